"""``BallPlate-v0`` (ballplate.gym): Gymnasium's checker on every plant and action mode, seeding, the
vector env against scalar envs, the Box under a PID, termination, truncation, rendering, bad options."""

import math
import os
import subprocess
import sys
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ballplate.gym  # noqa: F401  (registers BallPlate-v0)
from ballplate.errors import InputError
from ballplate.gym.env import BallPlateEnv
from ballplate.gym.policy import CascadePolicy, LinearPolicy, evaluate_policy
from ballplate.gym.vector import BallPlateVectorEnv
from ballplate.params import default_params, limits
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import Push, load_scenario

FRICTION = {"motor.friction_torque": {"dist": "uniform", "low": 0.0, "high": 0.04}}


def _can_render() -> bool:
    try:
        from ballplate.gym.render import Renderer
        Renderer(default_params(), 32, 32).close()
        return True
    except Exception:      # no OSMesa (or no OpenGL at all): the videos cannot render either
        return False


RENDERS = _can_render()


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["linear", "nonlinear", "multibody"])
@pytest.mark.parametrize("action", ["voltage", "motor_angle"])
def test_gymnasium_env_checker_passes(plant, action):
    env = gym.make("BallPlate-v0", plant=plant, action=action, max_episode_seconds=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # the checker's warnings fail the test too (the actions: [-1, 1])
        check_env(env.unwrapped, skip_render_check=not RENDERS)
    assert env.unwrapped.cfg.plant == plant and env.unwrapped.cfg.action == action
    assert list(env.action_space.high) == [1.0, 1.0]


@pytest.mark.parametrize("action", ["voltage", "motor_angle"])
def test_normalised_actions_are_the_limit_times_the_unit_ones(action):
    """An action of a in [-1, 1] is a times the limit (supply voltage, max motor angle): the same run
    as the same action in V or rad with ``action_units=True``."""
    lim = limits(default_params())
    scale = lim.voltage if action == "voltage" else lim.motor_angle
    norm = BallPlateEnv(plant="nonlinear", action=action)
    units = BallPlateEnv(plant="nonlinear", action=action, action_units=True)
    assert list(units.action_space.high) == [scale, scale]
    acts = np.random.default_rng(5).uniform(-0.3, 0.3, (200, 2))
    o1, _ = norm.reset(seed=1)
    o2, _ = units.reset(seed=1)
    for a in acts:
        o1, r1, *_ = norm.step(a)
        o2, r2, *_ = units.step(a * scale)
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2


def test_seeded_resets_and_episodes_repeat():
    env = gym.make("BallPlate-v0", plant="nonlinear", action="voltage", randomize=FRICTION, action_units=True)
    rng = np.random.default_rng(3)
    actions = rng.uniform(-2.0, 2.0, (30, 2))

    def episode(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            out.append(env.step(a)[0])
        return np.array(out), env.unwrapped.params.motor.friction_torque

    a1, f1 = episode(11)
    a2, f2 = episode(11)
    b, fb = episode(12)
    np.testing.assert_array_equal(a1, a2)
    assert f1 == f2 and fb != f1 and 0.0 <= min(f1, fb) and max(f1, fb) <= 0.04
    assert not np.array_equal(a1[0], b[0])
    # the initial position is random within ±init_range (plate axes), at rest, and options fix it
    starts = np.array([env.unwrapped.plate_position() for _ in range(40) if env.reset()])
    assert np.all(np.abs(starts) <= 0.02) and np.ptp(starts[:, 0]) > 0.02 and np.ptp(starts[:, 1]) > 0.02
    obs, _ = env.reset(options={"x": 0.03, "y": -0.01})
    assert env.unwrapped.plate_position() == (0.03, -0.01) and np.all(obs[2:4] == 0.0)
    env.reset(options={"init_range": 0.0})
    assert env.unwrapped.plate_position() == (0.0, 0.0)


@pytest.mark.parametrize("plant, action", [("nonlinear", "voltage"), ("nonlinear", "motor_angle"),
                                           ("linear", "voltage")])
def test_vector_env_steps_as_scalar_envs_do(plant, action):
    # N scalar envs seeded s + j, reset the step after they end (next-step autoreset), against the
    # vector env seeded s, two threads: the same observations, rewards, terminations, truncations
    n, seed, steps = 4, 5, 400
    kw = dict(plant=plant, action=action, max_episode_seconds=0.12, randomize=FRICTION, init_range=0.06)
    vec = gym.make_vec("BallPlate-v0", num_envs=n, threads=2, **kw)
    assert isinstance(vec.unwrapped, BallPlateVectorEnv) and vec.unwrapped.threads == 2
    envs = [gym.make("BallPlate-v0", **kw) for _ in range(n)]
    vobs, _ = vec.reset(seed=seed)
    sobs = np.array([e.reset(seed=seed + j)[0] for j, e in enumerate(envs)])
    np.testing.assert_array_equal(vobs, sobs)
    rng = np.random.default_rng(0)
    lim = vec.single_action_space.high
    done = np.zeros(n, dtype=bool)
    ends, resets = np.zeros(2, dtype=int), 0
    for _ in range(steps):
        a = rng.uniform(-lim, lim, (n, 2))
        vobs, vrew, vterm, vtrunc, _ = vec.step(a)
        for j, e in enumerate(envs):
            if done[j]:
                o, r, te, tr = e.reset()[0], 0.0, False, False
                resets += 1
            else:
                o, r, te, tr, _ = e.step(a[j])
            np.testing.assert_array_equal(vobs[j], o)
            assert (vrew[j], vterm[j], vtrunc[j]) == (r, te, tr)
        done = vterm | vtrunc
        ends += (vterm.sum(), vtrunc.sum())
    assert resets > n and ends[1] > 0 and (ends[0] > 0 or action == "motor_angle")
    vec.close()


@pytest.mark.parametrize("action", ["voltage", "motor_angle"])
def test_observations_stay_in_the_box_under_the_pid(action):
    env = BallPlateEnv(plant="nonlinear", scenario="test1", action=action)
    pid = CascadePolicy(env)
    obs, _ = env.reset(options={"x": 0.0, "y": 0.0})
    pid.reset(obs)
    seen = [obs]
    while True:
        obs, _, term, trunc, _ = env.step(pid(obs))
        seen.append(obs)
        if term or trunc:
            break
    seen = np.array(seen)
    assert trunc and not term and env.t == pytest.approx(25.0)
    assert all(env.observation_space.contains(o) for o in seen)
    span = seen.max(axis=0) - seen.min(axis=0)
    assert span[0] > 0.05 and span[6] > math.radians(10)   # the ball travelled, the motors turned


def test_thresholds_are_those_documented():
    from ballplate.gym.config import envelope
    e = envelope([default_params()])
    assert (round(math.degrees(e.theta), 1), round(e.ball_speed, 1), round(e.motor_speed)) == (65.8, 7.8, 702)
    assert "(65.8°, 7.8 m/s, 702 rad/s for the paper's platform)" in " ".join(BallPlateEnv.__doc__.split())
    np.testing.assert_array_equal(BallPlateEnv(plant="linear").observation_space.high[[6, 2, 8, 10]],
                                  [2 * e.theta, 2 * e.ball_speed, 2 * e.motor_speed, limits().reference])


def test_evaluate_policy_gives_simulates_metrics():
    # the PID through the environment reproduces `ballplate simulate test1 --json` (nonlinear plant)
    m = evaluate_policy(CascadePolicy, "test1", plant="nonlinear", action="voltage")
    ref = simulate(load_scenario("test1"), plant="nonlinear").metrics()
    # the same samples, compiled in another function (fast-math may round differently): to 1e-9
    assert set(ref) <= set(m)
    _same({k: m[k] for k in ref}, ref, "metrics")
    assert m["controller"] == "paper" and m["return"] > 20.0


def _same(a, b, where):
    if isinstance(b, dict):
        assert set(a) == set(b), where
        for k in b:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(b, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12, nan_ok=True), where
    else:
        assert a == b, where


def test_linear_policy_round_trip_and_evaluation(tmp_path):
    lim = limits(default_params()).motor_angle
    w = np.zeros((2, 10))
    w[0, 0], w[1, 1], w[0, 2], w[1, 3] = 16.0 * 0.05, 16.0 * 0.05, 6.5 * 0.2, 6.5 * 0.2   # a PD on the error
    pol = LinearPolicy(w, [0.05, 0.05, 0.2, 0.2, 1, 1, 1, 1, 1, 1], lim, action="motor_angle", frame_skip=10)
    back = LinearPolicy.load(pol.save(tmp_path / "p.npz"))
    obs = np.r_[0.01, -0.02, 0.1, 0.0, np.zeros(6), 0.05, 0.0]
    np.testing.assert_array_equal(back(obs), pol(obs))
    assert (back.action, back.frame_skip) == ("motor_angle", 10)
    m = evaluate_policy(back, "test1", plant="linear")
    assert m["ball_on_plate"] and m["gains"]["outer"] is None and m["frame_skip"] == 10
    assert abs(m["axes"]["x"]["final_mm"] - 50.0) < 2.0


def test_termination_when_the_ball_is_pushed_off():
    sc = load_scenario("test1")
    lim = limits(default_params())
    shove = replace(sc, pushes=(Push(0.5, 1.0, lim.push_force, 0.0),))
    env = BallPlateEnv(plant="nonlinear", scenario=shove, action="motor_angle")
    obs, _ = env.reset(options={"x": 0.0, "y": 0.0})
    for i in range(5000):
        obs, r, term, trunc, info = env.step(np.zeros(2))
        if term or trunc:
            break
    assert term and not trunc and info["status"] == "off the plate"
    half = default_params().platform.side / 2
    assert half < abs(env.plate_position()[0]) < half + 0.005     # ended on the sample it crossed the edge
    assert 0.5 < env.t < 1.5 and r < -9.0                       # the fall penalty (10)
    assert env.observation_space.contains(obs)
    # a motor driven at full voltage (the normalised action 1) runs past the linkage's toggle angle: diverged
    env = BallPlateEnv(plant="nonlinear", action="voltage")
    env.reset(seed=0)
    for i in range(5000):
        obs, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
    assert term and info["status"] == "diverged" and env.observation_space.contains(obs)


def test_truncation_at_the_time_limit():
    env = BallPlateEnv(plant="nonlinear", action="motor_angle", max_episode_seconds=0.05, frame_skip=7)
    env.reset(seed=1)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(8)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])
    assert env.t == pytest.approx(0.05)                           # 7 x 7 samples, then 1
    short = replace(load_scenario("test1"), duration=0.03)       # default: the scenario's duration
    env = BallPlateEnv(plant="linear", scenario=short)
    env.reset(seed=1)
    n = 1
    while not env.step(np.zeros(2))[3]:
        n += 1
    assert n == 30
    vec = BallPlateVectorEnv(num_envs=3, plant="linear", scenario=short)
    first, _ = vec.reset(seed=2)
    for _ in range(30):
        obs, rew, term, trunc, info = vec.step(np.zeros((3, 2)))
    assert trunc.all() and not term.any() and np.all(info["status"] == 3)
    obs, rew, term, trunc, info = vec.step(np.full((3, 2), 5.0))  # next-step autoreset: action ignored
    assert np.all(rew == 0.0) and not (term | trunc).any() and np.all(info["t"] == 0.0)
    assert np.all(obs[:, 2:10] == 0.0) and np.all(np.abs(obs[:, :2]) <= 0.02)


