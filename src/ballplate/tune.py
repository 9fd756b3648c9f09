"""Auto-tuning of a cascade's outer gains (K_P, K_I, K_D): the part of §V the paper did by hand; and
of the MPC's weights (``[mpc]``'s Bryson weights on the ball's error, speed and integral: see
:data:`WEIGHTS`), searched in log10 over a factor of 5 either way, each run of a generation with its
own ``[mpc]`` (``sim.runner.batch_simulate``'s ``param_sets``).

Differential evolution (``scipy.optimize.differential_evolution``) evaluates each generation as one
compiled batch (``sim.runner.batch_simulate``, the whole population in parallel), under constraints
taken as penalties: the ball stays on the plate, the step settles, its overshoot is within
``max_overshoot_pct``, the motor angle stays within the linkage's limit, and (where the scenario
pushes) the push peak is no larger than the starting design's. The best gains are then replayed by
``sim.runner.simulate``, the same path as ``ballplate simulate --gains``, and what that run measures is
what ``tune`` reports, with the cost (penalties included) of the tuned gains and of the design
they started from. A design that breaks a constraint (the paper's 24 % overshoot against 5 %) costs
its penalty: the tuned gains beat it by meeting the constraints.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InputError
from .params import Params, check_number, default_params, limits
from .plants import BATCH_PLANTS, check_plant_name
from .sim import loop
from .sim.controllers import design_controller, refuse_pid_gains
from .sim.runner import batch_simulate, simulate
from .sim.scenario import Scenario
from .sim.verdict import folded_runs, settled_in_window

COSTS = {
    "settle": "the slower axis' 2 % settling time (s)",
    "itae": "ITAE of the step, ∫ t (|e_x| + |e_y|) dt (mm·s²)",
    "push": "the settling time plus the push peak in mm / 10 (both matter)",
    "tracking": "a path's RMS distance from the ball over its last two laps (mm; sim.tracking)",
}
PENALTY = 1e3
COL = {n: i for i, n in enumerate(loop.SUMMARY)}
#: the MPC's weights ``tune`` searches (``params.Mpc``; the others, the motor's and the voltage's, stay)
WEIGHTS = ("position", "speed", "integral")
WEIGHT_SPAN = 5.0     # the search's range: each weight from its value / 5 to x 5


@dataclass(frozen=True)
class TuneResult:
    gains: tuple[float, float, float]
    cost: float
    baseline_cost: float
    baseline_gains: tuple[float, float, float]
    metrics: dict            # simulate's metrics of the tuned gains
    baseline_metrics: dict   # ... and of the controller's own design
    batch_settling_time_s: float
    evaluations: int
    search_plant: str
    cost_terms: dict         # the tuned gains' cost, part by part (cost_terms): the figure, then each penalty
    weights: dict | None = None            # the MPC's tuned [mpc] weights (then gains are none: zeros)
    baseline_weights: dict | None = None   # ... and those it started from


def _step_reference(sc: Scenario) -> tuple[float, float]:
    ref_t, ref_x, ref_y = sc.ref_arrays()
    t = min(sc.first_event_after_start, sc.duration)
    xr = yr = 0.0
    for tk, x, y in zip(ref_t, ref_x, ref_y):
        if tk <= t:
            xr, yr = x, y
    return xr, yr


def batch_quantities(summary: np.ndarray, sc: Scenario, params: list[Params] | None = None) -> dict:
    """The figures a cost needs, per batch row (SI; overshoot in %). ``params``: each row's (or one for
    all; the defaults when None), for the linkage's fold angle."""
    xr, yr = _step_reference(sc)
    settle = np.maximum(summary[:, COL["settling_x"]], summary[:, COL["settling_y"]])
    over = np.zeros(len(summary))
    for ref, col in ((xr, "peak_x"), (yr, "peak_y")):
        if abs(ref) > 0:
            over = np.maximum(over, (summary[:, COL[col]] - abs(ref)) / abs(ref) * 100.0)
    return {"settle": settle, "overshoot": over, "itae": summary[:, COL["itae"]], "push_peak": summary[:, COL["push_peak"]],
            "fell": np.isfinite(summary[:, COL["fell_at"]]), "max_angle": summary[:, COL["max_motor_angle"]],
            "tracking": summary[:, COL["track_rms"]],
            "folded": folded_runs(summary, params or [default_params()])}


