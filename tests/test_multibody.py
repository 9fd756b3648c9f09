"""The MuJoCo plant against independent truth: Table I, the exact linkage, eq. (21), rolling
without slipping, the nonlinear plant, and the tests of §V."""

import json
import math

import mujoco
import numpy as np
import pytest
from images import assert_png

from ballplate.models.linkage import LinkageGeometry
from ballplate.params import default_params
from ballplate.plants.multibody import MultibodyPlant, build_mjcf
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario
from ballplate.validate import (
    identify_first_order,
    motor_step_data,
    simulate_first_order,
    validate_motor,
    validate_plant,
)

P = default_params()


def _body_mass(model, name):
    return model.body_mass[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)]


def test_mjcf_takes_table_one_from_params():
    m = MultibodyPlant(P).model
    assert _body_mass(m, "ball") == pytest.approx(0.032882)
    assert _body_mass(m, "platform") == pytest.approx(0.50193)
    assert _body_mass(m, "coupler_x") == pytest.approx(0.000733)
    # the rotor inertia is the motor joint's armature
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "motor_x")
    assert m.dof_armature[m.jnt_dofadr[j]] == pytest.approx(282.5e-7)
    # a solid sphere: I = 2/5 m r^2
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball")
    assert m.body_inertia[b][0] == pytest.approx(0.4 * 0.032882 * 0.01**2, rel=1e-6)
    heavier = P.with_overrides({"ball": {"mass": 0.05}})
    assert _body_mass(MultibodyPlant(heavier).model, "ball") == pytest.approx(0.05)
    assert "0.031" in build_mjcf(P)  # the coupler length l of Table I


@pytest.mark.parametrize("theta_deg", [-20.0, 5.0, 25.0])
def test_closed_loop_linkage_matches_exact_geometry(theta_deg):
    th = math.radians(theta_deg)
    pl = MultibodyPlant(P, lock_motors=(th, 0.0))
    pl.reset({"theta_x": th})
    for _ in range(200):
        pl.step((0.0, 0.0), (0.0, 0.0), 1e-3)
    alpha = pl.platform_angles()[0]
    assert alpha == pytest.approx(float(LinkageGeometry.from_params(P).platform_angle(th)), abs=2e-4)


def test_plant_validation_against_eq21():
    v = validate_plant(P)
    b = 5 * 9.80665 * 0.025 / (7 * 0.1)
    assert v["tf_final_mm"] == pytest.approx(-b * math.radians(1) * 2.5**2 / 2 * 1e3, abs=0.1)
    assert v["max_error_mm"] < 0.5                       # the paper saw about 2.5 mm
    assert v["multibody_final_mm"] == pytest.approx(v["tf_final_mm"], abs=0.5)


def test_ball_rolls_without_slipping():
    th = math.radians(1.0)
    pl = MultibodyPlant(P, lock_motors=(th, 0.0))
    pl.reset({"theta_x": th})
    d, m = pl.data, pl.model
    b = pl.ids.ball_body
    slips = []
    for _ in range(1500):
        pl.step((0.0, 0.0), (0.0, 0.0), 1e-3)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)  # [ω, v] in world axes
        n = d.xmat[pl.ids.platform].reshape(3, 3)[:, 2]                       # plate normal
        v_contact = vel[3:] + np.cross(vel[:3], -P.ball.radius * n)           # ball surface at the contact
        slips.append(np.linalg.norm(v_contact) / max(np.linalg.norm(vel[3:]), 1e-9))
    assert np.median(slips[200:]) < 0.01


def test_fast_and_generic_multibody_paths_agree():
    sc = load_scenario("test2")
    a = simulate(sc, plant="multibody", duration=3.0)
    b = simulate(sc, plant="multibody", duration=3.0, compiled=False)
    # one law, compiled twice (inlined in the fast loop, called from Python in the generic one): the two
    # may fuse multiply-adds differently, 1e-11 V here; a different law or plant step is far beyond
    assert np.max(np.abs(a.data - b.data)) < 1e-9


