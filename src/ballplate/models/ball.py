"""Ball on the plate (§IV-B): the linearization (1)-(5) and the transfer functions (6)-(7), (21)-(22).

The nonlinear equations of the ball on the two-axis plate are derived with the rest of the mechanism
in ``models.derivation``."""

from __future__ import annotations

import control as ct

from ..params import Params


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
