"""Your own controller in the loop: any object with ``reset(m)`` and ``step(k, m, ref)``.

- ``m``: a ``plants.Measurement`` (x, y, theta_x, theta_y, SI) as the simulated sensors report it
  (``[sensor]``, ``[camera]``/``[touch_panel]``, ``[encoder]`` of the parameters);
- ``ref``: a :class:`Reference` at sample ``k`` (t = k·T_s): x, y (m) and, on a path, vx, vy (m/s)
  and ax, ay (m/s²); zero for steps;
- ``step`` returns the motor voltages (V_x, V_y); the simulated driver (``[driver]``) applies them,
  within the supply.

``simulate(scenario, controller=obj)`` runs it on any plant through the generic loop
(``runner.closed_loop``); from the CLI, ``--controller package.module:ClassName`` builds it (with the
keyword arguments of ``--controller-params FILE.toml``). The batch, ``tune``, ``sweep`` and
``export c`` need a compiled law and refuse it (``controllers.check_controller_name`` says why).
"""

from __future__ import annotations

import importlib
import inspect
import math
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control import ControllerOptions, hardware, law
from ..errors import InputError
from ..params import Params, read_text_file, short_text
from ..plants.base import Measurement


@dataclass(frozen=True)
class Reference:
    """Where the ball should be at a sample, and how the reference moves there (SI)."""
    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    ax: float = 0.0
    ay: float = 0.0


def is_user_controller(obj) -> bool:
    """An object the loop can run as a controller: it has ``reset`` and ``step`` methods."""
    return not isinstance(obj, str) and callable(getattr(obj, "reset", None)) and callable(getattr(obj, "step", None))


def is_python_spec(name) -> bool:
    """``--controller`` text naming a Python class (``module:Class``) rather than a compiled law."""
    return isinstance(name, str) and ":" in name


def load_user_controller(spec: str, params_file: str | None = None, where: str = "--controller"):
    """Build ``module:Class`` (with the keyword arguments of the TOML file ``params_file``)."""
    mod_name, _, cls_name = spec.partition(":")
    if not mod_name or not cls_name or not all(p.isidentifier() for p in mod_name.split(".")) \
            or not cls_name.isidentifier():
        raise InputError(f"{where}: expected package.module:ClassName, got {short_text(spec)}")
    if "" not in sys.path and str(Path.cwd()) not in sys.path:
        sys.path.insert(0, str(Path.cwd()))     # a module in the folder the command runs in
    try:
        mod = importlib.import_module(mod_name)
    except Exception as exc:   # the user's module: whatever it raises on import is theirs
        raise InputError(f"{where}: cannot import {mod_name!r} ({type(exc).__name__}: {short_text(str(exc), 80)})") from None
    cls = getattr(mod, cls_name, None)
    if cls is None:
        raise InputError(f"{where}: {mod_name!r} has no {cls_name!r}")
    kwargs = {}
    if params_file is not None:
        text = read_text_file(Path(params_file), "--controller-params")
        try:
            kwargs = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"--controller-params: not valid TOML: {exc}") from None
    try:
        obj = cls(**kwargs)
    except Exception as exc:
        raise InputError(f"{where}: {cls_name}({', '.join(kwargs)}) failed ({type(exc).__name__}: "
                         f"{short_text(str(exc), 80)})") from None
    check_user_controller(obj, where)
    return obj


def check_user_controller(obj, where: str = "controller") -> None:
    for meth, n in (("reset", 1), ("step", 3)):
        f = getattr(obj, meth, None)
        if not callable(f):
            raise InputError(f"{where}: {type(obj).__name__} has no {meth}() method")
        try:
            inspect.signature(f).bind(*range(n))
        except TypeError:
            args = "m" if meth == "reset" else "k, m, ref"
            raise InputError(f"{where}: {type(obj).__name__}.{meth} must take ({args})") from None
        except ValueError:
            pass   # a builtin without a signature: called as it is


class UserControl:
    """A user's controller as ``runner.closed_loop``'s controller: the sensors before it and the driver
    after it, as the compiled laws have (``loop.control``), the reference with its derivatives."""

    def __init__(self, user, scenario, p: Params, options: ControllerOptions, n_steps: int):
        from .controllers import design_controller
        self.user = user
        # the sensor and driver fields of a record of p (the law's own fields are not read)
        self.rec = design_controller("paper", p, options).records(options, p)
        self.c = self.rec[0]
        self.memory = law.new_memory()
        self.cs = self.memory[0]   # the same memory, as a record
        self._plain = law.as_plain(self.rec)
        ts = options.sample_time
        t = np.arange(n_steps + 1) * ts
        if scenario.path is not None:
            self.ref = np.column_stack(scenario.path.sample(t))
        else:
            from . import loop
            ref_t, ref_x, ref_y = scenario.ref_arrays(ts)
            xy = np.array([loop.reference_at(tk, ref_t, ref_x, ref_y) for tk in t]).reshape(-1, 2)
            self.ref = np.column_stack([xy, np.zeros((len(t), 4))])
        self.vmax = float(self.c["max_voltage"])
        self.name = type(user).__name__

    def reset(self, x, y, thx, thy) -> None:
        law.controller_reset(self.cs, x, y, thx, thy)   # the sensor's frames (the law's part is unread)
        try:
            self.user.reset(Measurement(float(x), float(y), float(thx), float(thy)))
        except Exception as exc:
            raise InputError(f"controller: {self.name}.reset raised {type(exc).__name__}: {short_text(str(exc), 80)}") from None

    def control(self, k, x, y, thx, thy, xr, yr):
        xs, ys, tx, ty = hardware.sense_held(k, self._plain, self.memory, x, y, thx, thy)
        r = self.ref[min(k, len(self.ref) - 1)]
        try:
            out = self.user.step(k, Measurement(float(xs), float(ys), float(tx), float(ty)), Reference(*map(float, r)))
        except Exception as exc:   # the user's code: what it raises is reported, in one line, as theirs
            raise InputError(f"controller: {self.name}.step raised {type(exc).__name__} at sample {k}: "
                             f"{short_text(str(exc), 80)}") from None
        try:
            vx, vy = (float(v) for v in out)
        except (TypeError, ValueError):
            raise InputError(f"controller: {self.name}.step returned {short_text(out)}; expected (V_x, V_y)") from None
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise InputError(f"controller: {self.name}.step returned ({vx}, {vy}) at sample {k}; expected finite volts")
        vx, vy = (min(max(v, -self.vmax), self.vmax) for v in (vx, vy))   # the supply
        return hardware.drive_held(self._plain, vx, vy)
