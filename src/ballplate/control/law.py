"""The registry of compiled laws, and what is made from it: the controller record, the controller's
memory and the one compiled step every loop calls, whichever law a record holds.

- :data:`LAWS`: name -> ``control.lawspec.Law``, in order: the built-ins (:data:`BUILTIN`, one line
  per law), then the plug-ins, each a module with a ``LAW`` named by an entry point of the group
  ``ballplate.laws`` or in ``$BALLPLATE_LAWS`` (module names, comma-separated). They are read when
  this module is first imported, before any kernel compiles; a plug-in's source is part of the
  kernels' cache stamp (``ballplate.jit``), so a cached loop never runs without it.
- :data:`CONTROLLER_DTYPE`: the common fields (``lawspec.COMMON_FIELDS``), ``law`` (the record's law,
  its :func:`code`), every law's own fields, the sensors' and driver's (``hardware.HARDWARE_FIELDS``).
- :data:`STATE_DTYPE`: the memory, one named part per law (its ``state`` dtype) and ``sensor``
  (``hardware.STATE``); :func:`new_state` makes one.
- :func:`controller_reset`, :func:`controller_step`: generated from the registry, one branch per law
  (an unknown ``law`` code gives NaN voltages: the run diverges and says so, rather than running
  another law's code).
"""

from __future__ import annotations

import math
import os
from importlib import import_module, metadata
from pathlib import Path

import numba as nb
import numpy as np

from .. import jit
from ..errors import InputError
from . import hardware, lqr, mpc, pid
from .lawspec import COMMON_FIELDS, FF_WIDTH, Law

#: the built-in laws, in their codes' order (0, 1, ...): adding a law is its module and one entry here
BUILTIN = (pid.LAW, lqr.LAW, mpc.LAW)
ENTRY_POINTS = "ballplate.laws"
ENV = "BALLPLATE_LAWS"


def _plugins() -> list[tuple[Law, Path | None]]:
    """The plug-in laws (entry points, then ``$BALLPLATE_LAWS``) with their modules' files."""
    mods = [ep.value.split(":")[0] for ep in metadata.entry_points(group=ENTRY_POINTS)]
    mods += [m.strip() for m in os.environ.get(ENV, "").split(",") if m.strip()]
    out = []
    for name in dict.fromkeys(mods):
        try:
            mod = import_module(name)
        except ImportError as exc:
            raise InputError(f"{ENV}: cannot import the law module {name!r} ({exc})") from None
        lw = getattr(mod, "LAW", None)
        if not isinstance(lw, Law):
            raise InputError(f"{ENV}: {name} has no LAW (a ballplate.control.lawspec.Law; a law module imports "
                             "only ballplate.control.lawspec at its top, the rest inside its functions)")
        f = getattr(mod, "__file__", None)
        out.append((lw, Path(f).resolve() if f else None))
    return out


def _registry() -> dict[str, Law]:
    laws: dict[str, Law] = {}
    taken = {n for n, *_ in COMMON_FIELDS} | {n for n, *_ in hardware.HARDWARE_FIELDS} | {"law"}
    plugins = _plugins()
    jit.depend_on(Path(__file__).resolve(), [f for _, f in plugins if f is not None])
    for lw in [*BUILTIN, *(lw for lw, _ in plugins)]:
        if not lw.name.isidentifier() or lw.name in laws or lw.name == "sensor":
            raise InputError(f"{ENV}: a law's name must be a new identifier, got {lw.name!r}")
        clash = taken & {n for n, *_ in lw.fields}
        if clash:
            raise InputError(f"{ENV}: the law {lw.name} reuses the record field(s) {', '.join(sorted(clash))}")
        taken |= {n for n, *_ in lw.fields}
        laws[lw.name] = lw
    return laws


LAWS = _registry()
CONTROLLER_DTYPE = np.dtype([(n, np.float64) for n, *_ in COMMON_FIELDS] + [("law", np.float64)]
                            + [f for lw in LAWS.values() for f in lw.record_fields()]
                            + [(n, np.float64) for n, _, _ in hardware.HARDWARE_FIELDS])
STATE_DTYPE = np.dtype([(lw.name, lw.state) for lw in LAWS.values()] + [("sensor", hardware.STATE)])

#: a feedforward row that adds nothing (a reference without a path, or feedforward off)
NO_FEEDFORWARD = np.zeros(FF_WIDTH)


def code(name: str) -> float:
    """The ``law`` field's value of the named law."""
    return float(list(LAWS).index(name))


def name_of(rec) -> str:
    """The name of the law a record holds."""
    return list(LAWS)[int(rec["law"])]


def law_of(rec) -> Law:
    """The law a record holds."""
    return LAWS[name_of(rec)]


def units() -> dict[str, tuple[str, str]]:
    """(unit, meaning) of every field of the record but the sensors'."""
    out = {n: (u, d) for n, u, d in COMMON_FIELDS}
    out["law"] = ("-", "the law: " + ", ".join(f"{i}: {n}" for i, n in enumerate(LAWS)))
    for lw in LAWS.values():
        out.update({n: (u, d) for n, _, u, d in lw.fields})
    return out


