"""Stability maps of the outer loop over two of its gains, the third held: the linear boundary
(max real part of the closed-loop poles = 0) with the ideal and the actual inner loop, and a coarse
batch of nonlinear runs coloured by what the ball did.

The grid is evaluated from the characteristic polynomial of 1 + C·P = 0 with P = N/D the plant the
outer PID sees (``loops.outer_plant_tf``): s·D(s) + (K_D s² + K_P s + K_I)·N(s) (eq. 35 when P =
b/s²); with the derivative filtered, K_D N s/(s + N), it is multiplied through by (s + N):
s(s + N)D + (K_P s(s + N) + K_I (s + N) + K_D N s²)·N. Either is linear in the three gains, so one
polynomial per gain set is a sum of four fixed ones. With K_I = 0 the PID has no integrator: every term then holds a factor s (the cancelled
controller pole), which is divided out. The roots are the eigenvalues of the companion matrices,
all grid points at once.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import contourpy
import numpy as np

from .. import paper
from ..design import Gains, design_cascade
from ..errors import InputError
from ..params import Params
from .loops import GAIN_NAMES, LoopSpec, outer_plant_tf

RANGES = {"kp": (0.0, 60.0), "ki": (0.0, 40.0), "kd": (0.0, 15.0)}
UNITS = {"kp": "rad/m", "ki": "rad/(m·s)", "kd": "rad·s/m"}
LABELS = {"kp": "K_P", "ki": "K_I", "kd": "K_D"}
# a labelled point is drawn on a map when its held gain is this close to the map's (relative)
ON_SLICE = 0.05


def _coeffs(spec: LoopSpec, inner: str) -> dict:
    """The four polynomials of the characteristic polynomial (module docstring), highest power first."""
    plant = outer_plant_tf(spec, inner)
    num = np.atleast_1d(np.squeeze(plant.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(plant.den[0][0])).astype(float)
    n = spec.outer_filter_n
    f = [1.0, n] if n else [1.0]            # (s + N), or 1 for the ideal derivative
    parts = {"base": np.polymul(np.polymul([1.0, 0.0], f), den),
             "kd": np.polymul([n, 0.0, 0.0] if n else [1.0, 0.0, 0.0], num),
             "kp": np.polymul(np.polymul([1.0, 0.0], f), num), "ki": np.polymul(f, num)}
    n = max(len(v) for v in parts.values())
    return {k: np.r_[np.zeros(n - len(v)), v] for k, v in parts.items()}


def _roots_batch(c: np.ndarray) -> np.ndarray:
    """Roots of each row of ``c`` (highest power first, non-zero leading coefficient)."""
    c = c[:, 1:] / c[:, :1]
    n = c.shape[1]
    comp = np.zeros((c.shape[0], n, n))
    comp[:, 0, :] = -c
    comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    return np.linalg.eigvals(comp)


def max_real_part(spec: LoopSpec, kp, ki, kd, inner: str = "actual") -> np.ndarray:
    """The largest real part of the outer loop's closed-loop poles for each gain set (broadcast)."""
    kp, ki, kd = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (kp, ki, kd)))
    shape = kp.shape
    kp, ki, kd = kp.ravel(), ki.ravel(), kd.ravel()
    p = _coeffs(spec, inner)
    c = p["base"] + kp[:, None] * p["kp"] + ki[:, None] * p["ki"] + kd[:, None] * p["kd"]
    # leading zeros shared by all rows (a proper plant leaves base's leading coefficient alone)
    lead = int(np.argmax(np.any(c != 0.0, axis=0)))
    c = c[:, lead:]
    out = np.empty(len(kp))
    no_i = ki == 0.0
    for sel, cc in ((~no_i, c), (no_i, c[:, :-1])):   # K_I = 0: divide out the factor s
        if sel.any():
            out[sel] = np.max(np.real(_roots_batch(cc[sel])), axis=1)
    return out.reshape(shape)


def labelled_points(p: Params, spec: LoopSpec | None = None, name: str | None = None) -> dict:
    """The §IV-E design, tests 4-6 (§V) and, when it differs, the gains under analysis, labelled
    ``name`` (a controller's name; default "analysed"). When another controller is analysed, the
    §IV-E point is "paper design": "design" alone would claim it as that controller's."""
    d = design_cascade(p)["outer"]
    own = name in (None, "paper")
    pts = {"design" if own else "paper design": Gains(d["kp"], d["ki"], d["kd"])}
    pts.update({k: Gains(*v) for k, v in paper.TUNED_GAINS.items()})
    if spec is not None and all(not np.allclose(spec.outer.as_tuple(), g.as_tuple()) for g in pts.values()):
        pts[name or "analysed"] = spec.outer
    return pts


