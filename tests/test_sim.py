"""Closed-loop simulation against independent truth: python-control's closed-loop transfer functions,
analytic step responses, and the paper's described behaviour of tests 1-6."""

import json
import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest
from images import assert_png

from ballplate.control import CascadeGains, ControllerOptions
from ballplate.design import Gains, inner_closed_loop, outer_closed_loop
from ballplate.errors import InputError
from ballplate.params import default_params
from ballplate.sim.metrics import step_info
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario, scenario_from_dict

P = default_params()


def _pid_parts(g: Gains, ts: float):
    """Discrete PI (backward Euler) and D (backward difference) as python-control tfs."""
    pi = ct.tf([g.kp + g.ki * ts, -g.kp], [1.0, -1.0], ts)
    d = ct.tf([g.kd, -g.kd], [ts, 0.0], ts)
    return pi, d


def sampled_closed_loop(cg: CascadeGains, ts: float, derivative: str) -> ct.StateSpace:
    """x/x_ref of the sampled cascade on the linear plant, assembled by python-control."""
    b = P.environment.gravity * 0.025 / 0.1 / 1.4
    k, pole = P.identified_motor.gain, P.identified_motor.pole
    # plant states θ, ω, x, ẋ; input V; outputs θ, x  (eq. 21, 24)
    a = [[0, 1, 0, 0], [0, -pole, 0, 0], [0, 0, 0, 1], [-b, 0, 0, 0]]
    plant = ct.c2d(ct.ss(a, [[0], [k], [0], [0]], [[1, 0, 0, 0], [0, 0, 1, 0]], [[0], [0]]), ts, "zoh")
    plant = ct.ss(plant, inputs="V", outputs=["th", "x"], name="plant")
    pii, di = _pid_parts(cg.inner, ts)
    pio, do = _pid_parts(cg.outer, ts)
    if derivative == "error":
        inner = ct.append(ct.ss(pii + di), ct.ss(-(pii + di)))
        outer = ct.append(ct.ss(-(pio + do)), ct.ss(pio + do))
    else:
        inner = ct.append(ct.ss(pii), ct.ss(-(pii + di)))
        outer = ct.append(ct.ss(-pio), ct.ss(pio + do))
    inner = ct.ss(inner.A, inner.B, np.ones((1, 2)) @ inner.C, np.ones((1, 2)) @ inner.D, ts,
                  inputs=["thr", "th"], outputs="V", name="inner")
    outer = ct.ss(outer.A, outer.B, np.ones((1, 2)) @ outer.C, np.ones((1, 2)) @ outer.D, ts,
                  inputs=["xr", "x"], outputs="thr", name="outer")
    return ct.interconnect([plant, inner, outer], inplist="xr", outlist="x")


@pytest.mark.parametrize("derivative", ["measurement", "error"])
@pytest.mark.parametrize("scenario", ["test1", "test4"])
def test_linear_plant_equals_python_control_sampled_loop(derivative, scenario):
    sc = load_scenario(scenario).without_pushes()
    opts = ControllerOptions(derivative=derivative, sample_time=1e-3)
    res = simulate(sc, plant="linear", options=opts, duration=8.0)
    sys = sampled_closed_loop(res.gains, 1e-3, derivative)
    t = res.t
    ref = ct.forced_response(sys, t, np.full_like(t, sc.references[0][1])).outputs
    # RK4 against python-control's exact zero-order-hold discretisation: the only difference left is
    # RK4's truncation, largest in the first sample where the error derivative kicks the voltage
    scale = abs(sc.references[0][1])
    assert np.max(np.abs(res.col("x") - ref)) < 1e-5 * scale


