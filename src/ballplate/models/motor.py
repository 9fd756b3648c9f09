"""DC motor (§IV-B, eq. 8-20, 23-24)."""

from __future__ import annotations

import control as ct

from ..params import Motor, Params


def motor_speed_tf(m: Motor) -> ct.TransferFunction:
    """θ̇(s)/V(s) = K_t / ((J s + b)(L s + R) + K_t K_b)  (eq. 16, from eq. 8-15)."""
    j, b, la, r = m.rotor_inertia, m.viscous_damping, m.inductance, m.resistance
    den = [j * la, j * r + b * la, b * r + m.torque_constant * m.back_emf_constant]
    return ct.tf([m.torque_constant], den)


def motor_position_tf(m: Motor) -> ct.TransferFunction:
    """θ(s)/V(s) = (1/s) · θ̇(s)/V(s)  (eq. 20 applied to eq. 16)."""
    return motor_speed_tf(m) * ct.tf([1.0], [1.0, 0.0])


def motor_first_order(m: Motor) -> tuple[float, float]:
    """K and τ of θ̇/V = K/(τ s + 1) (eq. 19): eq. (16) with the armature inductance neglected.

    K = K_t / (b R + K_t K_b),  τ = J R / (b R + K_t K_b).
    """
    den = m.viscous_damping * m.resistance + m.torque_constant * m.back_emf_constant
    return m.torque_constant / den, m.rotor_inertia * m.resistance / den


def motor_first_order_tf(m: Motor, *, position: bool = True) -> ct.TransferFunction:
    """θ/V = (1/s)·K/(τ s + 1) (eq. 19-20), or θ̇/V with ``position=False``."""
    k, tau = motor_first_order(m)
    speed = ct.tf([k], [tau, 1.0])
    return speed * ct.tf([1.0], [1.0, 0.0]) if position else speed


def identified_motor_tf(p: Params, *, position: bool = True) -> ct.TransferFunction:
    """The paper's identified motor: θ/V = 1796/(s (s + 61.41)) (eq. 23, 24), from ``p.identified_motor``."""
    im = p.identified_motor
    return ct.tf([im.gain], [1.0, im.pole, 0.0] if position else [1.0, im.pole])
