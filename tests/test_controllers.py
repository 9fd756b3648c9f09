"""Named controllers, identification, design from it, and tuning: checked against the paper's spec,
the analytic motor, python-control, and an independent re-implementation of the LQR's equations."""

import json
import math

import control as ct
import numpy as np
import pytest

from ballplate import paper
from ballplate.cli import main
from ballplate.control import law
from ballplate.design import Spec, design_loop
from ballplate.params import default_params
from ballplate.sim.controllers import CONTROLLERS, design_controller
from ballplate.sim.identify import identify_first_order, identify_motor, read_step_csv
from ballplate.sim.runner import batch_simulate, simulate
from ballplate.sim.scenario import load_scenario

P = default_params()


def test_paper_controller_is_the_papers_design():
    d = design_controller("paper", P)
    for k in ("kp", "ki", "kd"):
        assert getattr(d.gains.outer, k) == pytest.approx(paper.OUTER[k], rel=2e-3)
        assert getattr(d.gains.inner, k) == pytest.approx(paper.INNER[k], rel=2e-3)
    assert d.setpoint_weight == 1.0 and d.outer_filter_n is None


@pytest.fixture(scope="module")
def test1_runs():
    sc = load_scenario("test1")
    return {c: simulate(sc, plant="nonlinear", controller=c).metrics() for c in CONTROLLERS}


def test_pid_meets_the_papers_spec_without_hunting(test1_runs):
    # the paper's own outer spec (Mp 5 %, ts 3.5 s) and the ripple bounds, with the datasheet friction
    assert P.motor.friction_torque > 0
    for axis in ("x", "y"):
        a = test1_runs["pid"]["axes"][axis]
        assert a["settling_time_s"] <= 3.5
        assert a["overshoot_pct"] <= 5.0
        assert a["motor_ripple_deg"] <= 0.5
        assert a["ball_ripple_mm"] <= 0.1
    # ... where the paper's controller hunts through the friction
    assert test1_runs["paper"]["axes"]["x"]["motor_ripple_deg"] > 5.0


def test_lqr_balances_and_rejects_the_pushes(test1_runs):
    m = test1_runs["lqr"]
    assert m["ball_on_plate"]
    assert all(d["recovery_time_s"] is not None for d in m["disturbances"])
    # as measured, and said by the verdict: the lqr has no motor-angle limit, and the first push drives
    # the x motor to 66.1 deg, past the linkage's fold at 65.8 deg (a constrained controller: issue 25)
    assert m["linkage_folded_at_s"] is not None and m["stability"] == "linkage folded" and not m["stable"]
    assert m["gains"] is None and m["controller"] == "lqr"


def _lqr_reference(c, a, meas, refs):
    """The LQR's equations written out again with numpy (filter form, integral, feedback, prediction)."""
    ad, bd, cm, m, k = c["lqr_ad"][a], c["lqr_bd"][a], c["lqr_cm"][a], c["lqr_m"][a], c["lqr_k"][a]
    xss, uss, kd, w, ts = c["lqr_xss"][a], c["lqr_uss"][a], c["lqr_kd"][a], c["outer_setpoint_weight"], c["sample_time"]
    xh = np.array([meas[0][0], 0.0, meas[0][1], 0.0, 0.0, 0.0])
    z, out = 0.0, []
    for (pos, th), r in zip(meas, refs):
        xf = xh + m @ (np.array([pos, th]) - cm @ xh)
        u = uss * r - k[:5] @ (xf[:5] - w * xss * r) - k[5] * z - kd * xf[5]
        vmax = c["max_voltage"]
        # clamping anti-windup: the integral holds while the voltage is limited and it would push further
        held = (u > vmax and -k[5] * (pos - r) > 0) or (u < -vmax and -k[5] * (pos - r) < 0)
        u = float(np.clip(u, -vmax, vmax))
        z += 0.0 if held else ts * (pos - r)
        xh = ad @ xf + bd * u
        out.append(u)
    return np.array(out)


def test_compiled_lqr_step_matches_its_equations():
    rec = design_controller("lqr", P).records(load_scenario("test1").options, P)[0]
    rng = np.random.default_rng(3)
    meas = rng.normal(0, [0.002, 0.01], size=(200, 2)).cumsum(axis=0) * 0.05
    refs = np.where(np.arange(200) < 50, 0.0, 0.02)
    cs = law.new_state()
    law.controller_reset(cs, meas[0, 0], 0.0, meas[0, 1], 0.0)
    got = [law.controller_step(cs, rec, pos, 0.0, th, 0.0, r, 0.0, law.NO_FEEDFORWARD)[0] for (pos, th), r in zip(meas, refs)]
    want = _lqr_reference(rec, 0, meas, refs)
    assert np.max(np.abs(np.array(got) - want)) < 1e-9 * max(1.0, np.max(np.abs(want)))