@pytest.mark.parametrize("derivative", ["measurement", "error"])
def test_linear_plant_converges_to_continuous_closed_loop_tf(derivative):
    """As the sample time shrinks, the sampled loop tends to the continuous closed loop of ballplate.design."""
    sc = load_scenario("test1").without_pushes()
    cg = CascadeGains.designed(P)
    motor = ct.tf([P.identified_motor.gain], [1, P.identified_motor.pole, 0])
    cl = outer_closed_loop(cg.outer, 1.7511875, inner_closed_loop(cg.inner, motor, derivative), derivative)
    errs = []
    for ts in (1e-3, 2.5e-4):
        res = simulate(sc, plant="linear", options=ControllerOptions(derivative=derivative, sample_time=ts),
                       duration=6.0)
        y = ct.forced_response(cl, res.t, np.full_like(res.t, 0.05)).outputs
        errs.append(np.max(np.abs(res.col("x") - y)))
    assert errs[1] < errs[0] / 2.5          # first-order convergence in the sample time
    assert errs[1] < 0.02 * 0.05             # within 2 % of the step at 0.25 ms


@pytest.mark.slow
def test_compiled_and_python_paths_agree():
    sc = load_scenario("test2")
    for plant in ("linear", "nonlinear"):
        a = simulate(sc, plant=plant, duration=12.0)
        b = simulate(sc, plant=plant, duration=12.0, compiled=False)
        assert a.data.shape == b.data.shape
        assert np.max(np.abs(a.data - b.data)) < 1e-9


def test_step_info_first_order_analytic():
    t = np.linspace(0, 10, 100001)
    info = step_info(t, 1 - np.exp(-t), y_final=1.0)
    assert info["rise_time"] == pytest.approx(math.log(9), rel=1e-4)
    assert info["settling_time"] == pytest.approx(-math.log(0.02), rel=1e-3)
    assert info["overshoot"] == 0.0


def test_step_info_second_order_analytic():
    zeta, wn = 0.5, 2.0
    sys = ct.tf([wn**2], [1, 2 * zeta * wn, wn**2])
    t = np.linspace(0, 15, 150001)
    y = ct.step_response(sys, t).outputs
    info = step_info(t, y, y_final=1.0)
    assert info["overshoot"] == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-4)
    assert info["peak_time"] == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), rel=1e-3)
    ref = ct.step_info(sys, T=t)
    for ours, theirs in (("rise_time", "RiseTime"), ("settling_time", "SettlingTime"), ("peak", "Peak"),
                         ("settling_min", "SettlingMin"), ("settling_max", "SettlingMax")):
        assert info[ours] == pytest.approx(ref[theirs], rel=2e-3), ours


def test_step_info_negative_step_and_undershoot():
    t = np.linspace(0, 10, 10001)
    info = step_info(t, -2 * (1 - np.exp(-t)), y_final=-2.0)
    assert info["rise_time"] == pytest.approx(math.log(9), rel=1e-3)
    # a non-minimum-phase response dips first
    sys = ct.tf([-1, 1], [1, 2, 1])
    y = ct.step_response(sys, t).outputs
    assert step_info(t, y)["undershoot"] > 10


def test_sign_convention_negative_feedback():
    """θ_ref = -PID(x_ref - x): a ball short of its reference tilts the plate towards it."""
    res = simulate(load_scenario("test1").without_pushes(), plant="linear", duration=0.05)
    assert res.col("theta_x")[-1] < 0 and res.col("x")[-1] > 0


def _metrics(name, plant="nonlinear", **kw):
    return simulate(load_scenario(name), plant=plant, **kw).metrics()


@pytest.mark.parametrize("name, plant", [("test1", "nonlinear"), ("test2", "nonlinear"), ("test3", "multibody")])
def test_tests_1_to_3(name, plant):
    m = _metrics(name, plant=plant)
    assert m["ball_on_plate"] and m["stable"]
    for a in m["axes"].values():
        assert abs(a["steady_state_error_mm"]) < 1.0
        assert a["settling_time_s"] is not None and a["settling_time_s"] < 5.0  # §VI
    assert len(m["disturbances"]) == 3
    # the push alone moves the rolling ball F τ² / (2 m (1 + I/mr²)) in its 0.1 s; the loop, slower
    # than that, lets it run on somewhat further before it brings it back
    m_e = P.ball.mass * (1 + P.ball.inertia_factor)
    for d in m["disturbances"]:
        push_alone = math.hypot(*d["force_n"]) * d["duration_s"] ** 2 / (2 * m_e) * 1e3
        assert 0.8 * push_alone < d["peak_deviation_mm"] < 2.0 * push_alone


