"""The coupled-plant linear analysis, checked against the limits it must reduce to and against the
multibody plant's behaviour."""

from dataclasses import replace

import numpy as np
import pytest

from ballplate.control import CascadeGains
from ballplate.coupling import cascade_max_real_part, coupled_axis_plant, tilt_zeros
from ballplate.design import Gains, design_cascade
from ballplate.params import default_params
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario

P = default_params()
G = CascadeGains.designed(P)


@pytest.mark.slow
def test_coupled_plant_reduces_to_eq4_at_low_frequency():
    # with the motor held (θ input through the states), the ball's DC behaviour is eq. (4): ẍ = -(5gd/7L) θ
    plant = coupled_axis_plant(P, sensor="platform")
    a = plant.A
    assert a[1, 2] == pytest.approx(-design_cascade(P)["plant_gain"], rel=0.02)


def test_tilt_zeros_by_hand():
    m, r, h = 0.032882, 0.01, 0.01 + P.platform.pivot_depth
    assert tilt_zeros(P) == pytest.approx(np.sqrt(m * 9.80665 / (m * h + 0.4 * m * r)), rel=1e-9)


def test_world_sensor_keeps_the_designed_poles():
    # the outer loop's dominant pair is designed at -1.143 (eq. 32); measured in world axes it stays there
    assert cascade_max_real_part(G.outer, G.inner, P, sensor="world") == pytest.approx(-1.1429, abs=0.02)
    assert 0 < cascade_max_real_part(Gains(16.49, 17.6, 0.6), G.inner, P, sensor="world") < 0.05  # test 5


def test_platform_sensor_destabilises_the_ideal_derivative():
    assert cascade_max_real_part(G.outer, G.inner, P, sensor="platform") > 1.0
    # a filtered outer derivative restores stability
    assert cascade_max_real_part(G.outer, G.inner, P, sensor="platform", outer_filter_n=8.0) < 0


@pytest.mark.slow
def test_analysis_predicts_the_multibody_plant():
    sc = load_scenario("test1").without_pushes()
    platform = replace(P, sensor=replace(P.sensor, frame="platform"))
    bad = simulate(sc, plant="multibody", params=platform, duration=6.0)
    good = simulate(sc, plant="multibody", params=P, duration=6.0)
    assert bad.fell_at is not None
    assert good.fell_at is None and abs(good.col("x")[-1] - 0.05) < 1e-3
