"""Motor friction with the datasheet's meaning, for a fixed-step integrator.

The datasheet gives a friction torque T_f (3 oz-in for every C23 winding) and a viscous damping b.
The model (the same in every plant):

- viscous: -b·ω, a smooth torque integrated with everything else;
- dry friction: a torque f with |f| <= T_f that opposes motion. While the motor turns, f = -T_f·sign(ω)
  (Coulomb); while it stands still, f takes whatever value in [-T_f, T_f] keeps it still (stiction,
  breakaway at T_f: the datasheet gives one figure, and MuJoCo's ``frictionloss`` has one too).

Dry friction is set-valued at ω = 0, so it is not written as a function of ω at all (no tanh, no
regularising speed): each integration step first finds where the motors would end without dry
friction (ω_free, one RK4 step), then solves the step's velocity-level complementarity problem (the
time-stepping method of Moreau and of Stewart & Trinkle, which MuJoCo uses for ``frictionloss`` too):
with ω⁺ = ω_free + h·W·f the end speeds (W: the motors' mobility, how a torque on either motor
accelerates both), each f_i is the value in [-T_f, T_f] that brings ω⁺_i to zero, or, where none
does, ±T_f against ω⁺_i. Held over the step, f adds h·W·f to the speeds and h²/2·W·f to the
positions. A motor that sticks therefore stays stuck (no creep), one that slips feels exactly T_f,
and the only numerical parameter is the step itself.
"""

from __future__ import annotations

import numba as nb

from .. import jit  # noqa: F401  (the kernel cache: see ballplate.jit)

GAUSS_SEIDEL_SWEEPS = 12  # W is nearly diagonal (the motors couple only through the ball): 2-3 suffice


@nb.njit(cache=True, inline="always")
def dry_friction_torques(w_free_x, w_free_y, w00, w01, w10, w11, h, limit):
    """(f_x, f_y): the dry-friction torques for the coming step of length ``h`` (see module docstring).

    ``w_free``: the motor speeds the step would end with without dry friction (rad/s); ``w``: the
    mobility ∂ω̇/∂τ (row-major, 1/(kg·m²)); ``limit``: T_f (N·m). Projected Gauss-Seidel on the
    2 x 2 box-constrained problem (W is symmetric positive definite, so it converges). No branch, no
    early exit (a zero ``limit`` clamps both to 0): the batch's lanes run it as SIMD code.
    """
    fx, fy = 0.0, 0.0
    g00, g11 = 1.0 / (h * w00), 1.0 / (h * w11)  # the sweeps' divisors, inverted once
    for _ in range(GAUSS_SEIDEL_SWEEPS):
        fx = min(max(fx - (w_free_x + h * (w00 * fx + w01 * fy)) * g00, -limit), limit)
        fy = min(max(fy - (w_free_y + h * (w10 * fx + w11 * fy)) * g11, -limit), limit)
    return fx, fy
