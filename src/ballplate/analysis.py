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

from dataclasses import replace

import control as ct
import numpy as np
from scipy.linalg import block_diag

from .design import Gains
from .params import Params, default_params


AXIS_STATES = (0, 1, 4, 5, 6)   # x, ẋ, θ_x, ω_x, i_x in plants.compiled's state vector


def coupled_axis_plant(p: Params | None = None, *, sensor: str | None = None) -> ct.StateSpace:
    """One axis of the derived mechanism (``models.derivation``, as compiled in ``plants.compiled``)
    linearised at rest, level, ball at the centre: states (x, ẋ, θ, θ̇, i), input V, outputs
    (x_meas, ẋ_meas, θ, θ̇), by central differences of the very equations the nonlinear plant
    integrates (dry friction, which has no linearisation, left out).
    """
    from .models.constants import plant_records
    from .plants import compiled as pc
    p = p or default_params()
    if sensor is not None:
        p = replace(p, sensor=replace(p.sensor, frame=sensor))
    rec = plant_records([p])[0]
    idx = list(AXIS_STATES)

    def f(z, v):
        s = np.zeros(pc.NS)
        s[idx] = z
        return np.array(pc.derivatives(pc.NONLINEAR, s, v, 0.0, 0.0, 0.0, 0.0, 0.0, rec))[idx]

    def meas(z):
        s = np.zeros(pc.NS)
        s[idx] = z
        return pc.measure(pc.NONLINEAR, s, rec)[0]

    steps = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
    a = np.zeros((5, 5))
    cx = np.zeros(5)
    for j, hj in enumerate(steps):
        e = np.zeros(5)
        e[j] = hj
        a[:, j] = (f(e, 0.0) - f(-e, 0.0)) / (2 * hj)
        cx[j] = (meas(e) - meas(-e)) / (2 * hj)
    b = ((f(np.zeros(5), 1e-3) - f(np.zeros(5), -1e-3)) / 2e-3).reshape(5, 1)
    cm = np.zeros((4, 5))
    cm[0] = cx                              # the sensor's reading depends on positions only (x, θ)
    cm[1, 1], cm[1, 3] = cx[0], cx[2]       # ... so its rate is the same map applied to (ẋ, θ̇)
    cm[2, 2] = cm[3, 3] = 1.0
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