def test_test3_the_ball_hops_and_is_kept():
    # the limiting case: a push makes the plate drop away faster than the ball falls; the ball flies
    # and lands (models.contact) in both plants, which the paper's Simscape model keeps too (Fig. 31)
    a, b = _metrics("test3"), _metrics("test3", plant="multibody")
    assert a["ball_on_plate"] and b["ball_on_plate"]
    assert a["hops"] >= 1 and b["hops"] >= 1
    # with the datasheet's friction (this scenario's): the same first hop to 10 ms (measured 8 ms apart)
    assert a["hop_list"][0]["t_s"] == pytest.approx(b["hop_list"][0]["t_s"], abs=0.01)
    assert a["contact"]["min_normal_force_n"] >= 0.0          # a contact never pulls


def test_test4_no_overshoot():
    # exact on the linear plant and on the nonlinear one without motor friction; with the datasheet's
    # dry friction the loop hunts (a stick-slip limit cycle, see test_plants_agree_with_friction)
    assert _metrics("test4", plant="linear")["axes"]["x"]["overshoot_pct"] < 0.05
    nofric = P.with_overrides({"motor": {"friction_torque": 0.0}})
    m = _metrics("test4", params=nofric)
    assert m["axes"]["x"]["overshoot_pct"] < 0.05
    assert m["axes"]["x"]["ball_ripple_mm"] < 0.01
    hunting = _metrics("test4")
    assert hunting["axes"]["x"]["motor_ripple_deg"] > 5.0


def _growth_and_frequency(t, e):
    """Envelope growth rate (1/s) and angular frequency (rad/s) of an oscillation, from its peaks."""
    from scipy.signal import find_peaks
    i, _ = find_peaks(np.abs(e), distance=200)
    tp, ap = t[i], np.abs(e)[i]
    rate = np.polyfit(tp, np.log(ap), 1)[0]
    return rate, np.pi / np.median(np.diff(tp))        # |e| peaks twice a period


def test_test5_at_the_verge():
    # the verge, measured: the oscillation grows at the rate python-control's poles of the same loop
    # give (max Re = +0.017 1/s), at their frequency; a loop past the verge or inside it fails this
    from ballplate.design import analyze_outer_gains
    sc = load_scenario("test5").without_pushes()
    res = simulate(sc, plant="linear", duration=40.0)
    sel = res.t > 5.0
    rate, w = _growth_and_frequency(res.t[sel], (res.col("x") - res.col("x_ref"))[sel])
    poles = analyze_outer_gains(sc.gains)["actual_inner"]["poles"]
    crit = max(poles, key=lambda z: z[0])
    assert rate == pytest.approx(crit[0], abs=0.004)
    assert w == pytest.approx(abs(crit[1]), rel=0.03)
    assert not simulate(load_scenario("test5"), plant="nonlinear").metrics()["stable"]


def test_test6_faster_than_test4_and_overshoots():
    m4, m6 = _metrics("test4"), _metrics("test6")
    assert m6["axes"]["x"]["rise_time_s"] < m4["axes"]["x"]["rise_time_s"]
    assert m6["axes"]["x"]["overshoot_pct"] > 10


@pytest.mark.parametrize("plant, scenario", [("linear", "test5"), ("nonlinear", "test1")])
def test_ball_leaving_plate_detected(plant, scenario):
    from ballplate.sim.scenario import Push
    sc = load_scenario(scenario)
    if plant == "linear":   # test 5's gains at a 50 mm step overshoot past the edge
        sc = replace(sc, references=((0.0, 0.05, 0.05),))
    else:                   # a hard shove outwards at 50 mm
        sc = replace(sc, pushes=(Push(10.0, 0.3, 1.0, 0.0),))
    res = simulate(sc, plant=plant)
    m = res.metrics()
    assert res.fell_at is not None
    assert not m["ball_on_plate"] and not m["stable"]
    assert abs(m["left_plate"]["x_mm"]) > 100 or abs(m["left_plate"]["y_mm"]) > 100
    # the run stops there
    assert res.t[-1] == pytest.approx(res.fell_at)


