"""The constrained MPC (``control.mpc``, ``design.mpc``) against independent truth: the LQR it must
equal where no limit binds (Rossiter's cost identity, computed here by brute force), the sampled
closed loop its predictions must equal, OSQP's solution of the same QP, and the multibody plant on
which it must keep its limits."""

import dataclasses
import math

import numpy as np
import pytest

from ballplate.control import mpc
from ballplate.errors import InputError
from ballplate.params import default_params
from ballplate.sim.controllers import design_controller
from ballplate.sim.mpc_osqp import AxisQP, OsqpMpc, record
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def rec():
    return record()[0]


def test_the_perturbed_lqr_costs_the_identity(rec):
    """J(c) of the closed loop u = −Kξ + c over an infinite horizon is ξ0ᵀPξ0 + (R + BᵀPB)·Σc²: the
    MPC's cost needs no Hessian (design.mpc). Summed here sample by sample on the design's own model
    (400 samples, then the cost-to-go ξᵀPξ)."""
    p = default_params()
    d = design_controller("mpc", p).lqr[0]
    a, b, q, r = d["a_aug"], d["b_aug"].ravel(), d["q"], float(d["r"][0, 0])
    k, pr = d["k"], d["riccati"]
    rng = np.random.default_rng(3)
    x0 = rng.normal(size=6) * np.array([0.02, 0.1, 0.2, 2.0, 0.5, 0.01])
    c = np.zeros(400)
    c[:40] = rng.normal(size=40)
    x, cost = x0.copy(), 0.0
    for ck in c:
        u = -k @ x + ck
        cost += x @ q @ x + r * u * u
        x = a @ x + b * u
    cost += x @ pr @ x          # what the horizon leaves: the LQR's cost-to-go (exact, P solves the DARE)
    expect = x0 @ pr @ x0 + (r + b @ pr @ b) * np.sum(c ** 2)
    assert cost == pytest.approx(expect, rel=1e-9)


