"""``ballplate analyze``: loop margins against python-control on loops built here by hand, analytic
cases, the stability maps against Routh, the nonlinear batch, the describing function, the CLI."""

import json
import math

import control as ct
import numpy as np
import pytest

from ballplate.analyze.limit_cycle import friction_limit_cycle, relay_limit_cycles, simulated_limit_cycle
from ballplate.analyze.loops import analyze_loops, critical_gains, loop_spec, margins, outer_loop_tf, root_locus
from ballplate.analyze.maps import (
    batch_outcomes,
    boundary_crossing,
    controller_design,
    labelled_points,
    max_real_part,
    stability_map,
)
from ballplate.cli import main
from ballplate.design import Gains, design_cascade, design_pid_pole_placement, inner_closed_loop, outer_closed_loop
from ballplate.params import default_params
from ballplate.sim.scenario import load_scenario

P = default_params()
B = 5 * 9.80665 * 0.025 / (7 * 0.100)          # 5gd/(7L), eq. (34)
D = design_cascade(P)
GI = Gains(D["inner"]["kp"], D["inner"]["ki"], D["inner"]["kd"])
GO = Gains(D["outer"]["kp"], D["outer"]["ki"], D["outer"]["kd"])
LOADED = ct.tf([312.07], [1.0, 38.83, 0.0])     # the motor identified driving the platform (validate)
TEST4, TEST5, TEST6 = Gains(16.49, 0.0, 6.5), Gains(16.49, 17.6, 0.6), Gains(16.49, 0.0, 2.4)


def _pm_ct(loop):
    gm, pm, _, _, wgc, _ = ct.stability_margins(loop)
    return gm, pm, wgc


