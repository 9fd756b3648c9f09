"""Moving references (issue 21): paths with their velocity and acceleration, sampled into the table the
compiled loops read, and the tracking figures that judge a run on them."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from ballplate import default_params
from ballplate.errors import InputError
from ballplate.params import limits
from ballplate.sim import loop
from ballplate.sim.paths import Path, path_from_dict
from ballplate.sim.runner import SimResult, simulate
from ballplate.sim.scenario import load_scenario, scenario_from_dict
from ballplate.sim.verdict import run_metrics

REACH = limits().reference


def _derivatives_agree(path: Path, t0=0.3, t1=7.7, n=2001, h=1e-5, tol=1e-6):
    """velocity and acceleration against central differences of the position (and of the velocity)"""
    t = np.linspace(t0, t1, n)
    x, y, vx, vy, ax, ay = path.sample(t)
    xp, yp, vxp, vyp, *_ = path.sample(t + h)
    xm, ym, vxm, vym, *_ = path.sample(t - h)
    assert np.allclose(vx, (xp - xm) / (2 * h), atol=tol) and np.allclose(vy, (yp - ym) / (2 * h), atol=tol)
    # at a corner's ends the curvature jumps (a square): only where both sides are on one piece
    ok = np.abs((vxp - vxm) / (2 * h) - ax) < 1e-3
    assert ok.mean() > 0.99


def test_a_circle_goes_round_at_its_speed_and_its_acceleration_points_inwards():
    c = path_from_dict({"path": "circle", "radius": 0.05, "period": 4.0, "centre": [0.01, -0.02], "ramp": 0.0},
                       "r", REACH)
    _derivatives_agree(c)
    t = np.linspace(0, 8, 801)
    x, y, vx, vy, ax, ay = c.sample(t)
    assert np.allclose(np.hypot(x - 0.01, y + 0.02), 0.05)
    v = 2 * math.pi * 0.05 / 4.0
    assert np.allclose(np.hypot(vx, vy), v) and np.allclose(np.hypot(ax, ay), v**2 / 0.05)
    assert np.allclose(ax * (x - 0.01) + ay * (y + 0.02), -v**2)           # towards the centre
    assert (x[0], y[0]) == pytest.approx((0.06, -0.02))
    cw = path_from_dict({"path": "circle", "radius": 0.05, "period": 4.0, "direction": "cw", "ramp": 0}, "r", REACH)
    assert cw.sample(np.array([1.0]))[1][0] == pytest.approx(-0.05)       # a quarter lap: down, not up


def test_figure8_and_square_are_what_they_say():
    f = path_from_dict({"path": "figure8", "size": [0.06, 0.03], "period": 6.0, "ramp": 0}, "r", REACH)
    _derivatives_agree(f)
    x, y, *_ = f.sample(np.linspace(0, 6, 6001))
    assert x.max() == pytest.approx(0.06, abs=1e-6) and y.min() == pytest.approx(-0.03, abs=1e-6)
    assert (x[0], y[0]) == (0.0, 0.0)
    s = path_from_dict({"path": "square", "side": 0.1, "corner": 0.01, "period": 8.0, "ramp": 0}, "r", REACH)
    _derivatives_agree(s, tol=1e-5)
    t = np.linspace(0, 8, 8001)
    x, y, vx, vy, ax, ay = s.sample(t)
    lap = 4 * (0.1 - 0.02) + 2 * math.pi * 0.01
    assert np.allclose(np.hypot(vx, vy), lap / 8.0)                          # constant speed
    assert np.abs(x).max() == pytest.approx(0.05, abs=1e-6) and np.abs(y).max() == pytest.approx(0.05, abs=1e-6)
    # on the sides the path is straight; in the corners the acceleration is v²/r_c
    a = np.hypot(ax, ay)
    assert set(np.round(a[a > 0] / ((lap / 8) ** 2 / 0.01), 9)) == {1.0}
    assert np.hypot(x[-1] - x[0], y[-1] - y[0]) < 1e-4                       # a lap closes


def test_a_path_grows_from_its_centre_without_a_jump():
    c = path_from_dict({"path": "circle", "radius": 0.05, "period": 4.0, "centre": [0.01, 0.0]}, "r", REACH)
    assert c.ramp == 4.0                                   # one lap by default
    _derivatives_agree(c, t0=0.0 + 1e-4, t1=6.0)           # its derivatives are its own, ramp and all
    x, y, vx, vy, ax, ay = c.sample(np.array([0.0, 4.0, 5.0]))
    assert (x[0], y[0], vx[0], vy[0], ax[0], ay[0]) == pytest.approx((0.01, 0.0, 0.0, 0.0, 0.0, 0.0))   # at rest, centre
    full = path_from_dict({"path": "circle", "radius": 0.05, "period": 4.0, "centre": [0.01, 0.0], "ramp": 0},
                          "r", REACH)
    assert np.allclose(np.array(c.sample(np.array([4.0, 5.0, 7.3]))), np.array(full.sample(np.array([4.0, 5.0, 7.3]))))
    # no jump in velocity or acceleration anywhere on the way out (a C² start)
    t = np.arange(0, 5, 1e-4)
    _, _, vx, vy, ax, ay = c.sample(t)
    for v in (vx, vy, ax, ay):
        assert np.max(np.abs(np.diff(v))) < 2e-3


def test_waypoints_are_a_c2_spline_through_the_points_at_the_speed():
    pts = [[0.0, 0.0], [0.04, 0.0], [0.04, 0.04], [0.0, 0.04], [0.0, 0.0]]
    w = path_from_dict({"path": "waypoints", "points": pts, "speed": 0.02}, "r", REACH)
    assert w.closed and w.period == pytest.approx(0.16 / 0.02)
    knots = np.array(w.knots)
    x, y, *_ = w.sample(knots[:, 0])
    assert np.allclose(np.column_stack([x, y]), np.array(pts), atol=1e-12)     # through every point
    # C²: the acceleration has no jump at a knot; and it repeats
    eps = 1e-7
    for tk in knots[1:-1, 0]:
        a_lo, a_hi = (np.array(w.sample(np.array([tk + d]))[4:]) for d in (-eps, eps))
        assert np.allclose(a_lo, a_hi, atol=1e-5)
    assert np.allclose(w.sample(np.array([1.0]))[:2], w.sample(np.array([1.0 + w.period]))[:2])
    opened = path_from_dict({"path": "waypoints", "points": pts[:4], "speed": 0.02}, "r", REACH)
    assert not opened.closed and opened.end() == pytest.approx(0.12 / 0.02)
    x, y, vx, vy, *_ = opened.sample(np.array([100.0]))
    assert (x[0], y[0], vx[0], vy[0]) == pytest.approx((0.0, 0.04, 0.0, 0.0))   # held at its end, at rest


def test_a_csv_path_and_its_refusals(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("t,x,y\n0,0,0\n1,0.02,0.01\n2,0.03,-0.01\n4,0,0\n")
    sc_text = ('name = "mine"\nduration = 5.0\n[reference]\npath = "csv"\nfile = "p.csv"\n')
    (tmp_path / "s.toml").write_text(sc_text)
    sc = load_scenario(str(tmp_path / "s.toml"))            # the file is found beside the scenario
    x, y, *_ = sc.path.sample(np.array([0.0, 1.0, 2.0, 4.0, 10.0]))
    assert np.allclose(x, [0, 0.02, 0.03, 0, 0]) and np.allclose(y, [0, 0.01, -0.01, 0, 0])
    for body, where in (("0,0,0\n1,x,0\n", "line 2"), ("0,0,0\n0,0.01,0\n", "row 2"), ("0,0,0\n", "2 to"),
                        ("0,0,0\n1,0.5,0\n", "at most")):
        f.write_text(body)
        with pytest.raises(InputError, match=where) as e:
            load_scenario(str(tmp_path / "s.toml"))
        assert str(e.value).startswith("s.reference")


@pytest.mark.parametrize("table, field", [
    ({"path": "circle", "radius": 0.1, "period": 4.0}, "s.reference: the circle reaches"),
    # past the reach only once grown: the check sees the path after its ramp, not only during it
    ({"path": "figure8", "size": [0.095, 0.03], "period": 6.0}, "s.reference: the figure8 reaches 95.0 mm"),
    ({"path": "circle", "radius": 0.05}, "s.reference.period"),
    ({"path": "spiral"}, "s.reference.path"),
    ({"path": "circle", "radius": 0.05, "period": 4.0, "speed": 1}, "s.reference.speed"),
    ({"path": "figure8", "size": [0.06], "period": 6.0}, "s.reference.size"),
    ({"path": "square", "side": 0.1, "corner": 0.08, "period": 8.0}, "s.reference.corner"),
    ({"path": "waypoints", "points": [[0, 0], [0, 0]], "speed": 0.1}, "s.reference.points[1]"),
    ({"path": "circle", "radius": 0.05, "period": 4.0, "direction": "up"}, "s.reference.direction"),
])
def test_a_bad_path_is_refused_naming_its_field(table, field):
    with pytest.raises(InputError) as e:
        scenario_from_dict({"duration": 5.0, "reference": table}, "s")
    assert str(e.value).startswith(field) and "\n" not in str(e.value)


def test_the_lookup_finds_the_last_row_at_or_before_the_time():
    rng = np.random.default_rng(3)
    ref_t = np.sort(rng.uniform(0, 10, 200))
    ref_x, ref_y = rng.normal(size=200), rng.normal(size=200)
    for t in np.concatenate([rng.uniform(-1, 11, 300), ref_t]):
        before = np.flatnonzero(ref_t <= t + 1e-12)       # the definition, by a scan
        want = (ref_x[before[-1]], ref_y[before[-1]]) if len(before) else (0.0, 0.0)
        assert loop.reference_at(t, ref_t, ref_x, ref_y) == want


def _result_following(path, lag, scale=1.0, t_end=12.0):
    """A run whose ball follows ``path`` ``lag`` s late, ``scale`` times as far from the centre."""
    sc = replace(load_scenario("circle"), path=path, duration=t_end)
    t = np.arange(0.0, t_end + 1e-9, 1e-3)
    x, y, *_ = path.sample(t - lag)
    xr, yr, *_ = path.sample(t)
    data = np.zeros((len(t), len(loop.COLUMNS)))
    for name, col in (("t", t), ("x", scale * x), ("y", scale * y), ("x_ref", xr), ("y_ref", yr),
                      ("normal_force", np.full_like(t, 0.5))):
        data[:, loop.COLUMNS.index(name)] = col
    base = simulate(load_scenario("test1"), duration=0.01)
    return SimResult(sc, "nonlinear", data, None, None, base.gains, base.options, "paper", None)


def test_tracking_figures_against_a_run_whose_error_is_known():
    c = path_from_dict({"path": "circle", "radius": 0.05, "period": 4.0, "ramp": 0}, "r", REACH)
    lag = 0.12
    m = run_metrics(_result_following(c, lag))
    tr = m["tracking"]
    # a ball 0.12 s behind on the circle is 2 r sin(ωτ/2) away, all the time
    chord = 2 * 0.05 * math.sin(2 * math.pi / 4.0 * lag / 2) * 1e3
    assert tr["rms_mm"] == pytest.approx(chord, rel=1e-6) and tr["max_mm"] == pytest.approx(chord, rel=1e-4)
    assert tr["lag_s"] == pytest.approx(lag, abs=2e-3) and tr["rms_after_lag_mm"] < 0.05
    assert tr["window_s"] == pytest.approx([4.0, 12.0]) and tr["laps"] == pytest.approx(2.0)
    assert m["stability"] == "tracking" and m["stable"]
    # a ball spiralling outwards is not tracking
    t = np.arange(0.0, 12.0 + 1e-9, 1e-3)
    grow = _result_following(c, 0.0)
    for ax in ("x", "y"):
        i = loop.COLUMNS.index(ax)
        grow.data[:, i] *= 1 + (t / 4.0) ** 4
    assert run_metrics(grow)["stability"] == "diverging"


@pytest.mark.slow
def test_a_circle_in_closed_loop_is_tracked_and_reported(run_cli):
    sc = load_scenario("circle")
    sc = replace(sc, options=replace(sc.options, feedforward=False))
    res = simulate(replace(sc, duration=12.0), controller="pid")
    x_ref = res.col("x_ref")
    want, *_ = sc.path.sample(res.t)
    assert np.array_equal(x_ref, want)                  # the table holds the path at every sample
    m = res.metrics()
    assert m["stability"] == "tracking" and m["ball_on_plate"]
    # without feedforward the loop lags the circle by most of a second: the error is a chord of it
    tr = m["tracking"]
    chord = 2 * 50.0 * math.sin(math.pi / 4.0 * tr["lag_s"])
    assert 0.3 < tr["lag_s"] < 1.5 and tr["rms_mm"] == pytest.approx(chord, rel=0.15)
    rc, out, err = run_cli("simulate", "circle", "--duration", "8", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert set(d["tracking"]) >= {"rms_mm", "max_mm", "lag_s", "window_s"} and d["path"].startswith("circle of radius 50")
    assert d["feedforward"] is True and "feedforward on" in run_cli("simulate", "circle", "--duration", "1")[1]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["circle", "figure8"])
def test_feedforward_from_the_plants_inverse_tracks_on_the_mechanism(name):
    # the mark: on the multibody plant (MuJoCo, not the model the feedforward inverts), with
    # the datasheet's motor friction, error RMS over the last two laps at most 1 mm, and at least 3
    # times less than without the feedforward
    sc = load_scenario(name)
    assert sc.options.feedforward and default_params().motor.friction_torque > 0
    off = replace(sc, options=replace(sc.options, feedforward=False))
    for c in ("pid", "lqr"):
        on_ = simulate(sc, plant="multibody", controller=c).metrics()
        off_ = simulate(off, plant="multibody", controller=c).metrics()
        assert on_["stability"] == "tracking" and on_["tracking"]["laps"] == pytest.approx(2.0)
        assert on_["tracking"]["rms_mm"] <= 1.0, (c, on_["tracking"])
        assert 3 * on_["tracking"]["rms_mm"] <= off_["tracking"]["rms_mm"], (c, on_["tracking"], off_["tracking"])


def test_the_feedforward_is_the_models_own_motion():
    # along a circle the state and voltage the feedforward takes satisfy the linear model's equations
    # (ż = A z + B V, row by row, derivatives by central differences): the θ̈ and i̇ rows exactly, the
    # ball's row to within the quasi-static θ's neglect of the zero dynamics (a pair at ±24 rad/s, far
    # above the path's 1.3 rad/s)
    from ballplate.plants.linearise import axis_model
    from ballplate.sim.feedforward import motion
    c = path_from_dict({"path": "circle", "radius": 0.04, "period": 5.0}, "r", REACH)
    ts = 1e-3
    t = np.arange(0, 10, ts)
    x, _, vx, _, ax, _ = c.sample(t)
    mod = axis_model(default_params(), axis="x")
    A, B = np.asarray(mod.A), np.asarray(mod.B)[:, 0]
    z = motion(A, B, x, vx, ax, ts)
    Z = np.column_stack([z["x"], z["v"], z["theta"], z["omega"], z["current"]])
    dZ = np.gradient(Z, ts, axis=0)
    res = dZ - Z @ A.T - np.outer(z["volt"], B)
    inner = slice(10, -10)    # central differences: not at the table's ends
    # (the 99th percentile: where the ramp ends the path's jerk steps, and θ̈ spikes for a sample)
    assert np.percentile(np.abs(res[inner, 1]), 99) < 0.01 * np.max(np.abs(ax))
    for row in (3, 4):
        assert np.max(np.abs(res[inner, row])) < 1e-6 * np.max(np.abs(dZ[inner, row])), row
    # the motor angle is the tilt the ball needs: ẍ = -b θ with b = 5 g d / (7 L) (eq. 21)
    from ballplate.models.ball import ball_plant_gain
    # (to 0.1 mrad: θ is smoothed over 20 ms, which shows where the ramp's jerk steps)
    assert np.allclose(z["theta"][inner], -ax[inner] / ball_plant_gain(default_params()), rtol=0.01, atol=1e-4)


def test_the_batch_measures_a_path_as_simulate_does():
    from ballplate.sim.loop import SUMMARY
    from ballplate.sim.runner import batch_simulate
    sc = replace(load_scenario("circle"), duration=14.0)
    for c in ("pid", "lqr"):
        for ff in (True, False):
            s = replace(sc, options=replace(sc.options, feedforward=ff))
            row = batch_simulate(s, controller=c)[0]
            tr = simulate(s, controller=c).metrics()["tracking"]
            assert row[SUMMARY.index("track_rms")] * 1e3 == pytest.approx(tr["rms_mm"], rel=1e-3, abs=1e-4), (c, ff)
            assert row[SUMMARY.index("track_max")] * 1e3 == pytest.approx(tr["max_mm"], rel=1e-3, abs=1e-4), (c, ff)
    step = batch_simulate(load_scenario("test1"), duration=2.0)[0]
    assert math.isnan(step[SUMMARY.index("track_rms")])      # a step has no tracking


def test_tune_by_tracking_on_a_path_and_only_there():
    from ballplate.tune import tune
    sc = replace(load_scenario("circle"), duration=12.0,
                 options=replace(load_scenario("circle").options, feedforward=False))
    r = tune(sc, controller="pid", cost="tracking", popsize=3, generations=2, seed=3)
    assert set(r.cost_terms) >= {"tracking", "ball fell"} and "not settled" not in r.cost_terms
    assert r.cost <= r.baseline_cost
    with pytest.raises(InputError, match="tracking is for a scenario with a path"):
        tune(load_scenario("test1"), cost="tracking")
    with pytest.raises(InputError, match="tracking is for a scenario with a path"):
        tune(sc, cost="settle")


def test_a_sweep_over_a_path_succeeds_by_being_tracked():
    from ballplate.sweep.core import success
    cols = {"fell": np.array([False, False, True, False]), "linkage_folded": np.array([False, True, False, False]),
            "settled": np.array([False, False, False, True]),
            "tracking_rms_mm": np.array([0.2, 0.3, np.nan, np.nan])}
    assert list(success(cols)) == [True, False, False, True]


def test_a_corner_asks_no_voltage_spike_of_the_feedforward():
    # a square's curvature jumps at each corner: the tilt it asks steps there; differentiated raw, the
    # step asked 12 V spikes and the ball hopped 20 times (pid and lqr); smoothed, none
    for c in ("pid", "lqr"):
        m = simulate(load_scenario("square"), controller=c).metrics()
        assert m["stability"] == "tracking" and m["hops"] == 0 and m["max_voltage_v"] < 2.0, (c, m["hops"])
        assert m["tracking"]["rms_mm"] < 0.5


def test_a_tuned_path_scenario_keeps_its_path(tmp_path):
    import tomllib

    from ballplate.tune import scenario_snippet
    for name in ("circle", "figure8", "square"):
        sc = load_scenario(name)
        again = scenario_from_dict(tomllib.loads(scenario_snippet(sc, "pid", (20.0, 1.0, 8.0))), "again")
        assert again.path == sc.path and again.gains.kp == 20.0 and again.options.feedforward
    f = tmp_path / "p.csv"
    f.write_text("0,0,0\n1,0.02,0.01\n3,0,0\n")
    (tmp_path / "s.toml").write_text('duration = 4.0\n[reference]\npath = "csv"\nfile = "p.csv"\n')
    sc = load_scenario(str(tmp_path / "s.toml"))
    again = scenario_from_dict(tomllib.loads(scenario_snippet(sc, "pid", (20.0, 1.0, 8.0))), "again")
    assert again.path.knots == sc.path.knots       # the file found from anywhere: its absolute path