def test_filter_and_sample_time_options_run():
    sc = load_scenario("test1").without_pushes()
    a = simulate(sc, options=ControllerOptions(filter_n=200.0), duration=8).metrics()
    b = simulate(sc, options=ControllerOptions(sample_time=5e-3), duration=8).metrics()
    assert abs(a["axes"]["x"]["steady_state_error_mm"]) < 1.5 and abs(b["axes"]["x"]["steady_state_error_mm"]) < 1.5


@pytest.mark.parametrize("bad, field", [
    ({"duration": -1, "reference": [{"t": 0, "x": 0, "y": 0}]}, "duration"),
    ({"reference": []}, "reference"),
    ({"reference": [{"t": 0, "x": 0.5, "y": 0}]}, "reference[0].x"),
    ({"reference": [{"t": 0, "x": 0, "z": 0}]}, "reference[0].z"),
    ({"reference": [{"t": 0, "x": 0, "y": 0}], "push": [{"t": 1, "fx": "big"}]}, "push[0].fx"),
    ({"reference": [{"t": 0, "x": 0, "y": 0}], "gains": {"kp": -1}}, "gains.kp"),
    ({"reference": [{"t": 0, "x": 0, "y": 0}], "controller": {"derivative": "both"}}, "derivative"),
    ({"reference": [{"t": 0, "x": 0, "y": 0}], "plant": "real"}, "plant"),
    ({"reference": [{"t": 0, "x": 0, "y": 0}], "colour": "red"}, "colour"),
])
def test_bad_scenarios_refused(bad, field):
    with pytest.raises(InputError) as e:
        scenario_from_dict(bad, "s")
    assert field in str(e.value)


@pytest.mark.slow
def test_simulate_cli_json_and_out(run_cli, tmp_path):
    rc, out, err = run_cli("simulate", "test1", "--json", "--out", str(tmp_path), "--duration", "12")
    assert rc == 0, err
    m = json.loads(out)
    for k in ("scenario", "plant", "ball_on_plate", "stable", "axes", "disturbances", "max_tilt_deg", "max_voltage_v",
              "hops", "max_hop_height_mm", "airtime_s", "hop_list"):
        assert k in m
    for k in ("reference_mm", "final_mm", "rise_time_s", "settling_time_s", "overshoot_pct", "steady_state_error_mm"):
        assert k in m["axes"]["x"]
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0]
    assert header == ("t_s,x_m,y_m,x_ref_m,y_ref_m,theta_x_rad,theta_y_rad,alpha_x_rad,alpha_y_rad,volt_x_V,volt_y_V,"
                      "force_x_N,force_y_N,normal_force_N,gap_m")
    assert json.loads((tmp_path / "metrics.json").read_text())["scenario"] == m["scenario"]
    for f in ("position.png", "motor.png", "voltage.png", "path.png"):
        assert_png(tmp_path / f)


