"""Linear analysis of the cascade on the *coupled* plant: the ball on the tilting plate with the
plate's angular acceleration acting on the rolling ball (c·α̈, derived in ``models.derivation``), the
platform's inertia on the motor, and the armature circuit, linearised at the centre.

This explains what the multibody plant shows: measured in the platform's axes, the ball's
response to the tilt has zeros at s = ±sqrt(m g / c) (about ±24 rad/s here), and the paper's ideal
outer derivative, whose gain keeps rising with frequency, destabilises the loop; measured in world
axes (a Simscape Transform Sensor's default), x_w = x - h α cancels most of c, and the loop is
stable. python-control does the algebra.
"""

from __future__ import annotations

import control as ct
import numpy as np
from scipy.linalg import block_diag

from .design import Gains
from .params import Params, default_params
from .models.constants import motor_side_inertia, platform_inertia


def coupled_axis_plant(p: Params | None = None, *, sensor: str | None = None) -> ct.StateSpace:
    """One axis linearised at x = 0, θ = 0: states (x, ẋ, θ, θ̇, i), input V, outputs (x_meas, ẋ_meas, θ, θ̇).

    Mass matrix [[m_e, -c k], [-c k, J_m + k² J_a]] as in the nonlinear plant, k = d/L (eq. 2).
    """
    p = p or default_params()
    sensor = sensor or p.sensor.frame
    m, r, g = p.ball.mass, p.ball.radius, p.environment.gravity
    ib = p.ball.inertia_factor * m * r * r
    me = m + ib / r**2
    h = r + p.platform.pivot_depth
    c = m * h + ib / r
    k = p.linkage.driving_link / p.platform.lever_arm
    ja = platform_inertia(p) + ib + m * h * h
    mo = p.motor
    mass = np.array([[me, -c * k], [-c * k, motor_side_inertia(p) + k * k * ja]])
    forces = np.zeros((2, 5))          # generalised forces as linear functions of the state
    forces[0, 2] = -m * g * k
    forces[1, 0] = -k * m * g
    forces[1, 2] = k * k * m * g * h
    forces[1, 3] = -mo.viscous_damping
    forces[1, 4] = mo.torque_constant
    acc = np.linalg.solve(mass, forces)
    a = np.zeros((5, 5))
    a[0, 1] = a[2, 3] = 1.0
    a[1], a[3] = acc[0], acc[1]
    a[4, 3] = -mo.back_emf_constant / mo.inductance
    a[4, 4] = -mo.resistance / mo.inductance
    b = np.zeros((5, 1))
    b[4, 0] = 1.0 / mo.inductance
    cm = np.zeros((4, 5))
    cm[0, 0] = cm[1, 1] = cm[2, 2] = cm[3, 3] = 1.0
    if sensor == "world":
        cm[0, 2] -= h * k   # x_w = x - h α to first order
        cm[1, 3] -= h * k
    return ct.ss(a, b, cm, np.zeros((4, 1)))


def cascade_max_real_part(outer: Gains, inner: Gains, p: Params | None = None, *, sensor: str | None = None,
                          outer_filter_n: float | None = None) -> float:
    """Largest real part of the closed-loop poles: both PIDs with the derivative on the measurement
    (ideal, or the outer one filtered by N/(s + N)). Poles at the origin that are cancelled in the
    loop (a non-minimal realisation) are left out."""
    plant = coupled_axis_plant(p, sensor=sensor)
    pi_in = ct.tf([inner.kp, inner.ki], [1.0, 0.0])
    pi_out = ct.tf([outer.kp, outer.ki], [1.0, 0.0]) if outer.ki else ct.tf([outer.kp], [1.0])
    if outer_filter_n is None:
        parts = [pi_in * pi_out, pi_in * outer.kd]
    else:
        parts = [pi_in * (pi_out + ct.tf([outer.kd * outer_filter_n, 0.0], [1.0, outer_filter_n])), ct.tf([0.0], [1.0])]
    parts += [-pi_in, ct.tf([-inner.kd], [1.0])]
    ks = [ct.ss(q) for q in parts]
    n = sum(q.nstates for q in ks)
    a = block_diag(*[q.A for q in ks]) if n else np.zeros((0, 0))
    k = ct.ss(a, block_diag(*[q.B for q in ks]), np.hstack([q.C for q in ks]), np.hstack([q.D for q in ks]))
    poles = ct.feedback(plant, k, sign=+1).poles()
    poles = poles[np.abs(poles) > 1e-6]
    return float(np.max(np.real(poles)))


def tilt_zeros(p: Params | None = None) -> float:
    """|s| of the zeros ±sqrt(m g / c) of the plate-axes ball response to the tilt, rad/s."""
    p = p or default_params()
    m, r = p.ball.mass, p.ball.radius
    c = m * (r + p.platform.pivot_depth) + p.ball.inertia_factor * m * r
    return float(np.sqrt(m * p.environment.gravity / c))
