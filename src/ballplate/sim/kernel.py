"""The compiled core: plant dynamics, the cascade controller and the closed-loop run, in numba.

Each model is written once here. The Python plants (``ballplate.plants``) and the controller
(``ballplate.control``) call these same functions step by step, and the fused loop ``run_closed_loop``
and the parallel ``run_batch`` call them in a compiled loop, so the three paths give the same numbers.

State vector ``s`` (10 floats, SI, plate frame):
    0 x, 1 ẋ, 2 y, 3 ẏ            ball position/velocity on the plate
    4 θx, 5 ωx, 6 ix              x motor: angle, speed, armature current
    7 θy, 8 ωy, 9 iy              y motor
(the linear plant leaves the currents at zero: its motor is the identified tf (24)).

Record columns (``COLUMNS``): t, x, y (as the sensor reports them, see ``measure``), x_ref, y_ref, theta_x, theta_y, alpha_x, alpha_y, volt_x,
volt_y, force_x, force_y.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

NS = 10
# fast-math without the no-NaN/no-Inf assumptions: NaN marks "never" in the batch summary
FAST = {"contract", "afn", "reassoc", "nsz", "arcp"}
COLUMNS = ("t", "x", "y", "x_ref", "y_ref", "theta_x", "theta_y", "alpha_x", "alpha_y", "volt_x", "volt_y",
           "force_x", "force_y")
LINEAR, NONLINEAR = 0, 1

# plant parameter vector (see ballplate.plants.pack_plant_params)
P_M, P_KI, P_G, P_L, P_D, P_LC, P_IP, P_JM, P_R, P_LA, P_KT, P_KB, P_B, P_TF, P_WS, P_HALF, P_BLIN, \
    P_KID, P_PID, P_RB, P_CHEB_HALF, P_H, P_WORLD = range(23)
CHEB_DEG = 22                 # Chebyshev degree of the linkage tables (alpha, dalpha, d2alpha)
P_CHEB = 23                   # five blocks of CHEB_DEG + 1 coefficients start here
N_CHEB = 5                    # α, dα/dθ, d²α/dθ², sin α, cos α as functions of θ
NPP = P_CHEB + N_CHEB * (CHEB_DEG + 1)
# controller parameter vector (see ballplate.control.pack_controller_params)
C_KPO, C_KIO, C_KDO, C_KPI, C_KII, C_KDI, C_DMEAS, C_N, C_TS, C_SAT, C_THMAX, C_VMAX, C_NO = range(13)
NCP = 13
# controller state per axis: outer (integral, previous derivative input, filtered derivative), inner (same)
NCS_AXIS = 6
NCS = 2 * NCS_AXIS + 1  # + 'started' flag


# --- linkage: tables of models.linkage.LinkageGeometry (see plants.linkage_tables) ------------------
@nb.njit(cache=True, fastmath=FAST, inline="always")
def _unit(pp, theta):
    u = theta / pp[P_CHEB_HALF]
    return 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)


@nb.njit(cache=True, fastmath=FAST, inline="always")
def linkage_tables_at(pp, theta):
    """(α, dα/dθ, d²α/dθ², sin α, cos α) at motor angle θ from the linkage tables (no trig call).

    The tables are polynomials in u = θ/half (power form of a Chebyshev fit), evaluated by Horner's
    rule as five independent chains, which the CPU overlaps.
    """
    u = _unit(pp, theta)
    n1 = CHEB_DEG + 1
    o = P_CHEB
    a = b = c = d = e = 0.0
    for j in range(CHEB_DEG, -1, -1):
        a = a * u + pp[o + j]
        b = b * u + pp[o + n1 + j]
        c = c * u + pp[o + 2 * n1 + j]
        d = d * u + pp[o + 3 * n1 + j]
        e = e * u + pp[o + 4 * n1 + j]
    return a, b, c, d, e


# --- plant dynamics -------------------------------------------------------------------------------
@nb.njit(cache=True, fastmath=FAST, inline="always")
def derivatives(kind, s, vx, vy, fx, fy, pp):
    """ds/dt of the plant ``kind`` (LINEAR or NONLINEAR) for motor voltages and push forces; ``s``
    and the result are 10-tuples (values in registers: the integrator makes no arrays)."""
    m, kin = pp[P_M], pp[P_KI]
    x, xd, y, yd = s[0], s[1], s[2], s[3]
    if kind == LINEAR:
        # eq. (21)-(22): ẍ = -b θ (plus the push), eq. (24): θ̈ = -p θ̇ + K V
        m_eff = m * (1.0 + kin)
        b = pp[P_BLIN]
        return (xd, -b * s[4] + fx / m_eff, yd, -b * s[7] + fy / m_eff,
                s[5], -pp[P_PID] * s[5] + pp[P_KID] * vx, 0.0,
                s[8], -pp[P_PID] * s[8] + pp[P_KID] * vy, 0.0)
    # the exact linkage through its tables (fitted to models.linkage, see plants.pack_plant_params)
    ax, kx, kpx, sax, cax = linkage_tables_at(pp, s[4])
    ay, ky, kpy, say, cay = linkage_tables_at(pp, s[7])
    adx = kx * s[5]
    ady = ky * s[8]
    # the cross term of the other tilt axis (x α̇ β̇) enters each ball equation as a force
    xdd, thdd_x = _axis_accel(pp, x, xd, s[5], s[6], kx, kpx, adx, sax, cax, fx + m * y * adx * ady)
    ydd, thdd_y = _axis_accel(pp, y, yd, s[8], s[9], ky, kpy, ady, say, cay, fy + m * x * adx * ady)
    # armature circuits, eq. (8) with (11)
    did_x = (vx - pp[P_R] * s[6] - pp[P_KB] * s[5]) / pp[P_LA]
    did_y = (vy - pp[P_R] * s[9] - pp[P_KB] * s[8]) / pp[P_LA]
    return (xd, xdd, yd, ydd, s[5], thdd_x, did_x, s[8], thdd_y, did_y)


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _tup(s):
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9])


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _axpy(a, c, b):
    """a + c·b for 10-tuples."""
    return (a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2], a[3] + c * b[3], a[4] + c * b[4],
            a[5] + c * b[5], a[6] + c * b[6], a[7] + c * b[7], a[8] + c * b[8], a[9] + c * b[9])


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _axis_accel(pp, q, qd, w, cur, k, kp, ad, salpha, calpha, force):
    """(q̈, θ̈) of one axis: the ball on the tilting plate coupled to the motor through the linkage.

    Lagrange's equations for the ball coordinate q and the motor angle θ (α = α(θ), α̇ = kθ̇,
    α̈ = kθ̈ + k'θ̇², k = dα/dθ), with the ball centre a height h above the tilt axis:

        m_e q̈ - c α̈ = m q α̇² - m g sin α + F                       (equation before (1), plus c α̈)
        J_m θ̈ + k [J_a α̈ - c q̈ + 2 m q q̇ α̇ + m g (q cos α - h sin α)] = K_t i - b ω - T_f tanh(ω/ω_s)

    m_e = m + I_b/r² (eq. 1), c = m h + I_b/r (the plate's angular acceleration drags the rolling
    ball: the term the paper's small-angle model leaves out), J_a = J_p + I_b + m(h² + q²). Motor
    torque from eq. (9)-(10); friction smoothed so a fixed-step solver stays stable. The 2x2 mass
    matrix is symmetric and solved directly.
    """
    m, r, h, g = pp[P_M], pp[P_RB], pp[P_H], pp[P_G]
    ib = pp[P_KI] * m * r * r
    m_e = m + ib / (r * r)
    c = m * h + ib / r
    j_a = pp[P_IP] + ib + m * (h * h + q * q)
    a11 = m_e
    a12 = -c * k
    a22 = pp[P_JM] + k * k * j_a
    r1 = m * q * ad * ad - m * g * salpha + force + c * kp * w * w
    torque = pp[P_KT] * cur - pp[P_B] * w - pp[P_TF] * math.tanh(w / pp[P_WS])
    r2 = torque - k * (j_a * kp * w * w + 2.0 * m * q * qd * ad + m * g * (q * calpha - h * salpha))
    det = a11 * a22 - a12 * a12
    return (r1 * a22 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det


@nb.njit(cache=True, fastmath=FAST)
def plant_step(kind, s, vx, vy, fx, fy, dt, n_sub, pp):
    """Advance ``s`` in place by ``dt`` with the inputs held (zero-order hold), RK4 in ``n_sub`` steps.

    The stages are tuples, not arrays, so the hot loop allocates nothing.
    """
    h = dt / n_sub
    st = _tup(s)
    for _ in range(n_sub):
        k1 = derivatives(kind, st, vx, vy, fx, fy, pp)
        k2 = derivatives(kind, _axpy(st, 0.5 * h, k1), vx, vy, fx, fy, pp)
        k3 = derivatives(kind, _axpy(st, 0.5 * h, k2), vx, vy, fx, fy, pp)
        k4 = derivatives(kind, _axpy(st, h, k3), vx, vy, fx, fy, pp)
        st = _axpy(_axpy(_axpy(_axpy(st, h / 6.0, k1), h / 3.0, k2), h / 3.0, k3), h / 6.0, k4)
    for i in range(NS):
        s[i] = st[i]


@nb.njit(cache=True, fastmath=FAST)
def measure(kind, s, pp):
    """The ball position the sensor reports, (x, y) in m.

    Plate coordinates (x, y) with the ball centre h above the pivot; with ``P_WORLD`` set, the
    pivot-to-ball vector R(α, β)·(x, y, h) resolved in world axes (the universal joint turns α
    about -y outside β about x), which is what a Simscape Transform Sensor reports by default.
    """
    if kind == LINEAR or pp[P_WORLD] == 0.0:
        return s[0], s[2]
    a = linkage_tables_at(pp, s[4])
    b = linkage_tables_at(pp, s[7])
    sa, ca, sb, cb = a[3], a[4], b[3], b[4]
    h = pp[P_H]
    return s[0] * ca - (s[2] * sb + h * cb) * sa, s[2] * cb - h * sb


@nb.njit(cache=True, fastmath=FAST)
def platform_angle(kind, theta, pp):
    """α of one axis: eq. (2) for the linear plant, the exact linkage otherwise."""
    if kind == LINEAR:
        return pp[P_D] / pp[P_L] * theta
    return linkage_tables_at(pp, theta)[0]


# --- controller -----------------------------------------------------------------------------------
@nb.njit(cache=True, fastmath=FAST)
def pid_update(cs, o, kp, ki, kd, e, meas, dmeas, n_filt, ts, lo, hi, saturate):
    """One sample of a PID on error ``e``; returns the (limited) output.

    Derivative (ideal unless ``n_filt`` > 0): on the error, or on the measurement (``dmeas``), by a
    backward difference over the sample time; with a filter it is K_D·N·s/(s + N), backward Euler.
    Integral: backward Euler, with clamping anti-windup (the update is undone when the output is
    limited and the error would drive it further into the limit).
    """
    dsig = -meas if dmeas else e
    raw = (dsig - cs[o + 1]) / ts
    cs[o + 1] = dsig
    if n_filt > 0.0:
        cs[o + 2] = (cs[o + 2] + kd * n_filt * ts * raw) / (1.0 + n_filt * ts)
        dterm = cs[o + 2]
    else:
        dterm = kd * raw
    integ = cs[o] + ki * e * ts
    u = kp * e + integ + dterm
    if saturate:
        if u > hi:
            if e > 0.0:
                integ = cs[o]
            u = hi
        elif u < lo:
            if e < 0.0:
                integ = cs[o]
            u = lo
    cs[o] = integ
    return u


@nb.njit(cache=True, fastmath=FAST)
def controller_reset(cs, cp, x, y, thx, thy):
    """Start the controller as if the references had been at the start position (0) before t = 0."""
    for i in range(NCS):
        cs[i] = 0.0
    # outer derivative inputs: -x (measurement) or e = 0 - x (error): both are -x before the step
    cs[1] = -x
    cs[NCS_AXIS + 1] = -y
    # inner derivative inputs: -θ (measurement) or e = θ_ref - θ with θ_ref = 0 before t = 0
    cs[4] = -thx
    cs[NCS_AXIS + 4] = -thy
    cs[NCS - 1] = 1.0


@nb.njit(cache=True, fastmath=FAST)
def cascade_step(cs, cp, x, y, thx, thy, xr, yr, out):
    """One sample of both axes' cascade (Fig. 19): out = [V_x, V_y, θref_x, θref_y].

    Outer: θ_ref = -PID(x_ref - x) (the minus because X/θ = -b/s², eq. 6); inner: V = PID(θ_ref - θ).
    """
    dmeas = cp[C_DMEAS] > 0.5
    sat = cp[C_SAT] > 0.5
    ts, n, n_out = cp[C_TS], cp[C_N], cp[C_NO]
    thmax, vmax = cp[C_THMAX], cp[C_VMAX]
    for axis in range(2):
        o = axis * NCS_AXIS
        pos, th, ref = (x, thx, xr) if axis == 0 else (y, thy, yr)
        # outer loop in the negated output -θ_ref so its limits are symmetric
        u = pid_update(cs, o, cp[C_KPO], cp[C_KIO], cp[C_KDO], ref - pos, pos, dmeas, n_out, ts, -thmax, thmax, sat)
        thref = -u
        v = pid_update(cs, o + 3, cp[C_KPI], cp[C_KII], cp[C_KDI], thref - th, th, dmeas, n, ts, -vmax, vmax, sat)
        out[axis] = v
        out[2 + axis] = thref


# --- scenario inputs ------------------------------------------------------------------------------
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


# --- the closed loop ------------------------------------------------------------------------------
@nb.njit(cache=True, fastmath=FAST)
def run_closed_loop(kind, s0, pp, cp, ref_t, ref_x, ref_y, pushes, n_steps, n_sub, record_every, rec):
    """Run the cascade against the plant for ``n_steps`` samples; fill ``rec`` (see COLUMNS).

    ``s0`` is overwritten with the final state. Returns (number of rows written, index of the
    sample where the ball left the plate or -1).
    """
    s = s0
    cs = np.zeros(NCS)
    out = np.zeros(4)
    xm, ym = measure(kind, s, pp)
    controller_reset(cs, cp, xm, ym, s[4], s[7])
    ts = cp[C_TS]
    half = pp[P_HALF]
    row = 0
    fell = -1
    for k in range(n_steps + 1):
        t = k * ts
        xr, yr = reference_at(t, ref_t, ref_x, ref_y)
        fx, fy = push_at(t, pushes)
        xm, ym = measure(kind, s, pp)
        cascade_step(cs, cp, xm, ym, s[4], s[7], xr, yr, out)
        if k % record_every == 0 and row < rec.shape[0]:
            rec[row, 0] = t
            rec[row, 1] = xm
            rec[row, 2] = ym
            rec[row, 3] = xr
            rec[row, 4] = yr
            rec[row, 5] = s[4]
            rec[row, 6] = s[7]
            rec[row, 7] = platform_angle(kind, s[4], pp)
            rec[row, 8] = platform_angle(kind, s[7], pp)
            rec[row, 9] = out[0]
            rec[row, 10] = out[1]
            rec[row, 11] = fx
            rec[row, 12] = fy
            row += 1
        if abs(s[0]) > half or abs(s[2]) > half:
            fell = k
            break
        if k < n_steps:
            plant_step(kind, s, out[0], out[1], fx, fy, ts, n_sub, pp)
    return row, fell


@nb.njit(cache=True, parallel=True, fastmath=FAST)
def run_batch(kind, s0, pp_batch, cp_batch, ref_t, ref_x, ref_y, pushes, n_steps, n_sub, band, t_window,
              summary):
    """Many closed loops in parallel (one per row of ``pp_batch``/``cp_batch``), keeping only a summary.

    summary columns: x, y at ``t_window`` (the end of the reference-step window), settling time x, y
    (last exit from the band around the reference before ``t_window``; NaN if outside at its end),
    peak x, peak y (max excursion towards the reference, before ``t_window``), time the ball left
    the plate (NaN if never).
    """
    n = pp_batch.shape[0]
    ts = cp_batch[0, C_TS]
    for j in nb.prange(n):
        pp = pp_batch[j]
        cp = cp_batch[j]
        s = s0.copy()
        cs = np.zeros(NCS)
        out = np.zeros(4)
        xm, ym = measure(kind, s, pp)
        controller_reset(cs, cp, xm, ym, s[4], s[7])
        last_out_x, last_out_y = 0.0, 0.0
        peak_x, peak_y = 0.0, 0.0
        fell = math.nan
        xr_f, yr_f = reference_at(t_window, ref_t, ref_x, ref_y)
        x_w, y_w = math.nan, math.nan
        bx, by = max(band * abs(xr_f), 1e-3), max(band * abs(yr_f), 1e-3)  # as runner._band
        for k in range(n_steps + 1):
            # the same sample as in run_closed_loop, written out again on purpose: as a shared
            # helper (inlined or not) numba's code measured 11-30 % slower per step
            t = k * ts
            xr, yr = reference_at(t, ref_t, ref_x, ref_y)
            fx, fy = push_at(t, pushes)
            xm, ym = measure(kind, s, pp)
            cascade_step(cs, cp, xm, ym, s[4], s[7], xr, yr, out)
            if t < t_window:
                if abs(xm - xr_f) > bx:
                    last_out_x = t
                if abs(ym - yr_f) > by:
                    last_out_y = t
                px = xm if xr_f >= 0 else -xm
                py = ym if yr_f >= 0 else -ym
                peak_x = max(peak_x, px)
                peak_y = max(peak_y, py)
                x_w, y_w = xm, ym
            if abs(s[0]) > pp[P_HALF] or abs(s[2]) > pp[P_HALF]:
                fell = t
                break
            if k < n_steps:
                plant_step(kind, s, out[0], out[1], fx, fy, ts, n_sub, pp)
        t_last = min(t_window, n_steps * ts) - ts
        summary[j, 0] = x_w
        summary[j, 1] = y_w
        summary[j, 2] = math.nan if (last_out_x >= t_last or not math.isnan(fell)) else last_out_x + ts
        summary[j, 3] = math.nan if (last_out_y >= t_last or not math.isnan(fell)) else last_out_y + ts
        summary[j, 4] = peak_x
        summary[j, 5] = peak_y
        summary[j, 6] = fell
