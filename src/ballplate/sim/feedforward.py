"""Feedforward for a path: what the mechanism must do for the ball to follow it, from the plant's inverse.

The model is the derived mechanism linearised at the centre (``plants.linearise.axis_model``, one
axis, states x, ẋ, θ, θ̇, i and the voltage V), the one ``lqr`` is designed on. Its rows

    ẍ = A₁·z,   θ̈ = A₃·z,   i̇ = A₄·z + B₄ V

are solved backwards along the reference x_r(t) (ball → plate tilt → motor angle → current →
voltage). Eliminating i between the first two leaves c₂θ̈ + c₁θ̇ + c₀θ = ẍ_r − d₁ẋ_r − d₀x_r: θ is not
an algebraic function of x_r (the zero dynamics have a fast pair of real zeros, ±24 rad/s for Table I).
θ is taken quasi-static, θ = (ẍ_r − d₁ẋ_r − d₀x_r)/c₀: a path is far slower than those zeros, and
the terms left out are under 1 % of ẍ_r (tested; iterating the correction amplifies the sampled
signal's noise above 24 rad/s instead). θ is then smoothed over :data:`SMOOTH_S`, and the current and the voltage follow from
the θ̈ and i̇ rows; derivatives of sampled signals are central differences at the controller's rate.

What each law adds (a row per sample, ``control.lawspec.FF_WIDTH`` wide):

- the cascade: its outer output gains K_P (1 − w) x_r + K_D v_r in the kernel (the reference's part
  of the P and D terms it would otherwise not see); θ_ref gains θ_r; V gains the model's voltage, the
  inner D term's share on a moving θ_r (K_D,inner θ̇_r, with D on the measurement) and the motors'
  dry friction ahead of the motion (R T_f / K_t, its sign from θ̇_r, smoothed over
  :data:`FRICTION_SMOOTH`);
- the LQR: V gains u_r + K z_r − (u_ss + w K x_ss) r, so that its law becomes u = u_r − K (x̂ − z_r) −
  K_z ∫e − k_d d̂ (its Kalman filter estimates the friction already);
- another law (a plug-in's): the row holds the path's velocity, θ_r and the model's voltage, for the
  law to use as it will.
"""

from __future__ import annotations

import numpy as np

from ..control import lawspec
from ..params import Params
from ..plants.linearise import axis_model

FRICTION_SMOOTH = 0.05   # rad/s: the motor speed over which the friction feedforward changes sign (tanh)
ITERATIONS = 0
#: s: θ_r is smoothed (a zero-phase Gaussian of this width) before it is differentiated. Where a path's
#: curvature jumps (a square's corners, a spline that stops dead) it asks a step of tilt, whose
#: derivatives ask 12 V spikes: the square threw the ball 20 times (hops) with pid and with lqr.
#: Smoothed: no hop, at most 1.1 V, and the circle and the figure-8 within 0.002 mm of before.
SMOOTH_S = 0.02


def motion(model_a: np.ndarray, model_b: np.ndarray, r, v, a, ts: float) -> dict[str, np.ndarray]:
    """The state and input trajectory (x, ẋ, θ, θ̇, i; V) along one axis's reference (position r,
    velocity v, acceleration a, sampled every ``ts``) on the linear model (A, B: its voltage column)."""
    A = model_a
    c2 = A[1, 4] / A[3, 4]
    c1 = A[1, 3] - c2 * A[3, 3]
    c0 = A[1, 2] - c2 * A[3, 2]
    d1 = A[1, 1] - c2 * A[3, 1]
    d0 = A[1, 0] - c2 * A[3, 0]
    rhs = a - d1 * v - d0 * r
    th = rhs / c0
    for _ in range(ITERATIONS):
        thd = np.gradient(th, ts)
        th = (rhs - c2 * np.gradient(thd, ts) - c1 * thd) / c0
    from scipy.ndimage import gaussian_filter1d
    th = gaussian_filter1d(th, SMOOTH_S / ts, mode="nearest")
    thd = np.gradient(th, ts)
    thdd = np.gradient(thd, ts)
    cur = (thdd - A[3, 0] * r - A[3, 1] * v - A[3, 2] * th - A[3, 3] * thd) / A[3, 4]
    volt = (np.gradient(cur, ts) - A[4, 0] * r - A[4, 1] * v - A[4, 2] * th - A[4, 3] * thd - A[4, 4] * cur) \
        / model_b[4]
    return {"x": r, "v": v, "theta": th, "omega": thd, "current": cur, "volt": volt}


def feedforward_table(path, t: np.ndarray, design, options, p: Params) -> np.ndarray:
    """The feedforward rows (``control.lawspec.FF_WIDTH``) of ``design`` (a ``sim.controllers.
    ControllerDesign``) along ``path`` at the controller's samples ``t`` (s)."""
    ts = float(t[1] - t[0]) if len(t) > 1 else options.sample_time
    x, y, vx, vy, ax, ay = path.sample(t)
    out = np.zeros((len(t), lawspec.FF_WIDTH))
    out[:, lawspec.FF_ON] = 1.0
    out[:, lawspec.FF_VX], out[:, lawspec.FF_VY] = vx, vy
    dmeas = options.derivative == "measurement"
    m = p.motor
    v_fric = m.resistance * m.friction_torque / m.torque_constant    # V that holds the dry friction
    for a, (axis, r, v, acc) in enumerate((("x", x, vx, ax), ("y", y, vy, ay))):
        mod = axis_model(p, axis=axis)
        z = motion(np.asarray(mod.A), np.asarray(mod.B)[:, 0], r, v, acc, ts)
        th_col = lawspec.FF_THX + a
        v_col = lawspec.FF_VOLTX + a
        if design.lqr is not None:   # a state feedback: its own gains carry the reference state
            d = design.lqr[a]
            k = np.asarray(d["k"], dtype=float)
            zr = np.column_stack([z["x"], z["v"], z["theta"], z["omega"], z["current"]])
            nx = zr.shape[1]
            w = design.setpoint_weight
            out[:, v_col] = (z["volt"] + zr @ k[:nx] - (float(d["uss"]) + w * float(k[:nx] @ np.asarray(d["xss"])))
                             * r)
        elif design.gains is None:   # another law: the plant's inverse alone, for it to read
            out[:, th_col] = z["theta"]
            out[:, v_col] = z["volt"]
        else:
            kd_inner = design.gains.inner.kd if dmeas else 0.0
            out[:, th_col] = z["theta"]
            out[:, v_col] = z["volt"] + kd_inner * z["omega"] + v_fric * np.tanh(z["omega"] / FRICTION_SMOOTH)
    return out
