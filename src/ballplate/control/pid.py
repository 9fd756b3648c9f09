"""The compiled cascade PID of Fig. 19/22 (§IV-E, §IV-F), both axes: the law ``cascade`` (:data:`LAW`).

Its fields (:data:`FIELDS`) sit in the controller record ``c`` (``control.law.CONTROLLER_DTYPE``)
beside the common ones (``control.lawspec.COMMON_FIELDS``: sample time, limits, set-point weight).
Its memory (:data:`STATE`) holds per PID (:data:`OUTER_X`, :data:`INNER_X`, :data:`OUTER_Y`,
:data:`INNER_Y`) the integral, the derivative's last input and the filtered derivative, and per axis
the outer loop's last (rate-limited) output. :data:`C_CODE` is the same law in C, line by line.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..jit import FAST
from .lawspec import FF_ON, FF_THX, FF_THY, FF_VOLTX, FF_VOLTY, FF_VX, FF_VY, CCode, Law

FIELDS = (
    ("outer_kp", (), "rad/m", "outer (ball) loop K_P"),
    ("outer_ki", (), "rad/(m*s)", "outer K_I"),
    ("outer_kd", (), "rad*s/m", "outer K_D"),
    ("inner_kp", (), "V/rad", "inner (motor) loop K_P"),
    ("inner_ki", (), "V/(rad*s)", "inner K_I"),
    ("inner_kd", (), "V*s/rad", "inner K_D"),
    ("derivative_on_measurement", (), "-", "1: D acts on the measurement; 0: on the error"),
    ("inner_filter_n", (), "rad/s", "inner derivative filter N (0: ideal)"),
    ("outer_filter_n", (), "rad/s", "outer derivative filter N (0: ideal)"),
    ("outer_rate_limit", (), "rad/s", "limit of θ_ref's rate of change (0: none)"),
)
OUTER_X, INNER_X, OUTER_Y, INNER_Y = range(4)
#: the cascade's memory: per PID (rows above) its integral, the derivative's last input, the filtered
#: derivative; per axis (x, y) the outer loop's last output, for θ_ref's rate limit
STATE = np.dtype([("integral", np.float64, (4,)), ("previous", np.float64, (4,)), ("filtered", np.float64, (4,)),
                  ("last_output", np.float64, (2,))])


@nb.njit(cache=True, fastmath=FAST, inline="always")
def pid_update(st, k, kp, ki, kd, e, ep, meas, dmeas, n_filt, ts, lo, hi, saturate, extra=0.0):
    """One sample of PID ``k`` (a row of :data:`STATE`, in the cascade's memory ``st``) on error ``e`` (``ep``: the error the P term sees, e unless a set-point
    weight applies; ``extra``: a term added to the output before it is limited, a feedforward);
    returns the (limited) output.

    Derivative (ideal unless ``n_filt`` > 0): on the error, or on the measurement (``dmeas``), by a
    backward difference over the sample time; with a filter it is K_D·N·s/(s + N), backward Euler.
    Integral: backward Euler, with clamping anti-windup (the update is undone when the output is
    limited and the error would drive it further into the limit).
    """
    dsig = -meas if dmeas else e
    raw = (dsig - st.previous[k]) / ts
    st.previous[k] = dsig
    if n_filt > 0.0:
        st.filtered[k] = (st.filtered[k] + kd * n_filt * ts * raw) / (1.0 + n_filt * ts)
        dterm = st.filtered[k]
    else:
        dterm = kd * raw
    integ = st.integral[k] + ki * e * ts
    u = kp * ep + integ + dterm + extra
    if saturate:
        if u > hi:
            if e > 0.0:
                integ = st.integral[k]
            u = hi
        elif u < lo:
            if e < 0.0:
                integ = st.integral[k]
            u = lo
    st.integral[k] = integ
    return u


@nb.njit(cache=True)
def pid_reset(st, x, y, thx, thy):
    """Start as if the references had been at the start position (0) before t = 0: the derivative
    inputs are -x, -θ on the measurement and 0 - x, 0 - θ on the error alike."""
    for k in range(4):
        st.integral[k] = 0.0
        st.filtered[k] = 0.0
    st.last_output[0] = 0.0
    st.last_output[1] = 0.0
    st.previous[OUTER_X] = -x
    st.previous[OUTER_Y] = -y
    st.previous[INNER_X] = -thx
    st.previous[INNER_Y] = -thy


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _slew(st, a, u, du):
    """``u`` within ``du`` of axis ``a``'s last outer output, remembered."""
    last = st.last_output[a]
    u = min(max(u, last - du), last + du)
    st.last_output[a] = u
    return u


