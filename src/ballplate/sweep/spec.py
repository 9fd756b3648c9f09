"""The sweep's spec: a TOML file naming a scenario, a plant, a controller and the parameters to vary.

::

    scenario = "test1"        # a built-in scenario or a scenario file (relative to the spec)
    plant = "nonlinear"       # nonlinear | linear (compiled batch) | multibody (one run after another)
    controller = "paper"      # paper | pid | lqr
    runs = 64                 # random draws (times the grid's points, if any)
    seed = 1                  # numpy Generator seed: the draws, and each run's sensor-noise seed
    chunk = 256               # runs per part (DIR/parts/), the unit of --resume and of the executors
    # duration = 25.0         # s, default the scenario's
    # params = "base.toml"    # a params file the draws start from (relative to the spec)
    [params]                  # ... and/or overrides of it, as in a params file
    sensor = { position = "touch", touch_noise = 0.0005 }
    [vary]                    # dotted parameter names (``ballplate params``), or gains.kp / ki / kd
    "motor.friction_torque" = { dist = "uniform", low = 0.0, high = 0.04 }
    "ball.mass" = { dist = "normal", mean = 0.032882, std = 0.003 }
    "gains.kd" = { dist = "grid", values = [-0.3, -0.4] }

Draws: draw ``i`` (of ``runs``) comes from its own ``numpy.random.Generator`` seeded with
``(seed, i)``, one value per uniform/normal entry in the order written, so run ``i`` is the same
whatever the sweep's size (a sweep can grow, and sweeps of different sizes compare run by run);
grid entries form a cartesian product, and run ``i`` is grid point ``i // runs`` with draw
``i % runs``. The whole table is drawn before anything runs, so it does not depend on the chunks or
the executor, and every drawn parameter set goes through ``Params``' own validation first.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..params import (
    SECTIONS,
    Params,
    check_number,
    default_params,
    is_number_field,
    load_params,
    parse_toml,
    read_text_file,
    short_text,
)
from ..plants import BATCH_PLANTS, PLANTS
from ..sim.controllers import check_controller_name, has_pid_gains, refuse_pid_gains
from ..sim.scenario import Scenario, load_scenario

TOP_KEYS = {"scenario", "plant", "controller", "runs", "seed", "chunk", "duration", "params", "vary"}
DISTS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "grid": ("values",)}
GAINS = ("kp", "ki", "kd")
MAX_RUNS = 1_000_000
SWEEP_PLANTS = (*BATCH_PLANTS, "multibody")   # the batch kernel's plants, and MuJoCo run by run


@dataclass(frozen=True)
class Vary:
    name: str          # dotted: "motor.friction_torque" or "gains.kp"
    dist: str
    args: tuple        # (low, high) | (mean, std) | (values...)


@dataclass(frozen=True)
class SweepSpec:
    scenario: Scenario
    scenario_arg: str          # what `ballplate simulate` is given to replay a run
    plant: str
    controller: str
    runs: int                  # draws per grid point
    seed: int
    chunk: int
    duration: float | None
    base: Params
    vary: tuple[Vary, ...]
    source: dict               # the parsed spec (its hash keys --resume)

    @property
    def grid(self) -> list[tuple]:
        g = [v.args for v in self.vary if v.dist == "grid"]
        return list(itertools.product(*g)) if g else [()]

    @property
    def n_runs(self) -> int:
        # counted, not built: a spec's grid is checked against MAX_RUNS before any of it exists
        return self.runs * math.prod(len(v.args) for v in self.vary if v.dist == "grid")

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.vary]

    def digest(self) -> str:
        return hashlib.sha256(json.dumps(self.source, sort_keys=True, default=str).encode()).hexdigest()[:16]


def param_field(name: str):
    """The dataclass field of a dotted parameter name, or an InputError listing what is allowed."""
    sec, _, key = name.partition(".")
    if sec == "gains":
        if key not in GAINS:
            raise InputError(f"vary.{short_text(name)}: unknown gain; allowed: gains.kp, gains.ki, gains.kd")
        return None
    if sec not in SECTIONS or not key:
        raise InputError(f"vary.{short_text(name)}: unknown parameter; give section.field of `ballplate params` "
                         f"({', '.join(SECTIONS)}) or gains.kp/ki/kd")
    sec_obj = getattr(default_params(), sec)
    numeric = [f.name for f in fields(sec_obj) if is_number_field(f)]
    if key not in numeric:
        raise InputError(f"vary.{short_text(name)}: unknown or non-numeric parameter; allowed in [{sec}]: {', '.join(numeric)}")
    return next(f for f in fields(sec_obj) if f.name == key)


def _parse_vary(name: str, d) -> Vary:
    where = f"vary.{short_text(name)}"
    param_field(name)
    if not isinstance(d, dict):
        raise InputError(f"{where}: expected a table {{ dist = \"uniform\", low = .., high = .. }}")
    dist = d.get("dist")
    if dist not in DISTS:
        raise InputError(f"{where}.dist: must be one of {', '.join(DISTS)}, got {short_text(dist)}")
    keys = set(d) - {"dist"}
    if keys != set(DISTS[dist]):
        extra = sorted(keys - set(DISTS[dist]))
        what = f"unknown key {short_text(extra[0])}" if extra else "missing " + ", ".join(sorted(set(DISTS[dist]) - keys))
        raise InputError(f"{where}: {what}; {dist} takes {', '.join(DISTS[dist])}")
    if dist == "grid":
        vals = d["values"]
        if not isinstance(vals, list) or not vals or len(vals) > 10_000:
            raise InputError(f"{where}.values: expected a list of 1 to 10000 numbers")
        return Vary(name, dist, tuple(check_number(f"{where}.values", v, positive=False) for v in vals))
    a, b = (check_number(f"{where}.{k}", d[k], positive=False) for k in DISTS[dist])
    if dist == "uniform" and not b >= a:
        raise InputError(f"{where}: high must be >= low, got low = {a:g}, high = {b:g}")
    if dist == "uniform" and not math.isfinite(b - a):
        raise InputError(f"{where}: high - low must be a finite number, got low = {a:g}, high = {b:g}")
    if dist == "normal" and b < 0:
        raise InputError(f"{where}.std: must be >= 0, got {b:g}")
    return Vary(name, dist, (a, b))


def _int(where: str, v, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise InputError(f"{where}: must be a whole number from {lo} to {hi}, got {short_text(v)}")
    return v


def spec_from_dict(d: dict, base_dir: Path = Path("."), source: str = "spec") -> SweepSpec:
    """Check every key of a parsed spec; an InputError names the first bad one."""
    if not isinstance(d, dict):
        raise InputError(f"{source}: expected a table of keys")
    for k in d:
        if k not in TOP_KEYS:
            raise InputError(f"{source}.{short_text(k)}: unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    base = default_params()
    ptab = d.get("params")
    if isinstance(ptab, str):
        base = load_params(base_dir / ptab)
    elif ptab is not None:
        if not isinstance(ptab, dict):
            raise InputError(f"{source}.params: expected a params file name or a table of overrides")
        base = base.with_overrides(ptab)
    sc_arg = d.get("scenario", "test1")
    if not isinstance(sc_arg, str) or not sc_arg:
        raise InputError(f"{source}.scenario: expected a scenario name (test1..test6) or a .toml file")
    if sc_arg.endswith(".toml"):
        sc_arg = str((base_dir / sc_arg))
    scenario = load_scenario(sc_arg, base)
    plant = d.get("plant", "nonlinear")
    if plant not in SWEEP_PLANTS:
        raise InputError(f"{source}.plant: must be one of {', '.join(SWEEP_PLANTS)}, got {short_text(plant)}")
    assert set(SWEEP_PLANTS) <= set(PLANTS)
    controller = check_controller_name(d.get("controller", scenario.controller_name), f"{source}.controller")
    runs = _int(f"{source}.runs", d.get("runs", 64), 1, MAX_RUNS)
    seed = _int(f"{source}.seed", d.get("seed", 0), 0, 2**63 - 1)
    chunk = _int(f"{source}.chunk", d.get("chunk", 256), 1, 100_000)
    dur = d.get("duration")
    if dur is not None:
        dur = check_number(f"{source}.duration", dur, unit="s", minimum=0.01, maximum=3600.0)
    vtab = d.get("vary", {})
    if not isinstance(vtab, dict):
        raise InputError(f"{source}.vary: expected a table of dotted parameter names")
    vary = tuple(_parse_vary(k, v) for k, v in vtab.items())
    if not has_pid_gains(controller) and any(v.name.startswith("gains.") for v in vary):
        refuse_pid_gains(controller, f"{source}.vary", "no PID gains to vary")
    spec = SweepSpec(scenario, sc_arg, plant, controller, runs, seed, chunk, dur, base, vary, d)
    if spec.n_runs > MAX_RUNS:
        raise InputError(f"{source}.runs: {spec.n_runs:,} runs with the grid; at most {MAX_RUNS:,}")
    return spec


def load_spec(path: str | Path) -> SweepSpec:
    path = Path(path)
    text = read_text_file(path, "spec")
    return spec_from_dict(parse_toml(text, "spec", path.name), path.parent, path.name)


def draw(spec: SweepSpec) -> np.ndarray:
    """The sample table, n_runs x len(vary) (SI), draw i from ``Generator((seed, i))``: see the module
    docstring."""
    drawn = [v for v in spec.vary if v.dist in ("uniform", "normal")]
    cols = {v.name: np.empty(spec.runs) for v in drawn}
    for i in range(spec.runs):
        rng = np.random.default_rng([spec.seed, i])
        for v in drawn:
            cols[v.name][i] = (rng.uniform(v.args[0], v.args[1]) if v.dist == "uniform"
                               else rng.normal(v.args[0], v.args[1]))
    grid = spec.grid
    gnames = [v.name for v in spec.vary if v.dist == "grid"]
    out = np.zeros((spec.n_runs, len(spec.vary)))
    for j, v in enumerate(spec.vary):
        if v.dist == "grid":
            g = gnames.index(v.name)
            out[:, j] = np.repeat([pt[g] for pt in grid], spec.runs)
        else:
            out[:, j] = np.tile(cols[v.name], len(grid))
    return out


def overrides(spec: SweepSpec, row: np.ndarray, run: int) -> tuple[dict, dict]:
    """(params overrides, gains) of one run: its drawn values, and its own sensor-noise seed."""
    ov: dict = {}
    gains: dict = {}
    for v, x in zip(spec.vary, row):
        sec, _, key = v.name.partition(".")
        if sec == "gains":
            gains[key] = float(x)
        else:
            ov.setdefault(sec, {})[key] = float(x)
    if hasattr(spec.base.sensor, "seed"):
        ov.setdefault("sensor", {})["seed"] = int((spec.seed * 1_000_003 + run) % 2**53)
    return ov, gains


def param_sets(spec: SweepSpec, samples: np.ndarray, lo: int, hi: int) -> tuple[list[Params], list[dict]]:
    """The Params (validated) and the gains of runs lo..hi-1."""
    ps, gs = [], []
    for i in range(lo, hi):
        ov, g = overrides(spec, samples[i], i)
        try:
            ps.append(spec.base.with_overrides(ov) if ov else spec.base)
        except InputError as exc:
            vals = ", ".join(f"{n} = {x:.6g}" for n, x in zip(spec.names, samples[i]))
            raise InputError(f"vary: run {i} ({vals}) is refused: {exc}") from None
        gs.append(g)
    return ps, gs


def validate_all(spec: SweepSpec, samples: np.ndarray) -> None:
    """Every drawn parameter set through Params' validation, before anything runs."""
    param_sets(spec, samples, 0, len(samples))
    for v in spec.vary:
        if v.name.startswith("gains."):
            j = spec.names.index(v.name)
            bad = np.flatnonzero(~(np.abs(samples[:, j]) <= 200.0))
            if bad.size:
                raise InputError(f"vary.{v.name}: run {bad[0]} draws {samples[bad[0], j]:.6g}; gains must be within ±200")
    if not all(math.isfinite(x) for x in samples.ravel()):
        raise InputError("vary: a draw is not a finite number")
