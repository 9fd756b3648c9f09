"""The laws are a registry: a law from outside ballplate (``tests/plugins/bp_fixture_pd.py``, named in
``$BALLPLATE_LAWS`` and nowhere else) runs through simulate, the batch, the HMI and the Gymnasium
environment, and ``export c`` refuses it in one line because it brings no C."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ballplate.control import law

# slow: a plug-in law changes the registry, so its subprocess recompiles the loops (about 40 s cold)
pytestmark = pytest.mark.slow

PLUGINS = Path(__file__).parent / "plugins"

_SCRIPT = r"""
import json, math
import numpy as np
from ballplate.control import law
from ballplate.sim.controllers import CONTROLLER_NAMES, design_controller
from ballplate.sim.runner import simulate, batch_simulate
from ballplate.sim.scenario import load_scenario
from ballplate.hmi.live import LiveSim
from ballplate.gym.policy import evaluate_policy

out = {"laws": list(law.LAWS), "controllers": list(CONTROLLER_NAMES)}
sc = load_scenario("test1")
m = simulate(sc, controller="pdfix", duration=8.0).metrics()
out["simulate"] = {"on": m["ball_on_plate"], "settle": m["axes"]["x"]["settling_time_s"],
                   "err": m["axes"]["x"]["steady_state_error_mm"]}
