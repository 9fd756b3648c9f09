"""The constrained MPC's design: the LQR it is wherever no limit binds, the block model its
predictions run on, and its limits in SI (``control.mpc`` runs it).

**Formulation** (per axis; the axes decouple at the centre, ``plants.linearise``). The law is the
LQR of ``design_lqr_axis`` plus a perturbation c held through blocks of M samples:

    u_k = −K_ξ ξ_k + k_r r + v_ff + c_b(k),     ξ = [x̂ (x, ẋ, θ, θ̇, i, d); z]

(x̂ the Kalman estimate with the shaft torque d, z the integral of the ball error, k_r r the
reference's voltage, v_ff a path's feedforward). With K the LQR gain of the design's own cost
(Q, R, the DARE's P), the infinite-horizon cost of the closed loop with the perturbations is

    J = ξ_0ᵀ P ξ_0 + Σ_k c_kᵀ (R + Bᵀ P B) c_k

(the closed-loop paradigm of Rossiter, Kouvaritakis & Rice 1998: the cross terms vanish because K
is optimal). So over the blocks the cost is M·(R + BᵀPB)·Σ_b c_b², a multiple of the identity:
the MPC is the perturbation of least energy that keeps the predicted trajectory inside its limits,
and with none binding c = 0 and the MPC *is* the LQR (``test_mpc.py`` checks J numerically). The
QP (``control.mpc.build_qp``) has N_c unknowns (the blocks' c in units of the supply voltage) and two
one-sided rows per limit and checkpoint; every row is soft (an L1 and a quadratic penalty on its
slack), so it is feasible whatever the state: a push the limits cannot absorb costs violation, not a
crash.

**Predictions** run block to block: ξ_{j+1} = Φ_M ξ_j + s_c (k_r r + v_ff + c_j) + s_r r, with Φ_M
the closed loop over M samples and s_c, s_r the block's responses to a held voltage and reference
(exact sums of the sampled closed loop). The limits are checked at the block boundaries j = 1..N_p
(θ, θ̇ as tilt rate, the ball's x) and the voltage at j = 0..N_p.

**Limits**: θ_lim = min(motor angle limit, the motor angle at which the exact four-bar tilts the plate
by the tilt limit), and the predictions keep a back-off inside it (``[mpc] back_off_deg``: what the
linear model does not foresee); θ̇_lim = tilt-rate limit / the largest dα/dθ within ±θ_lim (so the tilt's rate
stays within its limit wherever the motor is); the ball within the usable half-side less the margin.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..errors import InputError
from ..models.linkage import LinkageGeometry
from ..params import Params, limits
from . import KalmanNoise, LqrWeights, design_lqr_axis

NQ = 4           # the limited quantities per checkpoint: θ, θ̇, the ball x, the voltage
Q_THETA, Q_RATE, Q_BALL, Q_VOLT = range(NQ)
VOLT_PENALTY = 10.0    # the voltage's rows weigh this much more than the others (the supply is hard)


def mpc_weights(p: Params) -> LqrWeights:
    """The LQR weights of ``[mpc]``."""
    m = p.mpc
    return LqrWeights(m.position, m.speed, m.motor_angle, m.motor_speed, m.integral, m.voltage)


def mpc_limits(p: Params) -> dict:
    """The MPC's limits in SI: ``theta`` (rad: the predictions' limit, the back-off inside
    ``theta_limit``), ``theta_rate`` (rad/s), ``ball`` (m), ``voltage`` (V), and what bound each (see the
    module docstring). An InputError when the motor angle limit lies past the linkage's fold."""
    m, geo = p.mpc, LinkageGeometry.from_params(p)
    fold = geo.toggle_angle()
    th_motor = math.radians(m.motor_angle_limit_deg)
    if th_motor >= fold:
        raise InputError(f"mpc.motor_angle_limit_deg: must be below the linkage's fold, {math.degrees(fold):.1f} deg, "
                         f"got {m.motor_angle_limit_deg:g}")
    tilt = math.radians(m.tilt_limit_deg)

    def over(th):   # the larger tilt of ±θ past the limit (the four-bar is not symmetric: −θ tilts more)
        return max(abs(float(geo.platform_angle(th))), abs(float(geo.platform_angle(-th)))) - tilt

    th_tilt = brentq(over, 0.0, fold) if over(fold) > 0.0 else math.inf
    if math.radians(m.back_off_deg) >= min(th_motor, th_tilt):
        raise InputError(f"mpc.back_off_deg: must be below the motor angle limit, "
                         f"{math.degrees(min(th_motor, th_tilt)):.1f} deg, got {m.back_off_deg:g}")
    theta = min(th_motor, th_tilt)
    ratio = float(np.max(np.abs(geo.ratio(np.linspace(-theta, theta, 201)))))
    return {"theta": theta - math.radians(m.back_off_deg), "theta_limit": theta,
            "theta_rate": math.radians(m.tilt_rate_limit_deg_s) / ratio,
            "ball": limits(p).reference - m.plate_margin, "voltage": p.motor.supply_voltage,
            "theta_by": "motor angle limit" if th_motor <= th_tilt else "tilt limit", "max_ratio": ratio}


def limit_field(lim: dict):
    """The record's ``mpc_lim`` (θ, θ̇, ball, V) from :func:`mpc_limits`."""
    return np.array([lim["theta"], lim["theta_rate"], lim["ball"], lim["voltage"]])


def block_model(lqr_axis: dict, sample_time: float, block: int) -> dict:
    """Φ_M, s_c, s_r and K_ξ, k_r of one axis (see the module docstring) from its ``design_lqr_axis``
    dict; ``w`` the set-point weight 0 of the LQR (the reference enters through the integral)."""
    ad, bd, cm, k = lqr_axis["ad"], lqr_axis["bd"], lqr_axis["cm"], lqr_axis["k"]
    ne = ad.shape[0]
    n = ne + 1
    a = np.zeros((n, n))
    a[:ne, :ne] = ad
    a[ne, :ne] = sample_time * cm[0]      # z[k+1] = z[k] + T_s (sensor reading − r)
    a[ne, ne] = 1.0
    b = np.zeros(n)
    b[:ne] = bd
    e_r = np.zeros(n)
    e_r[ne] = -sample_time
    k_xi = np.concatenate([k[:ne - 1], [lqr_axis["kd"]], [k[ne - 1]]])   # [K on x, k_d on d, K on z]
    phi = a - np.outer(b, k_xi)
    phi_m, s_c, s_r = np.eye(n), np.zeros(n), np.zeros(n)
    for _ in range(block):
        s_c = phi @ s_c + b
        s_r = phi @ s_r + e_r
        phi_m = phi @ phi_m
    return {"phi": phi, "phi_m": phi_m, "s_c": s_c, "s_r": s_r, "k_xi": k_xi, "k_r": float(lqr_axis["uss"]),
            "b": b, "e_r": e_r}


def design_mpc_axis(plant, sample_time: float, p: Params, noise: KalmanNoise = KalmanNoise()) -> dict:
    """One axis: the LQR (``design_lqr_axis`` with ``[mpc]``'s weights) and its block model."""
    block = int(p.mpc.block)
    if block * sample_time > 0.1 + 1e-12:
        raise InputError(f"mpc.block: {block} samples of {sample_time:g} s is {block * sample_time:g} s per decision; "
                         "at most 0.1 s (the motor's own response is faster)")
    d = design_lqr_axis(plant, sample_time, mpc_weights(p), noise)
    d.update(block_model(d, sample_time, block))
    d["ts"] = sample_time
    return d