@nb.njit(cache=True, fastmath=FAST, inline="always")
def cascade_step(st, c, x, y, thx, thy, xr, yr, ff):
    """One sample of both axes' cascade (Fig. 19): returns (V_x, V_y, θref_x, θref_y).

    Outer: θ_ref = -PID(x_ref - x) (the minus because X/θ = -b/s², eq. 6); inner: V = PID(θ_ref - θ).
    The outer PID runs on the negated output -θ_ref so that its limits are symmetric. Its P term acts
    on w·x_ref - x (set-point weight w, Åström & Hägglund's two-degree-of-freedom PID): w = 1 is the
    paper's loop; w = 0 removes the zero -K_I/K_P from the reference path, so a step follows the
    designed poles alone (the disturbance response is the same for every w). With
    ``outer_rate_limit`` > 0 the outer output moves at most that fast (rad/s): a push's velocity kick
    then cannot turn into a θ_ref step that whips the plate off the ball.

    Feedforward (a row ``ff``, ``control.lawspec.FF_WIDTH``; zeros: none): the outer PID's output gains what its P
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
    ux = pid_update(st, OUTER_X, c.outer_kp, c.outer_ki, c.outer_kd, xr - x, wx * xr - x, x, dmeas,
                    c.outer_filter_n, ts, -thmax, thmax, sat, on * kdff * ff[FF_VX])
    if c.outer_rate_limit > 0.0:
        ux = _slew(st, 0, ux, c.outer_rate_limit * ts)
    rx = -ux + ff[FF_THX]
    if sat:
        rx = min(max(rx, -thmax), thmax)
    ex = rx - thx
    vx = pid_update(st, INNER_X, c.inner_kp, c.inner_ki, c.inner_kd, ex, ex, thx, dmeas, c.inner_filter_n,
                    ts, -vmax, vmax, sat) + ff[FF_VOLTX]
    uy = pid_update(st, OUTER_Y, c.outer_kp, c.outer_ki, c.outer_kd, yr - y, wx * yr - y, y, dmeas,
                    c.outer_filter_n, ts, -thmax, thmax, sat, on * kdff * ff[FF_VY])
    if c.outer_rate_limit > 0.0:
        uy = _slew(st, 1, uy, c.outer_rate_limit * ts)
    ry = -uy + ff[FF_THY]
    if sat:
        ry = min(max(ry, -thmax), thmax)
    ey = ry - thy
    vy = pid_update(st, INNER_Y, c.inner_kp, c.inner_ki, c.inner_kd, ey, ey, thy, dmeas, c.inner_filter_n,
                    ts, -vmax, vmax, sat) + ff[FF_VOLTY]
    if sat:
        vx = min(max(vx, -vmax), vmax)
        vy = min(max(vy, -vmax), vmax)
    return vx, vy, rx, ry


# --- the same law in C (``export.ccode`` assembles the module; ``bp_add`` is its compensated sum) ------
_C_STATE = """\
    /* per PID (outer x, inner x, outer y, inner y): the derivative's last input (m or rad), the
       filtered derivative term (rad or V) */
    ballplate_real pid[4][2];
    /* per PID: its integral (rad or V), and what a compensated sum carries (float build only) */
    ballplate_est pid_integral[4];
    ballplate_est carry[4];
    /* per axis: the outer loop's last output (rad), for theta_ref's rate limit */
    ballplate_real last_out[2];"""

_C_CODE = r"""
/* --- the cascade PID: control.pid, line by line -------------------------------------------------- */
enum { BP_OUTER_X = 0, BP_INNER_X = 1, BP_OUTER_Y = 2, BP_INNER_Y = 3 };
enum { BP_PREVIOUS = 0, BP_FILTERED = 1 };   /* the integral is kept apart, in est_t */

/* One sample of one PID (control.pid.pid_update): e the error, ep the error the P term sees, meas the
   measurement (for the derivative on the measurement). Returns the output, limited to [lo, hi] when
   saturate is set, with clamping anti-windup (the integral update is undone when the output is limited
   and the error would drive it further into the limit). */
static real_t bp_pid(real_t s[2], est_t *integral, est_t *carry, real_t kp, real_t ki, real_t kd, real_t e,
                     real_t ep, real_t meas, int dmeas, real_t n_filt, real_t ts, real_t lo, real_t hi, int saturate)
{
    const real_t dsig = dmeas ? -meas : e;
    const real_t raw = (dsig - s[BP_PREVIOUS]) / ts;
    real_t dterm, u;
    est_t integ, carried = *carry;
    s[BP_PREVIOUS] = dsig;
    if (n_filt > ZERO) {
        /* K_D N s / (s + N), backward Euler */
        s[BP_FILTERED] = (s[BP_FILTERED] + kd * n_filt * ts * raw) / (ONE + n_filt * ts);
        dterm = s[BP_FILTERED];
    } else {
        dterm = kd * raw;
    }
    integ = bp_add(*integral, &carried, (est_t)(ki * e * ts));
    u = kp * ep + (real_t)integ + dterm;
    if (saturate) {
        if (u > hi) {
            if (e > ZERO) { integ = *integral; carried = *carry; }
            u = hi;
        } else if (u < lo) {
            if (e < ZERO) { integ = *integral; carried = *carry; }
            u = lo;
        }
    }
    *integral = integ;
    *carry = carried;
    return u;
}