from ballplate.sim.loop import SUMMARY
b = batch_simulate(sc, controller="pdfix", duration=8.0)[0]
out["batch"] = {"settle": float(b[SUMMARY.index("settling_x")]), "fell": float(b[SUMMARY.index("fell_at")])}
sim = LiveSim(controller="pdfix", x_ref=0.03)
sim.step(3000)
st = sim.state()
out["hmi"] = {"controller": st["controller"], "x": sim.m.x, "on": st["ball_on_plate"]}
g = evaluate_policy("pdfix", "test1", plant="nonlinear", max_episode_seconds=8.0)
out["gym"] = {"on": g["ball_on_plate"], "end": g["end"]["error_mm"], "controller": g["controller"]}
ga = evaluate_policy("pdfix", "test1", plant="nonlinear", action="motor_angle", max_episode_seconds=8.0)
out["gym_angle"] = {"on": ga["ball_on_plate"], "end": ga["end"]["error_mm"]}
print(json.dumps(out))
"""


def _env():
    env = dict(os.environ)
    env["BALLPLATE_LAWS"] = "bp_fixture_pd"
    env["PYTHONPATH"] = os.pathsep.join([str(PLUGINS), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


@pytest.fixture(scope="module")
def plugged():
    r = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, env=_env(), timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_a_law_registers_by_its_module_alone(plugged):
    assert plugged["laws"] == [lw.name for lw in law.BUILTIN] + ["pdfix"]
    assert "pdfix" in plugged["controllers"]
    # ... and only there: this process, without the variable, has the built-ins
    assert list(law.LAWS) == [lw.name for lw in law.BUILTIN] == ["cascade", "lqr", "mpc"]


def test_the_plugged_law_balances_in_simulate_and_the_batch_agrees(plugged):
    s, b = plugged["simulate"], plugged["batch"]
    assert s["on"] and s["settle"] is not None and s["settle"] < 4.0, s
    assert math.isnan(b["fell"]) and b["settle"] == pytest.approx(s["settle"], abs=2e-3)


def test_the_plugged_law_runs_in_the_hmi_and_the_gym(plugged):
    h = plugged["hmi"]
    assert h["controller"] == "pdfix" and h["on"] and abs(h["x"] - 0.03) < 0.005, h   # 3 s after a 30 mm reference
    assert plugged["gym"]["on"] and plugged["gym"]["end"] < 3.0 and plugged["gym"]["controller"] == "pdfix"
    assert plugged["gym_angle"]["on"] and plugged["gym_angle"]["end"] < 3.0


def test_export_refuses_a_law_without_c_in_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ballplate.cli", "export", "c", "--controller", "pdfix", "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, env=_env(), timeout=300)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert "pdfix law has no C code" in r.stderr and not (tmp_path / "out").exists()


def test_the_plugged_controller_is_listed_with_its_numbers():
    r = subprocess.run([sys.executable, "-m", "ballplate.cli", "controllers"], capture_output=True, text=True,
                       env=_env(), timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "pdfix" in r.stdout and "law pdfix: pdfix_kp 16.5, pdfix_kd 7.8" in r.stdout


def test_a_plugin_that_is_not_a_law_is_one_line():
    env = _env()
    env["BALLPLATE_LAWS"] = "json"      # a module without LAW
    r = subprocess.run([sys.executable, "-m", "ballplate.cli", "simulate", "test1"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1 and "BALLPLATE_LAWS: json has no LAW" in r.stderr


def test_each_law_owns_its_named_memory():
    cs = law.new_state()
    assert set(law.STATE_DTYPE.names) == {"cascade", "lqr", "mpc", "sensor"}
    assert law.STATE_DTYPE["cascade"].names == ("integral", "previous", "filtered", "last_output")
    assert law.STATE_DTYPE["lqr"].names == ("est", "zint")
    rec = np.zeros(1, law.CONTROLLER_DTYPE)[0]
    rec["law"], rec["sample_time"], rec["max_voltage"] = law.code("lqr"), 1e-3, 12.0
    law.controller_reset(cs, 0.01, -0.02, 0.1, 0.2)
    assert cs["lqr"]["est"][0, 0] == 0.01 and cs["lqr"]["est"][1, 2] == 0.2
    assert cs["cascade"]["previous"][0] == -0.01 and cs["sensor"]["start"][1] == -0.02


def test_an_unknown_law_code_diverges_rather_than_runs_another_law():
    # the generated C once picked its law with `law > 0.5`: a third law ran the LQR's code
    rec = np.zeros(1, law.CONTROLLER_DTYPE)[0]
    rec["law"], rec["sample_time"], rec["max_voltage"] = float(len(law.LAWS)), 1e-3, 12.0
    cs = law.new_state()
    law.controller_reset(cs, 0.0, 0.0, 0.0, 0.0)
    vx, vy, _, _ = law.controller_step(cs, rec, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, law.NO_FEEDFORWARD)
    assert math.isnan(vx) and math.isnan(vy)


@pytest.mark.parametrize("controller, own, foreign", [("paper", "bp_pid(", "bp_lqr_axis("),
                                                      ("lqr", "bp_lqr_axis(", "bp_pid(")])
def test_the_exported_c_is_the_records_law_alone(controller, own, foreign):
    from ballplate.export.ccode import make_record, render
    rec, design = make_record(controller)
    files = render(rec[0], {"controller": controller, "params_source": "defaults", "ballplate_version": "t",
                            "date": "d", "design": design})
    c = files["ballplate_ctrl.c"]
    assert own in c and foreign not in c and "P->law" not in c
    assert json.loads(files["controller.json"])["law"] == law.name_of(rec[0])


def test_no_law_is_told_by_its_name_outside_its_module_and_the_registry():
    # a third law must not fall into another's branch: no `== "lqr"` (or "cascade") in the code that
    # dispatches, exports, sweeps or draws; the laws' modules and the registries may name themselves
    import re
    root = Path(__file__).parents[1] / "src" / "ballplate"
    own = {"control/law.py", "control/pid.py", "control/lqr.py", "control/mpc.py", "control/lawspec.py",
           "sim/controllers.py"}
    pattern = re.compile(r"""[=!]=\s*["'](lqr|cascade|mpc)["']|["'](lqr|cascade|mpc)["']\s*[=!]=|"""
                         r"""\bin\s*\(\s*["'](lqr|cascade|mpc)["']""")
    found = [f"{f.relative_to(root)}:{i}" for f in root.rglob("*.py") if str(f.relative_to(root)) not in own
             for i, line in enumerate(f.read_text().splitlines(), 1) if pattern.search(line)]
    assert found == []
