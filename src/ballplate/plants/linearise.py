"""One axis of the derived mechanism linearised at rest, level, ball at the centre.

The equations are the very ones the nonlinear plant integrates (``plants.compiled.derivatives``, i.e.
``models.eom`` from the Kane derivation in ``models.derivation``) differentiated by central
differences; dry friction, which has no linearisation, is left out (it enters as a torque input).
At the centre the two axes decouple to first order, so each axis is a 5-state system.
"""

from __future__ import annotations

from dataclasses import replace

import control as ct
import numpy as np

from ..models.constants import plant_records
from ..params import Params, default_params
from . import compiled as pc

# x, ẋ, θ, θ̇, i of each axis in plants.compiled's state vector
AXIS_STATES = {"x": (0, 1, 4, 5, 6), "y": (2, 3, 7, 8, 9)}
STEP = 1e-6


def axis_model(p: Params | None = None, *, axis: str = "x", sensor: str | None = None) -> ct.StateSpace:
    """States (x, ẋ, θ, θ̇, i) of ``axis``; inputs (V, F_push, τ_shaft); outputs (x_meas, ẋ_meas, θ, θ̇),
    x_meas as the sensor (``p.sensor.frame``, or ``sensor``) reports it."""
    p = p or default_params()
    if sensor is not None:
        p = replace(p, sensor=replace(p.sensor, frame=sensor))
    rec = plant_records([p])[0]
    idx = list(AXIS_STATES[axis])
    ax = 0 if axis == "x" else 1

    def f(z, u):
        s = np.zeros(pc.NS)
        s[idx] = z
        v, fo, tq = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
        v[ax], fo[ax], tq[ax] = u
        return np.array(pc.derivatives(pc.NONLINEAR, s, v[0], v[1], fo[0], fo[1], tq[0], tq[1], rec))[idx]

    def meas(z):
        s = np.zeros(pc.NS)
        s[idx] = z
        return pc.measure(pc.NONLINEAR, s, rec)[ax]

    a, cx = np.zeros((5, 5)), np.zeros(5)
    z0, u0 = np.zeros(5), np.zeros(3)
    for j in range(5):
        e = np.zeros(5)
        e[j] = STEP
        a[:, j] = (f(e, u0) - f(-e, u0)) / (2 * STEP)
        cx[j] = (meas(e) - meas(-e)) / (2 * STEP)
    b = np.zeros((5, 3))
    for j, h in enumerate((1e-3, 1e-4, 1e-5)):   # inputs of their own scale (V, N, N·m)
        du = np.zeros(3)
        du[j] = h
        b[:, j] = (f(z0, du) - f(z0, -du)) / (2 * h)
    cm = np.zeros((4, 5))
    cm[0] = cx                              # the sensor's reading depends on positions only (x, θ)
    cm[1, 1], cm[1, 3] = cx[0], cx[2]       # ... so its rate is the same map applied to (ẋ, θ̇)
    cm[2, 2] = cm[3, 3] = 1.0
    return ct.ss(a, b, cm, np.zeros((4, 3)))


def servo_axis_model(p: Params, *, axis: str = "x") -> ct.StateSpace:
    """:func:`axis_model` with the axis' RC servo's own loop closed (``models.servo`` without its dead band
    and supply limit: V = K_s (u - θ), K_s = supply / proportional band): the same states and outputs,
    the inputs (u, F_push, τ_shaft) with u the servo's command, rad."""
    full = axis_model(p, axis=axis)
    a, b = np.array(full.A), np.array(full.B)
    k_s = p.motor.supply_voltage / p.actuator.proportional_band
    a[:, 2] -= k_s * b[:, 0]          # θ is state 2: the drive pushes back against the angle
    b[:, 0] *= k_s
    return ct.ss(a, b, full.C, full.D)