def run_quantities(res) -> dict:
    """The same figures from one ``simulate`` result (one-element arrays)."""
    m = res.metrics()
    sc = res.scenario
    stepped = [a for a in m["axes"].values() if a["reference_mm"] != 0.0]
    st = [a["last_entered_band_s"] for a in stepped]   # as the batch's summary: cost_terms judges the margin
    settle = max(st) if st and all(v is not None for v in st) else math.nan
    over = max(((a["overshoot_pct"] or 0.0) for a in stepped), default=0.0)
    t = res.t
    win = min(sc.first_event_after_start, sc.duration + 1.0)
    sel = t < win - 1e-12
    err = np.abs(res.col("x") - res.col("x_ref")) + np.abs(res.col("y") - res.col("y_ref"))
    itae = float(np.sum(t[sel] * err[sel]) * res.options.sample_time)
    dev = np.hypot(res.col("x") - res.col("x_ref"), res.col("y") - res.col("y_ref"))[~sel]
    return {"settle": np.array([settle]), "overshoot": np.array([over]), "itae": np.array([itae]),
            "push_peak": np.array([float(dev.max()) if dev.size else 0.0]), "fell": np.array([not m["ball_on_plate"]]),
            "max_angle": np.array([np.radians(m["max_motor_angle_deg"])]),
            "tracking": np.array([(m["tracking"] or {}).get("rms_mm") or math.nan]) / 1e3
            if m["ball_on_plate"] else np.array([math.nan]),
            "folded": np.array([m["linkage_folded_at_s"] is not None])}


def cost_terms(q: dict, sc: Scenario, cost: str, *, max_overshoot_pct: float, max_angle: float,
               push_limit: float | None) -> dict[str, np.ndarray]:
    """The parts of each run's cost, named (see the module docstring): ``cost`` (the figure asked
    for), then one penalty per broken constraint (zero where it holds). A step that enters its band
    within ``sim.verdict.SETTLE_MARGIN`` of its window's end counts as unsettled. On a path (cost
    ``tracking``) there is no step: the tracking error, with the plate, the fold and the motor angle
    as constraints."""
    if cost == "tracking":
        return {"tracking": q["tracking"] * 1e3, "ball fell": PENALTY * 10.0 * q["fell"],
                "linkage folded": PENALTY * 10.0 * q["folded"],
                f"motor angle past {np.degrees(max_angle):.1f} deg": PENALTY * np.maximum(q["max_angle"] - max_angle, 0.0)
                / max_angle}
    window = min(sc.first_event_after_start, sc.duration)
    unsettled = ~settled_in_window(q["settle"], window)
    settle = np.where(unsettled, 2.0 * sc.duration, q["settle"])
    terms = {cost: {"settle": settle, "itae": q["itae"] * 1e3, "push": settle + q["push_peak"] * 1e3 / 10.0}[cost],
             "ball fell": PENALTY * 10.0 * q["fell"],
             "linkage folded": PENALTY * 10.0 * q["folded"],
             "not settled": PENALTY * unsettled,
             f"overshoot past {max_overshoot_pct:g} %": PENALTY * np.maximum(q["overshoot"] - max_overshoot_pct, 0.0)
             / max_overshoot_pct,
             f"motor angle past {np.degrees(max_angle):.1f} deg": PENALTY * np.maximum(q["max_angle"] - max_angle, 0.0)
             / max_angle}
    if push_limit is not None:
        terms[f"push peak past {push_limit * 1e3:.2f} mm"] = PENALTY * np.maximum(q["push_peak"] - push_limit, 0.0) / push_limit
    return terms


def costs(q: dict, sc: Scenario, cost: str, **limits_) -> np.ndarray:
    """One cost per run: the sum of :func:`cost_terms` (a run whose figures are no number costs
    ``PENALTY * 100``)."""
    out = sum(cost_terms(q, sc, cost, **limits_).values())
    return np.where(np.isfinite(out), out, PENALTY * 100.0)


