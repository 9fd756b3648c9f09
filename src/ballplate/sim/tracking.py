"""How well the ball follows a path (``sim.paths``): the error over a window, the lag, and a verdict
that says only what was measured.

The window: a periodic path's last two laps (the first laps carry the start's transient), or the whole
path from its start when the run is shorter than that or the path is not periodic; it ends where the
run ends, or where the ball left the plate.
"""

from __future__ import annotations

import math

import numpy as np

#: a path is "diverging" when the last lap's largest error is this many times the lap's before it
#: (and above GROWTH_FLOOR): anything less is called tracking, with its numbers
GROWTH = 2.0
GROWTH_FLOOR = 5e-3   # m


def window_start(path, end: float) -> float:
    """Where the tracking window of a run ending at ``end`` (s) starts: two laps before it, or the
    path's start (see the module docstring). The batch (``loop.run_batch``) uses the same."""
    laps = 2
    if path.period is not None and end - laps * path.period >= path.start:
        return end - laps * path.period
    return path.start


def tracking(t: np.ndarray, x: np.ndarray, y: np.ndarray, path, t_end: float | None = None) -> dict:
    """Tracking figures of a run (times ``t``, ball positions ``x``, ``y``, SI) against ``path``."""
    end = float(t[-1]) if t_end is None else min(float(t[-1]), t_end)
    lo = window_start(path, end)
    sel = (t >= lo - 1e-12) & (t <= end + 1e-12)
    tw, xw, yw = t[sel], x[sel], y[sel]
    if len(tw) < 3:
        return {"window_s": [lo, end], "rms_mm": None, "max_mm": None, "lag_s": None, "rms_after_lag_mm": None,
                "laps": 0.0, "verdict": "too short to judge"}
    xr, yr, *_ = path.sample(tw)
    err = np.hypot(xw - xr, yw - yr)
    lag, rms_lag = _lag(tw, xw, yw, path)
    out = {"window_s": [float(tw[0]), float(tw[-1])], "rms_mm": float(np.sqrt(np.mean(err**2))) * 1e3,
           "max_mm": float(err.max()) * 1e3, "lag_s": lag, "rms_after_lag_mm": rms_lag,
           "laps": (tw[-1] - tw[0]) / path.period if path.period else None}
    out["verdict"] = _verdict(t, x, y, path, end)
    return out


def _lag(t, x, y, path) -> tuple[float | None, float | None]:
    """The delay τ (s) that best lines the reference up with the ball: min over τ of the RMS of
    ball(t) - reference(t - τ), τ in [0, a quarter lap] (at most 1 s), and that RMS (mm)."""
    from scipy.optimize import minimize_scalar
    top = min(1.0, path.period / 4 if path.period else 1.0)

    def rms(tau):
        xr, yr, *_ = path.sample(t - tau)
        return float(np.sqrt(np.mean((x - xr) ** 2 + (y - yr) ** 2)))
    # a coarse look first (the error is not convex over a lap), then a bounded refinement
    taus = np.linspace(0.0, top, 41)
    best = int(np.argmin([rms(v) for v in taus]))
    a, b = taus[max(best - 1, 0)], taus[min(best + 1, len(taus) - 1)]
    r = minimize_scalar(rms, bounds=(a, b), method="bounded", options={"xatol": 1e-4})
    return float(r.x), float(r.fun) * 1e3


def _verdict(t, x, y, path, end) -> str:
    """'tracking' or 'diverging' (the last lap's largest error GROWTH times the previous lap's)."""
    if path.period is None or end - 2 * path.period < path.start:
        return "tracking"
    worst = []
    for lo in (end - 2 * path.period, end - path.period):
        s = (t >= lo) & (t <= lo + path.period)
        xr, yr, *_ = path.sample(t[s])
        worst.append(float(np.max(np.hypot(x[s] - xr, y[s] - yr))) if s.any() else math.nan)
    return "diverging" if worst[1] > GROWTH * worst[0] and worst[1] > GROWTH_FLOOR else "tracking"