@pytest.mark.parametrize("args, text", [
    (["simulate", "nope"], "unknown scenario"),
    (["simulate", "test1", "--gains", "1,2"], "--gains"),
    (["simulate", "test1", "--gains", "1,-2,3"], "--gains KI"),
    (["simulate", "test1", "--duration", "0"], "--duration"),
    (["simulate", "test1", "--plant", "real"], "--plant"),
    (["simulate", "test1", "--sample-time", "nan"], "sample"),
])
@pytest.mark.slow
def test_simulate_cli_bad_input(run_cli, args, text):
    rc, out, err = run_cli(*args)
    assert rc == 2 and text in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_bad_scenario_file(run_cli, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("duration = 'long'\n[[reference]]\nt=0\nx=0\ny=0\n")
    rc, _, err = run_cli("simulate", str(f))
    assert rc == 2 and "duration" in err


def test_batch_matches_single_runs():
    from ballplate.sim.runner import batch_simulate
    sc = load_scenario("test1")
    gains = np.array([[16.483, 17.898, 7.831], [16.49, 0.0, 6.5], [16.49, 0.0, 2.4]])
    summary = batch_simulate(sc, gains, duration=12.0)
    for row, g in zip(summary, gains):
        res = simulate(sc, gains=Gains(*g), duration=12.0)
        m = res.metrics()
        i_end = np.searchsorted(res.t, sc.first_event_after_start) - 1
        assert row[0] == pytest.approx(res.col("x")[i_end], abs=1e-12)
        st = m["axes"]["x"]["last_entered_band_s"]   # the batch's settle is the same: it judges the margin later
        if st is None:
            assert np.isnan(row[2])      # both say: never settled
        else:
            assert row[2] == pytest.approx(st, abs=1.5e-3)
        assert math.isnan(row[6])


def test_python_control_comparison_is_the_same_model():
    """The bench's python-control system reproduces our trajectory (the speed ratio is the bench's)."""
    from ballplate.bench import python_control_run
    sc = load_scenario("test1")
    t, y = python_control_run(sc, P, 2.0)
    res = simulate(sc, duration=2.0)
    assert np.max(np.abs(res.col("x") - y[0])) < 1e-10


@pytest.mark.slow
def test_python_control_comparison_runs_as_plain_python():
    """The bench times python-control on the model as plain Python (numba off, in a subprocess): the
    same trajectory as the compiled one (it failed, the law's memory read as attributes of a np.void)."""
    from ballplate.bench import _python_control_pure, python_control_run
    _, y_pure = _python_control_pure(0.3)
    _, y = python_control_run(load_scenario("test1"), P, 0.3)
    assert y_pure.shape == y.shape and np.max(np.abs(y_pure - y)) < 1e-9


def test_stability_is_judged_after_the_pushes_the_run_saw():
    # cut before its second push, test 5 must still be judged: it oscillates, so not stable
    m = simulate(load_scenario("test5"), duration=12.0).metrics()
    assert not m["stable"] and len(m["disturbances"]) == 1
    # 3.4 s after its first push, without the friction limit cycle: recovered
    nofric = P.with_overrides({"motor": {"friction_torque": 0.0}})
    m = simulate(load_scenario("test1"), duration=13.5, params=nofric).metrics()
    assert m["stable"]


def test_batch_over_parameter_sets():
    from ballplate.sim.runner import batch_simulate
    sc = load_scenario("test1").without_pushes()
    sets = [P, P.with_overrides({"ball": {"mass": 0.05}}), P.with_overrides({"platform": {"mass": 0.8}})]
    summary = batch_simulate(sc, param_sets=sets, duration=6.0)
    for row, q in zip(summary, sets):
        res = simulate(sc, params=q, duration=6.0)
        i_end = np.searchsorted(res.t, 6.0) - 1   # the summary is taken before the window's end
        assert row[0] == pytest.approx(res.col("x")[i_end], abs=1e-12)
    with pytest.raises(InputError):
        batch_simulate(sc, np.ones((2, 3)), param_sets=sets, duration=1.0)


# --- the lockstep (SIMD) batch against the one-run kernel -----------------------------------------
def _mixed_sets(n):
    """Parameter sets that differ where the lanes differ: friction on and off, ball mass, touch noise."""
    rng = np.random.default_rng(7)
    return [P.with_overrides({"ball": {"mass": float(rng.uniform(0.026, 0.04))},
                              "motor": {"friction_torque": 0.0 if i % 3 == 0 else P.motor.friction_torque},
                              "sensor": {"touch_noise": 0.0 if i % 2 else 5e-5, "seed": float(i)}})
            for i in range(n)]


@pytest.mark.slow
def test_lockstep_batch_equals_one_run_at_a_time():
    from ballplate.plants.lanes import LANES
    from ballplate.sim.runner import batch_simulate
    sc = load_scenario("test1")
    n = LANES + 5                                      # a partial last block
    sets = _mixed_sets(n)
    gains = np.tile([16.483, 17.898, 7.831], (n, 1))
    gains[4] = (60.0, 0.0, 0.5)                        # this one falls, while its block runs on
    a = batch_simulate(sc, gains, param_sets=sets, duration=12.0, lockstep=True)
    b = batch_simulate(sc, gains, param_sets=sets, duration=12.0, lockstep=False)
    assert np.isfinite(a[4, 6]) and np.isnan(np.delete(a[:, 6], 4)).all()
    # a ball that never leaves the surface: positions and times to rounding (the settling times are
    # sample instants: equal). One that does (the touch noise makes the paper's motors slam, and its
    # ball chatters on the plate: ~0.1 s of micro-flights in 12 s) is decided by the sign of a normal
    # force near 0 at each contact, which rounding can flip: the same outcome, and positions within the
    # friction limit cycle the paper's controller hunts in (~1 mm peak to peak: its phase is what differs)
    rolled = (a[:, loop_col("lift_offs")] == 0) & (b[:, loop_col("lift_offs")] == 0)
    assert rolled.sum() >= n // 2
    np.testing.assert_array_equal(np.isnan(a[rolled]), np.isnan(b[rolled]))
    np.testing.assert_allclose(a[rolled], b[rolled], rtol=0, atol=1e-9, equal_nan=True)
    np.testing.assert_array_equal(np.isnan(a[:, 6]), np.isnan(b[:, 6]))
    pos = [loop_col(c) for c in ("x_window", "y_window", "peak_x", "peak_y")]
    np.testing.assert_allclose(a[~rolled][:, pos], b[~rolled][:, pos], rtol=0, atol=1.5e-3)


@pytest.mark.parametrize("name", ["test1", "test3"])
def test_lockstep_trajectories_equal_the_fused_loop(name):
    """Every sample of 20 s runs (three controllers in one block, each lane its own parameters and
    controller designed from them) within 1e-9 m of the one-run kernel (issue 13 asks 1e-6 m;
    measured 1e-15 to 5e-11 m, the most where pid's motor sticks and slips)."""
    from ballplate.control import hardware
    from ballplate.models.constants import plant_records
    from ballplate.plants import compiled as pc
    from ballplate.sim import loop
    from ballplate.sim.controllers import design_controller
    sc = load_scenario(name)
    names = ["paper", "pid", "lqr"] * 2
    sets = _mixed_sets(len(names))
    crec = np.concatenate([design_controller(c, q).records(sc.options, q, 1) for c, q in zip(names, sets)]).view(np.recarray)
    hardware.fill(crec, sets)
    prec = plant_records(sets)
    n_steps = int(round(20.0 / sc.options.sample_time))
    traj = np.full((len(names), n_steps + 1, 2), np.nan)
    summary = np.zeros((len(names), len(loop.SUMMARY)))
    ref_t, ref_x, ref_y = sc.ref_arrays()
    loop.run_batch_lanes(np.zeros(pc.NS), prec, crec, ref_t, ref_x, ref_y, np.zeros((len(ref_t), 7)), sc.push_array(), n_steps,
                         pc.substeps(sc.options.sample_time), 0.02, sc.first_event_after_start, math.inf, summary,
                         traj)
    for i, (c, q) in enumerate(zip(names, sets)):
        res = simulate(replace(sc, duration=20.0), plant="nonlinear", params=q, controller=c)
        m = min(len(res.t), n_steps + 1)
        err = np.max(np.abs(traj[i, :m] - np.c_[res.col("x"), res.col("y")][:m]), axis=1)
        off = np.flatnonzero(res.col("gap")[:m] > 0.0)
        k = off[0] if len(off) else m                  # the first sample the ball is off the surface
        # rolling, the two kernels are one arithmetic to rounding; a lift-off and a landing are decided
        # on the sign of a force, and from the first one on, a rounding apart grows as in any hybrid
        # system (measured: 1.5e-6 m at most over the rest of these runs)
        print(name, c, f"rolling {np.nanmax(err[:k]):.1e} m, whole run {np.nanmax(err):.1e} m, first off {k}")
        assert np.nanmax(err[:k]) <= 1e-9, (c, err[:k].max())
        assert np.nanmax(err) <= 1e-5, (c, np.nanmax(err))
        assert np.isnan(traj[i, m:]).all()             # a lane is recorded while its ball is on the plate


def test_vectorisable_sincos_is_libm_to_two_ulp():
    import numba as nb

    from ballplate.plants.trig import sincos

    @nb.njit
    def both(x):
        s, c = np.empty_like(x), np.empty_like(x)
        for i in range(x.size):
            s[i], c[i] = sincos(x[i])
        return s, c
    x = np.r_[np.linspace(-4.0, 4.0, 400_001), np.linspace(-1e5, 1e5, 400_001), [0.0, -0.0, 1e-300]]
    s, c = both(x)
    assert np.max(np.abs(s - np.sin(x)) / np.spacing(np.maximum(np.abs(np.sin(x)), 1e-300))) <= 2.0
    assert np.max(np.abs(c - np.cos(x)) / np.spacing(np.abs(np.cos(x)))) <= 2.0


def test_lockstep_batch_flies_and_lands_as_one_run_at_a_time():
    # pushes doubled: the balls hop (some lanes fly while the rest of their block rolls), and the
    # summaries, hops included, are the one-run kernel's to rounding, and the single runs' counts
    from ballplate.plants.lanes import LANES
    from ballplate.sim.runner import batch_simulate
    from ballplate.validate import scaled_pushes
    sc = scaled_pushes(load_scenario("test1"), 2.0)
    n = LANES + 3
    sets = [q.with_overrides({"sensor": {"touch_noise": 0.0}}) for q in _mixed_sets(n)]
    a = batch_simulate(sc, param_sets=sets, duration=20.0, lockstep=True)
    b = batch_simulate(sc, param_sets=sets, duration=20.0, lockstep=False)
    hops = a[:, loop_col("hops")]
    assert (hops > 0).sum() >= n // 2
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, equal_nan=True)   # no touch noise: no chatter
    for i in (0, 1, 5):
        m = simulate(sc, params=sets[i], duration=20.0).metrics()
        assert m["hops"] == hops[i]
        assert m["max_hop_height_mm"] == pytest.approx(a[i, loop_col("max_hop_height")] * 1e3, rel=1e-9)
        assert m["airtime_s"] == pytest.approx(a[i, loop_col("airtime")], abs=1e-9)


