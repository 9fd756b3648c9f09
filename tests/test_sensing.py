"""The sensing chain of issue 24: touch-panel faults, the Kalman estimator, and (below) the rendered
camera with its detector and calibration. Truth: the discrete Riccati equation (scipy), the fault rates
as drawn, a known projection, and the closed loops on the paper's tests."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from ballplate.control import hardware, law
from ballplate.params import default_params
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario


def _ca_model(dt: float, q: float):
    f = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    qm = q * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2], [dt**3 / 6, dt**2 / 2, dt]])
    return f, qm


def test_the_kalman_filter_reaches_the_riccati_steady_state():
    dt, jerk, r = 1 / 30, 3.0, 5e-4
    f, qm = _ca_model(dt, jerk**2)
    h = np.array([[1.0, 0.0, 0.0]])
    p_prior = scipy.linalg.solve_discrete_are(f.T, h.T, qm, np.array([[r * r]]))   # the predicted covariance
    gain = p_prior @ h.T / (h @ p_prior @ h.T + r * r)
    xs, ps = np.zeros(3), np.diag([r * r, 0.25, 100.0])
    for _ in range(400):
        hardware.kalman_predict(xs, ps, dt, jerk**2)
        prior = ps.copy()
        hardware.kalman_update(xs, ps, 0.0, r * r)
    assert prior == pytest.approx(p_prior, rel=1e-6)
    assert ps == pytest.approx(p_prior - gain @ h @ p_prior, rel=1e-6)
    # and it follows a constant acceleration exactly (the model's own motion: no lag once converged)
    xs, ps = np.zeros(3), np.diag([r * r, 0.25, 100.0])
    for i in range(1, 300):
        hardware.kalman_predict(xs, ps, dt, jerk**2)
        hardware.kalman_update(xs, ps, 0.5 * 2.0 * (i * dt) ** 2, r * r)
    assert xs == pytest.approx([(299 * dt) ** 2, 2.0 * 299 * dt, 2.0], rel=1e-6)


def _record(p):
    rec = np.zeros(1, law.CONTROLLER_DTYPE)     # the sensor reads only its own fields of the record
    hardware.fill(rec, p)
    return rec[0]


def test_touch_faults_are_drawn_at_their_rates_per_seed():
    p = default_params().with_overrides({"sensor": {"touch_dropout": 0.05, "touch_spike": 0.01, "touch_bounce": 0.02,
                                                    "seed": 7}})
    c = _record(p)
    n = 40000
    xy = np.array([hardware._capture(c, f, 0.03, -0.02) for f in range(n)])
    missing = np.isnan(xy[:, 0])
    exact = ~missing & (xy[:, 0] == 0.03) & (xy[:, 1] == -0.02)
    on_the_way = ~missing & ~exact & (np.abs(xy[:, 1] + xy[:, 0] * 2 / 3) < 1e-15) & (np.abs(xy[:, 0]) <= 0.03)
    spike = ~missing & ~exact & ~on_the_way          # a spike lands on that segment with probability 0
    for got, rate in ((missing, 0.05), (spike, 0.01), (on_the_way, 0.02)):
        assert abs(got.mean() - rate) < 4 * math.sqrt(rate / n), (got.mean(), rate)    # binomial, four sigma
    assert np.all(np.abs(xy[spike]) <= 0.1) and np.std(xy[spike, 0]) > 0.05          # anywhere on the plate
    other = np.array([hardware._capture(_record(p.with_overrides({"sensor": {"seed": 8}})), f, 0.03, -0.02)
                      for f in range(200)])
    assert not np.array_equal(np.isnan(other[:, 0]), missing[:200])


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["pid", "mpc"])
def test_the_filtered_loop_keeps_the_ball_on_a_faulty_panel(controller):
    """5 % dropouts, 1 % spikes, 0.1 mm noise: with the Kalman filter the law keeps the ball on tests 1-3
    and settles test 1 (within the report's band). The raw loop's outcome is stated in the note (pid:
    a sustained oscillation; mpc: off the plate in test 3). The lqr is left out: it folds the linkage on
    test 1's push with an ideal sensor too."""
    base = default_params().with_overrides({"sensor": {"touch_dropout": 0.05, "touch_spike": 0.01,
                                                       "touch_noise": 1e-4, "seed": 1}})
    kal = base.with_overrides({"estimator": {"kind": "kalman"}})
    for name in ("test1", "test2", "test3"):
        m = simulate(load_scenario(name), params=kal, controller=controller).metrics()
        assert m["ball_on_plate"] and m["stability"] == "settled", (name, m["stability"])
        assert m["linkage_folded_at_s"] is None


def test_without_faults_or_estimator_the_sensor_is_unchanged():
    """The estimator off and no faults: the paper's test 1 is what it was (the fields default to off)."""
    sc = load_scenario("test1")
    p = default_params()
    a = simulate(sc, params=p, duration=3.0)
    b = simulate(sc, params=p.with_overrides({"sensor": {"touch_dropout": 0.0}, "estimator": {"kind": "none"}}),
                 duration=3.0)
    assert np.array_equal(a.data, b.data)
    k = simulate(sc, params=p.with_overrides({"estimator": {"kind": "kalman", "measurement": 1e-6}}), duration=3.0)
    assert not np.array_equal(a.data, k.data)
    assert np.max(np.abs(k.col("x") - a.col("x"))) < 5e-4      # an exact reading, barely filtered: the same run