def coupled_axis_plant(p: Params | None = None, *, sensor: str | None = None, axis: str = "x") -> ct.StateSpace:
    """:func:`axis_model` with the voltage as its only input (what a loop analysis needs)."""
    full = axis_model(p, axis=axis, sensor=sensor)
    return ct.ss(full.A, full.B[:, :1], full.C, full.D[:, :1])


def three_arm_axis_model(p: Params, *, axis: str = "x") -> ct.StateSpace:
    """One axis of the three-arm plate (``plants.three_arm``) linearised at rest, level, the ball at the
    centre, with the three servos' own loops closed (``models.servo`` without its dead band and supply
    limit) on the commands of the linearised mixer (``control.arm_mixer``: θ_cmd = J (α_cmd, β_cmd), J the
    inverse kinematics' Jacobian at level). States (x, ẋ, α, α̇, i_axis), i_axis the armature currents'
    pattern that tilts this axis (J's column, unit length: at level the axes, and the currents' common
    mode, decouple to first order); inputs (the tilt command, rad; F_push, N; a torque on the servos'
    shafts in the axis' pattern, N·m); outputs (x_meas, ẋ_meas, α, α̇), as :func:`axis_model`."""
    from ..models.three_arm_kinematics import inverse_kinematics
    from ..models.three_arm_record import three_arm_record
    from . import three_arm as ta
    rec = three_arm_record(p)[0]
    ax = 0 if axis == "x" else 1
    h = 1e-6
    jac = np.zeros((3, 2))
    for j in range(2):
        d = [0.0, 0.0]
        d[j] = h
        jac[:, j] = (np.array(inverse_kinematics(d[0], d[1], rec)) - np.array(inverse_kinematics(-d[0], -d[1], rec))) / (2 * h)
    pattern = jac[:, ax] / np.linalg.norm(jac[:, ax])
    k_s = p.motor.supply_voltage / p.actuator.proportional_band
    pos = (0, 1, 4, 5) if axis == "x" else (2, 3, 6, 7)   # x, ẋ, α, α̇ (or y, ẏ, β, β̇) in the plant's state

    def full(z, u):
        s = np.zeros(ta.NS)
        s[list(pos)] = z[:4]
        s[8:11] = z[4] * pattern
        cmd = np.zeros(2)
        cmd[ax] = u[0]
        th = np.array(inverse_kinematics(s[4], s[6], rec))
        v = k_s * (jac @ cmd - th)
        f = [0.0, 0.0]
        f[ax] = u[1]
        d = np.array(ta._rates(s, v[0], v[1], v[2], f[0], f[1], rec))
        return np.concatenate([d[list(pos)], [pattern @ d[8:11]]])

    def meas(z):
        s = np.zeros(ta.NS)
        s[list(pos)] = z[:4]
        return ta.measure(s, rec)[ax]

    a, cx = np.zeros((5, 5)), np.zeros(5)
    for j in range(5):
        e = np.zeros(5)
        e[j] = STEP
        a[:, j] = (full(e, np.zeros(3)) - full(-e, np.zeros(3))) / (2 * STEP)
        cx[j] = (meas(e) - meas(-e)) / (2 * STEP)
    b = np.zeros((5, 3))
    for j, du in enumerate((1e-4, 1e-4)):
        u = np.zeros(3)
        u[j] = du
        b[:, j] = (full(np.zeros(5), u) - full(np.zeros(5), -u)) / (2 * du)
    # a torque on the servos' shafts in this axis' pattern (N·m, as axis_model's shaft torque: the Kalman
    # filter's disturbance input) acts on the mechanism as K_t times a current does, and not on the circuits
    b[:4, 2] = a[:4, 4] / p.motor.torque_constant
    cm = np.zeros((4, 5))
    cm[0] = cx
    cm[1, 1], cm[1, 3] = cx[0], cx[2]
    cm[2, 2] = cm[3, 3] = 1.0
    return ct.ss(a, b, cm, np.zeros((4, 3)))
