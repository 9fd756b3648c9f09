"""The compiled plants: the linear one of eq. (21)-(24) and the nonlinear mechanism of ``models.eom``.

State ``s`` (10 floats, SI): 0 x, 1 ẋ, 2 y, 3 ẏ (ball on the plate, plate axes), 4 θ_x, 5 ω_x, 6 i_x
(x motor: angle, speed, armature current), 7 θ_y, 8 ω_y, 9 i_y. The linear plant leaves the currents
at zero (its motor is the identified tf (24)). ``p`` is a record of ``models.constants.PLANT_DTYPE``.

Integration: classical RK4 with the inputs held over each substep (at most ``MAX_SUBSTEP``); the
motors' dry friction is then found for the substep by ``models.friction`` and applied as a torque held
over it.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..models import eom
from ..models.friction import dry_friction_torques

NS = 10
LINEAR, NONLINEAR = 0, 1
KIND_NAMES = {"linear": LINEAR, "nonlinear": NONLINEAR}
MAX_SUBSTEP = 1e-3  # s: the armature pole R/L_a = 1400 1/s needs h·λ below RK4's 2.8 (stability)
FAST = {"contract", "afn", "reassoc", "nsz", "arcp"}  # fast-math, keeping NaN and Inf meaningful


def substeps(dt: float, max_substep: float = MAX_SUBSTEP) -> int:
    """RK4 substeps per sample of ``dt`` s."""
    return max(1, int(math.ceil(dt / max_substep - 1e-9)))


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _motor_torques(s, p):
    """Armature torque K_t·i (eq. 10) less viscous friction b·ω (eq. 9), per motor, N·m."""
    return (p.torque_constant * s[6] - p.viscous_damping * s[5],
            p.torque_constant * s[9] - p.viscous_damping * s[8])


@nb.njit(cache=True, fastmath=FAST, inline="always")
def derivatives(kind, s, vx, vy, fx, fy, dry_x, dry_y, p):
    """ds/dt for motor voltages (V), a push on the ball in plate axes (N) and dry-friction torques (N·m).

    The result is a 10-tuple (values in registers: the integrator makes no arrays).
    """
    if kind == LINEAR:
        # eq. (21)-(22): ẍ = -(5gd/7L)·θ (plus the push on the rolling ball), eq. (24): θ̈ = -p θ̇ + K V
        m_eff = p.ball_mass * (1.0 + p.ball_inertia_factor)
        b, kp, pole = p.linear_ball_gain, p.identified_gain, p.identified_pole
        return (s[1], -b * s[4] + fx / m_eff, s[3], -b * s[7] + fy / m_eff,
                s[5], -pole * s[5] + kp * vx, 0.0, s[8], -pole * s[8] + kp * vy, 0.0)
    al, be = eom.platform_angles(s[4], s[7], p)
    ua, ub = eom.platform_rates(s[4], s[7], al, be, s[5], s[8], p)
    tx, ty = _motor_torques(s, p)
    a = eom.accelerations(s[4], s[7], s[0], s[2], al, be, s[5], s[8], s[1], s[3], ua, ub, fx, fy,
                          tx + dry_x, ty + dry_y, p)
    # armature circuits, eq. (8) with (11)
    dix = (vx - p.resistance * s[6] - p.back_emf_constant * s[5]) / p.inductance
    diy = (vy - p.resistance * s[9] - p.back_emf_constant * s[8]) / p.inductance
    return (s[1], a[2], s[3], a[3], s[5], a[0], dix, s[8], a[1], diy)


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _axpy(a, c, b):
    """a + c·b for 10-tuples."""
    return (a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2], a[3] + c * b[3], a[4] + c * b[4],
            a[5] + c * b[5], a[6] + c * b[6], a[7] + c * b[7], a[8] + c * b[8], a[9] + c * b[9])


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _rk4(kind, st, vx, vy, fx, fy, dry_x, dry_y, h, p):
    k1 = derivatives(kind, st, vx, vy, fx, fy, dry_x, dry_y, p)
    k2 = derivatives(kind, _axpy(st, 0.5 * h, k1), vx, vy, fx, fy, dry_x, dry_y, p)
    k3 = derivatives(kind, _axpy(st, 0.5 * h, k2), vx, vy, fx, fy, dry_x, dry_y, p)
    k4 = derivatives(kind, _axpy(st, h, k3), vx, vy, fx, fy, dry_x, dry_y, p)
    return _axpy(_axpy(_axpy(_axpy(st, h / 6.0, k1), h / 3.0, k2), h / 3.0, k3), h / 6.0, k4)


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _mobility(st, fx, fy, p):
    """(start-of-step accelerations, ∂(ω̇_x, ω̇_y, v̇_x, v̇_y)/∂(τ_x, τ_y)) of the mechanism at ``st``."""
    al, be = eom.platform_angles(st[4], st[7], p)
    ua, ub = eom.platform_rates(st[4], st[7], al, be, st[5], st[8], p)
    tx, ty = _motor_torques(st, p)
    return eom.accelerations_and_mobility(st[4], st[7], st[0], st[2], al, be, st[5], st[8], st[1], st[3],
                                          ua, ub, fx, fy, tx, ty, p)


@nb.njit(cache=True, fastmath=FAST, inline="always")
def _with_dry_friction(start, free, fx, fy, h, p):
    """The substep's end state with dry friction (``models.friction``): the friction torques f solve the
    step's complementarity problem for the frictionless end speeds of ``free``; held over the step, they
    add h·W·f to the speeds and h²/2·W·f to the positions (W: the mobility at the step's start). A
    motor that sticks ends at rest (ω = 0 exactly); one that was at rest and sticks keeps its angle."""
    _, w = _mobility(start, fx, fy, p)
    lim = p.friction_torque
    f1, f2 = dry_friction_torques(free[5], free[8], w[0], w[1], w[2], w[3], h, lim)
    dw_x, dw_y = h * (w[0] * f1 + w[1] * f2), h * (w[2] * f1 + w[3] * f2)
    dv_x, dv_y = h * (w[4] * f1 + w[5] * f2), h * (w[6] * f1 + w[7] * f2)
    hh = 0.5 * h
    th_x, w_x = free[4] + hh * dw_x, free[5] + dw_x
    th_y, w_y = free[7] + hh * dw_y, free[8] + dw_y
    # a motor that sticks over the step has not moved at all (exactly, not to the step's accuracy)
    if abs(f1) < lim * (1.0 - 1e-12) and start[5] == 0.0:
        th_x, w_x = start[4], 0.0
    elif abs(f1) < lim * (1.0 - 1e-12):
        w_x = 0.0
    if abs(f2) < lim * (1.0 - 1e-12) and start[8] == 0.0:
        th_y, w_y = start[7], 0.0
    elif abs(f2) < lim * (1.0 - 1e-12):
        w_y = 0.0
    return (free[0] + hh * dv_x, free[1] + dv_x, free[2] + hh * dv_y, free[3] + dv_y,
            th_x, w_x, free[6], th_y, w_y, free[9])


@nb.njit(cache=True, fastmath=FAST)
def plant_step(kind, s, vx, vy, fx, fy, dt, n_sub, p):
    """Advance ``s`` in place by ``dt`` with the inputs held (zero-order hold), RK4 in ``n_sub`` steps,
    each followed by the dry friction's correction (nonlinear plant with friction)."""
    h = dt / n_sub
    st = (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9])
    dry = kind != LINEAR and p.friction_torque > 0.0
    for _ in range(n_sub):
        free = _rk4(kind, st, vx, vy, fx, fy, 0.0, 0.0, h, p)
        st = _with_dry_friction(st, free, fx, fy, h, p) if dry else free
    for i in range(NS):
        s[i] = st[i]


