"""The sampling loop, compiled: one controller sample (``sample``) shared by every path.

- ``run_compiled``: the whole closed loop in numba for the compiled plants (``plants.compiled``);
- ``run_batch``: many such loops in parallel, keeping a summary per run;
- ``sim.multibody_loop.run_multibody``: the MuJoCo plant, MuJoCo's calls in Python, the rest compiled;
- the runner's generic loop (any object satisfying ``plants.Plant``) calls ``sample`` too.

Record columns (:data:`COLUMNS`), SI: t, x, y (as the sensor reports them), x_ref, y_ref, theta_x,
theta_y, alpha_x (the joint's α, tilted by the x motor), alpha_y (β), volt_x, volt_y, force_x, force_y
(the push, plate axes), normal_force (the plate's normal force on the ball, N).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control import hardware, law
from ..plants import compiled as pc

COLUMNS = ("t", "x", "y", "x_ref", "y_ref", "theta_x", "theta_y", "alpha_x", "alpha_y", "volt_x", "volt_y",
           "force_x", "force_y", "normal_force")
UNITS = ("s", "m", "m", "m", "m", "rad", "rad", "rad", "rad", "V", "V", "N", "N", "N")
FAST = pc.FAST
# summary columns of run_batch
CS_SHAPE = law.STATE_SHAPE  # the controller memory, made inside the compiled loops
SUMMARY = ("x_window", "y_window", "settling_x", "settling_y", "peak_x", "peak_y", "fell_at", "itae",
           "push_peak", "max_voltage", "max_motor_angle", "ripple_x", "ripple_y")
RIPPLE_WINDOW = 2.0  # s: the ripple columns' window, as sim.runner's ball ripple


@nb.njit(cache=True, fastmath=FAST)
def reference_at(t, ref_t, ref_x, ref_y):
    """Piecewise-constant reference: the last entry with ref_t <= t (0 before the first)."""
    xr, yr = 0.0, 0.0
    for i in range(ref_t.shape[0]):
        if ref_t[i] <= t + 1e-12:
            xr, yr = ref_x[i], ref_y[i]
    return xr, yr


@nb.njit(cache=True, fastmath=FAST)
def push_at(t, pushes):
    """Sum of the rectangular pushes (rows: t_start, duration, fx, fy) active at t."""
    fx, fy = 0.0, 0.0
    for i in range(pushes.shape[0]):
        if pushes[i, 0] <= t + 1e-12 and t + 1e-12 < pushes[i, 0] + pushes[i, 1]:
            fx += pushes[i, 2]
            fy += pushes[i, 3]
    return fx, fy


@nb.njit(cache=True, fastmath=FAST, inline="always")
def sample(k, cs, c, xm, ym, thx, thy, ref_t, ref_x, ref_y, pushes):
    """Sample ``k``: the references and the push at t = k·T_s, then the controller on what the sensors
    report of the measurement (``control.hardware.sense``), through the driver (``hardware.drive``).

    Returns (t, x_ref, y_ref, f_x, f_y, V_x, V_y): the voltages the driver applies.
    """
    t = k * c.sample_time
    xr, yr = reference_at(t, ref_t, ref_x, ref_y)
    fx, fy = push_at(t, pushes)
    xs, ys, ths_x, ths_y = hardware.sense(k, c, xm, ym, thx, thy)
    vx, vy, _, _ = law.controller_step(cs, c, xs, ys, ths_x, ths_y, xr, yr)
    vx, vy = hardware.drive(c, vx, vy)
    return t, xr, yr, fx, fy, vx, vy


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _record(rec, row, t, xm, ym, xr, yr, thx, thy, al, be, vx, vy, fx, fy, fn):
    rec[row, 0] = t
    rec[row, 1] = xm
    rec[row, 2] = ym
    rec[row, 3] = xr
    rec[row, 4] = yr
    rec[row, 5] = thx
    rec[row, 6] = thy
    rec[row, 7] = al
    rec[row, 8] = be
    rec[row, 9] = vx
    rec[row, 10] = vy
    rec[row, 11] = fx
    rec[row, 12] = fy
    rec[row, 13] = fn


@nb.njit(cache=True, fastmath=FAST)
def run_compiled(kind, s, p, c, ref_t, ref_x, ref_y, pushes, n_steps, n_sub, record_every, rec):
    """The cascade against a compiled plant for ``n_steps`` samples, filling ``rec`` (see COLUMNS).

    ``s`` is overwritten with the final state. Returns (rows written, index of the sample where the
    ball left the plate or the state diverged, or -1).
    """
    cs = np.zeros(CS_SHAPE)
    xm, ym = pc.measure(kind, s, p)
    law.controller_reset(cs, xm, ym, s[4], s[7])
    row = 0
    for k in range(n_steps + 1):
        xm, ym = pc.measure(kind, s, p)
        t, xr, yr, fx, fy, vx, vy = sample(k, cs, c, xm, ym, s[4], s[7], ref_t, ref_x, ref_y, pushes)
        recording = k % record_every == 0 and row < rec.shape[0]
        if recording:
            al, be = pc.platform_angles(kind, s, p)
            _record(rec, row, t, xm, ym, xr, yr, s[4], s[7], al, be, vx, vy, fx, fy, math.nan)
            row += 1
        if not pc.on_plate(s, p):
            return row, k
        if k < n_steps:
            fn = pc.plant_step(kind, s, vx, vy, fx, fy, c.sample_time, n_sub, p)
        else:
            fn = pc.normal_force(kind, s, vx, vy, fx, fy, c.sample_time, n_sub, p)
        if recording:
            rec[row - 1, 13] = fn     # the step reports the force at its start: this row's
    return row, -1


@nb.njit(cache=True, parallel=True, fastmath=FAST)
def run_batch(kind, s0, p_batch, c_batch, ref_t, ref_x, ref_y, pushes, n_steps, n_sub, band, t_window,
              summary):
    """Many closed loops in parallel (one per row of ``p_batch``/``c_batch``), keeping a summary.

    summary columns (:data:`SUMMARY`): x, y at ``t_window`` (the end of the reference-step window),
    settling time x, y (last exit from the band around the reference before ``t_window``; NaN if
    outside at its end), peak x, peak y (max excursion towards the reference, before ``t_window``),
    time the ball left the plate or the run diverged (NaN if never); ITAE ∫ t (|e_x| + |e_y|) dt of the
    step before ``t_window`` (m·s²); the largest distance from the reference from ``t_window`` on (the
    pushes, m; 0 without any); the largest |V| and |θ| of the whole run (V, rad); the ball's
    peak-to-peak x, y over the last ``RIPPLE_WINDOW`` s before ``t_window`` (m; NaN if the run is
    shorter than that window or the ball fell), as ``sim.runner._ripple`` for one run.
    """
    n = p_batch.shape[0]
    for j in nb.prange(n):
        p = p_batch[j]
        c = c_batch[j]
        ts = c.sample_time
        s = s0.copy()
        cs = np.zeros(CS_SHAPE)
        xm, ym = pc.measure(kind, s, p)
        law.controller_reset(cs, xm, ym, s[4], s[7])
        last_out_x, last_out_y = 0.0, 0.0
        peak_x, peak_y = 0.0, 0.0
        fell = math.nan
        xr_f, yr_f = reference_at(t_window, ref_t, ref_x, ref_y)
        x_w, y_w = math.nan, math.nan
        itae, push_peak, vmax, thmax = 0.0, 0.0, 0.0, 0.0
        bx, by = max(band * abs(xr_f), 1e-3), max(band * abs(yr_f), 1e-3)  # as runner._band
        w_end = min(t_window, n_steps * ts + 1e-9)      # as runner.run_metrics' window
        w_start = w_end - RIPPLE_WINDOW
        rx_lo, rx_hi, ry_lo, ry_hi = math.inf, -math.inf, math.inf, -math.inf
        for k in range(n_steps + 1):
            xm, ym = pc.measure(kind, s, p)
            t, xr, yr, fx, fy, vx, vy = sample(k, cs, c, xm, ym, s[4], s[7], ref_t, ref_x, ref_y, pushes)
            if t < t_window:
                if abs(xm - xr_f) > bx:
                    last_out_x = t
                if abs(ym - yr_f) > by:
                    last_out_y = t
                peak_x = max(peak_x, xm if xr_f >= 0 else -xm)
                peak_y = max(peak_y, ym if yr_f >= 0 else -ym)
                x_w, y_w = xm, ym
                if t >= w_start - 1e-12 and t < w_end - 1e-12:
                    rx_lo, rx_hi = min(rx_lo, xm), max(rx_hi, xm)
                    ry_lo, ry_hi = min(ry_lo, ym), max(ry_hi, ym)
                itae += t * (abs(xm - xr) + abs(ym - yr)) * ts
            else:
                push_peak = max(push_peak, math.hypot(xm - xr, ym - yr))
            vmax = max(vmax, abs(vx), abs(vy))
            thmax = max(thmax, abs(s[4]), abs(s[7]))
            if not pc.on_plate(s, p):
                fell = t
                break
            if k < n_steps:
                pc.plant_step(kind, s, vx, vy, fx, fy, ts, n_sub, p)
        t_last = min(t_window, n_steps * ts) - ts
        summary[j, 0] = x_w
        summary[j, 1] = y_w
        summary[j, 2] = math.nan if (last_out_x >= t_last or not math.isnan(fell)) else last_out_x + ts
        summary[j, 3] = math.nan if (last_out_y >= t_last or not math.isnan(fell)) else last_out_y + ts
        summary[j, 4] = peak_x
        summary[j, 5] = peak_y
        summary[j, 6] = fell
        summary[j, 7] = itae
        summary[j, 8] = push_peak
        summary[j, 9] = vmax
        summary[j, 10] = thmax
        whole = w_start >= -0.01 and math.isnan(fell) and rx_hi >= rx_lo
        summary[j, 11] = rx_hi - rx_lo if whole else math.nan
        summary[j, 12] = ry_hi - ry_lo if whole else math.nan
