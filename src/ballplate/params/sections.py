"""The sections of the parameters for the mechanism (Table I), the motor (Table II, the C23 datasheet),
the identified motor (eq. 23), the driver, the contact and the MPC (the whole set:
:mod:`ballplate.params.core`). SI units. Datasheet presets are kept in the
datasheet's own units and converted by ``ballplate.datasheet`` (code that is tested, not numbers
typed twice).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..datasheet import (
    DATASHEET,
    MOTOR_PRESETS,
    SERVO_DATASHEET,
    SERVO_ESTIMATES,
    SERVO_PRESETS,
    g_cm2_to_kg_m2,
    kgf_cm_to_nm,
    oz_in_per_amp_to_nm_per_amp,
    oz_in_per_krpm_to_nm_s_per_rad,
    oz_in_to_nm,
    s_per_60deg_to_rad_s,
    servo_motor_constants,
    v_per_krpm_to_v_s_per_rad,
)
from ..errors import InputError
from .numbers import number_field as _num


@dataclass(frozen=True)
class Ball:
    """The steel ball (Table I)."""
    radius: float = _num("m", "ball radius (Table I: r = 10 mm)", minimum=0.001, maximum=0.1)
    mass: float = _num("kg", "ball mass (Table I: 32.882 g, steel)", minimum=0.0001, maximum=10.0)
    inertia_factor: float = _num("-", "I_b / (m r^2); 2/5 for a solid sphere, which gives 5/7 in eq. (4)",
                                 maximum=1.0)


@dataclass(frozen=True)
class Platform:
    """The glass platform on its universal joint (Table I, §IV-A)."""
    side: float = _num("m", "edge of the square plate (§IV-A: 200 x 200 mm)", minimum=0.02, maximum=2.0)
    mass: float = _num("kg", "platform mass (Table I: 501.93 g, glass)", minimum=0.001, maximum=100.0)
    lever_arm: float = _num("m", "L: pivot to coupler joint (Table I: L = 100 mm)", minimum=0.005, maximum=1.5)
    thickness: float = _num("m", "plate thickness (501.93 g of glass at 2500 kg/m^3 over 200x200 mm)", minimum=0.0001, maximum=0.1)
    pivot_depth: float = _num("m", "tilt axes below the plate's top surface (the ball centre sits radius + this above them)",
                              positive=False, minimum=0.0, maximum=0.2)


@dataclass(frozen=True)
class Linkage:
    """Driving link and coupler of each axis (Table I, Fig. 3)."""
    driving_link: float = _num("m", "d: motor shaft to coupler joint (Table I: d = 25 mm)", minimum=0.001, maximum=1.0)
    coupler: float = _num("m", "l: coupler length (Table I: l = 31 mm)", minimum=0.001, maximum=1.0)
    driving_link_mass: float = _num("kg", "driving link mass (Table I: 1.136 g)", minimum=1e-06, maximum=10.0)
    coupler_mass: float = _num("kg", "coupler mass (Table I: 0.733 g)", minimum=1e-06, maximum=10.0)
    max_motor_angle: float = _num("rad", "limit on the outer loop's output theta_ref; 30 deg keeps the loaded "
                                  "inner loop's overshoot clear of the linkage's toggle at 65.8 deg",
                                  maximum=math.pi / 2)


@dataclass(frozen=True)
class Motor:
    """A permanent-magnet DC motor (Table II, datasheet), SI units."""
    name: str = field(metadata={"unit": "", "doc": "datasheet preset this motor came from"})
    resistance: float = _num("ohm", "armature resistance R", minimum=0.001, maximum=1000.0)
    inductance: float = _num("H", "armature inductance L_a", minimum=1e-06, maximum=1.0)
    torque_constant: float = _num("N*m/A", "torque sensitivity K_t", minimum=0.0001, maximum=10.0)
    back_emf_constant: float = _num("V*s/rad", "back-EMF constant K_b", minimum=0.0001, maximum=10.0)
    rotor_inertia: float = _num("kg*m^2", "rotor inertia J", minimum=1e-09, maximum=1.0)
    viscous_damping: float = _num("N*m*s/rad", "viscous damping b", positive=False, minimum=0.0, maximum=10.0)
    friction_torque: float = _num("N*m", "dry friction torque: Coulomb while turning, stiction (breakaway) at rest",
                                  positive=False, minimum=0.0, maximum=10.0)
    supply_voltage: float = _num("V", "supply voltage (the saturation of the inner loop's output)", minimum=0.1, maximum=1000.0)
    rated_current: float = _num("A", "rated current (datasheet)", minimum=0.001, maximum=1000.0)


ACTUATOR_KINDS = ("dc-motor", "rc-servo")


@dataclass(frozen=True)
class Actuator:
    """What turns each driving link: the paper's DC motor driven by the controller's voltage, or an RC
    servo (its motor in ``[motor]``, at the output shaft) driven by an angle command through its own
    position loop (``models.servo``). The fields below describe the servo; a DC motor ignores them."""
    kind: str = field(default="dc-motor", metadata={"unit": "", "choices": ACTUATOR_KINDS, "doc": (
        "dc-motor: the controller's voltage drives [motor] (the paper's rig); rc-servo: the controller "
        "commands an angle and the servo's own loop drives [motor] (preset = \"MG996R\" loads one)")})
    frame_rate: float = _num("Hz", "RC signal frames per second: each frame's command is taken and held until the "
                             "next (RC PWM: 50 Hz)", minimum=1.0, maximum=10000.0, default=50.0)
    command_step: float = _num("rad", "resolution of the command the servo receives (the pulse width's step; 0: "
                               "exact)", positive=False, minimum=0.0, maximum=0.2, default=0.0)
    dead_band: float = _num("rad", "the servo's dead band, its whole width: within half of it either side of the "
                            "command the drive is off", positive=False, minimum=0.0, maximum=0.2, default=0.0)
    proportional_band: float = _num("rad", "the error at which the servo's drive reaches the full supply "
                                    "([motor] supply_voltage)", minimum=1e-4, maximum=1.0,
                                    default=math.radians(5.0))
    travel: float = _num("rad", "the servo's reach either side of centre: commands are held within it",
                         minimum=0.01, maximum=math.pi, default=math.radians(60.0))


MECHANISM_KINDS = ("ujoint", "three-arm")


@dataclass(frozen=True)
class Mechanism:
    """What tilts the plate: the paper's universal joint with two couplers ([platform], [linkage]), or a
    three-arm plate (Project Moab's layout, ``models.three_arm``): a central joint, three servo arms at
    120 deg under the plate, a pushrod from each arm's tip to the plate's rim. The fields below
    describe the three-arm plate (its plate is a disc of diameter ``platform.side``); the universal
    joint ignores them."""
    kind: str = field(default="ujoint", metadata={"unit": "", "choices": MECHANISM_KINDS, "doc": (
        "ujoint: the paper's universal joint and two couplers; three-arm: three servo arms and pushrods "
        "(the plate a disc of diameter platform.side)")})
    attach_radius: float = _num("m", "R: the pushrods' joints on the plate, from its centre (the arms' shafts "
                                "sit R - arm_length out)", minimum=0.005, maximum=1.0, default=0.05)
    arm_length: float = _num("m", "a: servo shaft to the pushrod's joint (level at a level plate)",
                             minimum=0.002, maximum=0.5, default=0.035)
    rod_length: float = _num("m", "l: the pushrod, joint to joint (vertical at a level plate)",
                             minimum=0.002, maximum=1.0, default=0.06)
    arm_mass: float = _num("kg", "one arm (a thin rod); the pushrods are massless", minimum=1e-06,
                           maximum=10.0, default=0.005)
    max_tilt: float = _num("rad", "limit on the outer loop's output, the plate's tilt about each axis "
                           "(Project Moab: 22 deg)", minimum=0.005, maximum=1.0, default=0.3839724354387525)


@dataclass(frozen=True)
class IdentifiedMotor:
    """The paper's identified first-order motor model K/(s + p), eq. (23)/(24)."""
    gain: float = _num("rad/s^2/V", "numerator K of theta/V = K / (s (s + p)) (eq. 23: 1796)", minimum=1.0, maximum=1000000.0)
    pole: float = _num("1/s", "pole p (eq. 23: 61.41)", minimum=0.01, maximum=100000.0)


@dataclass(frozen=True)
class Driver:
    """The motor driver between the controller's voltage and the motor (off by default: ideal)."""
    pwm_bits: float = _num("bit", "PWM duty resolution: the voltage is rounded to supply/(2^bits - 1) (0: ideal)",
                           positive=False, minimum=0.0, maximum=32.0, default=0.0)
    dead_band: float = _num("V", "driver dead band: a command below it gives 0 V (0: none)",
                            positive=False, minimum=0.0, maximum=100.0, default=0.0)


@dataclass(frozen=True)
class Contact:
    """The ball's contact with the plate, one law for both plants (``models.contact``): rolling without
    slip while the plate pushes on the ball, flight when it would have to pull, a landing that
    re-establishes rolling with a normal restitution."""
    restitution: float = _num("-", "normal coefficient of restitution of a landing (0: the ball stays on the plate "
                              "when it lands, as the Simscape Spatial Contact Force's defaults give for this ball "
                              "(1e6 N/m, 1e3 N*s/m: damping ratio 2.8); 1: elastic)",
                              positive=False, minimum=0.0, maximum=1.0, default=0.0)


MPC_MAX_HORIZON = 16            # blocks of the MPC's decisions (the solver's size, control.mpc)
MPC_MAX_CONSTRAINT_HORIZON = 40  # blocks over which its constraints are checked


@dataclass(frozen=True)
class Mpc:
    """The constrained MPC (``--controller mpc``, ``control.mpc``): its limits, horizon and weights.

    Limits are in degrees here (a file's edge) and converted once, by ``design.mpc``. The weights are
    Bryson's: the deviation of each quantity that costs as much as the others (the LQR's defaults,
    ``design.LqrWeights``); the MPC is that LQR wherever no limit binds.
    """
    motor_angle_limit_deg: float = _num("deg", "limit of |theta|, the motor angle, at every sample (below the "
                                        "linkage's fold, 65.8 deg for Table I)", maximum=89.0, default=40.0)
    tilt_limit_deg: float = _num("deg", "limit of the plate's tilt |alpha| about each axis", maximum=45.0, default=10.0)
    tilt_rate_limit_deg_s: float = _num("deg/s", "limit of the tilt's rate (Project Moab's plate: 300 deg/s)",
                                        maximum=1e5, default=300.0)
    back_off_deg: float = _num("deg", "the predictions keep the motor angle this far inside its limit: the margin for "
                               "what the linear model does not foresee (an unmeasured push, the linkage's "
                               "nonlinearity; without it test 3's pushes overrun the limit by 0.1 deg on the "
                               "multibody plant)", positive=False, minimum=0.0, maximum=30.0, default=1.0)
    plate_margin: float = _num("m", "the ball's centre is kept this far inside the usable plate (a soft limit)",
                               positive=False, minimum=0.0, maximum=1.0, default=0.0)
    block: float = _num("samples", "controller samples per decision block of the horizon", minimum=1.0,
                        maximum=1000.0, default=5.0)
    solve_every: float = _num("samples", "controller samples from one solve to the next (1: every sample; more "
                              "holds the first block's move between solves: cheaper, but the fast LQR under a held "
                              "move chatters against a limit)", minimum=1.0, maximum=1000.0, default=1.0)
    horizon: float = _num("blocks", f"blocks of free decisions (1 to {MPC_MAX_HORIZON}); after them the LQR alone",
                          minimum=1.0, maximum=float(MPC_MAX_HORIZON), default=16.0)
    constraint_horizon: float = _num("blocks", f"blocks over which the limits are checked, >= horizon (to "
                                     f"{MPC_MAX_CONSTRAINT_HORIZON}); beyond the horizon they check the LQR's free "
                                     "tail, which a hard push can make infeasible whatever the moves: its soft "
                                     "penalty then bends them (test 3 with a 25 deg limit ran to 40 deg at 30 "
                                     "blocks, kept 24 at 16)", minimum=1.0,
                                     maximum=float(MPC_MAX_CONSTRAINT_HORIZON), default=16.0)
    iterations: float = _num("-", "most interior-point iterations per solve (the solver's bounded cost)",
                             minimum=5.0, maximum=200.0, default=40.0)
    soft_penalty: float = _num("-", "weight of a limit's violation against the cost of one block's move at full "
                               "voltage (linear and quadratic; the voltage's x10)", minimum=1e-3, maximum=1e6,
                               default=100.0)
    position: float = _num("m", "Bryson weight: ball error", minimum=1e-9, maximum=1e6, default=0.01)
    speed: float = _num("m/s", "Bryson weight: ball speed", minimum=1e-9, maximum=1e6, default=0.05)
    motor_angle: float = _num("rad", "Bryson weight: motor angle", minimum=1e-9, maximum=1e6, default=0.35)
    motor_speed: float = _num("rad/s", "Bryson weight: motor speed", minimum=1e-9, maximum=1e6, default=10.0)
    integral: float = _num("m*s", "Bryson weight: integral of the ball error", minimum=1e-9, maximum=1e6,
                           default=0.005)
    voltage: float = _num("V", "Bryson weight: voltage", minimum=1e-9, maximum=1e6, default=12.0)


@dataclass(frozen=True)
class Environment:
    gravity: float = _num("m/s^2", "gravitational acceleration (standard gravity reproduces eq. 34's 1.75119)", minimum=0.1, maximum=100.0)


def motor_preset(name: str, supply_voltage: float | None = None) -> Motor:
    """A datasheet winding as a :class:`Motor`, converted to SI.

    Parameters
    ----------
    name : one of :data:`MOTOR_PRESETS`, e.g. ``"C23-L40-10"`` (the paper's motor).
    supply_voltage : defaults to the datasheet's terminal voltage of that winding.
    """
    if name not in DATASHEET:
        raise InputError(f"motor.preset: unknown motor {name!r}; allowed: {', '.join(MOTOR_PRESETS)}")
    v, kt, kb, r, l_mh, j, fric, damp, i_rated = DATASHEET[name]
    return Motor(
        name=name,
        resistance=r,
        inductance=l_mh * 1e-3,
        torque_constant=oz_in_per_amp_to_nm_per_amp(kt),
        back_emf_constant=v_per_krpm_to_v_s_per_rad(kb),
        rotor_inertia=g_cm2_to_kg_m2(j),
        viscous_damping=oz_in_per_krpm_to_nm_s_per_rad(damp),
        friction_torque=oz_in_to_nm(fric),
        supply_voltage=float(v if supply_voltage is None else supply_voltage),
        rated_current=i_rated,
    )


def servo_preset(name: str) -> tuple[Actuator, Motor]:
    """An RC servo's datasheet (``datasheet.SERVO_DATASHEET``) as the ``[actuator]`` and the ``[motor]``
    (its motor at the output shaft: ``datasheet.servo_motor_constants``) it implies, SI; what the
    datasheet does not give is ``datasheet.SERVO_ESTIMATES``'."""
    if name not in SERVO_DATASHEET:
        raise InputError(f"actuator.preset: unknown servo {name!r}; allowed: {', '.join(SERVO_PRESETS)}")
    d = {k: v for k, (v, _) in SERVO_DATASHEET[name].items()}
    e = {k: v for k, (v, _) in SERVO_ESTIMATES.items()}
    k = servo_motor_constants(d["supply_v"], kgf_cm_to_nm(d["stall_torque_kgf_cm"]),
                              s_per_60deg_to_rad_s(d["speed_s_per_60deg"]), d["stall_current_a"])
    rad_per_us = math.radians(d["travel_deg"]) / d["pulse_span_us"]
    act = Actuator(kind="rc-servo", frame_rate=e["frame_rate_hz"], command_step=e["command_step_us"] * rad_per_us,
                   dead_band=d["dead_band_us"] * rad_per_us, proportional_band=math.radians(e["proportional_band_deg"]),
                   travel=math.radians(d["travel_deg"] / 2.0))
    motor = Motor(name=f"{name} servo at {d['supply_v']:g} V", resistance=k["resistance"], inductance=e["inductance"],
                  torque_constant=k["torque_constant"], back_emf_constant=k["back_emf_constant"],
                  rotor_inertia=e["rotor_inertia"], viscous_damping=e["viscous_damping"],
                  friction_torque=e["friction_torque"], supply_voltage=d["supply_v"],
                  rated_current=d["running_current_a"])
    return act, motor


def servo_sources(name: str) -> dict[str, str]:
    """Where each ``[actuator]`` and ``[motor]`` value of :func:`servo_preset` comes from, by field."""
    d, e = SERVO_DATASHEET[name], SERVO_ESTIMATES
    span = f"{d['pulse_span_us'][0]:g} us span for {d['travel_deg'][0]:g} deg"
    return {
        "resistance": f"{d['supply_v'][1]}; {d['stall_current_a'][1]}: R = V / I_stall",
        "torque_constant": f"{d['stall_torque_kgf_cm'][1]} over the stall current: K_t = torque / I_stall "
                           "(the gears' efficiency in it)",
        "back_emf_constant": f"{d['speed_s_per_60deg'][1]}: K_b = V / no-load speed",
        "supply_voltage": d["supply_v"][1],
        "rated_current": d["running_current_a"][1],
        "rotor_inertia": e["rotor_inertia"][1], "inductance": e["inductance"][1],
        "friction_torque": e["friction_torque"][1], "viscous_damping": e["viscous_damping"][1],
        "proportional_band": e["proportional_band_deg"][1],
        "dead_band": f"{d['dead_band_us'][1]}, at {span}",
        "command_step": f"{e['command_step_us'][1]}, at {span}",
        "travel": d["travel_deg"][1], "frame_rate": e["frame_rate_hz"][1],
    }


#: the names the servo presets give their motors (an edited one is marked modified, as a datasheet motor)
SERVO_MOTOR_NAMES = frozenset(servo_preset(n)[1].name for n in SERVO_PRESETS)
