import json
import math

import control as ct
import numpy as np
import pytest

from ballplate import paper
from ballplate.design import (
    Gains,
    Spec,
    analyze_outer_gains,
    damping_ratio,
    design_cascade,
    design_pid_pole_placement,
    inner_closed_loop,
    natural_frequency,
    outer_closed_loop,
)
from ballplate.errors import InputError

REL = 2e-3  # the 0.2 %


def test_zeta_limits_and_hand_values():
    assert damping_ratio(5.0) == pytest.approx(paper.INNER["zeta"], rel=1e-4)
    assert damping_ratio(99.999) == pytest.approx(0.0, abs=1e-4)
    assert damping_ratio(1e-9) == pytest.approx(1.0, abs=0.02)
    # Mp = 100 exp(-ζπ/sqrt(1-ζ²)) inverts eq. (25)
    for mp in (1.0, 10.0, 30.0):
        z = damping_ratio(mp)
        assert 100 * math.exp(-z * math.pi / math.sqrt(1 - z * z)) == pytest.approx(mp, rel=1e-10)


def test_paper_design_numbers():
    d = design_cascade()
    for loop, ref in (("inner", paper.INNER), ("outer", paper.OUTER)):
        for k in ("zeta", "wn", "kp", "ki", "kd"):
            assert d[loop][k] == pytest.approx(ref[k], rel=REL), (loop, k)
        assert d[loop]["poly"] == pytest.approx(ref["poly"], rel=REL)
    assert d["plant_gain"] == pytest.approx(paper.BALL_PLANT_GAIN_EQ34, rel=1e-5)


def test_second_spec_by_hand():
    # Mp 10 %, ts 1 s, pole factor 5 on b/(s²+2s), b = 50, computed by hand:
    # ζ = 0.591155, ζω_n = 4, ω_n = 6.766; poly (s²+8s+45.785)(s+20) = s³+28s²+205.785s+915.71
    g, info = design_pid_pole_placement(50.0, 2.0, Spec(10.0, 1.0, 5.0))
    assert info["zeta"] == pytest.approx(0.591155, rel=1e-5)
    wn = 4 / 0.591155
    assert info["poly"] == pytest.approx([1, 28, 8 * 20 + wn**2, 20 * wn**2], rel=1e-5)
    assert g.kd == pytest.approx((28 - 2) / 50)
    assert g.kp == pytest.approx((160 + wn**2) / 50, rel=1e-5)
    assert g.ki == pytest.approx(20 * wn**2 / 50, rel=1e-5)


def test_gains_place_poles_per_python_control():
    d = design_cascade()
    for loop, plant in (("inner", ct.tf([1796], [1, 61.41, 0])), ("outer", ct.tf([d["plant_gain"]], [1, 0, 0]))):
        g = Gains(d[loop]["kp"], d[loop]["ki"], d[loop]["kd"])
        cl = ct.feedback(ct.tf([g.kd, g.kp, g.ki], [1, 0]) * plant, 1)
        assert np.sort_complex(ct.poles(cl)) == pytest.approx(np.sort_complex(np.roots(d[loop]["poly"])), rel=1e-6)


def test_inner_loop_step_meets_spec():
    d = design_cascade()["inner"]
    g = Gains(d["kp"], d["ki"], d["kd"])
    info = ct.step_info(inner_closed_loop(g, ct.tf([1796], [1, 61.41, 0]), "measurement"), SettlingTimeThreshold=0.02)
    assert info["SettlingTime"] < 0.25


def test_test5_gains_at_the_verge():
    a = analyze_outer_gains(Gains(16.49, 17.6, 0.6))
    assert a["ideal_inner"]["verdict"] == "unstable"
    assert 0 < a["ideal_inner"]["max_real_part"] < 0.05  # barely: the verge
    assert a["critical_ki_ideal_inner"] == pytest.approx(16.49 * 0.6 * 1.7511875, rel=1e-9)
    assert 17.6 / a["critical_ki_ideal_inner"] - 1 < 0.03
    assert analyze_outer_gains(Gains(16.49, 0.0, 6.5))["actual_inner"]["verdict"] == "stable"


def test_actual_inner_loop_costs_little_with_design_gains():
    d = design_cascade()
    # the dominant outer poles barely move when the ideal inner loop is replaced by the real one
    actual = sorted(d["outer_with_actual_inner"]["poles"], key=lambda z: -z[0])[0]
    assert actual[0] == pytest.approx(-1.1429, rel=0.01)


def test_outer_closed_loop_ideal_dc_gain_one():
    g = Gains(16.483, 17.898, 7.831)
    assert ct.dcgain(outer_closed_loop(g, 1.7511875)) == pytest.approx(1.0)


@pytest.mark.parametrize("args", [(0.0, 1.0, 10.0), (100.0, 1.0, 10.0), (5.0, 0.0, 10.0), (5.0, -1.0, 10.0),
                                  (5.0, 1.0, 1.0), (float("nan"), 1.0, 10.0)])
def test_impossible_spec_refused(args):
    with pytest.raises(InputError):
        Spec(*args)


@pytest.mark.parametrize("flags, field", [(["--inner-mp", "0"], "--inner-mp"), (["--outer-mp", "100"], "--outer-mp"),
                                          (["--outer-ts", "0"], "--outer-ts"), (["--inner-ts", "-2"], "--inner-ts"),
                                          (["--pole-factor", "1"], "--pole-factor"),
                                          (["--pole-factor", "x"], "--pole-factor")])
@pytest.mark.slow
def test_impossible_spec_cli(run_cli, flags, field):
    rc, out, err = run_cli("design", *flags)
    assert rc == 2 and out == "" and field in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_design_json(run_cli):
    rc, out, err = run_cli("design", "--json")
    assert rc == 0, err
    d = json.loads(out)
    for loop, ref in (("inner", paper.INNER), ("outer", paper.OUTER)):
        for k in ("zeta", "wn", "kp", "ki", "kd"):
            assert d[loop][k] == pytest.approx(ref[k], rel=REL)
        assert len(d[loop]["poly"]) == 4 and len(d[loop]["poles"]) == 3
    assert d["plant_gain"] == pytest.approx(1.75119, rel=1e-5)
    rc, out, _ = run_cli("design", "--json", "--outer-ts", "2.0")
    assert json.loads(out)["outer"]["wn"] == pytest.approx(natural_frequency(2.0, damping_ratio(5.0)))


@pytest.mark.slow
def test_version(run_cli):
    rc, out, _ = run_cli("--version")
    assert rc == 0 and out.startswith("ballplate ")


@pytest.mark.slow
def test_design_text(run_cli):
    # the "ballplate" column carries our computed gains, the "paper" column the paper's: parse both
    import re
    rc, out, _ = run_cli("design")
    assert rc == 0 and max(len(line) for line in out.splitlines()) <= 100
    d = design_cascade()
    tables = out.split("\n\n")
    for loop, table in (("inner", tables[0]), ("outer", tables[1])):
        rows = {r[0]: r[1:] for r in (re.split(r"\s{2,}", line.strip()) for line in table.splitlines())}
        assert rows[f"{loop} ({'motor' if loop == 'inner' else 'ball'})"] == ["ballplate", "paper"]
        for k in ("kp", "ki", "kd"):
            ours, theirs = rows[k.upper()]
            assert float(ours) == pytest.approx(d[loop][k], rel=1e-4)
            assert float(theirs) == getattr(paper, loop.upper())[k]