def test_predictions_are_the_sampled_closed_loop(rec):
    """Every row of the QP (the voltage now, θ, θ̇ and V at each sample of the first block, θ, θ̇,
    the ball and V at each block's end) equals the closed loop stepped sample by sample."""
    n, m = mpc.qp_size(rec)
    xi = np.array([-0.05, 0.2, 0.6, 5.0, 1.0, 0.01, -0.002])
    r, fv = 0.02, 0.3
    g, bnd, w1, w2 = np.empty((m // 2, n)), np.empty(m), np.empty(m), np.empty(m)
    mpc.build_qp(rec, 0, xi, r, fv, g, bnd, w1, w2)
    y = np.random.default_rng(0).normal(size=n)
    got = (1.0 - bnd[0::2]) + g @ y       # each limit's normalised value for the moves y
    blk, nf, npt = int(rec["mpc_block"]), mpc.fine_samples(rec), int(rec["mpc_np"])
    phi, sc, sr, kxi = rec["mpc_phi1"][0], rec["mpc_sc1"][0], rec["mpc_sr1"][0], rec["mpc_kxi"][0]
    lim, vmax, ev = rec["mpc_lim"], rec["max_voltage"], rec["mpc_uss"][0] * r + fv

    def volt(x, k):
        return -kxi @ x + ev + (y[k // blk] * vmax if k // blk < n else 0.0)

    x, want = xi.copy(), [volt(xi, 0) / lim[3]]
    for k in range(1, blk * npt + 1):
        x = phi @ x + sc * (volt(x, k - 1) + kxi @ x) + sr * r      # phi is the closed loop: add back −Kx
        if k <= nf:
            want += [x[2] / lim[0], x[3] / lim[1], volt(x, k) / lim[3]]
        if k % blk == 0:
            want += [x[2] / lim[0], x[3] / lim[1], x[0] / lim[2], volt(x, k) / lim[3]]
    assert len(want) == len(got) == m // 2
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.slow
def test_the_compiled_solver_agrees_with_osqp(rec):
    """The interior-point solver and OSQP (polished) on 1,000 random states: the first move within 1e-6 V."""
    qp = AxisQP(rec, 0)
    n, m = mpc.qp_size(rec)
    rng = np.random.default_rng(1)
    scale = np.array([0.09, 0.5, 0.7, 20.0, 3.0, 0.05, 0.02])
    worst, active = 0.0, 0
    g, bnd, w1, w2, y = np.empty((m // 2, n)), np.empty(m), np.empty(m), np.empty(m), np.empty(n)
    for _ in range(1000):
        xi = rng.uniform(-1.0, 1.0, size=7) * scale
        r = rng.uniform(-0.05, 0.05)
        mpc.build_qp(rec, 0, xi, r, 0.0, g, bnd, w1, w2)
        it = mpc.solve_qp(g, bnd, w1, w2, m, n, int(rec["mpc_iters"]), y)
        assert 0 <= it < rec["mpc_iters"]
        active += it > 0
        ref = qp.solve_bounds(bnd)
        worst = max(worst, abs(ref[0] - y[0]) * rec["max_voltage"])
    assert qp.failed == 0 and qp.unpolished == 0
    assert active > 500          # most of these states press a limit: the comparison is of real solves
    assert worst <= 1e-6


def test_a_state_inside_every_limit_is_the_lqr_exactly(rec):
    """No limit binds: no iteration, no perturbation; a small step runs the LQR's trajectory."""
    n, m = mpc.qp_size(rec)
    g, bnd, w1, w2, y = np.empty((m // 2, n)), np.empty(m), np.empty(m), np.empty(m), np.empty(n)
    mpc.build_qp(rec, 0, np.array([0.005, 0, 0, 0, 0, 0, 0.0]), 0.0, 0.0, g, bnd, w1, w2)
    assert mpc.solve_qp(g, bnd, w1, w2, m, n, 40, y) == 0 and not np.any(y)
    sc = load_scenario("test1")
    small = dataclasses.replace(sc, references=tuple((t, 0.1 * x, 0.1 * yy) for t, x, yy in sc.references), pushes=())
    a = simulate(small, controller="mpc", duration=5.0).cols("x", "theta_x")
    b = simulate(small, controller="lqr", duration=5.0).cols("x", "theta_x")
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_mpc_keeps_its_limits_on_the_multibody_plant_with_friction():
    """Test 3 on the multibody plant, datasheet friction (the defaults): |θ| ≤ 40° and tilt ≤ 10° at
    every sample, the ball kept, each push recovered; where the LQR folds the linkage."""
    p = default_params()
    assert p.motor.friction_torque > 0
    sc = load_scenario("test3")
    res = simulate(sc, controller="mpc", plant="multibody")
    m = res.metrics()
    assert np.max(np.abs(res.cols("theta_x", "theta_y"))) <= math.radians(p.mpc.motor_angle_limit_deg)
    assert m["max_tilt_deg"] <= p.mpc.tilt_limit_deg
    assert m["ball_on_plate"] and m["stable"]
    assert all(d["recovery_time_s"] is not None for d in m["disturbances"])
    lqr = simulate(sc, controller="lqr", plant="multibody").metrics()
    assert lqr["max_motor_angle_deg"] > 60.0     # the limit the MPC keeps is one the LQR crosses


def test_settling_within_ten_percent_of_the_lqr():
    sc = load_scenario("test1")
    a = simulate(sc, controller="mpc").metrics()["axes"]["x"]["settling_time_s"]
    b = simulate(sc, controller="lqr").metrics()["axes"]["x"]["settling_time_s"]
    assert a is not None and b is not None and abs(a - b) <= 0.1 * b


def test_the_limits_come_from_the_parameters():
    p = default_params().with_overrides({"mpc": {"motor_angle_limit_deg": 25.0, "back_off_deg": 1.0}})
    res = simulate(load_scenario("test3"), controller="mpc", params=p)
    assert np.max(np.abs(res.cols("theta_x", "theta_y"))) <= math.radians(25.0)
    assert res.metrics()["ball_on_plate"]


@pytest.mark.parametrize("over, words", [
    ({"motor_angle_limit_deg": 70.0}, "mpc.motor_angle_limit_deg: must be below the linkage's fold"),
    ({"back_off_deg": 20.0, "motor_angle_limit_deg": 15.0}, "mpc.back_off_deg: must be below"),
    ({"horizon": 10.0, "constraint_horizon": 5.0}, "mpc.constraint_horizon: must be >= mpc.horizon"),
    ({"block": 2.5}, "mpc.block: must be a whole number"),
    ({"horizon": 17.0}, "mpc.horizon: must be <= 16"),
])
def test_bad_mpc_parameters_are_refused_by_name(over, words):
    with pytest.raises(InputError, match=words.replace("(", r"\(")):
        design_controller("mpc", default_params().with_overrides({"mpc": over}))


@pytest.mark.slow
def test_bad_mpc_parameters_from_a_file_exit_2(tmp_path, run_cli):
    f = tmp_path / "p.toml"
    f.write_text("[mpc]\nmotor_angle_limit_deg = 80\n")
    rc, out, err = run_cli("simulate", "test1", "--controller", "mpc", "--params", str(f), "--duration", "1")
    assert rc == 2 and err.count("\n") == 1 and "mpc.motor_angle_limit_deg" in err and "Traceback" not in err


@pytest.mark.slow
def test_the_osqp_path_runs_the_same_controller():
    """The Python controller with OSQP through the generic loop and the compiled law through the fused
    loop: one trajectory (test 3, limits pressed at every push)."""
    sc = load_scenario("test3")
    ctl = OsqpMpc()
    a = simulate(sc, controller=ctl, duration=11.0)
    b = simulate(sc, controller="mpc", duration=11.0)
    assert len(ctl.solve_s) > 10000 and ctl.qp[0].failed == 0
    assert np.max(np.abs(a.cols("x", "y") - b.cols("x", "y"))) < 1e-6
    assert np.degrees(np.max(np.abs(b.cols("theta_x")))) > 37.0      # the limit was pressed


@pytest.mark.slow
def test_the_unconstrained_mpc_loop_is_the_designs_and_has_margins(tmp_path, run_cli):
    """analyze --controller mpc: the loop at the plant input closes on exactly the design's poles (state
    feedback and Kalman filter: separation), and its margins are those of the LQR of [mpc]'s weights."""
    from ballplate.analyze.state_feedback import analyze_state_feedback
    res = analyze_state_feedback(default_params(), "mpc")
    for a in res["axes"].values():
        assert a["closed_loop_poles_match_design"] < 1e-9 and a["max_pole_magnitude"] < 1.0
        assert 0.2 < a["stability_margin"] < 1.0 and a["gain_margin_up_db"] > 3.0
    lqr = analyze_state_feedback(default_params(), "lqr")     # the same weights: the same loop
    assert res["axes"]["x"]["stability_margin"] == pytest.approx(lqr["axes"]["x"]["stability_margin"], rel=1e-9)
    rc, out, err = run_cli("analyze", "--controller", "mpc", "--out", str(tmp_path / "a"))
    assert rc == 0 and "stability margin" in out and (tmp_path / "a" / "nyquist_mpc.png").stat().st_size > 20000


def test_each_run_of_a_batch_gets_its_own_mpc_section():
    """A sweep that varies [mpc] varies the controller: each run's limits are its own (the plant's
    parameters never enter the design)."""
    from ballplate.sim.loop import SUMMARY
    from ballplate.sim.runner import batch_simulate
    p = default_params()
    sets = [p.with_overrides({"mpc": {"motor_angle_limit_deg": v}}) for v in (25.0, 40.0, 30.0)]
    s = batch_simulate(load_scenario("test3"), controller="mpc", params=p, param_sets=sets, duration=11.0)
    reached = np.degrees(s[:, SUMMARY.index("max_motor_angle")])
    assert np.all(reached <= [25.0, 40.0, 30.0]) and reached[1] > 37.0 and reached[0] < 24.5


@pytest.mark.slow
def test_tune_finds_mpc_weights_that_simulate_replays(tmp_path, capsys):
    """``tune --controller mpc`` searches [mpc]'s weights (each run of a generation its own section);
    what it claims is what ``simulate --params tuned_params.toml`` measures."""
    import json

    from ballplate.cli import main
    from ballplate.params import load_params
    sc = tmp_path / "short.toml"
    sc.write_text('name = "short"\nduration = 12.0\n[[reference]]\nt = 0.0\nx = 0.05\ny = 0.0\n'
                  '[[push]]\nt = 8.0\nduration = 0.1\nfx = -0.1\nfy = 0.0\n')   # a push presses the limit
    assert main(["tune", "--scenario", str(sc), "--controller", "mpc", "--popsize", "2", "--generations", "2",
                 "--json", "--out", str(tmp_path / "t")]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["gains"] is None and set(r["weights"]) == {"position", "speed", "integral"}
    # the MPC is held to its own limit (40 deg), not to the cascade's 36: no penalty where it keeps it
    assert not any(k.startswith("motor angle past") and v > 0 for k, v in r["cost_terms"].items())
    assert any(k == "motor angle past 40.0 deg" for k in r["cost_terms"])
    assert r["cost"] <= r["baseline"]["cost"]
    p = load_params(tmp_path / "t" / "tuned_params.toml")
    assert p.mpc.position == pytest.approx(r["weights"]["position"])
    m = simulate(load_scenario(str(sc)), controller="mpc", params=p).metrics()
    assert m["axes"]["x"]["settling_time_s"] == pytest.approx(r["settling_time_s"], rel=1e-9)


@pytest.mark.slow
def test_the_gymnasium_policy_evaluation_runs_the_mpc_as_simulate_does():
    from ballplate.gym.policy import evaluate_policy
    sc = dataclasses.replace(load_scenario("test3"), duration=11.0)
    r = evaluate_policy("mpc", sc)
    m = simulate(sc, controller="mpc").metrics()
    assert r["controller"] == "mpc" and r["ball_on_plate"]
    assert r["max_motor_angle_deg"] == pytest.approx(m["max_motor_angle_deg"], abs=1e-6)
    assert 37.0 < r["max_motor_angle_deg"] <= 40.0