def _segment_distance(pt, poly) -> float:
    """Distance from ``pt`` to the polyline ``poly`` (both in grid-cell units)."""
    if len(poly) == 1:
        return float(np.hypot(*(poly[0] - pt)))
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", pt - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
    return float(np.min(np.hypot(*(a + t[:, None] * ab - pt).T)))


def stability_map(spec: LoopSpec, x: str = "kp", y: str = "kd", *, fixed: float | None = None,
                  ranges: dict | None = None, n: int = 121, points: dict | None = None) -> dict:
    """The linear stability map over gains ``x`` and ``y`` (the third held at ``fixed``, default
    the analysed gains'; over ``RANGES``, grown to hold the labelled points): per inner model (ideal, actual), the max real part on an n x n grid and
    the boundary as polylines (``contourpy``'s zero contour); per labelled point, its linear verdict
    with its own gains and its distance to each boundary in grid cells (points on this slice only).
    """
    if x not in GAIN_NAMES or y not in GAIN_NAMES or x == y:
        raise InputError(f"stability map: two different gains of {', '.join(GAIN_NAMES)}, got {x!r}, {y!r}")
    if not 3 <= n <= 1001:
        raise InputError(f"stability map: n must be 3..1001, got {n}")
    z = next(k for k in GAIN_NAMES if k not in (x, y))
    fixed = float(getattr(spec.outer, z) if fixed is None else fixed)
    rng = {**RANGES, **(ranges or {})}
    if ranges is None:   # the default ranges grow to hold every labelled point, with a fifth to spare
        for k in (x, y):
            top = max((getattr(g, k) for g in (points or {}).values()), default=0.0)
            rng[k] = (rng[k][0], max(rng[k][1], 1.2 * top))
    xs, ys = np.linspace(rng[x][0], rng[x][1], n), np.linspace(rng[y][0], rng[y][1], n)
    gx, gy = np.meshgrid(xs, ys)   # rows: y, columns: x
    cell = np.array([xs[1] - xs[0], ys[1] - ys[0]])
    kw = {x: gx, y: gy, z: np.full_like(gx, fixed)}
    out: dict[str, Any] = {"x": x, "y": y, "held": z, "held_value": fixed, "x_range": list(rng[x]), "y_range": list(rng[y]),
           "n": n, "cell": cell.tolist(), "units": {k: UNITS[k] for k in (x, y, z)}, "_grid": {"x": xs, "y": ys}}
    for inner in ("ideal", "actual"):
        mrp = max_real_part(spec, kw["kp"], kw["ki"], kw["kd"], inner)
        lines: Any = contourpy.contour_generator(xs, ys, mrp).lines(0.0)   # a list of (n, 2) arrays
        out[inner] = {"boundary": [ln.tolist() for ln in lines if len(ln) >= 2],
                      "stable_fraction": float(np.mean(mrp < 0))}
        out["_grid"][inner] = mrp
    pts = points if points is not None else {}
    labelled = {}
    for name, g in pts.items():
        gv = getattr(g, z)
        on = abs(gv - fixed) <= ON_SLICE * max(abs(fixed), 1.0)
        row = {"gains": list(g.as_tuple()), "on_slice": bool(on)}
        for inner in ("ideal", "actual"):
            m = float(max_real_part(spec, g.kp, g.ki, g.kd, inner))
            row[f"max_real_part_{inner}"] = m
            row[f"stable_{inner}"] = m < 0
            if on:
                pt = np.array([getattr(g, x), getattr(g, y)]) / cell
                d = [_segment_distance(pt, np.asarray(ln) / cell) for ln in out[inner]["boundary"]]
                row[f"boundary_distance_cells_{inner}"] = min(d) if d else math.inf
        labelled[name] = row
    out["points"] = labelled
    return out


def boundary_crossing(m: dict, inner: str, at: float, along: str = "x") -> list[float]:
    """Where the map's boundary crosses the line ``y = at`` (``along='x'``: the x values) or
    ``x = at`` (``along='y'``), by linear interpolation on the polylines."""
    k, other = (1, 0) if along == "x" else (0, 1)
    hits = []
    for ln in m[inner]["boundary"]:
        ln = np.asarray(ln)
        for a, b in zip(ln[:-1], ln[1:]):
            if (a[k] - at) * (b[k] - at) <= 0 and a[k] != b[k]:
                hits.append(float(a[other] + (at - a[k]) / (b[k] - a[k]) * (b[other] - a[other])))
    return sorted(set(hits))


# --- the nonlinear batch --------------------------------------------------------------------------
OUTCOMES = ("settles", "oscillates", "falls")