def _check(ours, loop):
    gm, pm, wgc = _pm_ct(loop)
    assert ours["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
    assert ours["crossover_rad_s"] == pytest.approx(wgc, rel=1e-6)
    assert ours["gain_margin_db"] == (math.inf if not np.isfinite(gm) else pytest.approx(20 * np.log10(gm), rel=1e-6))
    assert ours["delay_margin_s"] == pytest.approx(math.radians(pm) / wgc, rel=1e-6)   # one crossover here


@pytest.mark.parametrize("motor", ["paper", "loaded"])
def test_margins_agree_with_python_control_on_loops_built_by_hand(motor):
    k, a = (1796.0, 61.41) if motor == "paper" else (312.07, 38.83)
    m = ct.tf([k], [1.0, a, 0.0])
    spec = loop_spec(P, inner_plant=m)
    res = analyze_loops(spec)
    c_in = ct.tf([GI.kd, GI.kp, GI.ki], [1.0, 0.0])
    c_out = ct.tf([GO.kd, GO.kp, GO.ki], [1.0, 0.0])
    ball = ct.tf([B], [1.0, 0.0, 0.0])
    # inner closed loop, derivative on the measurement: θ/θ_ref = (K_P s + K_I)K / (s²(s + a) + (K_D s² + K_P s + K_I)K)
    t_in = ct.tf(np.polymul([GI.kp, GI.ki], [k]),
                 np.polyadd([1.0, a, 0.0, 0.0], np.polymul([GI.kd, GI.kp, GI.ki], [k])))
    _check(res["inner"], c_in * m)
    _check(res["outer_ideal_inner"]["margins"], c_out * ball)
    _check(res["outer_actual_inner"]["margins"], c_out * t_in * ball)
    _check(res["outer"], c_out * t_in * ball)
    assert res["inner"]["gain_margin_db"] == math.inf          # type 2, relative degree 1: never -180°


def test_pd_on_a_double_integrator_by_formula():
    # L = b(K_D s + K_P)/s²: |L(jω)| = 1 at ω⁴ = b²(K_D² ω² + K_P²); the phase -180° + atan(K_D ω / K_P)
    # never reaches -180° for ω > 0, so the gain margin is infinite
    kp, kd = TEST4.kp, TEST4.kd
    w2 = (B**2 * kd**2 + math.sqrt(B**4 * kd**4 + 4 * B**2 * kp**2)) / 2
    wc = math.sqrt(w2)
    pm = math.degrees(math.atan(kd * wc / kp))
    res = analyze_loops(loop_spec(P, gains=TEST4))["outer_ideal_inner"]["margins"]
    assert res["crossover_rad_s"] == pytest.approx(wc, rel=1e-9)
    assert res["phase_margin_deg"] == pytest.approx(pm, rel=1e-9)
    assert res["delay_margin_s"] == pytest.approx(math.radians(pm) / wc, rel=1e-9)
    assert res["gain_margin_db"] == math.inf


def test_the_ideal_outer_loop_is_conditionally_stable_by_the_routh_ratio():
    # s³ + k b K_D s² + k b K_P s + k b K_I is stable for k > K_I/(b K_P K_D): a gain-reduction margin
    res = analyze_loops(loop_spec(P))["outer_ideal_inner"]["margins"]
    assert res["gain_margin_db"] == pytest.approx(20 * math.log10(GO.ki / (B * GO.kp * GO.kd)), abs=1e-6)
    assert res["gain_margin_db"] < 0


def test_closed_loop_poles_ideal_and_actual_inner_loop():
    res = analyze_loops(loop_spec(P))
    # ideal: the desired polynomial of eq. (32)-(33): ζω_n = 4/3.5, the third pole at 10ζω_n
    poles = np.array([complex(*z) for z in res["outer_ideal_inner"]["poles"]])
    assert np.sort(poles.real) == pytest.approx([-40 / 3.5, -4 / 3.5, -4 / 3.5], rel=1e-6)
    actual = design_cascade(P)["outer_with_actual_inner"]
    assert res["outer_actual_inner"]["max_real_part"] == pytest.approx(actual["max_real_part"], rel=1e-6)
    assert len(res["outer_actual_inner"]["poles"]) == 6
    loaded = analyze_loops(loop_spec(P, inner_plant=LOADED))["outer_actual_inner"]
    t = outer_closed_loop(GO, B, inner_closed_loop(GI, LOADED))
    assert loaded["max_real_part"] == pytest.approx(max(ct.poles(t).real), rel=1e-6)


def test_critical_gains_from_the_root_locus_match_routh():
    spec = loop_spec(P, gains=TEST5)
    crit = {g: critical_gains(spec, g, "ideal") for g in ("kp", "ki", "kd")}
    assert [c["gain"] for c in crit["ki"]] == pytest.approx([B * TEST5.kp * TEST5.kd], rel=1e-6)
    assert [c["gain"] for c in crit["kd"]] == pytest.approx([TEST5.ki / (B * TEST5.kp)], rel=1e-6)
    assert [c["gain"] for c in crit["kp"]] == pytest.approx([TEST5.ki / (B * TEST5.kd)], rel=1e-6)
    # and python-control's locus at that K_I has a pole pair on the jω axis
    rl = root_locus(spec, "ki", "ideal", gains=[crit["ki"][0]["gain"]])
    assert np.min(np.abs(rl.loci[0].real)) < 1e-6


def test_the_grid_evaluation_matches_the_closed_loops_of_design():
    spec = loop_spec(P, inner_plant=LOADED)
    rng = np.random.default_rng(3)
    gains = [Gains(*g) for g in rng.uniform([0.5, 0.0, 0.1], [60, 40, 15], size=(8, 3))] + [TEST4, TEST6]
    for g in gains:
        want = max(ct.poles(outer_closed_loop(g, B, inner_closed_loop(GI, LOADED))).real)
        assert max_real_part(spec, g.kp, g.ki, g.kd, "actual") == pytest.approx(want, rel=1e-6, abs=1e-9)
        want = max(ct.poles(outer_closed_loop(g, B)).real)
        assert max_real_part(spec, g.kp, g.ki, g.kd, "ideal") == pytest.approx(want, rel=1e-6, abs=1e-9)


@pytest.fixture(scope="module")
def maps():
    spec = loop_spec(P)
    pts = labelled_points(P, spec)
    return (stability_map(spec, "kp", "kd", fixed=TEST5.ki, points=pts),
            stability_map(spec, "ki", "kd", fixed=TEST5.kp, points=pts))


def test_the_boundary_is_routh_at_test5(maps):
    kpkd, kikd = maps
    # ideal inner loop: critical K_I = b K_P K_D (Routh on s³ + b K_D s² + b K_P s + b K_I)
    assert boundary_crossing(kikd, "ideal", TEST5.kd) == [pytest.approx(B * TEST5.kp * TEST5.kd, rel=0.05)]
    assert boundary_crossing(kpkd, "ideal", TEST5.kp, along="y") == [pytest.approx(TEST5.ki / (B * TEST5.kp),
                                                                                   rel=0.05)]
    # the actual inner loop's lag moves it a little, to lower K_I
    (ki_actual,) = boundary_crossing(kikd, "actual", TEST5.kd)
    assert 0.9 * B * TEST5.kp * TEST5.kd < ki_actual < B * TEST5.kp * TEST5.kd


def test_test5_sits_on_the_boundary_and_the_others_inside(maps):
    for m in maps:
        t5 = m["points"]["test5"]
        for inner in ("ideal", "actual"):
            assert t5[f"boundary_distance_cells_{inner}"] <= 1.0
    kikd = maps[1]
    for name in ("design", "test4", "test6"):
        pt = kikd["points"][name]
        assert pt["on_slice"]
        for inner in ("ideal", "actual"):
            assert pt[f"stable_{inner}"] and pt[f"max_real_part_{inner}"] < 0
            assert pt[f"boundary_distance_cells_{inner}"] > 1.0


@pytest.mark.slow
def test_the_nonlinear_batch_confirms_inside_and_outside():
    spec = loop_spec(P)
    inside, outside = GO, Gains(16.49, 35.0, 0.3)
    assert max_real_part(spec, *outside.as_tuple(), "actual") > 0.3
    rows = batch_outcomes(spec, P, [inside.as_tuple(), outside.as_tuple()])
    assert rows[0]["outcome"] == "settles"
    assert rows[1]["outcome"] in ("oscillates", "falls")


@pytest.mark.slow
def test_pid_is_the_registrys_controller_and_the_runs_use_it():
    from ballplate.sim.controllers import PID_INNER_SPEC, design_controller
    from ballplate.sim.identify import loaded_motor_tf
    spec = loop_spec(P, "pid", loaded_motor=LOADED)
    k, pole, _ = loaded_motor_tf(P)
    want, _ = design_pid_pole_placement(k, pole, PID_INNER_SPEC)
    assert spec.inner.as_tuple() == pytest.approx(want.as_tuple(), rel=1e-9)
    d = design_controller("pid", P)
    assert spec.outer_setpoint_weight == d.setpoint_weight == 0.0 and spec.inner_plant is LOADED
    assert spec.outer_filter_n == d.outer_filter_n and spec.outer_rate_limit == d.outer_rate_limit > 0
    # the nonlinear runs use exactly these gains, weight, filter and rate limit
    c = controller_design(spec).records(load_scenario("test1").options, P)[0]
    assert (c["inner_kp"], c["outer_kd"], c["outer_filter_n"], c["outer_setpoint_weight"], c["outer_rate_limit"]) == \
        pytest.approx((spec.inner.kp, spec.outer.kd, spec.outer_filter_n or 0.0, 0.0, spec.outer_rate_limit))


def test_a_filtered_derivative_is_in_the_loop_and_the_map():
    from dataclasses import replace as rep
    spec = rep(loop_spec(P), outer_filter_n=20.0)
    g = spec.outer
    c = ct.tf([g.kp], [1]) + ct.tf([g.ki], [1, 0]) + ct.tf([g.kd * 20.0, 0], [1, 20.0])
    loop = c * ct.tf([spec.ball_gain], [1, 0, 0])
    want = float(np.max(np.real(ct.poles(ct.feedback(loop, 1)))))
    assert max_real_part(spec, g.kp, g.ki, g.kd, "ideal") == pytest.approx(want, abs=1e-6)
    assert margins(outer_loop_tf(spec, "ideal"))["phase_margin_deg"] == pytest.approx(
        ct.stability_margins(loop)[1], rel=1e-6)


def test_relay_describing_function_on_a_textbook_loop():
    # K/(s(s+1)(s+2)) under relay feedback: phase -180° at ω = sqrt(2), |G| = K/6, so A = 4hK/(6π)
    h, k = 0.7, 6.0
    (c,) = relay_limit_cycles(ct.tf([k], [1.0, 3.0, 2.0, 0.0]), h)
    assert c["omega_rad_s"] == pytest.approx(math.sqrt(2), rel=1e-9)
    assert c["amplitude"] == pytest.approx(4 * h * k / (6 * math.pi), rel=1e-9)
    assert c["stable"]


@pytest.mark.slow
def test_describing_function_predicts_the_simulated_hunting():
    # the paper's controller on the loaded motor with the datasheet's dry friction (test 1)
    spec = loop_spec(P)
    m = P.motor
    pred = friction_limit_cycle(loop_spec(P, inner_plant=LOADED), m.friction_torque, m.resistance,
                                m.torque_constant)["predicted"]
    sim = simulated_limit_cycle(P, spec)
    assert sim["motor_peak_to_peak_deg"] > 5.0           # it hunts
    assert pred["frequency_hz"] == pytest.approx(sim["frequency_hz"], rel=0.25)
    assert pred["motor_amplitude_deg"] == pytest.approx(sim["motor_amplitude_deg"], rel=0.25)
    # without friction there is nothing to predict and nothing to see
    assert friction_limit_cycle(spec, 0.0, m.resistance, m.torque_constant)["predicted"] is None


@pytest.mark.slow
def test_cli_json_and_out(tmp_path, capsys):
    out = tmp_path / "an"
    rc = main(["analyze", "--json", "--no-batch", "--out", str(out)])
    text, err = capsys.readouterr()
    assert rc == 0, err
    assert "Infinity" not in text and "NaN" not in text
    d = json.loads(text)
    for loop in ("inner", "outer"):
        assert set(d[loop]) >= {"gain_margin_db", "phase_margin_deg", "delay_margin_s", "crossover_rad_s"}
    assert d["inner"]["gain_margin_db"] is None                   # infinite
    for k in ("outer_ideal_inner", "outer_actual_inner"):
        assert {"poles", "max_real_part"} <= set(d[k]) and all(len(z) == 2 for z in d[k]["poles"])
    sm = d["stability_map"]
    assert {"maps", "points"} <= set(sm) and all(m["ideal"]["boundary"] and m["actual"]["boundary"] for m in sm["maps"])
    assert sm["points"]["test5"]["stable_ideal"] is False and sm["points"]["test4"]["stable_actual"] is True
    assert {"predicted", "simulated"} <= set(d["limit_cycle"])
    assert sorted(p.name for p in out.iterdir()) == ["analysis.json", "bode.png", "limit_cycle.png", "nyquist.png",
                                                     "root_locus.png", "stability_map.png"]
    assert json.loads((out / "analysis.json").read_text()) == d


def test_pid_is_analysed_on_maps_through_its_own_gains(capsys):
    rc = main(["analyze", "--controller", "pid", "--json", "--no-batch"])
    text, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(text)
    own = d["gains"]["outer"]
    kpkd, kikd = d["stability_map"]["maps"]
    assert kpkd["held_value"] == pytest.approx(own[1]) and kikd["held_value"] == pytest.approx(own[0])
    for m in (kpkd, kikd):
        pt = m["points"]["pid"]
        assert pt["on_slice"] and pt["gains"] == pytest.approx(own)
        for k, rng in (("x", m["x_range"]), ("y", m["y_range"])):   # drawn inside the map, not off its edge
            assert rng[0] <= own["kp ki kd".split().index(m[k])] <= rng[1]
        # the §IV-E point is the paper's design, not pid's
        assert "design" not in m["points"] and "paper design" in m["points"]
    # the paper's own analysis keeps the slices through test 5 (the verge of §V)
    main(["analyze", "--json", "--no-batch"])
    paper_maps = json.loads(capsys.readouterr()[0])["stability_map"]["maps"]
    assert [m["held_value"] for m in paper_maps] == [TEST5.ki, TEST5.kp]


@pytest.mark.parametrize("argv, flag", [
    (["--gains", "1,2"], "--gains"),
    (["--gains", "1,x,3"], "--gains"),
    (["--ki", "-1"], "--ki"),
    (["--ki", "abc"], "--ki"),
    (["--controller", "lqr", "--inner-plant", "paper"], "--inner-plant"),
    (["--controller", "mpc", "--ki", "1"], "--ki"),
    (["--controller", "cascade"], "--controller"),
    (["--gains", "1,2,3", "--controller", "pid"], "--controller"),
    (["--inner-plant", "motor"], "--inner-plant"),
    (["--batch-scenario", "nope"], "--batch-scenario"),
])
def test_cli_bad_flags_exit_2_with_one_line(capsys, argv, flag):
    try:
        rc = main(["analyze", *argv])
    except SystemExit as exc:      # argparse's own refusals
        rc = exc.code
    _, err = capsys.readouterr()
    assert rc == 2
    assert err.startswith("ballplate: error: ") and len(err.strip().splitlines()) == 1, err
    assert flag in err and "Traceback" not in err


def test_cli_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["analyze", "--no-batch", "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and len(err.strip().splitlines()) == 1
    assert f.read_text() == "x"