@pytest.mark.skipif(not RENDERS, reason="no OSMesa/OpenGL: MuJoCo cannot render offscreen")
@pytest.mark.parametrize("plant", ["linear", "nonlinear", "multibody"])
def test_render_gives_rgb_frames(plant):
    env = gym.make("BallPlate-v0", plant=plant, render_mode="rgb_array", width=160, height=120,
                   action="motor_angle", action_units=True)
    env.reset(options={"x": 0.05, "y": 0.05})
    level = env.render()
    assert level.shape == (120, 160, 3) and level.dtype == np.uint8
    for _ in range(300):
        env.step(np.array([0.4, -0.4]))                          # tilt the plate
    tilted = env.render()
    assert tilted.shape == (120, 160, 3) and np.mean(np.abs(tilted.astype(int) - level)) > 1.0
    env.close()


@pytest.mark.parametrize("kwargs, field", [
    ({"plant": "rigid"}, "plant"),
    ({"action": "torque"}, "action"),
    ({"scenario": "test9"}, "scenario"),
    ({"frame_skip": 0}, "frame_skip"),
    ({"frame_skip": 2.5}, "frame_skip"),
    ({"max_episode_seconds": -1}, "max_episode_seconds"),
    ({"init_range": 0.5}, "init_range"),
    ({"effort_weight": float("nan")}, "effort_weight"),
    ({"pushes": "yes"}, "pushes"),
    ({"render_mode": "human"}, "render_mode"),
    ({"params": {"motor.friction": 0.1}}, "motor.friction"),
    ({"params": {"ball": {"mass": -1.0}}}, "ball.mass"),
    ({"randomize": {"motor.friction_torque": {"dist": "beta", "low": 0, "high": 1}}}, "randomize.motor.friction_torque.dist"),
    ({"randomize": {"motor.friction_torque": {"dist": "uniform", "low": 0}}}, "randomize.motor.friction_torque.high"),
    ({"randomize": {"motor.friction_torque": {"dist": "uniform", "low": -1, "high": 0.1}}}, "randomize.motor.friction_torque.low"),
    ({"randomize": {"motor.friction_torque": {"dist": "uniform", "low": 0.1, "high": 0.0}}}, "randomize.motor.friction_torque.low"),
    ({"randomize": {"ball.mass": {"dist": "normal", "mean": 0.03, "std": -1}}}, "randomize.ball.mass.std"),
    ({"randomize": {"motors.friction_torque": {"dist": "uniform", "low": 0, "high": 1}}}, "randomize"),
    ({"randomize": {"sensor.frame": {"dist": "uniform", "low": 0, "high": 1}}}, "sensor.frame"),
    ({"randomize": {"linkage.coupler": {"dist": "uniform", "low": 0.01, "high": 0.04}}}, "linkage.coupler"),
])
def test_bad_options_are_refused_in_one_line(kwargs, field):
    with pytest.raises(InputError) as exc:
        BallPlateEnv(**kwargs)
    msg = str(exc.value)
    assert field in msg and "\n" not in msg and len(msg) < 300


