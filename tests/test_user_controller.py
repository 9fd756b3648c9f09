"""Your own controller (issue 21): any class with reset(m) and step(k, m, ref), run by simulate() and by
`ballplate simulate --controller module:Class`, through the same simulated sensors and driver."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest

from ballplate import default_params
from ballplate.design import Gains
from ballplate.errors import InputError
from ballplate.sim.controllers import design_controller
from ballplate.sim.runner import simulate
from ballplate.sim.scenario import load_scenario

# the paper's own compiled law, wrapped as a user's class: the loop around it must be the one the
# named controllers run in, so the two runs are the same to the last bit
MODULE = textwrap.dedent('''
    from ballplate import default_params
    from ballplate.control import ControllerOptions, law
    from ballplate.sim.controllers import design_controller

    class Wrapped:
        def __init__(self, name="paper", scale=1.0):
            p = default_params()
            opts = ControllerOptions(derivative="measurement", sample_time=0.001)
            self.c = design_controller(name, p, opts).records(opts, p)[0]
            self.cs = law.new_state()
            self.scale = scale
            self.refs = []

        def reset(self, m):
            law.controller_reset(self.cs, m.x, m.y, m.theta_x, m.theta_y)

        def step(self, k, m, ref):
            self.refs.append((ref.x, ref.vx, ref.ax))
            vx, vy, _, _ = law.controller_step(self.cs, self.c, m.x, m.y, m.theta_x, m.theta_y, ref.x, ref.y,
                                                law.NO_FEEDFORWARD)
            return self.scale * vx, self.scale * vy

    class NoStep:
        def reset(self, m):
            pass

    class Junk(Wrapped):
        def step(self, k, m, ref):
            return "volts"

    class Raises(Wrapped):
        def step(self, k, m, ref):
            if k > 5:
                raise ValueError("boom")
            return 0.0, 0.0
''')


@pytest.fixture(scope="module")
def user_module(tmp_path_factory):
    d = tmp_path_factory.mktemp("mine")
    (d / "mine.py").write_text(MODULE)
    sys.path.insert(0, str(d))
    import mine
    yield d, mine
    sys.path.remove(str(d))
    sys.modules.pop("mine", None)


@pytest.mark.slow
def test_a_users_class_runs_in_the_same_loop_as_the_named_laws(user_module):
    _, mine = user_module
    sc = replace(load_scenario("test1"), duration=11.0)      # the step and the first push
    want = simulate(sc, controller="paper", compiled=False)  # the generic loop with the compiled law
    got = simulate(sc, controller=mine.Wrapped())
    # the same arithmetic, compiled apart: rounding only (the fused loop contracts differently)
    assert np.max(np.abs(got.data[:, 1:3] - want.data[:, 1:3])) < 1e-12      # m
    assert np.max(np.abs(got.data - want.data)) < 1e-9                       # every column (V, rad, N)
    assert got.controller == "Wrapped" and got.gains is None
    m = got.metrics()
    assert m["stability"] == want.metrics()["stability"] and m["ball_on_plate"]


def test_the_sensors_and_the_driver_stand_between_the_plant_and_a_users_class(user_module):
    _, mine = user_module
    p = default_params().with_overrides({"sensor": {"touch_noise": 0.001}, "driver": {"dead_band": 0.5}})
    sc = replace(load_scenario("test1"), duration=2.0)
    want = simulate(sc, controller="paper", compiled=False, params=p)
    ctrl = mine.Wrapped()
    ctrl.c = design_controller("paper", p, sc.options).records(sc.options, p)[0]
    got = simulate(sc, controller=ctrl, params=p)
    ideal = simulate(sc, controller=mine.Wrapped())
    dev = lambda a, b: np.max(np.abs(a.data[:, 1:3] - b.data[:, 1:3]))   # noqa: E731
    # the noise and the dead band reached the class's run as they reach the law's (a rounding at the
    # dead band's edge can flip one sample: micrometres), and it is not the ideal sensors' run
    assert dev(got, want) < 2e-5 and dev(got, ideal) > 20 * dev(got, want)


def test_a_path_reaches_a_users_step_with_its_velocity_and_acceleration(user_module):
    _, mine = user_module
    sc = replace(load_scenario("circle"), duration=5.0)
    ctrl = mine.Wrapped("pid")
    simulate(sc, controller=ctrl)
    x, vx, ax = np.array(ctrl.refs).T
    t = np.arange(len(x)) * 1e-3
    px, _, pvx, _, pax, _ = sc.path.sample(t)
    assert np.allclose(x, px) and np.allclose(vx, pvx) and np.allclose(ax, pax) and np.abs(ax).max() > 0.1


def _cli(cwd, *args):
    r = subprocess.run([sys.executable, "-m", "ballplate.cli", *args], cwd=cwd, capture_output=True, text=True,
                       timeout=180)
    return r.returncode, r.stdout, r.stderr


@pytest.mark.slow
def test_the_cli_builds_a_users_class_with_its_parameters(user_module):
    d, mine = user_module
    (d / "half.toml").write_text("scale = 0.5\nname = 'paper'\n")
    rc, out, err = _cli(d, "simulate", "test1", "--controller", "mine:Wrapped", "--controller-params", "half.toml",
                        "--duration", "3", "--json")
    assert rc == 0, err
    m = json.loads(out)
    want = simulate(replace(load_scenario("test1"), duration=3.0), controller=mine.Wrapped(scale=0.5)).metrics()
    assert m["controller"] == "Wrapped" and m["axes"]["x"]["final_mm"] == pytest.approx(want["axes"]["x"]["final_mm"])


@pytest.mark.parametrize("args, says", [
    (["--controller", "nowhere:Thing"], "--controller: cannot import 'nowhere'"),
    (["--controller", "mine:Nope"], "--controller: 'mine' has no 'Nope'"),
    (["--controller", "mine:NoStep"], "--controller: NoStep has no step() method"),
    (["--controller", "mine:Wrapped", "--controller-params", "missing.toml"], "--controller-params"),
    (["--controller", "mine:Wrapped", "--gains", "1,2,3"], "--gains"),
    (["--controller", "paper", "--controller-params", "x.toml"], "--controller-params"),
    (["--controller", "mine:Junk"], "controller: Junk.step returned"),
    (["--controller", "mine:Raises"], "controller: Raises.step raised ValueError at sample 6: boom"),
    (["--controller", "mine:"], "--controller: expected package.module:ClassName"),
])
@pytest.mark.slow
def test_a_users_class_that_cannot_run_is_one_line(user_module, args, says):
    d, _ = user_module
    rc, out, err = _cli(d, "simulate", "test1", "--duration", "0.5", *args)
    assert rc == 2 and err.startswith(f"ballplate: error: {says}") and err.count("\n") == 1, err


@pytest.mark.slow
def test_paths_that_need_a_compiled_law_say_so(user_module, tmp_path):
    d, mine = user_module
    for args in (["export", "c", "--controller", "mine:Wrapped", "--out", str(tmp_path / "x")],
                 ["hmi", "--controller", "mine:Wrapped"], ["reproduce", "--controller", "mine:Wrapped"]):
        rc, out, err = _cli(d, *args)
        assert rc == 2 and err.count("\n") == 1 and "is a Python controller" in err, err
    with pytest.raises(InputError, match="is a Python controller; this runs compiled laws only"):
        design_controller("mine:Wrapped", default_params())
    with pytest.raises(InputError, match="gains"):
        simulate(load_scenario("test1"), controller=mine.Wrapped(), gains=Gains(1.0, 2.0, 3.0))


@pytest.mark.slow
def test_the_readmes_own_controller_does_what_the_readme_says(tmp_path):
    # the README's example class, run as the README says, with the numbers it states
    from pathlib import Path
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = readme.split("```python\n# mine.py\n", 1)[1].split("```", 1)[0]
    (tmp_path / "readme_mine.py").write_text(code)
    sys.path.insert(0, str(tmp_path))
    try:
        import readme_mine
        m = simulate(load_scenario("test1"), controller=readme_mine.BallPD()).metrics()
        assert m["stability"] == "linkage folded" and m["ball_on_plate"]
        assert m["axes"]["x"]["final_mm"] == pytest.approx(45.7, abs=0.1)          # "4.3 mm short"
        assert m["linkage_folded"]["angle_deg"] == pytest.approx(66.1, abs=0.1)
        tr = simulate(load_scenario("circle"), controller=readme_mine.BallPD()).metrics()["tracking"]
        assert tr["rms_mm"] == pytest.approx(9.5, abs=0.05)
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("readme_mine", None)