def controller_design(spec: LoopSpec):
    """The controller the nonlinear runs use: exactly ``spec``'s gains, set-point weight and outer
    derivative filter (``sim.controllers.ControllerDesign``)."""
    from ..control import CascadeGains
    from ..sim.controllers import ControllerDesign
    return ControllerDesign(spec.controller, "cascade", CascadeGains(spec.outer, spec.inner), spec.outer_setpoint_weight,
                            outer_filter_n=spec.outer_filter_n, outer_rate_limit=spec.outer_rate_limit)


def classify(summary: np.ndarray) -> list[str]:
    """settles (both axes inside the band by the end of the window), falls (the ball left the plate),
    else oscillates (not settled in the window: sustained, growing or slowly decaying)."""
    from ..sim.loop import SUMMARY
    i = {k: SUMMARY.index(k) for k in ("settling_x", "settling_y", "fell_at")}
    out = []
    for row in summary:
        if np.isfinite(row[i["fell_at"]]):
            out.append("falls")
        elif np.isfinite(row[i["settling_x"]]) and np.isfinite(row[i["settling_y"]]):
            out.append("settles")
        else:
            out.append("oscillates")
    return out


def batch_outcomes(spec: LoopSpec, p: Params, gains, *, scenario: str = "test1", duration: float = 10.0,
                   friction: bool = False, progress: bool = False) -> list[dict]:
    """Run each outer gain set (rows kp, ki, kd) on the nonlinear plant with ``spec``'s inner loop,
    the scenario's references without its pushes, and say what the ball did.

    ``friction=False`` takes the motors' dry friction out: the linear maps have none, and with it the
    paper's controller hunts (``limit_cycle``), which keeps the ball from settling in the band at
    points the linear model calls stable. The controller is ``spec``'s own (``controller_design``).
    """
    from ..sim.loop import SUMMARY
    from ..sim.runner import batch_simulate
    from ..sim.scenario import load_scenario
    q = p
    if not friction:
        q = q.with_overrides({"motor": {"friction_torque": 0.0}})
    sc = load_scenario(scenario, q).without_pushes()
    g = np.atleast_2d(np.asarray(gains, dtype=float))
    opts = replace(sc.options, derivative=spec.derivative)
    summ = batch_simulate(sc, g, plant="nonlinear", params=q, options=opts, duration=duration, progress=progress,
                          controller=controller_design(spec))
    kinds = classify(summ)
    i = {k: SUMMARY.index(k) for k in SUMMARY}
    rows = []
    for gg, s, kind in zip(g, summ, kinds):
        st = [s[i["settling_x"]], s[i["settling_y"]]]
        rows.append({"gains": [float(v) for v in gg], "outcome": kind,
                     "settling_s": None if not all(np.isfinite(st)) else float(max(st)),
                     "fell_at_s": float(s[i["fell_at"]]) if np.isfinite(s[i["fell_at"]]) else None})
    return rows


def batch_grid(m: dict, n: int = 12) -> np.ndarray:
    """Gain rows (kp, ki, kd) at the centres of an n x n division of the map's area."""
    def centres(r):
        return r[0] + (np.arange(n) + 0.5) * (r[1] - r[0]) / n
    gx, gy = np.meshgrid(centres(m["x_range"]), centres(m["y_range"]))
    cols = {m["x"]: gx.ravel(), m["y"]: gy.ravel(), m["held"]: np.full(gx.size, m["held_value"])}
    return np.column_stack([cols[k] for k in GAIN_NAMES])


def confirm_map(m: dict, spec: LoopSpec, p: Params, *, n: int = 12, friction: bool = False,
                progress: bool = False, **kw) -> dict:
    """The nonlinear batch on the map's coarse grid (and its labelled points), each run beside the
    linear verdicts, and a count of how they agree."""
    grid = batch_grid(m, n)
    names = [k for k, v in m["points"].items() if v["on_slice"]]
    rows = np.vstack([grid] + [np.array(m["points"][k]["gains"]) for k in names]) if names else grid
    res = batch_outcomes(spec, p, rows, friction=friction, progress=progress, **kw)
    for r in res:
        for inner in ("ideal", "actual"):
            kp, ki, kd = r["gains"]
            r[f"stable_{inner}"] = bool(max_real_part(spec, kp, ki, kd, inner) < 0)
    for name, r in zip(names, res[len(grid):]):
        m["points"][name]["nonlinear"] = r["outcome"]
    table: dict[str, Any] = {}
    for r in res[:len(grid)]:
        key = "linear_stable" if r["stable_actual"] else "linear_unstable"
        table.setdefault(key, {k: 0 for k in OUTCOMES})[r["outcome"]] += 1
    return {"runs": res[:len(grid)], "n": n, "motor_friction": friction, "by_linear_verdict": table}