@pytest.mark.parametrize("name", ["test1", "test2", "test3"])
def test_tests_1_to_3_multibody(name):
    m = simulate(load_scenario(name), plant="multibody").metrics()
    assert m["ball_on_plate"] and m["stable"]
    for a in m["axes"].values():
        assert abs(a["steady_state_error_mm"]) < 1.0
        assert a["settling_time_s"] is not None and a["settling_time_s"] < 5.0
    assert all(3.0 < d["peak_deviation_mm"] < 40.0 for d in m["disturbances"])


@pytest.mark.slow
def test_tests_4_to_6_multibody():
    m4, m5, m6 = (simulate(load_scenario(f"test{i}"), plant="multibody").metrics() for i in (4, 5, 6))
    # test 4: overdamped; what overshoot there is stays inside the 1 mm band (motor stiction)
    assert m4["axes"]["x"]["overshoot_pct"] * 0.5 < 1.1 and m4["stable"]
    assert not m5["stable"]
    assert m6["axes"]["x"]["rise_time_s"] < m4["axes"]["x"]["rise_time_s"]
    assert m6["axes"]["x"]["overshoot_pct"] > 10


def test_identification_recovers_a_known_first_order_system():
    ts = 1e-3
    u = np.r_[np.zeros(20), np.full(380, 12.0)]
    y = simulate_first_order(1796.0, 61.41, u, ts)
    r = identify_first_order(u, y, ts)
    assert r["gain"] == pytest.approx(1796.0, rel=1e-6) and r["pole"] == pytest.approx(61.41, rel=1e-6)
    assert r["fit_percent"] == pytest.approx(100.0, abs=1e-6)


def test_motor_validation_against_eq16():
    import control as ct

    from ballplate.models.motor import motor_first_order, motor_speed_tf
    v = validate_motor(P)
    k_dc, _ = motor_first_order(P.motor)
    assert v["gain"] / v["pole"] == pytest.approx(k_dc, rel=5e-3)        # the DC gain of eq. (16)/(19)
    slow = -max(np.real(ct.poles(motor_speed_tf(P.motor))))
    assert v["pole"] == pytest.approx(slow, rel=0.06)                    # near eq. (16)'s slow pole
    assert v["fit_percent"] > 95.0
    # the loaded motor is slower, and the inner loop designed on the unloaded one overshoots more
    assert v["loaded"]["pole"] < v["pole"]
    assert v["inner_loop_on_loaded_motor"]["overshoot_pct"] > v["inner_loop_on_identified_motor"]["overshoot_pct"]


def test_motor_step_data_is_the_full_model():
    d = motor_step_data(P, duration=0.4)
    m = P.motor
    w_ss = 12.0 * m.torque_constant / (m.viscous_damping * m.resistance + m.torque_constant * m.back_emf_constant)
    assert d["speed"][-1] == pytest.approx(w_ss, rel=1e-6)


@pytest.mark.slow
def test_validate_cli(run_cli, tmp_path):
    rc, out, err = run_cli("validate", "plant", "--json", "--out", str(tmp_path))
    assert rc == 0, err
    v = json.loads(out)
    assert {"max_error_mm", "tf_final_mm", "multibody_final_mm"} <= set(v)
    assert_png(tmp_path / "plant_validation.png")
    rc, out, err = run_cli("validate", "motor", "--json")
    assert rc == 0, err
    assert {"gain", "pole", "fit_percent"} <= set(json.loads(out))
    rc, _, err = run_cli("validate", "ball")
    assert rc == 2 and "invalid choice" in err


@pytest.mark.slow
def test_video_renders(run_cli, tmp_path):
    import imageio.v2 as imageio
    f = tmp_path / "t1.mp4"
    rc, out, err = run_cli("simulate", "test1", "--plant", "multibody", "--duration", "1", "--video", str(f))
    assert rc == 0, err
    frames = sum(1 for _ in imageio.get_reader(f))
    assert frames >= 30
    frame = imageio.get_reader(f).get_data(10)
    assert frame.shape == (480, 640, 3) and frame.std() > 10   # a picture, not a blank
    rc, _, err = run_cli("simulate", "test1", "--video", str(f))
    assert rc == 2 and "--video" in err