def loop_col(name):
    from ballplate.sim import loop
    return loop.SUMMARY.index(name)


def test_the_tuned_scenarios_hold_the_papers_printed_gains():
    # the gains of tests 4-6 are data (scenarios/test4-6.toml, what a user edits) and an oracle
    # (paper.TUNED_GAINS, §V as printed); the report and the HMI's presets read the oracle
    from ballplate import paper
    for name, gains in paper.TUNED_GAINS.items():
        assert load_scenario(name).gains.as_tuple() == gains, name
    assert all(load_scenario(n).gains is None for n in ("test1", "test2", "test3"))   # the §IV-E design


@pytest.mark.parametrize("state, plant, match", [
    ({"z": 0.01}, "nonlinear", "initial_state: the nonlinear plant takes x, y, theta_x, theta_y, gap; got 'z'"),
    ({"gap": 0.01}, "linear", "initial_state: the linear plant takes x, y, theta_x, theta_y; got 'gap'"),
    ({"x": "0.01"}, "nonlinear", "initial_state.x: a finite number"),
    ({"theta_x": float("nan")}, "nonlinear", "initial_state.theta_x: a finite number"),
    ({"gap": -0.01}, "nonlinear", "initial_state.gap: .* 0 or more"),
])
def test_an_initial_state_the_plant_would_not_take_is_refused_naming_the_key(state, plant, match):
    """A start the plant would silently not take (a key it does not read, a number that is none) is
    refused in one line naming the key (it was ignored)."""
    with pytest.raises(InputError, match=match):
        simulate(load_scenario("test1"), plant=plant, initial_state=state, duration=0.01)
