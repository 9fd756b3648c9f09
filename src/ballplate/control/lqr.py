"""The compiled LQR: per axis a stationary Kalman filter, state feedback and integral action; the
law ``lqr`` (:data:`LAW`).

The matrices come from ``design.design_lqr_axis`` (the derived mechanism linearised at the centre,
``plants.linearise.axis_model``); they sit in the controller record (``control.law.CONTROLLER_DTYPE``):
the estimator's ``lqr_ad`` (2×6×6), ``lqr_bd`` (2×6), ``lqr_cm`` (2×2×6), ``lqr_m`` (2×6×2); the
feedback ``lqr_k`` (2×6), ``lqr_kd`` (2), ``lqr_xss`` (2×5), ``lqr_uss`` (2); one slice per axis (x, y).

Memory (:data:`STATE`): per axis the prediction ``est`` x̂[k|k−1] of (x, ẋ, θ, θ̇, i, d) (d: the shaft
torque it estimates) and ``zint``, the integral of the ball error. The record's common
``outer_setpoint_weight`` w weights the reference in the state error x̂ − w·x_ss·r (w = 0: the
reference reaches the loop through the integral only). :data:`C_CODE` is the law in C, line by line.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..jit import FAST
from .lawspec import FF_VOLTX, FF_VOLTY, CCode, Law

NX = 5                    # the plant's states per axis
NE = NX + 1               # the estimator's: and the shaft torque d
STATE = np.dtype([("est", np.float64, (2, NE)), ("zint", np.float64, (2,))])
FIELDS = (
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
def lqr_reset(st, x, y, thx, thy):
    """The estimate starts at the measured ball and motor angle, at rest; the integral at zero."""
    for a in range(2):
        for i in range(NE):
            st.est[a, i] = 0.0
        st.zint[a] = 0.0
    st.est[0, 0], st.est[0, 2] = x, thx
    st.est[1, 0], st.est[1, 2] = y, thy


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _axis(st, c, a, pos, th, r, fv):
    """One axis: correct the estimate with (pos, θ), the voltage from it (plus the feedforward ``fv``,
    V: ``sim.feedforward``), then predict. Returns V."""
    e0 = pos
    e1 = th
    for i in range(NE):
        e0 -= c.lqr_cm[a, 0, i] * st.est[a, i]
        e1 -= c.lqr_cm[a, 1, i] * st.est[a, i]
    xh = [0.0] * NE
    for i in range(NE):
        xh[i] = st.est[a, i] + c.lqr_m[a, i, 0] * e0 + c.lqr_m[a, i, 1] * e1
    z = st.zint[a]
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
    st.zint[a] = z_next
    for i in range(NE):
        acc = c.lqr_bd[a, i] * u
        for j in range(NE):
            acc += c.lqr_ad[a, i, j] * xh[j]
        st.est[a, i] = acc
    return u


@nb.njit(cache=True, fastmath=FAST)
def lqr_step(st, c, x, y, thx, thy, xr, yr, ff):
    """One sample of both axes: returns (V_x, V_y, 0, 0) (an LQR has no motor-angle reference); ``ff``
    a feedforward row (``control.lawspec.FF_WIDTH``: the LQR reads its voltages)."""
    vx = _axis(st, c, 0, x, thx, xr, ff[FF_VOLTX])
    vy = _axis(st, c, 1, y, thy, yr, ff[FF_VOLTY])
    return vx, vy, 0.0, 0.0


# --- the same law in C (``export.ccode`` assembles the module; ``bp_add`` is its compensated sum) ------
_C_STATE = f"""\
    /* per axis: the Kalman prediction of (x m, x' m/s, theta rad, theta' rad/s, i A, d N*m) */
    ballplate_est est[2][{NE}];
    /* per axis: what the compensated sums of the estimate and of the integral carry (float build only) */
    ballplate_est est_carry[2][{NE + 1}];
    /* per axis: the integral of the ball error, m*s */
    ballplate_est integ[2];"""

_C_CODE = f"#define BP_NX {NX}   /* the plant's states per axis: x, x', theta, theta', i */\n" \
          f"#define BP_NE {NE}   /* the estimator's: and the shaft torque d */\n" + r"""
