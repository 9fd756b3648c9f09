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