def test_bad_calls_are_refused_in_one_line():
    env = BallPlateEnv(plant="linear")
    for options, field in (({"z": 1.0}, "options.z"), ({"x": 0.5}, "options.x"), ({"init_range": -1}, "options.init_range")):
        with pytest.raises(InputError, match=field.replace(".", r"\.")):
            env.reset(options=options)
    env.reset()
    for a in ([np.nan, 0.0], [1.0, 2.0, 3.0], "up"):
        with pytest.raises(InputError, match="action"):
            env.step(a)
    with pytest.raises(InputError, match="plant: the vector env runs the compiled plants"):
        BallPlateVectorEnv(num_envs=2, plant="multibody")
    with pytest.raises(InputError, match="num_envs"):
        BallPlateVectorEnv(num_envs=0)
    with pytest.raises(InputError, match="seed"):
        BallPlateVectorEnv(num_envs=2, plant="linear").reset(seed=[1, 2, 3])


@pytest.mark.parametrize("plant", ["nonlinear", "multibody"])
def test_the_environment_sees_through_the_sensors_and_drives_through_the_driver(plant):
    # as simulate's loops (control.hardware): a 1 mm touch panel, encoders of 1000 counts, a 6-bit PWM
    p = default_params().with_overrides({"sensor": {"touch_resolution": 0.001, "encoder_counts": 1000},
                                         "driver": {"pwm_bits": 6}})
    env = BallPlateEnv(plant=plant, action="motor_angle", params=p, record=True)
    obs, _ = env.reset(seed=3)
    for _ in range(40):
        obs, *_ = env.step(np.array([0.3, -0.2], dtype=np.float32))
    x = env.history()[:, 1:3]
    assert np.allclose(x / 1e-3, np.round(x / 1e-3), atol=1e-9)            # the panel's 1 mm steps
    th_step = 2 * np.pi / 1000
    assert np.allclose(obs[6:8] / th_step, np.round(obs[6:8] / th_step), atol=1e-6)   # the encoders' counts
    v = env.history()[:, 9:11]
    v_step = p.motor.supply_voltage / 63
    assert np.allclose(v / v_step, np.round(v / v_step), atol=1e-9) and np.abs(v).max() > 0   # the PWM's
    env.close()


def test_any_named_controller_is_a_policy_and_one_without_an_outer_loop_says_so():
    from ballplate.errors import InputError
    from ballplate.gym.policy import evaluate_policy
    m = evaluate_policy("lqr", "test1", plant="nonlinear", max_episode_seconds=6.0)
    assert m["controller"] == "lqr" and m["ball_on_plate"] and m["end"]["error_mm"] < 3.0
    with pytest.raises(InputError, match="action: the lqr controller gives no motor-angle reference"):
        evaluate_policy("lqr", "test1", plant="nonlinear", action="motor_angle", max_episode_seconds=1.0)


def test_rgb_array_renders_with_no_display_and_no_mujoco_gl_set():
    # what a notebook on a headless machine does: the compiled plant's env drawn, nothing chosen for
    # OpenGL beforehand (the suite's conftest sets MUJOCO_GL; a user's process does not)
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    code = ("import gymnasium as gym, ballplate.gym\n"
            "e = gym.make('BallPlate-v0', plant='nonlinear', render_mode='rgb_array', width=64, height=48)\n"
            "e.reset(seed=0)\nf = e.render()\nprint(f.shape, f.dtype, int(f.std() > 0))\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["(48,", "64,", "3)", "uint8", "1"]
