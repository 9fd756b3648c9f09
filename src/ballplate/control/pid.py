"""The compiled cascade PID of Fig. 19/22 (§IV-E, §IV-F), both axes, read from a named record.

``c`` is a record of ``control.law.CONTROLLER_DTYPE`` (the fields of :data:`CONTROLLER_FIELDS` are
the PID's); the controller's memory ``cs`` (``control.law.new_state``) has one row per PID
(:data:`OUTER_X`, :data:`INNER_X`, :data:`OUTER_Y`, :data:`INNER_Y`), the PID using columns
:data:`INTEGRAL`, :data:`PREVIOUS` (the derivative's last input), :data:`FILTERED` (the filtered
derivative).
"""

from __future__ import annotations

import numba as nb

from ..jit import FAST

CONTROLLER_FIELDS = (
    ("outer_kp", "rad/m", "outer (ball) loop K_P"),
    ("outer_ki", "rad/(m*s)", "outer K_I"),
    ("outer_kd", "rad*s/m", "outer K_D"),
    ("inner_kp", "V/rad", "inner (motor) loop K_P"),
    ("inner_ki", "V/(rad*s)", "inner K_I"),
    ("inner_kd", "V*s/rad", "inner K_D"),
    ("derivative_on_measurement", "-", "1: D acts on the measurement; 0: on the error"),
    ("inner_filter_n", "rad/s", "inner derivative filter N (0: ideal)"),
    ("outer_filter_n", "rad/s", "outer derivative filter N (0: ideal)"),
    ("sample_time", "s", "controller period"),
    ("saturate", "-", "1: limit V and θ_ref, with clamping anti-windup"),
    ("max_motor_angle", "rad", "limit of θ_ref"),
    ("max_voltage", "V", "limit of V (the supply)"),
    ("outer_setpoint_weight", "-", "outer P acts on w·x_ref - x (1: the paper's PID; 0: I-PD, no zero from P)"),
    ("outer_rate_limit", "rad/s", "limit of θ_ref's rate of change (0: none)"),
)
OUTER_X, INNER_X, OUTER_Y, INNER_Y = range(4)
#: a feedforward row (``sim.feedforward``): on (1 or 0), the reference's velocity x, y (m/s), the motor
#: angle the path needs x, y (rad), and the voltage that drives the motor along it x, y (V)
FF_ON, FF_VX, FF_VY, FF_THX, FF_THY, FF_VOLTX, FF_VOLTY = range(7)
FF_WIDTH = 7
INTEGRAL, PREVIOUS, FILTERED = range(3)
LAST_OUTPUT = 10   # column of an outer row: its last (rate-limited) output; past the LQR's columns 3-9


@nb.njit(cache=True, fastmath=FAST, inline="always")
def pid_update(cs, k, kp, ki, kd, e, ep, meas, dmeas, n_filt, ts, lo, hi, saturate, extra=0.0):
    """One sample of PID ``k`` on error ``e`` (``ep``: the error the P term sees, e unless a set-point
    weight applies; ``extra``: a term added to the output before it is limited, a feedforward);
    returns the (limited) output.

    Derivative (ideal unless ``n_filt`` > 0): on the error, or on the measurement (``dmeas``), by a
    backward difference over the sample time; with a filter it is K_D·N·s/(s + N), backward Euler.
    Integral: backward Euler, with clamping anti-windup (the update is undone when the output is
    limited and the error would drive it further into the limit).
    """
    dsig = -meas if dmeas else e
    raw = (dsig - cs[k, PREVIOUS]) / ts
    cs[k, PREVIOUS] = dsig
    if n_filt > 0.0:
        cs[k, FILTERED] = (cs[k, FILTERED] + kd * n_filt * ts * raw) / (1.0 + n_filt * ts)
        dterm = cs[k, FILTERED]
    else:
        dterm = kd * raw
    integ = cs[k, INTEGRAL] + ki * e * ts
    u = kp * ep + integ + dterm + extra
    if saturate:
        if u > hi:
            if e > 0.0:
                integ = cs[k, INTEGRAL]
            u = hi
        elif u < lo:
            if e < 0.0:
                integ = cs[k, INTEGRAL]
            u = lo
    cs[k, INTEGRAL] = integ
    return u