/* --- the LQR with its Kalman filter: control.lqr, line by line ----------------------------------- */
/* One axis: correct the prediction with (pos, theta), the voltage from the estimate, then predict. */
static real_t bp_lqr_axis(est_t est[BP_NE], est_t carry[BP_NE + 1], est_t *zint, const bp_config *P, int a,
                          real_t pos_in, real_t th_in, real_t r_in)
{
    const est_t pos = (est_t)pos_in, th = (est_t)th_in, r = (est_t)r_in;
    est_t e0 = pos, e1 = th, xh[BP_NE], u, err, z_next, acc, zc = carry[BP_NE];
    const est_t z = *zint, vmax = (est_t)P->max_voltage;
    int i, j;
    for (i = 0; i < BP_NE; i++) {
        e0 -= P->lqr_cm[a][0][i] * est[i];
        e1 -= P->lqr_cm[a][1][i] * est[i];
    }
    for (i = 0; i < BP_NE; i++)
#if BP_COMPENSATED   /* the correction, summed on with the prediction's carry */
        xh[i] = bp_add(est[i], &carry[i], P->lqr_m[a][i][0] * e0 + P->lqr_m[a][i][1] * e1);
#else                /* as control.lqr, term by term */
        xh[i] = est[i] + P->lqr_m[a][i][0] * e0 + P->lqr_m[a][i][1] * e1;
#endif
    u = P->lqr_uss[a] * r - P->lqr_k[a][BP_NX] * z - P->lqr_kd[a] * xh[BP_NX];
    for (i = 0; i < BP_NX; i++)
        u -= P->lqr_k[a][i] * (xh[i] - P->outer_setpoint_weight * P->lqr_xss[a][i] * r);
    err = pos - r;
    z_next = bp_add(z, &zc, BP_TS_EST * err);
    if (P->saturate > HALF) {
        /* clamping anti-windup: hold the integral while V is limited and it would push further */
        if (u > vmax) {
            u = vmax;
            if (-P->lqr_k[a][BP_NX] * err > EZERO) { z_next = z; zc = carry[BP_NE]; }
        } else if (u < -vmax) {
            u = -vmax;
            if (-P->lqr_k[a][BP_NX] * err < EZERO) { z_next = z; zc = carry[BP_NE]; }
        }
    }
    *zint = z_next;
    carry[BP_NE] = zc;
    /* predict: x_{k+1} = A_d x + B_d u. A float build takes it as xh + ((A_d - I) xh + B_d u) and adds the
       small step to the state by the compensated sum (A_d is the identity plus O(ts)): the estimate
       moves by ts * velocity per sample, which float's 24 bits would round away at rest */
    for (i = 0; i < BP_NE; i++) {
        acc = P->lqr_bd[a][i] * u;
#if BP_COMPENSATED
        for (j = 0; j < BP_NE; j++)
            acc += P->lqr_adi[a][i][j] * xh[j];
        est[i] = bp_add(xh[i], &carry[i], acc);
#else
        for (j = 0; j < BP_NE; j++)
            acc += P->lqr_ad[a][i][j] * xh[j];
        est[i] = acc;
#endif
    }
    return (real_t)u;
}

static void bp_law_step(ballplate_ctrl_state *st, const bp_config *P, const ballplate_meas *m,
                        const ballplate_refs *r, ballplate_out *o)
{
    o->volt_x = bp_lqr_axis(st->est[0], st->est_carry[0], &st->integ[0], P, 0, m->x, m->theta_x, r->x_ref);
    o->volt_y = bp_lqr_axis(st->est[1], st->est_carry[1], &st->integ[1], P, 1, m->y, m->theta_y, r->y_ref);
    o->theta_ref_x = ZERO;   /* an LQR has no motor-angle reference */
    o->theta_ref_y = ZERO;
}

/* the estimate starts at the measured ball and motor angle, at rest (control.lqr.lqr_reset) */
static void bp_law_init(ballplate_ctrl_state *st, real_t x, real_t y, real_t theta_x, real_t theta_y)
{
    int i, j;
    for (i = 0; i < 2; i++) {
        for (j = 0; j < BP_NE; j++)
            st->est[i][j] = EZERO;
        for (j = 0; j <= BP_NE; j++)
            st->est_carry[i][j] = EZERO;
        st->integ[i] = EZERO;
    }
    st->est[0][0] = x;
    st->est[0][2] = theta_x;
    st->est[1][0] = y;
    st->est[1][2] = theta_y;
}
"""


def _c_derived(rec, precision: str) -> dict:
    """Fields the float build's C reads beyond the record: A_d - I, formed in double before it is
    rounded (float(A_d) - 1 would keep only the float's last bits of the O(ts) part)."""
    if precision != "float":
        return {}
    ad = np.asarray(rec["lqr_ad"], dtype=float)
    return {"lqr_adi": (ad - np.eye(ad.shape[-1]), "lqr_ad minus the identity, formed in double")}


#: the law ``lqr`` (registered in ``control.law``)
LAW = Law("lqr", "LQR with integral action and a stationary Kalman filter that estimates the shaft torque",
          FIELDS, STATE, lqr_reset, lqr_step,
          c=CCode(_C_STATE, _C_CODE, est_fields=tuple(n for n, *_ in FIELDS), derived=_c_derived))