def test_lqr_closed_loop_poles_are_python_controls():
    d = design_controller("lqr", P).lqr[0]
    n = 5
    a_aug = np.block([[d["ad"][:n, :n], np.zeros((n, 1))], [1e-3 * d["cm"][:1, :n], np.ones((1, 1))]])
    b_aug = np.concatenate([d["bd"][:n], [0.0]]).reshape(-1, 1)
    cl = np.linalg.eigvals(a_aug - b_aug @ d["k"].reshape(1, -1))
    assert np.allclose(np.sort_complex(cl), np.sort_complex(d["poles"]), atol=1e-8)
    assert np.all(np.abs(cl) < 1.0)


def test_batch_runs_every_controller_as_simulate_does():
    sc = load_scenario("test1").without_pushes()
    for c in ("pid", "lqr"):
        s = batch_simulate(sc, plant="nonlinear", controller=c, duration=6.0)
        m = simulate(sc, plant="nonlinear", controller=c, duration=6.0).metrics()
        assert s[0, 2] == pytest.approx(m["axes"]["x"]["settling_time_s"], abs=2e-3)
    with pytest.raises(Exception, match="no PID gains"):
        batch_simulate(sc, [1.0, 0.0, 1.0], plant="nonlinear", controller="lqr")


@pytest.mark.slow
@pytest.mark.parametrize("controller", [None, "paper", "pid", "lqr"])
def test_a_scenario_means_the_same_to_the_batch_and_to_simulate(controller):
    # its gains (test 4-6's tuned ones belong to the cascade), its controller and its plant, unless told;
    # the step's settling and overshoot and whether the ball fell, on every test of §V
    for name in ("test1", "test2", "test3", "test4", "test5", "test6"):
        sc = load_scenario(name)
        row = batch_simulate(sc, controller=controller)[0]
        m = simulate(sc, controller=controller).metrics()
        assert math.isnan(row[6]) == m["ball_on_plate"], name
        if not m["ball_on_plate"]:
            continue
        for i, ax in enumerate("xy"):
            a = m["axes"][ax]
            st = a["last_entered_band_s"]
            assert (st is None) == math.isnan(row[2 + i]), (name, ax)
            if st is not None:
                assert row[2 + i] == pytest.approx(st, abs=2e-3), (name, ax)
            ref = a["reference_mm"] / 1e3
            if ref:
                over = max(0.0, (row[4 + i] - abs(ref)) / abs(ref) * 100.0)
                assert over == pytest.approx(a["overshoot_pct"] or 0.0, abs=0.05), (name, ax)


def test_second_order_fit_finds_the_motors_two_poles():
    # eq. (16): theta_dot/V = K_t / ((J s + b)(L s + R) + K_t K_b): both poles, analytically
    m = P.motor
    den = [m.rotor_inertia * m.inductance, m.rotor_inertia * m.resistance + m.viscous_damping * m.inductance,
           m.viscous_damping * m.resistance + m.torque_constant * m.back_emf_constant]
    poles = np.sort(-np.roots(den).real)
    r = identify_motor(p=P)
    assert r["second"]["poles"] == pytest.approx(poles, rel=0.01)
    assert r["second"]["fit_percent"] > 99.5


def test_identify_a_measured_csv_in_other_units(tmp_path):
    # the exact continuous response of theta/V = K/(s (s + p)) to a 6 V pulse of 0.2 s, sampled
    k, pole, ts, v, t1 = 1796.0, 61.41, 1e-3, 6.0, 0.2
    t = np.arange(400) * ts
    u = np.where(t < t1, v, 0.0)
    w_inf = k * v / pole
    on = t < t1
    w1, th1 = w_inf * (1 - math.exp(-pole * t1)), w_inf * (t1 - (1 - math.exp(-pole * t1)) / pole)
    angle = np.where(on, w_inf * (t - (1 - np.exp(-pole * t)) / pole),
                     th1 + w1 / pole * (1 - np.exp(-pole * (t - t1))))
    f = tmp_path / "step.csv"
    f.write_text("time [ms],voltage_V,angle_deg\n" + "\n".join(f"{a_*1e3:.6f},{b:.6f},{math.degrees(c):.9f}"
                                                             for a_, b, c in zip(t, u, angle)))
    d = read_step_csv(f)
    fit = identify_first_order(d["u"], d["speed"], ts)
    assert fit["gain"] == pytest.approx(k, rel=0.02) and fit["pole"] == pytest.approx(pole, rel=0.02)