@nb.njit(cache=True, fastmath=FAST)
def platform_angles(kind, s, p):
    """(α, β): eq. (2) on the linear plant; the closed 3-D linkage on the nonlinear one (rad)."""
    if kind == LINEAR:
        r = p.driving_link / p.lever_arm
        return r * s[4], r * s[7]
    return eom.platform_angles(s[4], s[7], p)


@nb.njit(cache=True, fastmath=FAST)
def measure(kind, s, p):
    """The ball position the sensor reports, (x, y) in m.

    Plate coordinates, or (``p.sensor_world``) the joint-to-ball vector resolved in world axes, which
    is what a Simscape Transform Sensor reports by default.
    """
    if kind == LINEAR or p.sensor_world == 0.0:
        return s[0], s[2]
    al, be = eom.platform_angles(s[4], s[7], p)
    return eom.ball_world(s[0], s[2], al, be, p)


@nb.njit(cache=True, fastmath=FAST)
def normal_force(kind, s, vx, vy, fx, fy, h, p):
    """The plate's normal force on the ball (N) at state ``s`` with these inputs, the dry friction as
    predicted for the coming substep ``h`` from the start-of-step accelerations. Below zero the ball would lift off: the rolling model (and the
    paper's assumption that the ball always touches the plate) no longer holds. The linear plant
    has no such force: its ball always rests with its weight, m·g."""
    if kind == LINEAR:
        return p.ball_mass * p.gravity
    dx, dy = 0.0, 0.0
    if p.friction_torque > 0.0:
        a0, w = _mobility(s, fx, fy, p)
        dx, dy = dry_friction_torques(s[5] + h * a0[0], s[8] + h * a0[1], w[0], w[1], w[2], w[3], h,
                                      p.friction_torque)
    al, be = eom.platform_angles(s[4], s[7], p)
    ua, ub = eom.platform_rates(s[4], s[7], al, be, s[5], s[8], p)
    tx, ty = _motor_torques(s, p)
    a = eom.accelerations(s[4], s[7], s[0], s[2], al, be, s[5], s[8], s[1], s[3], ua, ub, fx, fy,
                          tx + dx, ty + dy, p)
    return eom.normal_force(s[0], s[2], al, be, s[5], s[8], s[1], s[3], ua, ub, a[0], a[1], a[2], a[3], a[4],
                            a[5], p)