def tune(sc: Scenario, *, plant: str = "nonlinear", controller: str = "pid", cost: str = "settle",
         params: Params | None = None, max_overshoot_pct: float = 5.0, popsize: int = 10, generations: int = 20,
         seed: int = 1, progress: bool = False) -> TuneResult:
    """Tune the outer gains of ``controller`` on scenario ``sc`` (see the module docstring).

    The search runs on ``plant`` when it batches (linear, nonlinear) and on the nonlinear plant
    otherwise (the multibody plant then replays the result).
    """
    from scipy.optimize import differential_evolution
    from tqdm import tqdm
    p = params or default_params()
    if cost not in COSTS:
        raise InputError(f"cost: must be one of {', '.join(COSTS)}, got {cost!r}")
    if (cost == "tracking") != (sc.path is not None):
        raise InputError("cost: tracking is for a scenario with a path, and a path is tuned by tracking "
                         f"({sc.name} {'has' if sc.path is not None else 'has no'} path)")
    check_number("max_overshoot", max_overshoot_pct, unit="%", minimum=0.1, maximum=99.0)
    for name, v, top in (("popsize", popsize, 200), ("generations", generations, 1000)):
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= top:
            raise InputError(f"{name}: a whole number from 1 to {top}, got {v!r}")
    design = design_controller(controller, p, sc.options)
    search_plant = plant if plant in BATCH_PLANTS else "nonlinear"
    check_plant_name(search_plant, "plant", BATCH_PLANTS)
    if not design.has_pid_gains:
        if not design.keeps_limits:
            refuse_pid_gains(controller, "controller", "no PID gains or [mpc] weights to tune")
        return _tune_weights(sc, plant, search_plant, controller, cost, p, max_overshoot_pct, popsize, generations,
                             seed, progress)
    g0 = np.array(design.pid_gains.outer.as_tuple())
    lim = limits(p)
    base_sum = batch_simulate(sc, g0, plant=search_plant, params=p, controller=controller)
    push_limit = float(base_sum[0, COL["push_peak"]]) if sc.pushes else None
    kw: dict[str, Any] = dict(max_overshoot_pct=max_overshoot_pct, max_angle=lim.motor_angle * 1.2,
                              push_limit=push_limit)
    hi = np.minimum(np.maximum(3.0 * g0, 1.0), lim.max_gain)
    bounds = [(0.05 * g0[0], hi[0]), (0.0, hi[1]), (0.0, hi[2])]
    evaluations = [0]
    bar = tqdm(total=generations, desc="tune", unit="gen", disable=not progress)

    def f(x):   # x: 3 × S, the population: one batch
        g = np.asarray(x, dtype=float).T
        evaluations[0] += len(g)
        s = batch_simulate(sc, g, plant=search_plant, params=p, controller=controller)
        return costs(batch_quantities(s, sc, [p]), sc, cost, **kw)

    def cb(*_args, **_kw):
        bar.update(1)

    try:
        sol = differential_evolution(f, bounds, popsize=popsize, maxiter=generations, seed=seed, polish=False,
                                     vectorized=True, updating="deferred", x0=g0, callback=cb, tol=1e-6)
    finally:
        bar.close()
    best = (float(sol.x[0]), float(sol.x[1]), float(sol.x[2]))
    best_sum = batch_simulate(sc, np.array(best), plant=search_plant, params=p, controller=controller)
    from .design import Gains
    run = simulate(sc, plant=plant, params=p, controller=controller, gains=Gains(*best))
    run0 = simulate(sc, plant=plant, params=p, controller=controller, gains=Gains(*g0))
    q_best = run_quantities(run)
    c_best = float(costs(q_best, sc, cost, **kw)[0])
    terms = {k: float(v[0]) for k, v in cost_terms(q_best, sc, cost, **kw).items()}
    c_base = float(costs(run_quantities(run0), sc, cost, **kw)[0])
    m, m0 = run.metrics(), run0.metrics()
    bst = float(np.maximum(best_sum[0, COL["settling_x"]], best_sum[0, COL["settling_y"]]))
    return TuneResult(best, c_best, c_base, (float(g0[0]), float(g0[1]), float(g0[2])), m, m0, bst, evaluations[0], search_plant,
                      terms)


def _with_weights(p: Params, w) -> Params:
    from dataclasses import replace
    return replace(p, mpc=replace(p.mpc, **{k: float(v) for k, v in zip(WEIGHTS, w)}))


