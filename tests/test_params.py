import math
import tomllib

import pytest

from ballplate.datasheet import (
    MOTOR_PRESETS,
    g_cm2_to_kg_m2,
    oz_in_per_krpm_to_nm_s_per_rad,
    oz_in_to_nm,
    v_per_krpm_to_v_s_per_rad,
)
from ballplate.errors import InputError
from ballplate.params import default_params, load_params, motor_preset, params_toml


def test_unit_conversions_by_hand():
    # 1 oz-in = 1/16 lbf * 1 in = (0.45359237/16 kg * 9.80665) * 0.0254 m
    assert oz_in_to_nm(1.0) == pytest.approx(0.45359237 / 16 * 9.80665 * 0.0254, rel=1e-12)
    # 1 V/KRPM: 1000 rpm = 104.7198 rad/s
    assert v_per_krpm_to_v_s_per_rad(1.0) == pytest.approx(60 / (2000 * math.pi), rel=1e-12)
    assert g_cm2_to_kg_m2(282.5) == pytest.approx(2.825e-5, rel=1e-12)
    assert oz_in_per_krpm_to_nm_s_per_rad(0.1) == pytest.approx(oz_in_to_nm(0.1) / (1000 * 2 * math.pi / 60))


# The datasheet's own SI rows (appendix): torque sensitivity Nm/A and back EMF V/rad/s, friction Nm
DATASHEET_SI = {
    "C23-L33-10": (0.0187, 0.0191), "C23-L33-20": (0.0300, 0.0301), "C23-L33-30": (0.0438, 0.0439),
    "C23-L33-40": (0.0724, 0.0726), "C23-L33-50": (0.1112, 0.1098), "C23-L40-10": (0.0342, 0.0342),
    "C23-L40-20": (0.0547, 0.0546), "C23-L40-30": (0.0847, 0.0842), "C23-L40-40": (0.1306, 0.1320),
    "C23-L40-50": (0.2030, 0.2026),
}


@pytest.mark.parametrize("name", MOTOR_PRESETS)
def test_presets_match_datasheet_si_rows(name):
    m = motor_preset(name)
    kt, kb = DATASHEET_SI[name]
    assert m.torque_constant == pytest.approx(kt, rel=6e-3)
    assert m.back_emf_constant == pytest.approx(kb, rel=6e-3)
    assert m.friction_torque == pytest.approx(0.02, abs=0.0015)
    # datasheet damping row: 0.001 Nm/KRPM
    assert m.viscous_damping * 1000 * 2 * math.pi / 60 == pytest.approx(0.001, rel=0.3)


def test_all_ten_windings():
    assert len(MOTOR_PRESETS) == 10


def test_table_ii_motor():
    m = default_params().motor
    assert m.name == "C23-L40-10"
    assert m.resistance == 0.7 and m.inductance == pytest.approx(0.5e-3)
    assert m.back_emf_constant == pytest.approx(0.0342, rel=1e-3)
    assert m.rotor_inertia == pytest.approx(282.5e-7)
    assert m.supply_voltage == 12.0


def test_datasheet_time_constants_follow_from_parameters():
    # the datasheet's electrical time constant L/R and mechanical JR/(Kt Kb) are derived columns
    m = motor_preset("C23-L40-10")
    assert m.inductance / m.resistance * 1e3 == pytest.approx(0.7143, rel=1e-3)
    assert m.rotor_inertia * m.resistance / (m.torque_constant * m.back_emf_constant) * 1e3 == pytest.approx(16.919, rel=2e-3)


def test_default_toml_round_trips(tmp_path):
    text = params_toml()
    tomllib.loads(text)
    f = tmp_path / "p.toml"
    f.write_text(text)
    assert load_params(f) == default_params()


def test_subset_override(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[ball]\nmass = 0.05\n[motor]\npreset = 'C23-L33-20'\n")
    p = load_params(f)
    assert p.ball.mass == 0.05 and p.ball.radius == 0.010
    assert p.motor.name == "C23-L33-20" and p.motor.resistance == 1.0


@pytest.mark.parametrize("body, field", [
    ("[ball]\nmass = -1\n", "ball.mass"),
    ("[ball]\nradius = 0\n", "ball.radius"),
    ("[platform]\nlever_arm = nan\n", "platform.lever_arm"),
    ("[motor]\nresistance = 'low'\n", "motor.resistance"),
    ("[ball]\nmas = 0.03\n", "ball.mas"),
    ("[bal]\nmass = 0.03\n", "[bal]"),
    ("[motor]\npreset = 'C99'\n", "motor.preset"),
    ("[linkage]\ndriving_link = 0.2\n", "linkage.driving_link"),
    ("[motor]\nviscous_damping = -1e-6\n", "motor.viscous_damping"),
    ("[ball]\nmass = true\n", "ball.mass"),
    ("[motor]\npreset = 'C23-L33-20'\nsupply_voltage = 'twelve'\n", "motor.supply_voltage"),
    ("[sensor]\nframe = 'camera'\n", "sensor.frame"),
])
def test_bad_params_refused(tmp_path, body, field):
    f = tmp_path / "bad.toml"
    f.write_text(body)
    with pytest.raises(InputError) as e:
        load_params(f)
    assert field in str(e.value) and "\n" not in str(e.value)


@pytest.mark.slow
def test_bad_params_cli(tmp_path, run_cli):
    f = tmp_path / "bad.toml"
    f.write_text("[ball]\nmass = -1\n")
    rc, out, err = run_cli("design", "--params", str(f))
    assert rc == 2 and out == ""
    assert err.startswith("ballplate: error: ball.mass") and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
    rc, out, err = run_cli("params", "--params", str(tmp_path / "missing.toml"))
    assert rc == 2 and "cannot read" in err
    f.write_text("not toml ===")
    rc, out, err = run_cli("design", "--params", str(f))
    assert rc == 2 and "not valid TOML" in err


@pytest.mark.slow
def test_params_command_prints_loadable_file(run_cli, tmp_path):
    rc, out, _ = run_cli("params")
    assert rc == 0 and "[motor]" in out and "[m]" in out
    f = tmp_path / "p.toml"
    f.write_text(out)
    assert load_params(f) == default_params()