def new_state():
    """The controller's memory (:data:`STATE_DTYPE`, zeros), for stepping a law from Python: a record
    that the compiled functions change in place."""
    return np.zeros(1, STATE_DTYPE)[0]


def new_memory() -> np.ndarray:
    """The controller's memory as an array of one (zeros): what a caller in Python that steps a law
    sample by sample passes (:func:`controller_step_held`); its ``[0]`` is :func:`new_state`'s record."""
    return np.zeros(1, STATE_DTYPE)


def as_plain(rec: np.ndarray) -> np.ndarray:
    """Controller records (a recarray or not) as a plain array of :data:`CONTROLLER_DTYPE` sharing their
    memory. From Python, numba takes a plain array of records in 0.3 µs, a recarray in 1.9 µs and one
    record in 8 µs (it types a scalar record's 600 fields at every call): for a call per sample, the
    difference is most of the time the loop spends outside the physics. Making the view costs 7 µs
    (numpy checks the 600 fields): a caller per sample makes it again only when its ``rec`` is another
    object (:class:`PlainOf`)."""
    return rec.view(dtype=CONTROLLER_DTYPE, type=np.ndarray)


class PlainOf:
    """:func:`as_plain` of a record array, made again only when the array is another object."""

    def __init__(self) -> None:
        self._of: np.ndarray | None = None
        self._view: np.ndarray | None = None

    def __call__(self, rec: np.ndarray) -> np.ndarray:
        if rec is not self._of or self._view is None:
            self._of, self._view = rec, as_plain(rec)
        return self._view


def _generated(name: str, src: list[str], scope: dict):
    """A numba function from generated source (its text kept as the function's ``__doc__``)."""
    text = "\n".join(src) + "\n"
    exec(compile(text, f"<ballplate.control.law: {name}>", "exec"), scope)  # noqa: S102 - our own text
    fn = scope[name]
    fn.__doc__ = text
    return nb.njit(inline="always")(fn)


def _zeros(part: str, dtype: np.dtype) -> list[str]:
    """Source lines that set every field of ``part`` (a record of ``dtype``) to 0, element by element."""
    lines = []
    for name in dtype.names or ():
        shape = dtype[name].shape
        if not shape:
            lines.append(f"    {part}.{name} = 0.0")
            continue
        idx = [f"i{d}" for d in range(len(shape))]
        for d, n in enumerate(shape):
            lines.append("    " + "    " * d + f"for {idx[d]} in range({n}):")
        lines.append("    " + "    " * len(shape) + f"{part}.{name}[{', '.join(idx)}] = 0.0")
    return lines


def _dispatch():
    scope = {"math": math, "sensor_reset": hardware.sensor_reset}
    reset = ["def _reset(cs, x, y, thx, thy):"]
    step = ["def _step(cs, c, x, y, thx, thy, xr, yr, ff):"]
    for i, lw in enumerate(LAWS.values()):
        scope[f"reset_{i}"], scope[f"step_{i}"] = lw.reset, lw.step
        reset += _zeros(f"cs.{lw.name}", lw.state)    # a law's reset starts from zeros, every time
        reset.append(f"    reset_{i}(cs.{lw.name}, x, y, thx, thy)")
        step += [f"    if c.law == {float(i)!r}:", f"        return step_{i}(cs.{lw.name}, c, x, y, thx, thy, xr, yr, ff)"]
    reset.append("    sensor_reset(cs.sensor, x, y)")
    step.append("    return math.nan, math.nan, 0.0, 0.0")
    return _generated("_reset", reset, scope), _generated("_step", step, scope)


_reset, _step = _dispatch()


# Called, not inlined, by the loops: compiled once (and cached) for every loop that runs a law, instead
# of typed and lowered again inside each (measured: a cold `simulate test1` compiles in 19.0 s against
# 23.1 s inlined; one run and the batch as fast, within the machine's noise)
@nb.njit(cache=True)
def controller_reset(cs, x, y, thx, thy):
    """Every law's memory and the sensor's for a start at this measurement (only the record's law
    reads its part). ``cs``: a record of :data:`STATE_DTYPE`."""
    _reset(cs, x, y, thx, thy)


@nb.njit(cache=True)
def controller_step(cs, c, x, y, thx, thy, xr, yr, ff):
    """One sample of the record's law: (V_x, V_y, θref_x, θref_y) from the measurement and the
    references (SI); ``ff`` a feedforward row (``lawspec.FF_WIDTH``; :data:`NO_FEEDFORWARD`: none)."""
    return _step(cs, c, x, y, thx, thy, xr, yr, ff)


@nb.njit(cache=True)
def controller_step_held(memory, crec, x, y, thx, thy, xr, yr, ff):
    """:func:`controller_step` on ``memory[0]`` and ``crec[0]``, given as arrays of one
    (:func:`new_memory`, :func:`as_plain`): the call for Python callers that step sample by sample."""
    return controller_step(memory[0], crec[0], x, y, thx, thy, xr, yr, ff)
