"""Bad input anywhere: one line naming the field, exit code 2, no traceback, nothing half-written."""

import socket

import pytest

from ballplate.cli import main

SCENARIO = """name = "s"
duration = {duration}
[[reference]]
t = 0.0
x = 0.02
y = 0.0
{extra}
"""


def _run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    # the first run after an install or an edit notes that it compiles, before it runs: that line says
    # what the cache held, not what the input was
    err = "".join(line for line in err.splitlines(keepends=True) if not line.startswith("ballplate: compiling "))
    return rc, out, err


def _refused(capsys, field, *argv):
    rc, out, err = _run(capsys, *argv)
    assert rc == 2, (rc, out, err)
    assert err.startswith("ballplate: error: ") and len(err.strip().splitlines()) == 1, err
    assert field in err, err
    assert "Traceback" not in err
    return err


def _scenario(tmp_path, duration="1.0", extra=""):
    f = tmp_path / "s.toml"
    f.write_text(SCENARIO.format(duration=duration, extra=extra))
    return str(f)


def test_huge_integers_are_refused(tmp_path, capsys):
    _refused(capsys, "duration", "simulate", _scenario(tmp_path, duration=str(10**400)))
    p = tmp_path / "p.toml"
    p.write_text(f"[ball]\nmass = {10**400}\n")
    err = _refused(capsys, "ball.mass", "design", "--params", str(p))
    assert len(err) < 200          # the 400 digits are not echoed back


def test_a_push_that_is_not_a_table(tmp_path, capsys):
    _refused(capsys, "push", "simulate", _scenario(tmp_path, extra="push = 5"))


def test_binary_files(tmp_path, capsys):
    b = tmp_path / "bin.toml"
    b.write_bytes(bytes(range(256)) * 4)
    _refused(capsys, "scenario", "simulate", str(b))
    _refused(capsys, "--params", "design", "--params", str(b))


def test_runs_beyond_the_budget_are_refused_up_front(tmp_path, capsys):
    _refused(capsys, "sample_time", "simulate", _scenario(tmp_path, extra="[controller]\nsample_time = 1e-9"))
    err = _refused(capsys, "duration", "simulate", "test1", "--duration", "3600", "--sample-time", "1e-5")
    assert "360,000,000 samples" in err


@pytest.mark.parametrize("target", ["/proc/x", "/dev/full/x", "FILE"])
def test_unwritable_out_is_refused_before_the_run(tmp_path, capsys, target):
    if target == "FILE":
        target = str(tmp_path / "a_file")
        (tmp_path / "a_file").write_text("keep me")
    _refused(capsys, "--out", "simulate", "test1", "--duration", "0.2", "--out", target)


def test_nothing_half_written(tmp_path, capsys):
    out = tmp_path / "out"
    (out / "metrics.json").mkdir(parents=True)      # a folder where a file must go
    _refused(capsys, "metrics.json", "simulate", "test1", "--duration", "0.3", "--out", str(out))
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json"]     # no timeseries.csv or figures
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".ballplate-")]   # no staging left
    # and the same command into a fresh folder writes everything
    rc, _, _ = _run(capsys, "simulate", "test1", "--duration", "0.3", "--out", str(tmp_path / "good"))
    assert rc == 0 and {"timeseries.csv", "metrics.json", "position.png"} <= {p.name for p in (tmp_path / "good").iterdir()}


def test_hmi_on_a_busy_port(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        rc, out, err = _run(capsys, "hmi", "--port", str(port))
    assert rc == 2 and out == "" and "--port" in err and len(err.strip().splitlines()) == 1


# --- found by a reviewer trying to break it ---------------------------------------------------------
def test_a_push_at_the_very_start_runs(tmp_path, capsys):
    f = _scenario(tmp_path, extra="[[push]]\nt = 0.0\nduration = 0.1\nfx = 0.1\nfy = 0.0")
    rc, out, err = _run(capsys, "simulate", f, "--json")
    assert rc == 0, err
    import json
    m = json.loads(out)
    assert m["axes"]["x"]["settling_time_s"] is None


def test_metrics_do_not_depend_on_record_every(tmp_path, capsys):
    import json
    rc, a, _ = _run(capsys, "simulate", "test1", "--duration", "5", "--json")
    rc2, b, _ = _run(capsys, "simulate", "test1", "--duration", "5", "--json", "--record-every", "500",
                     "--out", str(tmp_path / "o"))
    assert rc == rc2 == 0 and json.loads(a)["axes"] == json.loads(b)["axes"]
    assert len((tmp_path / "o" / "timeseries.csv").read_text().splitlines()) == 1 + 11


@pytest.mark.parametrize("argv, field", [
    (["design", "--inner-ts", "1e-300"], "--inner-ts"),
    (["design", "--inner-ts", "1e300"], "--inner-ts"),
    (["design", "--pole-factor", "1e300"], "--pole-factor"),
    (["simulate", "test1", "--plant", "multibody", "--video", ".mp4"], "--video"),
    (["simulate", "test1", "--duration", "1", "--record-every", "99999999999999999999999"], "--record-every"),
    (["simulate", "test1", "--gains", ""], "--gains"),
    (["simulate", "test1", "--out", ""], "--out"),
    (["simulate", "test1", "--gains", "5000,0,0"], "--gains"),
    (["simulate", "test1", "--duration", "1e-9"], "--duration"),
    (["params", "--params", "/dev/zero"], "--params"),
])
def test_more_bad_flags(capsys, argv, field):
    _refused(capsys, field, *argv)


@pytest.mark.parametrize("body, field", [
    ("[linkage]\ncoupler = 1e300\n", "linkage.coupler"),
    ("[linkage]\ndriving_link_mass = 1e-20\n", "linkage.driving_link_mass"),
    ("[motor]\ninductance = 1e-300\n", "motor.inductance"),
    ("[environment]\ngravity = 1e300\n", "environment.gravity"),
    ("[ball]\nmass = " + "9" * 5000 + "\n", "--params"),
])
def test_params_out_of_any_sensible_range(tmp_path, capsys, body, field):
    f = tmp_path / "p.toml"
    f.write_text(body)
    _refused(capsys, field, "params", "--params", str(f))


def test_a_description_that_is_not_text(tmp_path, capsys):
    f = tmp_path / "d.toml"
    f.write_text("description = [1]\n" + SCENARIO.format(duration="1.0", extra=""))
    err = _refused(capsys, "d.description", "simulate", str(f))
    assert "expected a string" in err


@pytest.mark.parametrize("extra, field", [
    ("[[push]]\nt = 1.0\nduration = 1e-12\nfx = 0.1", "push[0].duration"),
    ("[[push]]\nduration = 0.1\nfx = 0.1", "push[0].t"),
])
def test_more_bad_scenarios(tmp_path, capsys, extra, field):
    _refused(capsys, field, "simulate", _scenario(tmp_path, extra=extra))


def test_a_video_that_cannot_be_written_leaves_nothing(tmp_path, capsys):
    (tmp_path / "v.mp4").mkdir()
    _refused(capsys, "--video", "simulate", "test1", "--plant", "multibody", "--duration", "0.2",
             "--video", str(tmp_path / "v.mp4"), "--out", str(tmp_path / "out"))
    assert not (tmp_path / "out").exists()
