
import control as ct
import numpy as np
import pytest

from ballplate import paper
from ballplate.models import (
    LinkageGeometry,
    ball_plant_gain,
    ball_tf,
    identified_motor_tf,
    linear_platform_angle,
    motor_first_order,
    motor_first_order_tf,
    motor_speed_tf,
)
from ballplate.params import default_params

P = default_params()


def test_plant_gain_eq21_eq34():
    b = ball_plant_gain(P)
    assert b == pytest.approx(5 * 9.80665 * 0.025 / (7 * 0.1), rel=1e-12)  # eq. (4) by hand
    assert b == pytest.approx(paper.BALL_PLANT_GAIN_EQ34, rel=1e-5)
    assert b == pytest.approx(paper.BALL_PLANT_GAIN_EQ21, rel=2e-3)


def test_ball_tf_is_negative_double_integrator():
    g = ball_tf(P)
    assert ct.poles(g) == pytest.approx([0, 0])
    # unit step in theta: x = -b t^2 / 2
    t = np.linspace(0, 1, 11)
    r = ct.step_response(g, t)
    assert r.outputs == pytest.approx(-ball_plant_gain(P) * t**2 / 2, abs=1e-9)


def test_linkage_small_angle_is_eq2():
    g = LinkageGeometry.from_params(P)
    assert g.platform_angle(0.0) == pytest.approx(0.0, abs=1e-14)
    assert g.ratio(0.0) == pytest.approx(0.025 / 0.1, rel=1e-9)
    th = 1e-3
    assert g.platform_angle(th) == pytest.approx(linear_platform_angle(th, P), rel=1e-3)


def test_linkage_closes_exactly():
    g = LinkageGeometry.from_params(P)
    th = np.linspace(-1.0, 1.0, 41)
    (ax, az), (px, pz) = g.coupler_points(th)
    assert np.hypot(px - ax, pz - az) == pytest.approx(np.full_like(th, 0.031), abs=1e-12)
    assert np.hypot(px, pz) == pytest.approx(np.full_like(th, 0.1), abs=1e-12)
    # ratio agrees with a finite difference of the angle
    h = 1e-6
    fd = (g.platform_angle(th + h) - g.platform_angle(th - h)) / (2 * h)
    assert g.ratio(th) == pytest.approx(fd, rel=1e-6)


def test_linkage_error_grows_with_angle():
    g = LinkageGeometry.from_params(P)
    e_small, e_big = g.linear_error(0.1)["max_abs_error_rad"], g.linear_error(0.8)["max_abs_error_rad"]
    assert e_small < 1e-3 < e_big


def test_motor_full_model_eq16_against_state_space():
    m = P.motor
    # electrical + mechanical state space from eq. (8)-(11) directly
    a = [[-m.resistance / m.inductance, -m.back_emf_constant / m.inductance],
         [m.torque_constant / m.rotor_inertia, -m.viscous_damping / m.rotor_inertia]]
    ss = ct.ss(a, [[1 / m.inductance], [0]], [[0, 1]], [[0]])
    w = np.logspace(0, 4, 20)
    assert np.abs(motor_speed_tf(m)(1j * w)) == pytest.approx(np.abs(ss(1j * w)).ravel(), rel=1e-9)


def test_first_order_eq19():
    m = P.motor
    k, tau = motor_first_order(m)
    assert k == pytest.approx(m.torque_constant / (m.viscous_damping * m.resistance + m.torque_constant * m.back_emf_constant))
    # neglecting L: DC gain of eq. (16) equals K; the slow pole of eq. (16) is close to 1/τ
    assert ct.dcgain(motor_speed_tf(m)) == pytest.approx(k, rel=1e-9)
    slow = max(np.real(ct.poles(motor_speed_tf(m))))
    assert -1 / tau == pytest.approx(slow, rel=0.05)
    assert ct.dcgain(motor_first_order_tf(m, position=False)) == pytest.approx(k)


def test_identified_motor_eq23():
    g = identified_motor_tf(P)
    assert sorted(np.real(ct.poles(g))) == pytest.approx([-61.41, 0.0])
    assert ct.dcgain(identified_motor_tf(P, position=False)) == pytest.approx(1796 / 61.41)
