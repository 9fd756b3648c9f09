"""Scenarios are data: reference steps, finger pushes, gains, plant and controller options.

A scenario file is TOML, SI units::

    name = "mytest"
    description = "..."
    duration = 25.0            # s
    plant = "nonlinear"        # linear | nonlinear | multibody
    [[reference]]              # piecewise-constant reference, from t on
    t = 0.0                    # s
    x = 0.050                  # m
    y = 0.050                  # m
    # ... or one [reference] table naming a path (circle, figure8, square, waypoints, csv: sim.paths)
    [[push]]                   # a finger push: a force on the ball for a while
    t = 10.0                   # s (start)
    duration = 0.1             # s
    fx = 0.0                   # N
    fy = -0.05                 # N
    [start]                    # where the ball is placed at rest (default the centre)
    x = 0.055                  # m
    y = 0.055                  # m
    [gains]                    # outer PID gains; omit for the §IV-E design
    kp = 16.49
    ki = 0.0
    kd = 6.5
    [controller]               # any of: name (paper | pid | lqr | mpc | a plug-in law's), derivative
                               # (measurement | error), filter_n, outer_filter_n (rad/s),
                               # sample_time (s), saturate, feedforward (on a path; default true)
    derivative = "measurement"

Only these keys are read; any other is refused in one line naming it and the allowed ones. Omitted:
``plant`` nonlinear, ``duration`` 25 s, a push's ``duration`` 0.1 s, ``[gains]`` the design's,
``[controller]`` the paper's cascade with its options' defaults.

Built in: ``test1`` ... ``test6`` of §V, the paths ``circle``, ``figure8``, ``square``, and
``centre`` (Project Moab's "centre the ball", for the three-arm plate: ``examples/moab.toml``)
(``ballplate scenarios`` lists them).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path as FilePath

import numpy as np

from ..control import ControllerOptions
from ..design import Gains
from ..errors import InputError
from ..params import Params, check_number, limits, parse_toml, read_text_file, short_text
from ..plants import check_plant_name
from .controllers import check_controller_name
from .paths import Path, path_from_dict

BUILTIN = tuple(f"test{i}" for i in range(1, 7))   # the paper's tests (§V)
PUSHED = BUILTIN[:3]                # tests 1-3: the design gains, with finger pushes (§V)
SETTLING = tuple(n for n in BUILTIN if n != "test5")   # all but test 5, which its gains leave at the verge (Fig. 33)
PATHS = ("circle", "figure8", "square")              # built-in paths to follow (sim.paths)
RIGS = ("centre", "moab-test1", "moab-test2", "moab-test3")        # built-in scenarios of other rigs (the three-arm plate's)


@dataclass(frozen=True)
class Push:
    t: float
    duration: float
    fx: float
    fy: float


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration: float
    references: tuple[tuple[float, float, float], ...]  # (t, x, y)
    pushes: tuple[Push, ...] = ()
    gains: Gains | None = None  # outer; None = designed
    plant: str = "nonlinear"
    options: ControllerOptions = field(default_factory=ControllerOptions)   # the [controller] table but its name
    controller_name: str = "paper"   # sim.controllers.CONTROLLERS
    path: Path | None = None          # a moving reference (then ``references`` holds its start only)
    start: tuple[float, float] = (0.0, 0.0)   # m: the ball placed at rest there, plate axes

    def start_state(self) -> dict | None:
        """The plants' ``reset`` state of :attr:`start` (None at the centre)."""
        return None if self.start == (0.0, 0.0) else {"x": self.start[0], "y": self.start[1]}

    def ref_arrays(self, sample_time: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ref_t, ref_x, ref_y): the steps, or a path sampled once per controller sample
        (``sample_time``, default the scenario's)."""
        if self.path is not None:
            return self.path.table(self.duration, sample_time or self.options.sample_time)
        r = np.array(self.references, dtype=float).reshape(-1, 3)
        return r[:, 0].copy(), r[:, 1].copy(), r[:, 2].copy()

    def push_array(self) -> np.ndarray:
        a = np.array([(p.t, p.duration, p.fx, p.fy) for p in self.pushes], dtype=float)
        return a.reshape(-1, 4)

    def without_pushes(self) -> "Scenario":
        return replace(self, pushes=())

    @property
    def first_event_after_start(self) -> float:
        """End of the reference-step window: the first push or the next reference change."""
        times = [p.t for p in self.pushes] + [r[0] for r in self.references if r[0] > 0]
        if self.path is not None:
            times.append(self.path.start)   # a path is no step: no step window after it starts
        return min(times) if times else self.duration


#: the keys a scenario file may hold, by table (what the module's docstring documents; a test checks
#: that it names each)
KEYS = {"": {"name", "description", "duration", "plant", "reference", "push", "gains", "controller", "start"},
        "start": {"x", "y"},
        "reference": {"t", "x", "y"}, "push": {"t", "duration", "fx", "fy"}, "gains": {"kp", "ki", "kd"},
        "controller": {"name", "derivative", "filter_n", "outer_filter_n", "sample_time", "saturate", "feedforward"}}
_TOP = KEYS[""]


def _table_keys(where: str, d: dict, allowed: set[str]) -> None:
    if not isinstance(d, dict):
        raise InputError(f"{where}: expected a table")
    for k in d:
        if k not in allowed:
            raise InputError(f"{where}.{short_text(k)}: unknown key; allowed: {', '.join(sorted(allowed))}")


def scenario_from_dict(d: dict, source: str = "scenario", params=None, base_dir: FilePath | None = None) -> Scenario:
    """Build and validate a :class:`Scenario` from parsed TOML, within ``params.limits(params)``;
    a path's CSV file is found relative to ``base_dir`` (the scenario file's folder)."""
    lim = limits(params)
    _table_keys(source, d, _TOP)
    name = d.get("name", source)
    # printed on terminals and in reports: no control characters (ESC, NUL) reach them
    if not isinstance(name, str):
        raise InputError(f"{source}.name: expected a string")
    if not name.isprintable() or not 0 < len(name) <= 200:
        raise InputError(f"{source}.name: expected 1 to 200 printable characters")
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise InputError(f"{source}.description: expected a string")
    if not all(c.isprintable() or c in "\n\t" for c in desc) or len(desc) > 2000:
        raise InputError(f"{source}.description: expected at most 2000 printable characters")
    duration = check_number(f"{source}.duration", d.get("duration", 25.0), unit="s", maximum=lim.duration)
    plant = check_plant_name(d.get("plant", "nonlinear"), f"{source}.plant")
    refs = d.get("reference", [])
    path = None
    if isinstance(refs, dict) and "path" in refs:
        path = path_from_dict(refs, f"{source}.reference", lim.reference, base_dir)
        x0, y0, *_ = path.sample(np.array([0.0]))
        refs = [{"t": 0.0, "x": float(x0[0]), "y": float(y0[0])}]
    if not isinstance(refs, list) or not refs:
        raise InputError(f"{source}.reference: give at least one [[reference]] with t, x, y (s, m), or one "
                         "[reference] table with a path")
    references = []
    for i, r in enumerate(refs):
        w = f"{source}.reference[{i}]"
        _table_keys(w, r, KEYS["reference"])
        t = check_number(f"{w}.t", r.get("t", 0.0), positive=False, minimum=0.0, maximum=lim.duration, unit="s")
        x = check_number(f"{w}.x", r.get("x", 0.0), positive=False, minimum=-lim.reference, maximum=lim.reference,
                         unit="m (on the plate)")
        y = check_number(f"{w}.y", r.get("y", 0.0), positive=False, minimum=-lim.reference, maximum=lim.reference,
                         unit="m (on the plate)")
        references.append((t, x, y))
    references.sort(key=lambda r: r[0])
    start = (0.0, 0.0)
    if "start" in d:
        _table_keys(f"{source}.start", d["start"], KEYS["start"])
        sx, sy = (check_number(f"{source}.start.{k}", d["start"].get(k, 0.0), positive=False, minimum=-lim.reference,
                               maximum=lim.reference, unit="m (on the plate)") for k in ("x", "y"))
        start = (sx, sy)
    if params is not None and params.mechanism.kind == "three-arm":   # a disc: the reach is a radius
        for w, (x, y) in [(f"{source}.start", start)] + [(f"{source}.reference[{i}]", r[1:]) for i, r in enumerate(references)]:
            if np.hypot(x, y) > lim.reference:
                raise InputError(f"{w}: must lie within {lim.reference:g} m of the centre (the round plate, less the "
                                 f"ball's radius), got {np.hypot(x, y):.4g} m")
    pushes = []
    raw_pushes = d.get("push", [])
    if not isinstance(raw_pushes, list):
        raise InputError(f"{source}.push: give [[push]] tables with t, duration, fx, fy (s, s, N, N)")
    for i, p in enumerate(raw_pushes):
        w = f"{source}.push[{i}]"
        _table_keys(w, p, KEYS["push"])
        if "t" not in p:
            raise InputError(f"{w}.t: missing: the push's start time, s")
        pushes.append(Push(check_number(f"{w}.t", p.get("t"), positive=False, minimum=0.0, maximum=lim.duration,
                                        unit="s"),
                           check_number(f"{w}.duration", p.get("duration", 0.1), unit="s", minimum=1e-4,
                                        maximum=lim.push_duration),
                           check_number(f"{w}.fx", p.get("fx", 0.0), positive=False, minimum=-lim.push_force,
                                        maximum=lim.push_force, unit="N"),
                           check_number(f"{w}.fy", p.get("fy", 0.0), positive=False, minimum=-lim.push_force,
                                        maximum=lim.push_force, unit="N")))
    gains = None
    if "gains" in d:
        g = d["gains"]
        _table_keys(f"{source}.gains", g, KEYS["gains"])
        gains = Gains(*(check_number(f"{source}.gains.{k}", g.get(k, 0.0), positive=False, minimum=0.0,
                                     maximum=lim.max_gain) for k in ("kp", "ki", "kd")))
    copts = d.get("controller", {})
    _table_keys(f"{source}.controller", copts, KEYS["controller"])
    copts = dict(copts)
    cname = check_controller_name(copts.pop("name", "paper"), f"{source}.controller.name")
    try:
        opts = ControllerOptions(**copts)
    except InputError as exc:
        raise InputError(f"{source}.controller.{exc}") from None
    return Scenario(name, str(desc), duration, tuple(references), tuple(pushes), gains, plant, opts, cname, path,
                    start)


def load_scenario(name_or_path: str, params: Params | None = None) -> Scenario:
    """A built-in scenario by name (``test1``...``test6``) or a TOML file by path."""
    if name_or_path in BUILTIN + PATHS + RIGS:
        text = resources.files("ballplate.scenarios").joinpath(f"{name_or_path}.toml").read_text("utf-8")
        source = name_or_path
        base = None
    else:
        path = FilePath(name_or_path)
        if not path.suffix == ".toml" and not path.exists():
            raise InputError(f"scenario: unknown scenario {name_or_path!r}; built in: {', '.join(BUILTIN + PATHS + RIGS)}, "
                             "or give a .toml file")
        text = read_text_file(path, "scenario")
        source = path.stem
        base = path.parent
    return scenario_from_dict(parse_toml(text, "scenario", source), source, params, base)


def list_scenarios() -> list[Scenario]:
    """The paper's tests, the built-in paths, then the other rigs' scenarios."""
    return [load_scenario(n) for n in BUILTIN + PATHS + RIGS]

