"""The compiled LQR: per axis a stationary Kalman filter, state feedback and integral action.

The matrices come from ``design.design_lqr_axis`` (the derived mechanism linearised at the centre,
``plants.linearise.axis_model``); they sit in the controller record (``control.law.CONTROLLER_DTYPE``):
the estimator's ``lqr_ad`` (2×6×6), ``lqr_bd`` (2×6), ``lqr_cm`` (2×2×6), ``lqr_m`` (2×6×2); the
feedback ``lqr_k`` (2×6), ``lqr_kd`` (2), ``lqr_xss`` (2×5), ``lqr_uss`` (2); one slice per axis (x, y).

Memory: axis a uses row a of the controller state, columns :data:`EST` … EST+5 for the prediction
x̂[k|k−1] of (x, ẋ, θ, θ̇, i, d) (d: the shaft torque it estimates) and :data:`ZINT` for the integral
of the ball error. The record's ``outer_setpoint_weight`` w weights the reference in the state
error x̂ − w·x_ss·r (w = 0: the reference reaches the loop through the integral only).
"""

from __future__ import annotations

import numba as nb

from ..jit import FAST

NX = 5                    # the plant's states per axis
NE = NX + 1               # the estimator's: and the shaft torque d
EST, ZINT = 3, 3 + NE     # columns of the controller state (0-2 belong to the PID)
LQR_FIELDS = (
    ("lqr_ad", (2, NE, NE), "-", "the estimator's discrete state matrix per axis (zero-order hold)"),
    ("lqr_bd", (2, NE), "1/V", "its discrete input vector"),
    ("lqr_cm", (2, 2, NE), "-", "measured outputs (ball position, motor angle)"),
    ("lqr_m", (2, NE, 2), "-", "Kalman filter gain, filter form"),
    ("lqr_k", (2, NX + 1), "V/state", "state feedback on [x̂ - x_ss r, z]"),
    ("lqr_kd", (2,), "V/(N*m)", "voltage cancelling the estimated shaft torque"),
    ("lqr_xss", (2, NX), "1/m", "equilibrium state per metre of reference"),
    ("lqr_uss", (2,), "V/m", "equilibrium voltage per metre of reference"),
)


@nb.njit(cache=True)
def lqr_reset(cs, x, y, thx, thy):
    """The estimate starts at the measured ball and motor angle, at rest; the integral at zero."""
    for a in range(2):
        for i in range(NE + 1):
            cs[a, EST + i] = 0.0
    cs[0, EST], cs[0, EST + 2] = x, thx
    cs[1, EST], cs[1, EST + 2] = y, thy


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _axis(cs, c, a, pos, th, r, fv):
    """One axis: correct the estimate with (pos, θ), the voltage from it (plus the feedforward ``fv``,
    V: ``sim.feedforward``), then predict. Returns V."""
    e0 = pos
    e1 = th
    for i in range(NE):
        e0 -= c.lqr_cm[a, 0, i] * cs[a, EST + i]
        e1 -= c.lqr_cm[a, 1, i] * cs[a, EST + i]
    xh = [0.0] * NE
    for i in range(NE):
        xh[i] = cs[a, EST + i] + c.lqr_m[a, i, 0] * e0 + c.lqr_m[a, i, 1] * e1
    z = cs[a, ZINT]
    u = c.lqr_uss[a] * r - c.lqr_k[a, NX] * z - c.lqr_kd[a] * xh[NX]
    for i in range(NX):
        u -= c.lqr_k[a, i] * (xh[i] - c.outer_setpoint_weight * c.lqr_xss[a, i] * r)
    u += fv
    err = pos - r
    z_next = z + c.sample_time * err
    vmax = c.max_voltage
    if c.saturate > 0.5:
        # clamping anti-windup: hold the integral while the voltage is limited and it would push further
        if u > vmax:
            u = vmax
            if -c.lqr_k[a, NX] * err > 0.0:
                z_next = z
        elif u < -vmax:
            u = -vmax
            if -c.lqr_k[a, NX] * err < 0.0:
                z_next = z
    cs[a, ZINT] = z_next
    for i in range(NE):
        acc = c.lqr_bd[a, i] * u
        for j in range(NE):
            acc += c.lqr_ad[a, i, j] * xh[j]
        cs[a, EST + i] = acc
    return u


@nb.njit(cache=True, fastmath=FAST)
def lqr_step(cs, c, x, y, thx, thy, xr, yr, ff):
    """One sample of both axes: returns (V_x, V_y, 0, 0) (an LQR has no motor-angle reference); ``ff``
    a feedforward row (``control.pid.FF_WIDTH``: the LQR reads its voltages)."""
    vx = _axis(cs, c, 0, x, thx, xr, ff[5])
    vy = _axis(cs, c, 1, y, thy, yr, ff[6])
    return vx, vy, 0.0, 0.0
