"""The figures show the run they are drawn from: each curve is the record's column in the axis's unit
(mm, degrees, volts, against time in s), the pushes are shaded where they act, and the PNG written is a
plot of the size it was drawn at. Checked on the figure objects themselves, not on the file's size."""

from pathlib import Path

import numpy as np
import pytest
from images import assert_png

from ballplate.report import figures
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    saved = {}
    keep = figures._save
    mp = pytest.MonkeyPatch()
    mp.setattr(figures, "_save", lambda fig, path: (saved.__setitem__(Path(path).name, fig), keep(fig, path))[1])
    try:
        res = simulate(load_scenario("test1"), plant="nonlinear", duration=16.0)   # two of its three pushes
        paths = figures.simulation_figures(res, out)
    finally:
        mp.undo()
    return res, saved, paths


def _has_curve(ax, x, y, tol=1e-9):
    return any(len(ln.get_xdata()) == len(x) and np.allclose(ln.get_xdata(), x, atol=tol)
               and np.allclose(ln.get_ydata(), y, atol=tol) for ln in ax.get_lines())


def test_position_is_the_ball_in_mm_against_time_with_the_pushes_shaded(drawn):
    res, saved, _ = drawn
    axs = saved["position.png"].axes
    t = res.t
    for ax, axis in zip(axs, ("x", "y")):
        assert ax.get_ylabel() == f"{axis} [mm]"
        assert _has_curve(ax, t, res.col(axis) * 1e3)
        assert _has_curve(ax, t, res.col(f"{axis}_ref") * 1e3)
        spans = [p.get_x() for p in ax.patches]      # axvspan: a rectangle from the push's start
        want = [p.t for p in res.scenario.pushes if p.t <= t[-1]]
        assert want and spans == pytest.approx(want)
    assert axs[-1].get_xlabel() == "time [s]"


def test_motor_and_voltage_are_the_records_in_degrees_and_volts(drawn):
    res, saved, _ = drawn
    (ax,) = saved["motor.png"].axes
    for axis in ("x", "y"):
        assert _has_curve(ax, res.t, np.degrees(res.col(f"theta_{axis}")))
        assert _has_curve(ax, res.t, np.degrees(res.col(f"alpha_{axis}")))
    (ax,) = saved["voltage.png"].axes
    assert ax.get_ylabel() == "motor voltage [V]"
    assert _has_curve(ax, res.t, res.col("volt_x")) and _has_curve(ax, res.t, res.col("volt_y"))


def test_the_path_is_the_ball_seen_from_above_on_the_plate(drawn):
    res, saved, _ = drawn
    ax = saved["path.png"].axes[0]
    assert _has_curve(ax, res.col("x") * 1e3, res.col("y") * 1e3)
    (plate,) = [p for p in ax.patches if p.get_width() > 0]
    assert plate.get_width() == pytest.approx(200.0) and plate.get_height() == pytest.approx(200.0)   # mm


def test_the_written_pngs_are_plots_of_their_drawn_size(drawn):
    _, saved, paths = drawn
    assert sorted(p.name for p in paths) == sorted(saved)
    for p in paths:
        w, h = saved[p.name].get_size_inches() * figures.DPI
        assert_png(p, size=(round(w), round(h)))