@nb.njit(cache=True)
def pid_reset(cs, x, y, thx, thy):
    """Start as if the references had been at the start position (0) before t = 0: the derivative
    inputs are -x, -θ on the measurement and 0 - x, 0 - θ on the error alike."""
    cs[:, :3] = 0.0
    cs[OUTER_X, LAST_OUTPUT] = 0.0
    cs[OUTER_Y, LAST_OUTPUT] = 0.0
    cs[OUTER_X, PREVIOUS] = -x
    cs[OUTER_Y, PREVIOUS] = -y
    cs[INNER_X, PREVIOUS] = -thx
    cs[INNER_Y, PREVIOUS] = -thy


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _slew(cs, k, u, du):
    """``u`` within ``du`` of loop ``k``'s last output, remembered."""
    last = cs[k, LAST_OUTPUT]
    u = min(max(u, last - du), last + du)
    cs[k, LAST_OUTPUT] = u
    return u


@nb.njit(cache=True, fastmath=FAST, inline="always")
def cascade_step(cs, c, x, y, thx, thy, xr, yr, ff):
    """One sample of both axes' cascade (Fig. 19): returns (V_x, V_y, θref_x, θref_y).

    Outer: θ_ref = -PID(x_ref - x) (the minus because X/θ = -b/s², eq. 6); inner: V = PID(θ_ref - θ).
    The outer PID runs on the negated output -θ_ref so that its limits are symmetric. Its P term acts
    on w·x_ref - x (set-point weight w, Åström & Hägglund's two-degree-of-freedom PID): w = 1 is the
    paper's loop; w = 0 removes the zero -K_I/K_P from the reference path, so a step follows the
    designed poles alone (the disturbance response is the same for every w). With
    ``outer_rate_limit`` > 0 the outer output moves at most that fast (rad/s): a push's velocity kick
    then cannot turn into a θ_ref step that whips the plate off the ball.

    Feedforward (a row ``ff``, :data:`FF_WIDTH`; zeros: none): the outer PID's output gains what its P
    and D would see of a moving reference, K_P (1 - w) x_ref + K_D v_ref (D on the measurement), so
    that the error's dynamics no longer depend on the reference; θ_ref gains the motor angle the path
    needs and V the voltage that drives the motor along it (``sim.feedforward``).
    """
    dmeas = c.derivative_on_measurement > 0.5
    sat = c.saturate > 0.5
    ts, thmax, vmax, w = c.sample_time, c.max_motor_angle, c.max_voltage, c.outer_setpoint_weight
    on = ff[FF_ON]
    kdff = c.outer_kd if dmeas else 0.0   # D on the error sees the reference's velocity already
    # the reference's share is in the PID before its limit and its rate limit: they must see the P and
    # D terms whole (with w = 0 the feedback part alone is large and cancelled by it: limited alone, it
    # winds the loop up and throws the ball off)
    wx = w + on * (1.0 - w)
    ux = pid_update(cs, OUTER_X, c.outer_kp, c.outer_ki, c.outer_kd, xr - x, wx * xr - x, x, dmeas,
                    c.outer_filter_n, ts, -thmax, thmax, sat, on * kdff * ff[FF_VX])
    if c.outer_rate_limit > 0.0:
        ux = _slew(cs, OUTER_X, ux, c.outer_rate_limit * ts)
    rx = -ux + ff[FF_THX]
    if sat:
        rx = min(max(rx, -thmax), thmax)
    ex = rx - thx
    vx = pid_update(cs, INNER_X, c.inner_kp, c.inner_ki, c.inner_kd, ex, ex, thx, dmeas, c.inner_filter_n,
                    ts, -vmax, vmax, sat) + ff[FF_VOLTX]
    uy = pid_update(cs, OUTER_Y, c.outer_kp, c.outer_ki, c.outer_kd, yr - y, wx * yr - y, y, dmeas,
                    c.outer_filter_n, ts, -thmax, thmax, sat, on * kdff * ff[FF_VY])
    if c.outer_rate_limit > 0.0:
        uy = _slew(cs, OUTER_Y, uy, c.outer_rate_limit * ts)
    ry = -uy + ff[FF_THY]
    if sat:
        ry = min(max(ry, -thmax), thmax)
    ey = ry - thy
    vy = pid_update(cs, INNER_Y, c.inner_kp, c.inner_ki, c.inner_kd, ey, ey, thy, dmeas, c.inner_filter_n,
                    ts, -vmax, vmax, sat) + ff[FF_VOLTY]
    if sat:
        vx = min(max(vx, -vmax), vmax)
        vy = min(max(vy, -vmax), vmax)
    return vx, vy, rx, ry