/* u within du of the last output *last, remembered (control.pid._slew: theta_ref's rate limit). */
static real_t bp_slew(real_t *last, real_t u, real_t du)
{
    if (u < *last - du) u = *last - du;
    if (u > *last + du) u = *last + du;
    *last = u;
    return u;
}

/* Both axes' cascade (control.pid.cascade_step). Outer: theta_ref = -PID(x_ref - x) (X/theta < 0,
   eq. 6), its P term on w*x_ref - x, its rate within outer_rate_limit; inner: V = PID(theta_ref - theta). */
static void bp_law_step(ballplate_ctrl_state *st, const bp_config *P, const ballplate_meas *m,
                        const ballplate_refs *r, ballplate_out *o)
{
    const int dmeas = P->derivative_on_measurement > HALF;
    const int sat = P->saturate > HALF;
    const real_t ts = P->sample_time, thmax = P->max_motor_angle, vmax = P->max_voltage;
    const real_t w = P->outer_setpoint_weight;
    real_t ux, uy, ex, ey;
    ux = bp_pid(st->pid[BP_OUTER_X], &st->pid_integral[BP_OUTER_X], &st->carry[BP_OUTER_X], P->outer_kp, P->outer_ki, P->outer_kd, r->x_ref - m->x,
                w * r->x_ref - m->x, m->x, dmeas, P->outer_filter_n, ts, -thmax, thmax, sat);
    if (P->outer_rate_limit > ZERO)
        ux = bp_slew(&st->last_out[0], ux, P->outer_rate_limit * ts);
    ex = -ux - m->theta_x;
    o->volt_x = bp_pid(st->pid[BP_INNER_X], &st->pid_integral[BP_INNER_X], &st->carry[BP_INNER_X], P->inner_kp, P->inner_ki, P->inner_kd, ex, ex, m->theta_x,
                       dmeas, P->inner_filter_n, ts, -vmax, vmax, sat);
    uy = bp_pid(st->pid[BP_OUTER_Y], &st->pid_integral[BP_OUTER_Y], &st->carry[BP_OUTER_Y], P->outer_kp, P->outer_ki, P->outer_kd, r->y_ref - m->y,
                w * r->y_ref - m->y, m->y, dmeas, P->outer_filter_n, ts, -thmax, thmax, sat);
    if (P->outer_rate_limit > ZERO)
        uy = bp_slew(&st->last_out[1], uy, P->outer_rate_limit * ts);
    ey = -uy - m->theta_y;
    o->volt_y = bp_pid(st->pid[BP_INNER_Y], &st->pid_integral[BP_INNER_Y], &st->carry[BP_INNER_Y], P->inner_kp, P->inner_ki, P->inner_kd, ey, ey, m->theta_y,
                       dmeas, P->inner_filter_n, ts, -vmax, vmax, sat);
    o->theta_ref_x = -ux;
    o->theta_ref_y = -uy;
}

/* as if the references had been at the start position before t = 0 (control.pid.pid_reset) */
static void bp_law_init(ballplate_ctrl_state *st, real_t x, real_t y, real_t theta_x, real_t theta_y)
{
    int i, j;
    for (i = 0; i < 4; i++) {
        for (j = 0; j < 2; j++)
            st->pid[i][j] = ZERO;
        st->pid_integral[i] = EZERO;
        st->carry[i] = EZERO;
    }
    st->pid[BP_OUTER_X][BP_PREVIOUS] = -x;
    st->pid[BP_OUTER_Y][BP_PREVIOUS] = -y;
    st->pid[BP_INNER_X][BP_PREVIOUS] = -theta_x;
    st->pid[BP_INNER_Y][BP_PREVIOUS] = -theta_y;
    st->last_out[0] = ZERO;
    st->last_out[1] = ZERO;
}
"""

#: the law ``cascade`` (registered in ``control.law``)
LAW = Law("cascade", "the cascade PID of Fig. 19: an outer PID on the ball gives the motor angle, an inner PID "
          "on the motor the voltage", FIELDS, STATE, pid_reset, cascade_step, motor_angle_reference=True,
          c=CCode(_C_STATE, _C_CODE))
