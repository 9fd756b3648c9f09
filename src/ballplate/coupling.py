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
from .plants.linearise import coupled_axis_plant  # noqa: F401  (re-exported: the loop analysis' plant)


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