def _tune_weights(sc, plant, search_plant, controller, cost, p, max_overshoot_pct, popsize, generations, seed,
                  progress) -> TuneResult:
    """:func:`tune` for the MPC: its weights (:data:`WEIGHTS`), the same costs and constraints."""
    from scipy.optimize import differential_evolution
    from tqdm import tqdm
    w0 = np.array([getattr(p.mpc, k) for k in WEIGHTS])
    base_sum = batch_simulate(sc, plant=search_plant, params=p, controller=controller)
    push_limit = float(base_sum[0, COL["push_peak"]]) if sc.pushes else None
    # the motor-angle constraint is the MPC's own limit (the cascade's is 1.2 x its θ_ref limit, 36 deg,
    # which the MPC rides past on every push by design: it made every candidate cost the same penalty)
    kw = dict(max_overshoot_pct=max_overshoot_pct, max_angle=np.radians(p.mpc.motor_angle_limit_deg),
              push_limit=push_limit)
    span = np.log10(WEIGHT_SPAN)
    bounds = [(np.log10(w) - span, np.log10(w) + span) for w in w0]
    evaluations = [0]
    bar = tqdm(total=generations, desc="tune", unit="gen", disable=not progress)

    def f(x):   # x: 3 × S, log10 of the weights: the population as one batch, each run its own [mpc]
        sets = [_with_weights(p, 10.0 ** col) for col in np.asarray(x, dtype=float).T]
        evaluations[0] += len(sets)
        s = batch_simulate(sc, plant=search_plant, params=p, param_sets=sets, controller=controller)
        return costs(batch_quantities(s, sc, sets), sc, cost, **kw)

    try:
        sol = differential_evolution(f, bounds, popsize=popsize, maxiter=generations, seed=seed, polish=False,
                                     vectorized=True, updating="deferred", x0=np.log10(w0),
                                     callback=lambda *a, **k: bar.update(1), tol=1e-6)
    finally:
        bar.close()
    best = 10.0 ** np.asarray(sol.x)
    pb = _with_weights(p, best)
    best_sum = batch_simulate(sc, plant=search_plant, params=pb, controller=controller)
    run = simulate(sc, plant=plant, params=pb, controller=controller)
    run0 = simulate(sc, plant=plant, params=p, controller=controller)
    q_best = run_quantities(run)
    terms = {k: float(v[0]) for k, v in cost_terms(q_best, sc, cost, **kw).items()}
    bst = float(np.maximum(best_sum[0, COL["settling_x"]], best_sum[0, COL["settling_y"]]))
    return TuneResult((0.0, 0.0, 0.0), float(costs(q_best, sc, cost, **kw)[0]),
                      float(costs(run_quantities(run0), sc, cost, **kw)[0]), (0.0, 0.0, 0.0), run.metrics(),
                      run0.metrics(), bst, evaluations[0], search_plant, terms,
                      weights=dict(zip(WEIGHTS, map(float, best))), baseline_weights=dict(zip(WEIGHTS, map(float, w0))))


def weights_snippet(weights: dict) -> str:
    """The tuned weights as a parameter file (``--params``)."""
    return "# the MPC's weights tuned by ballplate tune\n[mpc]\n" + "".join(f"{k} = {v!r}\n" for k, v in weights.items())


def scenario_snippet(sc: Scenario, controller: str, gains: tuple[float, float, float]) -> str:
    """The scenario with the tuned gains, as a TOML file ``ballplate simulate FILE`` runs."""
    lines = [f'name = "{sc.name}-tuned"', f'description = "{sc.name} with gains tuned by ballplate tune"',
             f"duration = {sc.duration!r}", f'plant = "{sc.plant}"']
    if sc.path is not None:   # the path as it was read
        lines += ["[reference]", sc.path.toml]
    else:
        for t, x, y in sc.references:
            lines += ["[[reference]]", f"t = {t!r}", f"x = {x!r}", f"y = {y!r}"]
    for pu in sc.pushes:
        lines += ["[[push]]", f"t = {pu.t!r}", f"duration = {pu.duration!r}", f"fx = {pu.fx!r}", f"fy = {pu.fy!r}"]
    lines += ["[gains]", f"kp = {gains[0]!r}", f"ki = {gains[1]!r}", f"kd = {gains[2]!r}"]
    o = sc.options
    lines += ["[controller]", f'name = "{controller}"', f'derivative = "{o.derivative}"', f"sample_time = {o.sample_time!r}",
              f"saturate = {'true' if o.saturate else 'false'}", f"feedforward = {'true' if o.feedforward else 'false'}"]
    if o.filter_n is not None:
        lines.append(f"filter_n = {o.filter_n!r}")
    if o.outer_filter_n is not None:
        lines.append(f"outer_filter_n = {o.outer_filter_n!r}")
    return "\n".join(lines) + "\n"
