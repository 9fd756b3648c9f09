"""Metrics: ``step_info`` with MATLAB ``stepinfo``'s definitions, per-push and per-run figures."""

from __future__ import annotations

import math

import numpy as np


def step_info(t, y, y_final: float | None = None, y_initial: float = 0.0, *, settling_threshold: float = 0.02,
              rise_limits: tuple[float, float] = (0.1, 0.9)) -> dict:
    """Step-response characteristics, as MATLAB's ``stepinfo`` defines them.

    python-control's ``step_info`` computes the same fields on time series (a test holds the two
    equal on a clean response); this one is kept because the runs need three things it does not do:
    a step from a non-zero start (``y_initial``), "never settled before the end of the data" as None
    rather than a time, and a band given in absolute terms (at least 1 mm, see ``verdict.settling_band``).

    Parameters
    ----------
    t, y : samples of the response.
    y_final : the steady-state value; defaults to the last sample (as ``stepinfo`` does).
    y_initial : the value before the step.

    Returns
    -------
    dict with ``rise_time`` (10 % to 90 % of the step), ``settling_time`` (the error
    |y - y_final| stays within ``settling_threshold`` of the step from then on; None if it never
    does before the end), ``settling_min``/``settling_max`` (extremes after the rise),
    ``overshoot``/``undershoot`` (percent of the step), ``peak`` (the largest |y|), ``peak_time``
    and ``steady_state_value``.

    Examples
    --------
    >>> t = np.linspace(0, 10, 10001); info = step_info(t, 1 - np.exp(-t))
    >>> round(info["rise_time"], 3)   # ln 9
    2.197
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    yf = float(y[-1]) if y_final is None else float(y_final)
    step = yf - y_initial
    if step == 0 or not np.all(np.isfinite(y)):
        nan = math.nan
        return {"rise_time": nan, "settling_time": None, "settling_min": nan, "settling_max": nan,
                "overshoot": nan, "undershoot": nan, "peak": float(np.max(np.abs(y))) if y.size else nan,
                "peak_time": nan, "steady_state_value": yf}
    sgn = 1.0 if step > 0 else -1.0
    frac = (y - y_initial) / step  # 0 -> 1 along the step
    lo, hi = rise_limits
    i_lo = _first_crossing(frac, lo)
    i_hi = _first_crossing(frac, hi)
    if i_lo is None or i_hi is None:
        rise = math.nan
    else:
        rise = _interp_time(t, frac, i_hi, hi) - _interp_time(t, frac, i_lo, lo)
    outside = np.nonzero(np.abs(y - yf) > settling_threshold * abs(step))[0]
    if outside.size == 0:
        settling = float(t[0])
    elif outside[-1] == len(y) - 1:
        settling = None
    else:
        settling = float(t[outside[-1] + 1])
    after = y[i_hi:] if i_hi is not None else y
    overshoot = max(0.0, 100.0 * float(np.max(sgn * (y - yf))) / abs(step))
    undershoot = max(0.0, 100.0 * float(np.max(-sgn * (y - y_initial))) / abs(step))
    ip = int(np.argmax(np.abs(y)))
    return {"rise_time": float(rise), "settling_time": settling, "settling_min": float(np.min(after)),
            "settling_max": float(np.max(after)), "overshoot": overshoot, "undershoot": undershoot,
            "peak": float(abs(y[ip])), "peak_time": float(t[ip]), "steady_state_value": yf}


def _first_crossing(frac, level):
    idx = np.nonzero(frac >= level)[0]
    return int(idx[0]) if idx.size else None


def _interp_time(t, frac, i, level):
    if i == 0:
        return float(t[0])
    f0, f1 = frac[i - 1], frac[i]
    return float(t[i - 1] + (level - f0) * (t[i] - t[i - 1]) / (f1 - f0))


def push_response(t, e, t_push: float, t_end: float, band: float) -> dict:
    """Peak deviation ``e`` (error from the reference) after a push starting at ``t_push``, and the
    recovery time: from the push until |e| stays within ``band`` (None if not before ``t_end``)."""
    sel = (t >= t_push) & (t < t_end)
    ts, es = t[sel], e[sel]
    if ts.size == 0:
        return {"peak_deviation": math.nan, "recovery_time": None}
    i = int(np.argmax(np.abs(es)))
    outside = np.nonzero(np.abs(es) > band)[0]
    if outside.size == 0:
        rec = 0.0
    elif outside[-1] == ts.size - 1:
        rec = None
    else:
        rec = float(ts[outside[-1] + 1] - t_push)
    return {"peak_deviation": float(abs(es[i])), "peak_time": float(ts[i] - t_push), "recovery_time": rec}


def oscillation_verdict(t, e, t_from: float, band: float) -> dict:
    """Stable, or not: after ``t_from`` the error must settle inside ``band`` and stay there.

    Not stable when it ends outside the band; 'growing' when the error's envelope in the last third
    of the window exceeds the first third's, else 'sustained oscillation' (or 'not settled' if
    it does not oscillate).
    """
    sel = t >= t_from
    es = e[sel]
    if es.size < 9:
        return {"stable": False, "kind": "too short to judge"}
    tail = es[-max(3, es.size // 10):]
    if np.all(np.isfinite(tail)) and float(np.max(np.abs(tail))) <= band:
        return {"stable": True, "kind": "settled"}
    n3 = es.size // 3
    first, last = float(np.max(np.abs(es[:n3]))), float(np.max(np.abs(es[-n3:])))
    crossings = int(np.count_nonzero(np.diff(np.sign(es[-n3:])) != 0))
    if last > 1.05 * first:
        kind = "growing oscillation" if crossings >= 2 else "diverging"
    else:
        kind = "sustained oscillation" if crossings >= 2 else "not settled"
    return {"stable": False, "kind": kind, "envelope_first_third": first, "envelope_last_third": last}


#: m: a flight counts as a hop once the ball is this far above touching (MuJoCo's soft contact lets
#: the ball separate by micrometres where the rigid contact of the compiled plant does not)
HOP_GAP = 1e-5


def hops(t, gap, threshold: float = HOP_GAP) -> list[dict]:
    """The ball's hops: each maximal stretch of samples with ``gap`` above ``threshold`` (m), as
    {t_s: take-off (first sample above), airtime_s: its samples times the sample period, height_mm:
    the largest gap}. A hop is not a fall: a ball that leaves the plate's edge is reported apart."""
    t = np.asarray(t, dtype=float)
    air = np.asarray(gap, dtype=float) > threshold
    if len(t) < 2 or not air.any():
        return []
    dt = float(t[1] - t[0])
    edges = np.diff(np.r_[0, air.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    g = np.asarray(gap, dtype=float)
    return [{"t_s": float(t[a]), "airtime_s": float((b - a) * dt), "height_mm": float(np.max(g[a:b])) * 1e3}
            for a, b in zip(starts, ends)]