def test_identify_writes_a_snippet_design_uses(tmp_path, capsys):
    out = tmp_path / "id"
    assert main(["identify", "motor", "--loaded", "--out", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert (out / "identification.png").stat().st_size > 10_000
    assert main(["design", "--inner-plant", str(out / "motor.toml"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    tf = ct.tf([res["first"]["gain"]], [1.0, res["first"]["pole"], 0.0])
    want = design_loop(tf, Spec(5.0, 0.2, 10.0)).gains
    assert d["inner"]["kp"] == pytest.approx(want.kp, rel=1e-4) and d["inner"]["ki"] == pytest.approx(want.ki, rel=1e-4)
    assert main(["design", "--inner-plant", "loaded", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["inner"]["kp"] == pytest.approx(want.kp, rel=1e-3)


@pytest.mark.parametrize("argv, words", [
    (["simulate", "test1", "--controller", "lqr", "--gains", "1,0,1"], "--gains"),
    (["simulate", "test1", "--controller", "fuzzy"], "--controller"),
    (["identify", "motor", "--csv", "nope.csv"], "--csv"),
    (["identify", "motor", "--csv", "a.csv", "--loaded"], "--loaded"),
    (["design", "--inner-plant", "missing.toml"], "missing.toml"),
    (["tune", "--generations", "0"], "--generations"),
    (["tune", "--controller", "lqr"], "--controller"),
    (["tune", "--seed", "-1"], "--seed"),
])
def test_bad_controller_inputs_are_one_line(argv, words, capsys):
    with pytest.raises(SystemExit) if argv[-1] == "lqr" else _nothing():
        assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1 and "Traceback" not in err


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False


def test_tune_claims_what_simulate_replays(tmp_path, capsys):
    sc = tmp_path / "short.toml"
    sc.write_text('name = "short"\nduration = 6.0\n[[reference]]\nt = 0.0\nx = 0.04\ny = 0.0\n')
    assert main(["tune", "--scenario", str(sc), "--popsize", "3", "--generations", "3", "--json",
                 "--out", str(tmp_path / "t")]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["cost"] <= r["baseline"]["cost"]
    g = r["gains"]
    m = simulate(load_scenario(str(tmp_path / "t" / "tuned.toml")), plant="nonlinear").metrics()
    assert m["controller"] == "pid"
    assert m["axes"]["x"]["settling_time_s"] == pytest.approx(r["settling_time_s"], rel=0.02)
    assert m["gains"]["outer"] == pytest.approx([g["kp"], g["ki"], g["kd"]])


def test_the_hmi_runs_and_switches_named_controllers():
    from ballplate.errors import InputError
    from ballplate.hmi.live import LiveSim
    sim = LiveSim(P, controller="pid", x_ref=0.03)
    assert sim.state()["controller"] == "pid"
    assert sim.state()["kp"] == pytest.approx(design_controller("pid", P).gains.outer.kp)
    sim.step(3000)
    assert abs(sim.state()["x"] - 0.03) < 2e-3          # pid brings the ball to 30 mm in 3 s
    sim.control({"controller": "lqr", "x_ref": -0.02})
    with pytest.raises(InputError, match="no PID gains"):
        sim.control({"kp": 10.0})
    sim.step(4000)
    s = sim.state()
    assert s["controller"] == "lqr" and s["ball_on_plate"] and abs(s["x"] + 0.02) < 2e-3
    with pytest.raises(InputError, match="controller: must be one of"):
        sim.control({"controller": "fuzzy"})
    before = sim.state()["controller"]
    with pytest.raises(InputError):        # all or nothing: a bad gain leaves the controller as it was
        sim.control({"controller": "paper", "kp": -1.0})
    assert sim.state()["controller"] == before


def test_pid_limits_the_rate_of_its_motor_angle_reference():
    # a push's velocity kick would make θ_ref jump; the pid design lets it move at most 20 rad/s
    from ballplate.sim.controllers import PID_OUTER_RATE_LIMIT
    rec = design_controller("pid", P).records(load_scenario("test1").options, P)[0]
    assert rec["outer_rate_limit"] == PID_OUTER_RATE_LIMIT > 0
    cs = law.new_state()
    law.controller_reset(cs, 0.0, 0.0, 0.0, 0.0)
    ts = rec["sample_time"]
    refs = [law.controller_step(cs, rec, x, 0.0, 0.0, 0.0, 0.05, 0.0, law.NO_FEEDFORWARD)[2] for x in [0.0] * 5 + [-0.04] * 50]
    steps = np.abs(np.diff([0.0] + refs))
    assert steps.max() <= PID_OUTER_RATE_LIMIT * ts * (1 + 1e-12)
    assert steps.max() >= 0.99 * PID_OUTER_RATE_LIMIT * ts     # the kick hits the limit
    # ... and the paper's controller has none: the same kick jumps
    prec = design_controller("paper", P).records(load_scenario("test1").options, P)[0]
    cs = law.new_state()
    law.controller_reset(cs, 0.0, 0.0, 0.0, 0.0)
    prefs = [law.controller_step(cs, prec, x, 0.0, 0.0, 0.0, 0.05, 0.0, law.NO_FEEDFORWARD)[2] for x in [0.0] * 5 + [-0.04] * 50]
    assert np.abs(np.diff([0.0] + prefs)).max() > 10 * PID_OUTER_RATE_LIMIT * ts


@pytest.mark.parametrize("rows, words", [
    ([(i * 1e-3, 0.0, 0.0) for i in range(50)], "never changes"),                       # no step at all
    ([(i * 1e-3, 12.0, -0.5 * i) for i in range(50)], "fit no motor model"),   # turns against its voltage
])
def test_identify_refuses_data_without_a_step_in_one_line(tmp_path, capsys, rows, words):
    f = tmp_path / "bad.csv"
    f.write_text("time_s,voltage_V,speed_rad/s\n" + "\n".join(f"{t},{v},{w}" for t, v, w in rows))
    assert main(["identify", "motor", "--csv", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1


@pytest.mark.slow
def test_identify_reads_a_long_measured_log(tmp_path):
    # 200,000 samples at 10 µs (2 s of a 100 kHz logger): past the 1 MB of a params file, well within a CSV's
    k, pole, ts = 1796.0, 61.41, 1e-5
    t = np.arange(200_000) * ts
    a = math.exp(-pole * ts)
    speed = 12.0 * k / pole * (1 - a ** np.arange(len(t)))           # the exact ZOH response to a 12 V step
    f = tmp_path / "long.csv"
    f.write_text("time_s,voltage_V,speed_rad/s\n" + "\n".join(f"{x:.5f},12,{w:.6f}" for x, w in zip(t, speed)))
    assert f.stat().st_size > 1_000_000
    r = identify_motor(p=P, csv_path=f)
    assert r["first"]["gain"] == pytest.approx(k, rel=1e-3) and r["first"]["pole"] == pytest.approx(pole, rel=1e-3)


@pytest.mark.parametrize("n_filt", [30.0, 200.0])
def test_the_filtered_derivative_is_python_controls_backward_euler(n_filt):
    # the D term with a filter is K_D N s / (s + N), discretised by backward Euler: python-control's
    # own discretisation of that transfer function, driven by the same error, is the independent truth
    from ballplate.control import pid
    ts, kd = 1e-3, 0.7
    rng = np.random.default_rng(5)
    e = np.concatenate([[0.0], np.cumsum(rng.normal(0.0, 0.01, 400))])
    st = np.zeros(1, pid.STATE)[0]
    got = [pid.pid_update(st, pid.INNER_X, 0.0, 0.0, kd, ek, ek, 0.0, False, n_filt, ts, -1e9, 1e9, False)
           for ek in e]
    d = ct.c2d(ct.tf([kd * n_filt, 0.0], [1.0, n_filt]), ts, method="backward_diff")
    want = ct.forced_response(d, T=np.arange(len(e)) * ts, U=e).outputs
    assert np.max(np.abs(np.array(got) - want)) < 1e-9 * max(1.0, np.max(np.abs(want)))
    # ... and it is not the unfiltered derivative (which this test would then not have checked)
    raw = kd * np.diff(e, prepend=0.0) / ts
    assert np.max(np.abs(np.array(got) - raw)) > 0.1 * np.max(np.abs(raw))
