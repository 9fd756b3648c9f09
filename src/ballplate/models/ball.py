"""Ball on the plate (§IV-B): the nonlinear equation before (1), its linearization (1)-(5) and the
transfer functions (6)-(7), (21)-(22)."""

from __future__ import annotations

import math

import control as ct

from ..params import Params


def ball_acceleration(x: float, alpha: float, alpha_dot: float, p: Params, *, y: float = 0.0,
                      beta_dot: float = 0.0, force: float = 0.0) -> float:
    """Ball acceleration along one plate axis, in the plate frame (equation before (1)).

    ``(I_b/r² + m) ẍ = m (x α̇² + y α̇ β̇) - m g sin α + F``; the ``y α̇ β̇`` term is the coupling to the
    other tilt axis (zero in the paper's 2-D reduction, Fig. 2) and ``F`` an external push on the ball.
    """
    b = p.ball
    m_eff = b.mass * (1.0 + b.inertia_factor)
    return (b.mass * (x * alpha_dot**2 + y * alpha_dot * beta_dot)
            - b.mass * p.environment.gravity * math.sin(alpha) + force) / m_eff


def ball_plant_gain(p: Params) -> float:
    """The magnitude of ẍ/θ from eq. (3)-(4): ``m g (d/L) / (I_b/r² + m)`` = 5gd/(7L) for a solid ball.

    With standard gravity this is 1.75119 (eq. 34); eq. (21) prints 1.7519.
    """
    b = p.ball
    return p.environment.gravity * (p.linkage.driving_link / p.platform.lever_arm) / (1.0 + b.inertia_factor)


def ball_tf(p: Params, *, of: str = "theta") -> ct.TransferFunction:
    """X(s)/θ(s) = -5gd/(7L)/s² (eq. 6, 21), or X(s)/α(s) = -g/(1+I/mr²)/s² with ``of="alpha"`` (eq. 1)."""
    if of == "theta":
        k = ball_plant_gain(p)
    elif of == "alpha":
        k = p.environment.gravity / (1.0 + p.ball.inertia_factor)
    else:
        raise ValueError("of must be 'theta' or 'alpha'")
    return ct.tf([-k], [1.0, 0.0, 0.0])
