"""The three-arm plate's constants as one named record (what its compiled physics reads), from ``Params``.

As ``models.constants`` for the universal joint: the generated code (``models.eom_three_arm``) reads
every constant by name (``p.arm_length``); the derivation's symbols (``models.three_arm``) carry the
same names. Derived quantities are computed here and nowhere else.
"""

from __future__ import annotations

import numpy as np

from ..params import Params

#: the arms and their azimuths about the plate's centre, degrees (arm 1 under the +x edge)
ARMS = 3
AZIMUTHS = (0, 120, 240)

#: (name, unit, meaning) of every field of the three-arm record
THREE_ARM_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("ball_mass", "kg", "m"),
    ("ball_radius", "m", "r"),
    ("ball_inertia_factor", "-", "I_b/(m r^2): 2/3 for a thin shell, 2/5 for a solid sphere"),
    ("ball_height", "m", "h: ball centre above the tilt axes (r + pivot depth)"),
    ("plate_mass", "kg", "the plate (a disc)"),
    ("plate_side", "m", "the plate's diameter"),
    ("plate_thickness", "m", "plate thickness"),
    ("plate_com_height", "m", "plate centre of mass above the tilt axes (pivot depth - thickness/2)"),
    ("attach_radius", "m", "R: the pushrods' joints on the plate, from its centre"),
    ("arm_length", "m", "a: servo shaft to pushrod joint"),
    ("rod_length", "m", "l: pushrod, joint to joint"),
    ("arm_mass", "kg", "one arm (a thin rod)"),
    ("rotor_inertia", "kg*m^2", "J: the servo's geared rotor at its output shaft"),
    ("gravity", "m/s^2", "g"),
    ("resistance", "ohm", "R, the servo motor's armature at the output shaft"),
    ("inv_inductance", "1/H", "1/L_a"),
    ("torque_constant", "N*m/A", "K_t at the output shaft"),
    ("back_emf_constant", "V*s/rad", "K_b at the output shaft"),
    ("viscous_damping", "N*m*s/rad", "b"),
    ("servo_gain", "V/rad", "the servo's drive per radian of error (supply / proportional band)"),
    ("servo_half_dead_band", "rad", "half the servo's dead band"),
    ("supply_voltage", "V", "the supply: the servo's drive is held within it"),
    ("half_side", "m", "the plate's radius: beyond it the ball is off the plate"),
    ("sensor_world", "-", "1: ball position resolved in world axes; 0: plate axes"),
    ("restitution", "-", "normal coefficient of restitution of a landing (models.contact)"),
)
THREE_ARM_DTYPE = np.dtype([(name, np.float64) for name, _, _ in THREE_ARM_FIELDS])


def three_arm_record(p: Params) -> np.recarray:
    """The one-row record of ``p`` (a three-arm rig: ``[mechanism] kind = "three-arm"``)."""
    b, pl, mech, m = p.ball, p.platform, p.mechanism, p.motor
    values = dict(
        ball_mass=b.mass, ball_radius=b.radius, ball_inertia_factor=b.inertia_factor,
        ball_height=b.radius + pl.pivot_depth, plate_mass=pl.mass, plate_side=pl.side,
        plate_thickness=pl.thickness, plate_com_height=pl.pivot_depth - pl.thickness / 2.0,
        attach_radius=mech.attach_radius, arm_length=mech.arm_length, rod_length=mech.rod_length,
        arm_mass=mech.arm_mass, rotor_inertia=m.rotor_inertia, gravity=p.environment.gravity,
        resistance=m.resistance, inv_inductance=1.0 / m.inductance, torque_constant=m.torque_constant,
        back_emf_constant=m.back_emf_constant, viscous_damping=m.viscous_damping,
        servo_gain=m.supply_voltage / p.actuator.proportional_band,
        servo_half_dead_band=p.actuator.dead_band / 2.0, supply_voltage=m.supply_voltage,
        half_side=pl.side / 2.0, sensor_world=1.0 if p.sensor.frame == "world" else 0.0,
        restitution=p.contact.restitution)
    rec = np.zeros(1, dtype=THREE_ARM_DTYPE)
    for k, v in values.items():
        rec[0][k] = v
    return rec.view(np.recarray)
