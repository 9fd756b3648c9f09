"""Plants behind one interface: ``reset(state)`` and ``step(volts, force, dt)`` -> measurements.

The controller never knows which plant it drives. Measurements are what the paper feeds back: the
ball's position on the plate (Transform Sensor) and the two motor angles.

- :class:`LinearPlant`: exactly the transfer functions (21)-(24) in the loop of Fig. 19.
- :class:`NonlinearPlant`: both tilt axes with sin α, the x·α̇² and cross-coupling terms, the exact
  linkage, DC motors from the electrical model (8)-(11) driving the platform's reflected inertia,
  friction, and the ball's weight as a load. It also keeps one term the paper's equation drops:
  the rolling ball is dragged by the plate's angular acceleration (c·α̈, c = m h + I_b/r, h the
  ball centre's height over the tilt axes). The multibody model has it by construction, and with
  it the two plants agree; without it they do not (see ``sim.kernel._axis_accel``).
- ``ballplate.plants.multibody.MultibodyPlant``: the mechanism in MuJoCo (§IV-C).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..models.ball import ball_plant_gain
from ..models.linkage import LinkageGeometry
from ..params import Params, default_params
from ..sim import kernel as K

FRICTION_SMOOTHING = 0.5  # rad/s: Coulomb friction is T_f·tanh(ω/ω_s) so a fixed-step solver stays stable
MAX_SUBSTEP = 1e-3  # s: RK4 substep; the armature pole R/L_a = 1400 1/s needs h·λ below 2.8 (stability)


@dataclass(frozen=True)
class Measurement:
    """What the controller may see, SI: the ball position as the sensor reports it (``Params.sensor``)
    and the motor angles."""
    x: float
    y: float
    theta_x: float
    theta_y: float


def platform_inertia(p: Params) -> float:
    """Platform (plus the platform half of each coupler) about one tilt axis through the pivot, kg·m²."""
    pl = p.platform
    return (pl.mass * (pl.side**2 + pl.thickness**2) / 12.0
            + 0.5 * p.linkage.coupler_mass * pl.lever_arm**2)


def motor_side_inertia(p: Params) -> float:
    """Rotor, driving link (a rod about the shaft) and the link half of the coupler, kg·m²."""
    lk = p.linkage
    return (p.motor.rotor_inertia + lk.driving_link_mass * lk.driving_link**2 / 3.0
            + 0.5 * lk.coupler_mass * lk.driving_link**2)


def pack_plant_params(p: Params) -> np.ndarray:
    """The float vector the compiled kernel reads (index names in ``sim.kernel``)."""
    pp = np.zeros(K.NPP)
    m = p.motor
    pp[K.P_M] = p.ball.mass
    pp[K.P_KI] = p.ball.inertia_factor
    pp[K.P_G] = p.environment.gravity
    pp[K.P_L] = p.platform.lever_arm
    pp[K.P_D] = p.linkage.driving_link
    pp[K.P_LC] = p.linkage.coupler
    pp[K.P_IP] = platform_inertia(p)
    pp[K.P_JM] = motor_side_inertia(p)
    pp[K.P_R] = m.resistance
    pp[K.P_LA] = m.inductance
    pp[K.P_KT] = m.torque_constant
    pp[K.P_KB] = m.back_emf_constant
    pp[K.P_B] = m.viscous_damping
    pp[K.P_TF] = m.friction_torque
    pp[K.P_WS] = FRICTION_SMOOTHING
    pp[K.P_HALF] = p.platform.side / 2.0
    pp[K.P_BLIN] = ball_plant_gain(p)
    pp[K.P_KID] = p.identified_motor.gain
    pp[K.P_PID] = p.identified_motor.pole
    pp[K.P_RB] = p.ball.radius
    pp[K.P_H] = p.ball.radius + p.platform.pivot_depth
    pp[K.P_WORLD] = 1.0 if p.sensor.frame == "world" else 0.0
    pp[K.P_CHEB_HALF] = half = linkage_table_range(p)
    for block, coef in enumerate(linkage_tables(p, half)):
        o = K.P_CHEB + block * (K.CHEB_DEG + 1)
        pp[o:o + K.CHEB_DEG + 1] = coef
    return pp


def linkage_table_range(p: Params) -> float:
    """Motor angles the linkage tables cover (rad): ±86°, well past the outer loop's limit (which
    the loaded inner loop overshoots) and past the linkage's fold at 65.8°, where Table I's linkage
    still closes. A linkage that cannot close there is refused."""
    half = 1.5
    geom = LinkageGeometry.from_params(p)
    try:
        geom.platform_angle(np.array([-half, half]))
    except ValueError:
        from ..errors import InputError
        raise InputError("linkage: the coupler cannot close the loop over ±86° of motor angle "
                         "(make linkage.coupler longer or linkage.driving_link shorter)") from None
    return half


def linkage_tables(p: Params, half: float) -> list[np.ndarray]:
    """Polynomial coefficients (in θ/half, lowest power first) of α(θ), dα/dθ, d²α/dθ², sin α(θ), cos α(θ) of the exact linkage on ±half."""
    geom = LinkageGeometry.from_params(p)
    nodes = np.cos(np.pi * (np.arange(4 * K.CHEB_DEG) + 0.5) / (4 * K.CHEB_DEG))
    th = half * nodes
    alpha = geom.platform_angle(th)
    ratio = geom.ratio(th)
    h = 1e-5
    dratio = (geom.ratio(th + h) - geom.ratio(th - h)) / (2 * h)
    # fitted in the Chebyshev basis (well conditioned), stored in power form for Horner's rule
    cheb = np.polynomial.chebyshev
    return [cheb.cheb2poly(cheb.chebfit(nodes, v, K.CHEB_DEG))
            for v in (alpha, ratio, dratio, np.sin(alpha), np.cos(alpha))]


class _KernelPlant:
    """A plant whose dynamics live in ``sim.kernel`` (shared with the fused and batch loops)."""

    kind: int = -1
    name = ""

    def __init__(self, params: Params | None = None):
        self.params = params or default_params()
        self.pp = pack_plant_params(self.params)
        self.state = np.zeros(K.NS)
        self.t = 0.0

    def reset(self, state: dict | None = None) -> Measurement:
        """Start from rest; ``state`` may set ``x``, ``y`` (m) and ``theta_x``, ``theta_y`` (rad)."""
        self.state[:] = 0.0
        self.t = 0.0
        for key, idx in (("x", 0), ("y", 2), ("theta_x", 4), ("theta_y", 7)):
            if state and key in state:
                self.state[idx] = float(state[key])
        return self.measure()

    def n_sub(self, dt: float) -> int:
        return max(1, int(np.ceil(dt / MAX_SUBSTEP - 1e-9)))

    def step(self, volts, force, dt: float) -> Measurement:
        """Advance ``dt`` s with motor voltages ``volts`` (V) and push ``force`` (N) on the ball held."""
        K.plant_step(self.kind, self.state, float(volts[0]), float(volts[1]), float(force[0]),
                     float(force[1]), float(dt), self.n_sub(dt), self.pp)
        self.t += dt
        return self.measure()

    def measure(self) -> Measurement:
        s = self.state
        x, y = K.measure(self.kind, s, self.pp)
        return Measurement(x, y, s[4], s[7])

    def platform_angles(self) -> tuple[float, float]:
        return (K.platform_angle(self.kind, self.state[4], self.pp),
                K.platform_angle(self.kind, self.state[7], self.pp))

    def plate_position(self) -> tuple[float, float]:
        """The ball centre in plate coordinates (decides whether it is still on the plate), m."""
        return float(self.state[0]), float(self.state[2])

    def ball_on_plate(self) -> bool:
        half = self.params.platform.side / 2.0
        return abs(self.state[0]) <= half and abs(self.state[2]) <= half


class LinearPlant(_KernelPlant):
    """Eq. (21)-(24) in the loop of Fig. 19: X/θ = -5gd/(7L)/s², θ/V = 1796/(s(s + 61.41))."""
    kind = K.LINEAR
    name = "linear"


class NonlinearPlant(_KernelPlant):
    """Full ball-on-plate dynamics, exact linkage, electrical DC motors (see module docstring)."""
    kind = K.NONLINEAR
    name = "nonlinear"


PLANTS = ("linear", "nonlinear", "multibody")


def make_plant(name: str, params: Params | None = None):
    from ..errors import InputError
    if name == "linear":
        return LinearPlant(params)
    if name == "nonlinear":
        return NonlinearPlant(params)
    if name == "multibody":
        from .multibody import MultibodyPlant
        return MultibodyPlant(params)
    raise InputError(f"--plant: unknown plant {name!r}; allowed: {', '.join(PLANTS)}")
