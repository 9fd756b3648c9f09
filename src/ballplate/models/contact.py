"""The ball's contact with the plate: one law, the same in the compiled and the multibody plant.

The contact is unilateral. While the plate pushes on the ball (normal force N > 0, ``eom.normal_force``)
the ball rolls without slipping or spinning about the normal (the rolling phase of
``models.derivation``). When N would have to pull (the plate drops faster than the ball can follow,
or a push lifts it), the ball flies (``derive(phase="flight")``): free under gravity and the push, its
spin constant, the plate moving on under the motors. It lands when its gap to the plate closes:

1. compression, a perfectly plastic impact of a rough sphere: the contact impulses (normal,
   tangential, torsional) do no work on any motion of the rolling model, so its generalized momenta
   are conserved (``eom.landing_speeds``, derived in ``derive``). Rolling is re-established, with the
   spin the ball brought (its angular momentum about the contact point).
2. restitution (Newton's law, ``restitution`` e from ``[contact]``): the ball leaves again with a
   normal relative speed e times its arrival speed, given by one normal impulse between plate and
   ball through the flight model (``eom.flight_impulse_response``); it can only take kinetic energy
   out (the impact's loss is ½(1 - e²)v²/(M⁻¹)_zz plus the tangential slip's). A bounce slower than
   :data:`REST_SPEED` is a landing: an elastic ball would otherwise bounce ever lower, ever faster.

Why impacts and not a stiff spring: the rolling phase is exact (Kane's, no penetration), and a
spring stiff enough to match it needs steps of microseconds at every touch. MuJoCo's contact is
soft by design; :func:`mujoco_solref` makes it as stiff as its step allows and damps it so that its
restitution is the same e. A linear spring-damper's restitution is e = exp(-ζπ/√(1-ζ²)), so
ζ = -ln e / √(π² + ln² e) (the same relation as the paper's eq. 25 between overshoot and ζ); ζ ≥ 1
would give e = 0. MuJoCo departs from the linear spring in two ways, measured by dropping the ball on
a fixed plate at 0.05-2 m/s (0.25 ms step): in its (time constant, damping ratio) form the damping is
fixed at 2/time constant, and below ζ ≈ 1 the stiffness that form implies makes it gain energy (asked
for e = 0.5, it bounced back at 1-4 times the speed); critically damped (today's contact, ζ = 1) it
still bounced at 0.13 of the arrival speed at 1.1 m/s, and 0.20 at 2 m/s, because most of the impact
is resolved in one step. So e = 0 is ζ = 2 in that form (at most 0.05 of the arrival speed up to
2 m/s), and e > 0 is MuJoCo's direct form (stiffness ω², damping 2ζω at ω = 1/(2 steps)), which
gave 0.32-0.43 for 0.3, 0.50-0.58 for 0.5 and 0.80-0.81 for 0.8 (the direct form with ζ ≥ 1 is
unstable at this step: damping times step must stay below 1).
"""

from __future__ import annotations

import math

#: m/s: a landing whose bounce would leave slower than this stays on the plate (a bounce of
#: v²/2g = 1.3 µm, below anything a sensor of the rig resolves)
REST_SPEED = 0.005


#: MuJoCo's damping ratio for a plastic contact (restitution 0), in its (time constant, ratio) form
PLASTIC_DAMPING_RATIO = 2.0


def damping_ratio(restitution: float) -> float:
    """ζ of the linear spring-damper whose restitution is ``restitution`` (module docstring); 1 at 0."""
    e = float(restitution)
    if e <= 0.0:
        return 1.0
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    return -le / math.sqrt(math.pi**2 + le * le)


def mujoco_solref(restitution: float, timestep: float) -> str:
    """The ``solref`` of the ball's and the plate's geoms in MuJoCo for this restitution and step
    (see the module docstring for the forms and what each measured)."""
    tc = 2.0 * timestep
    if restitution <= 0.0:
        return f"{tc} {PLASTIC_DAMPING_RATIO}"
    w = 1.0 / tc
    return f"{-w * w} {-2.0 * damping_ratio(restitution) * w}"


def bounce(height: float, restitution: float, gravity: float) -> dict[str, float]:
    """The closed form of a ball dropped from ``height`` (m, its gap to a still plate) onto a still,
    level plate: landing speed √(2gH), time to land √(2H/g), the bounce's height e²H and its time
    in the air 2e√(2H/g) (``tests``: the compiled plant against this)."""
    v = math.sqrt(2.0 * gravity * height)
    return {"landing_speed": v, "time_to_land": v / gravity, "bounce_height": restitution**2 * height,
            "bounce_time": 2.0 * restitution * v / gravity}