@nb.njit(cache=True)
def on_plate(s, p):
    """False once the ball's centre is past the plate's edge, or the state is no number (diverged)."""
    return abs(s[0]) <= p.half_side and abs(s[2]) <= p.half_side and np.isfinite(s[4]) and np.isfinite(s[7])


@nb.njit(cache=True)
def mechanical_energy(s, p):
    """Kinetic plus potential energy of the mechanism (``models.eom.energy``), J."""
    al, be = eom.platform_angles(s[4], s[7], p)
    ua, ub = eom.platform_rates(s[4], s[7], al, be, s[5], s[8], p)
    return eom.energy(s[4], s[7], s[0], s[2], al, be, s[5], s[8], s[1], s[3], ua, ub, p)


# --- the Python objects ---------------------------------------------------------------------------
class CompiledPlant:
    """A plant whose dynamics are the compiled functions above (shared with the fused and batch loops)."""

    kind_code: int = -1
    name = ""
    timestep = None  # any sample time: the integrator substeps it

    def __init__(self, params=None):
        from ..models.constants import plant_records
        from ..params import default_params
        self.params = params or default_params()
        self._rec = plant_records([self.params])
        self.record = self._rec[0]
        self.state = np.zeros(NS)
        self.t = 0.0

    @property
    def kind(self) -> str:
        return self.name

    def reset(self, state: dict | None = None):
        """Start from rest; ``state`` may set ``x``, ``y`` (m, plate axes), ``theta_x``, ``theta_y`` (rad)."""
        self.state[:] = 0.0
        self.t = 0.0
        for key, idx in (("x", 0), ("y", 2), ("theta_x", 4), ("theta_y", 7)):
            if state and key in state:
                self.state[idx] = float(state[key])
        return self.measure()

    def n_sub(self, dt: float) -> int:
        return substeps(dt)

    def step(self, volts, force, dt: float):
        """Advance ``dt`` s with motor voltages ``volts`` (V) and the push ``force`` (N, plate axes) held."""
        plant_step(self.kind_code, self.state, float(volts[0]), float(volts[1]), float(force[0]),
                   float(force[1]), float(dt), self.n_sub(dt), self.record)
        self.t += dt
        return self.measure()

    def measure(self):
        from .base import Measurement
        x, y = measure(self.kind_code, self.state, self.record)
        return Measurement(float(x), float(y), float(self.state[4]), float(self.state[7]))

    def platform_angles(self) -> tuple[float, float]:
        a, b = platform_angles(self.kind_code, self.state, self.record)
        return float(a), float(b)

    def plate_position(self) -> tuple[float, float]:
        return float(self.state[0]), float(self.state[2])

    def ball_on_plate(self) -> bool:
        return bool(on_plate(self.state, self.record))

    def normal_force(self, volts, force, dt: float) -> float:
        return float(normal_force(self.kind_code, self.state, float(volts[0]), float(volts[1]), float(force[0]),
                                  float(force[1]), dt / self.n_sub(dt), self.record))


class LinearPlant(CompiledPlant):
    """Eq. (21)-(24) in the loop of Fig. 19: X/θ = -5gd/(7L)/s², θ/V = 1796/(s(s + 61.41))."""
    kind_code = LINEAR
    name = "linear"


class NonlinearPlant(CompiledPlant):
    """The whole mechanism of ``models.derivation``: ball rolling on the universal-joint plate, both
    3-D linkages, rotors, armature circuits (eq. 8-11), the datasheet's friction (``models.friction``)."""
    kind_code = NONLINEAR
    name = "nonlinear"
