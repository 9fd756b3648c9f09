"""The closed-loop runner: a scenario, a plant, the cascade -> a time series and its metrics.

Two paths give the same numbers: for the linear and nonlinear plants the whole loop runs compiled
(``kernel.run_closed_loop``), and a plant may offer its own ``run_closed_loop`` (the MuJoCo plant
does: the per-step arithmetic compiled, only MuJoCo's calls left in Python); for any other plant
(your own object with ``reset``/``step``) the same compiled controller is stepped from Python.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..control import CascadeController, CascadeGains, ControllerOptions, pack_controller_params
from ..design import Gains
from ..errors import InputError
from ..params import Params, default_params
from ..plants import MAX_SUBSTEP, make_plant, pack_plant_params
from . import kernel as K
from .metrics import oscillation_verdict, push_response, step_info
from .scenario import Scenario


@dataclass
class SimResult:
    scenario: Scenario
    plant: str
    data: np.ndarray            # rows of K.COLUMNS, SI units
    fell_at: float | None       # time the ball left the plate (None: it stayed on)
    fell_position: tuple[float, float] | None  # where, in plate coordinates (m)
    gains: CascadeGains
    options: ControllerOptions

    def col(self, name: str) -> np.ndarray:
        return self.data[:, K.COLUMNS.index(name)]

    @property
    def t(self) -> np.ndarray:
        return self.col("t")

    def metrics(self) -> dict:
        return run_metrics(self)

    def write_csv(self, path: Path) -> None:
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(K.COLUMNS)
            for row in self.data:
                w.writerow([f"{v:.9g}" for v in row])


def _options_for(plant: str, opts: ControllerOptions) -> ControllerOptions:
    # the linear plant is exactly eq. (21)-(24) in the loop: nothing saturates there
    return replace(opts, saturate=False) if plant == "linear" else opts


def simulate(scenario: Scenario, *, plant: str | object | None = None, params: Params | None = None,
             gains: Gains | None = None, options: ControllerOptions | None = None,
             duration: float | None = None, disturbances: bool = True, record_every: int = 1,
             compiled: bool = True, initial_state: dict | None = None, progress=None) -> SimResult:
    """Run ``scenario`` in closed loop.

    Parameters
    ----------
    plant : 'linear', 'nonlinear', 'multibody' or a plant object; default the scenario's.
    gains : outer PID gains; default the scenario's, else the §IV-E design.
    options : controller options; default the scenario's.
    compiled : use the fused compiled loop where the plant allows it (same result, faster).
    progress : optional callable(fraction) for long runs on the Python path.
    """
    p = params or default_params()
    sc = scenario if disturbances else scenario.without_pushes()
    if duration is not None:
        sc = replace(sc, duration=float(duration))
    plant = plant or sc.plant
    plant_obj = make_plant(plant, p) if isinstance(plant, str) else plant
    pname = plant if isinstance(plant, str) else getattr(plant_obj, "name", type(plant_obj).__name__)
    opts = _options_for(pname, options or sc.controller)
    designed = CascadeGains.designed(p)
    cg = CascadeGains(gains or sc.gains or designed.outer, designed.inner)
    ts = opts.sample_time
    n_steps = int(round(sc.duration / ts))
    ref_t, ref_x, ref_y = sc.ref_arrays()
    pushes = sc.push_array()
    m0 = plant_obj.reset(initial_state)
    if compiled and hasattr(plant_obj, "kind") and plant_obj.kind in (K.LINEAR, K.NONLINEAR):
        rec = np.zeros((n_steps // record_every + 1, len(K.COLUMNS)))
        cp = pack_controller_params(cg, opts, p)
        state = plant_obj.state.copy()
        rows, fell = K.run_closed_loop(plant_obj.kind, state, plant_obj.pp, cp, ref_t, ref_x,
                                       ref_y, pushes, n_steps, plant_obj.n_sub(ts), record_every, rec)
        data = rec[:rows]
        if fell < 0:
            return SimResult(sc, pname, data, None, None, cg, opts)
        return SimResult(sc, pname, data, fell * ts, (float(state[0]), float(state[2])), cg, opts)
    fast = getattr(plant_obj, "run_closed_loop", None)
    if compiled and fast is not None and abs(ts - getattr(plant_obj, "timestep", -1.0)) < 1e-12:
        data, fell_at, fell_pos = fast(pack_controller_params(cg, opts, p), ref_t, ref_x, ref_y, pushes,
                                       n_steps, record_every)
        return SimResult(sc, pname, data, fell_at, fell_pos, cg, opts)
    ctrl = CascadeController(cg, opts, p)
    ctrl.reset(m0)
    m = m0
    show_ref = getattr(plant_obj, "set_reference", None)  # lets a recording plant mark the reference
    rows = []
    fell_at = fell_pos = None
    for k in range(n_steps + 1):
        t = k * ts
        xr, yr = K.reference_at(t, ref_t, ref_x, ref_y)
        fx, fy = K.push_at(t, pushes)
        u = ctrl.step(m, xr, yr)
        if show_ref is not None:
            show_ref(xr, yr)
        if k % record_every == 0:
            ax, ay = plant_obj.platform_angles()
            rows.append((t, m.x, m.y, xr, yr, m.theta_x, m.theta_y, ax, ay, u[0], u[1], fx, fy))
        if not plant_obj.ball_on_plate():
            fell_at, fell_pos = t, plant_obj.plate_position()
            break
        if k < n_steps:
            m = plant_obj.step(u[:2], (fx, fy), ts)
        if progress is not None and k % 500 == 0:
            progress(k / n_steps)
    data = np.array(rows, dtype=float).reshape(-1, len(K.COLUMNS))
    return SimResult(sc, pname, data, fell_at, fell_pos, cg, opts)


def _band(step: float) -> float:
    """Settling band: 2 % of the step (MATLAB's default), at least 1 mm."""
    return max(0.02 * abs(step), 1e-3)


def run_metrics(res: SimResult) -> dict:
    """Step metrics on the reference step (before the first push), per-push figures, run figures."""
    sc = res.scenario
    t = res.t
    win_end = min(sc.first_event_after_start, t[-1] + 1e-9)
    sel = t < win_end - 1e-12
    axes = {}
    for axis in ("x", "y"):
        pos, ref = res.col(axis), res.col(f"{axis}_ref")
        r = float(ref[sel][-1]) if sel.any() else float(ref[0])
        info = step_info(t[sel], pos[sel], y_final=r, settling_threshold=_band(r) / abs(r) if r else 0.02)
        final = float(pos[sel][-1]) if sel.any() else math.nan
        axes[axis] = {
            "reference_mm": r * 1e3, "final_mm": final * 1e3,
            "rise_time_s": _nan_none(info["rise_time"]),
            "settling_time_s": info["settling_time"],
            "overshoot_pct": _nan_none(info["overshoot"]),
            "undershoot_pct": _nan_none(info["undershoot"]),
            "peak_time_s": _nan_none(info["peak_time"]),
            "steady_state_error_mm": (final - r) * 1e3,
        }
    ex, ey = res.col("x") - res.col("x_ref"), res.col("y") - res.col("y_ref")
    radial = np.hypot(ex, ey)
    starts = [p.t for p in sc.pushes]
    band = max(_band(float(res.col("x_ref")[-1])), _band(float(res.col("y_ref")[-1])))
    dist = []
    for i, p in enumerate(sc.pushes):
        if p.t > t[-1]:
            break  # the run ended (or the ball fell) before this push
        t_end = starts[i + 1] if i + 1 < len(starts) else t[-1] + 1e-9
        pr = push_response(t, radial, p.t, t_end, band)
        dist.append({"t_s": p.t, "duration_s": p.duration, "force_n": [p.fx, p.fy],
                     "peak_deviation_mm": pr["peak_deviation"] * 1e3,
                     "recovery_time_s": pr["recovery_time"]})
    # judge stability after the last push the run saw (or over its second half, without one)
    seen = [p for p in sc.pushes if p.t <= t[-1]]
    t_from = (seen[-1].t + seen[-1].duration) if seen else min(win_end, t[-1]) / 2
    verdicts = [oscillation_verdict(t, e, t_from, band) for e in (ex, ey)]
    on_plate = res.fell_at is None
    stable = on_plate and all(v["stable"] for v in verdicts)
    kinds = [v["kind"] for v in verdicts]
    out = {
        "scenario": sc.name, "plant": res.plant, "ball_on_plate": on_plate, "stable": stable,
        "stability": "left the plate" if not on_plate else ("settled" if stable else
                                                            next(k for k in kinds if k != "settled")),
        "axes": axes, "disturbances": dist,
        "max_tilt_deg": math.degrees(float(np.max(np.abs(res.data[:, [7, 8]])))) if len(t) else math.nan,
        "max_motor_angle_deg": math.degrees(float(np.max(np.abs(res.data[:, [5, 6]])))),
        "max_voltage_v": float(np.max(np.abs(res.data[:, [9, 10]]))),
        "gains": {"outer": list(res.gains.outer.as_tuple()), "inner": list(res.gains.inner.as_tuple())},
        "derivative": res.options.derivative,
        "duration_s": float(t[-1]) if len(t) else 0.0,
    }
    if not on_plate:
        out["left_plate"] = {"t_s": res.fell_at, "x_mm": res.fell_position[0] * 1e3,
                             "y_mm": res.fell_position[1] * 1e3}
    return out


def _nan_none(v):
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def write_outputs(res: SimResult, out: Path, metrics: dict | None = None) -> list[Path]:
    """timeseries.csv, metrics.json and the figures into ``out``."""
    from ..report.figures import simulation_figures
    out.mkdir(parents=True, exist_ok=True)
    res.write_csv(out / "timeseries.csv")
    metrics = metrics or res.metrics()
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    return [out / "timeseries.csv", out / "metrics.json", *simulation_figures(res, out)]


def batch_simulate(scenario: Scenario, outer_gains=None, *, plant: str = "nonlinear",
                   params: Params | None = None, param_sets: list[Params] | None = None,
                   options: ControllerOptions | None = None, duration: float | None = None,
                   progress: bool = False) -> np.ndarray:
    """Run the scenario once per gain set and/or parameter set, in parallel, compiled.

    Parameters
    ----------
    outer_gains : N x 3 (kp, ki, kd) or one row for all runs; None: the §IV-E design.
    param_sets : one :class:`Params` per run (e.g. a sweep of ball masses); None: ``params`` for all.
        The inner loop keeps the design computed from ``params`` (the controller a user would build).
    progress : show a progress bar (the runs go in chunks; the numbers are the same).

    Returns the kernel's summary (N x 7), taken on the reference step before the first push: x, y
    at the end of that window (m), settling time x, y (2 % band, at least 1 mm; s, NaN if not
    settled), peak x, peak y (m, towards the reference); and the time the ball left the plate (s,
    NaN if never).
    """
    p = params or default_params()
    opts = _options_for(plant, options or scenario.controller)
    designed = CascadeGains.designed(p)
    g = np.atleast_2d(np.asarray(designed.outer.as_tuple() if outer_gains is None else outer_gains, dtype=float))
    pps = np.atleast_2d(np.array([pack_plant_params(q) for q in (param_sets or [p])]))
    n = max(g.shape[0], pps.shape[0])
    for name, rows in (("outer_gains", g), ("param_sets", pps)):
        if rows.shape[0] not in (1, n):
            raise InputError(f"{name}: {rows.shape[0]} rows; give 1 or {n}")
    g = np.broadcast_to(g, (n, 3))
    pp = np.ascontiguousarray(np.broadcast_to(pps, (n, pps.shape[1])))
    base_cp = pack_controller_params(designed, opts, p)
    cp = np.repeat(base_cp[None, :], n, axis=0)
    cp[:, K.C_KPO], cp[:, K.C_KIO], cp[:, K.C_KDO] = g[:, 0], g[:, 1], g[:, 2]
    kind = K.LINEAR if plant == "linear" else K.NONLINEAR
    dur = duration or scenario.duration
    n_steps = int(round(dur / opts.sample_time))
    ref_t, ref_x, ref_y = scenario.ref_arrays()
    summary = np.zeros((n, 7))
    n_sub = max(1, int(np.ceil(opts.sample_time / MAX_SUBSTEP - 1e-9)))
    sc = replace(scenario, duration=dur)
    t_window = min(sc.first_event_after_start, dur + opts.sample_time)
    chunk = max(64, n // 40) if progress else n
    from tqdm import tqdm
    with tqdm(total=n, desc="batch", unit="run", disable=not progress) as bar:
        for i in range(0, n, chunk):
            j = min(n, i + chunk)
            K.run_batch(kind, np.zeros(K.NS), pp[i:j], cp[i:j], ref_t, ref_x, ref_y, sc.push_array(), n_steps,
                        n_sub, 0.02, t_window, summary[i:j])
            bar.update(j - i)
    return summary
