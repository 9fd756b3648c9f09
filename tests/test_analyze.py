"""``ballplate analyze``: loop margins against python-control on loops built here by hand, analytic
cases, the stability maps against Routh, the nonlinear batch, the describing function, the CLI."""

import math

import control as ct
import numpy as np
import pytest

from ballplate.analyze.loops import analyse_loops, critical_gains, loop_spec, root_locus
from ballplate.design import Gains, design_cascade, inner_closed_loop, outer_closed_loop
from ballplate.params import default_params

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
    res = analyse_loops(spec)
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
    res = analyse_loops(loop_spec(P, gains=TEST4))["outer_ideal_inner"]["margins"]
    assert res["crossover_rad_s"] == pytest.approx(wc, rel=1e-9)
    assert res["phase_margin_deg"] == pytest.approx(pm, rel=1e-9)
    assert res["delay_margin_s"] == pytest.approx(math.radians(pm) / wc, rel=1e-9)
    assert res["gain_margin_db"] == math.inf


def test_the_ideal_outer_loop_is_conditionally_stable_by_the_routh_ratio():
    # s³ + k b K_D s² + k b K_P s + k b K_I is stable for k > K_I/(b K_P K_D): a gain-reduction margin
    res = analyse_loops(loop_spec(P))["outer_ideal_inner"]["margins"]
    assert res["gain_margin_db"] == pytest.approx(20 * math.log10(GO.ki / (B * GO.kp * GO.kd)), abs=1e-6)
    assert res["gain_margin_db"] < 0


def test_closed_loop_poles_ideal_and_actual_inner_loop():
    res = analyse_loops(loop_spec(P))
    # ideal: the desired polynomial of eq. (32)-(33): ζω_n = 4/3.5, the third pole at 10ζω_n
    poles = np.array([complex(*z) for z in res["outer_ideal_inner"]["poles"]])
    assert np.sort(poles.real) == pytest.approx([-40 / 3.5, -4 / 3.5, -4 / 3.5], rel=1e-6)
    actual = design_cascade(P)["outer_with_actual_inner"]
    assert res["outer_actual_inner"]["max_real_part"] == pytest.approx(actual["max_real_part"], rel=1e-6)
    assert len(res["outer_actual_inner"]["poles"]) == 6
    loaded = analyse_loops(loop_spec(P, inner_plant=LOADED))["outer_actual_inner"]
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
