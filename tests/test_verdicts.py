"""Verdicts say what was measured (issue 28): the linkage's fold is an event every path reports, a sweep
counts only steps settled with a margin, a tune names its penalties; and the holes found are closed
(the HIL bridge with no controller, the HMI's token, framing and repeated headers, the inputs that
raised tracebacks)."""

from __future__ import annotations

import asyncio
import json
import math

import numpy as np
import pytest

from ballplate import default_params
from ballplate.errors import InputError
from ballplate.models.linkage import LinkageGeometry
from ballplate.sim import loop
from ballplate.sim.runner import SimResult, simulate
from ballplate.sim.scenario import load_scenario, scenario_from_dict
from ballplate.sim.verdict import SETTLE_MARGIN, fold_angle, folded_runs, run_metrics, settled_in_window


# --- the linkage's fold --------------------------------------------------------------------------
def _fold_by_hand(p) -> float:
    """Independent truth: the first motor angle where the plate's angle stops growing with it
    (dα/dθ = 0, by central differences of the exact four-bar), found by bisection."""
    g = LinkageGeometry.from_params(p)
    slope = lambda th: float(g.platform_angle(th + 1e-6) - g.platform_angle(th - 1e-6))  # noqa: E731
    lo, hi = 0.1, 1.6
    assert slope(lo) > 0 > slope(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if slope(mid) > 0 else (lo, mid)
    return lo


def test_the_fold_angle_is_where_the_plate_stops_following_the_motor():
    p = default_params()
    assert fold_angle(p) == pytest.approx(_fold_by_hand(p), abs=1e-6)
    assert math.degrees(fold_angle(p)) == pytest.approx(65.8, abs=0.05)      # Table I, as the README says
    longer = p.with_overrides({"linkage": {"coupler": 0.040}})
    assert fold_angle(longer) == pytest.approx(_fold_by_hand(longer), abs=1e-6)


def _result_with_motor_angles(theta_x, p=None) -> SimResult:
    sc = load_scenario("test1")
    n = len(theta_x)
    data = np.zeros((n, len(loop.COLUMNS)))
    data[:, loop.COLUMNS.index("t")] = np.arange(n) * 1e-3
    data[:, loop.COLUMNS.index("theta_x")] = theta_x
    base = simulate(sc, duration=0.01)
    return SimResult(sc, "nonlinear", data, None, None, base.gains, base.options, "paper", p)


def test_a_motor_past_the_fold_is_an_event_and_the_verdict_names_it():
    p = default_params()
    fa = fold_angle(p)
    th = np.linspace(0.0, fa * 1.01, 1001)      # crosses the fold at the 991st sample
    m = run_metrics(_result_with_motor_angles(th, p))
    first = int(np.argmax(np.abs(th) >= fa))
    assert m["linkage_folded_at_s"] == pytest.approx(first * 1e-3)
    assert m["linkage_folded"]["motor"] == "x" and m["stability"] == "linkage folded" and not m["stable"]
    m = run_metrics(_result_with_motor_angles(np.linspace(0.0, fa * 0.99, 1001), p))
    assert m["linkage_folded_at_s"] is None and "linkage_folded" not in m


@pytest.mark.slow
def test_lqr_on_the_mechanism_says_it_folded(run_cli):
    """The issue's case: lqr drives a motor to 66.2 deg on test 1 (multibody), past the 65.8 deg fold."""
    rc, out, err = run_cli("simulate", "test1", "--plant", "multibody", "--controller", "lqr", "--json", timeout=300)
    assert rc == 0, err
    m = json.loads(out)
    assert (m["linkage_folded_at_s"] is not None) == (m["max_motor_angle_deg"] >= m["fold_angle_deg"])
    if m["linkage_folded_at_s"] is not None:
        assert m["stability"] == "linkage folded" and not m["stable"]


def test_the_batch_counts_a_fold_from_each_runs_own_geometry():
    p = default_params()
    short = p.with_overrides({"linkage": {"coupler": 0.040}})
    s = np.full((2, len(loop.SUMMARY)), np.nan)
    th = loop.SUMMARY.index("max_motor_angle")
    s[:, th] = 0.5 * (fold_angle(p) + fold_angle(short))      # between the two fold angles
    got = folded_runs(s, [p, short])
    assert list(got) == [fold_angle(p) <= s[0, th], fold_angle(short) <= s[1, th]]
    assert got[0] != got[1]


# --- settled, with a margin ------------------------------------------------------------------------
def test_a_step_that_enters_its_band_at_the_windows_end_is_not_settled():
    st = np.array([2.0, 10.0 - SETTLE_MARGIN, 10.0 - SETTLE_MARGIN + 0.01, 9.98, np.nan])
    assert list(settled_in_window(st, 10.0)) == [True, True, False, False, False]


def _step_entering_its_band_at(t_in: float) -> SimResult:
    """test 1's window (its first push at 10 s) with x ramping to its reference, reaching it at ``t_in``."""
    sc = load_scenario("test1")
    t = np.arange(0.0, 12.0, 1e-3)
    ref = 0.05
    data = np.zeros((len(t), len(loop.COLUMNS)))
    data[:, loop.COLUMNS.index("t")] = t
    for c in ("x", "y"):
        data[:, loop.COLUMNS.index(f"{c}_ref")] = ref
        data[:, loop.COLUMNS.index(c)] = ref * np.minimum(t / t_in, 1.0)
    data[:, loop.COLUMNS.index("normal_force")] = 0.5
    base = simulate(sc, duration=0.01)
    return SimResult(sc, "nonlinear", data, None, None, base.gains, base.options, "paper", None)


def test_a_run_whose_step_enters_its_band_near_the_push_has_no_settling_time():
    # the report's friction table showed "10.00 / 10.00": a settling time taken at the window's end
    assert load_scenario("test1").first_event_after_start == pytest.approx(10.0)
    early = run_metrics(_step_entering_its_band_at(3.0))["axes"]["x"]
    late = run_metrics(_step_entering_its_band_at(9.5))["axes"]["x"]
    band_in = lambda t_in: t_in * (1 - 0.02)   # noqa: E731  (2 % of 50 mm is 1 mm: the band's floor)
    assert early["settled"] and early["settling_time_s"] == pytest.approx(band_in(3.0), abs=2e-3)
    assert not late["settled"] and late["settling_time_s"] is None
    assert late["last_entered_band_s"] == pytest.approx(band_in(9.5), abs=2e-3)


def test_sweep_success_needs_the_margin_and_no_fold():
    from ballplate.sweep.core import success
    cols = {"fell": np.array([False, False, False, True]),
            "linkage_folded": np.array([False, False, True, False]),
            "settled": np.array([True, False, True, True])}
    assert list(success(cols)) == [True, False, False, False]


def test_a_grid_is_drawn_at_the_values_that_were_run():
    from ballplate.sweep.report import success_by_value
    x = np.repeat([4.0, 7.831], 50)
    ok = np.r_[np.ones(50, bool), np.zeros(50, bool)]
    where, rate = success_by_value(x, ok)
    assert list(where) == [4.0, 7.831] and list(rate) == [100.0, 0.0]
    # a draw: each bin at the median of its own runs, so every point lies among values that ran
    x = np.random.default_rng(0).uniform(0.0, 1.0, 1000)
    where, rate = success_by_value(x, x < 0.5)
    assert len(where) == 12 and all(np.min(np.abs(x - w)) < 1e-2 for w in where)


def test_tune_names_every_part_of_its_cost():
    from ballplate.tune import PENALTY, cost_terms, costs
    sc = load_scenario("test1")
    q = {"settle": np.array([1.4, 1.4, 9.99]), "overshoot": np.array([0.0, 0.0, 0.0]),
         "itae": np.zeros(3), "push_peak": np.zeros(3), "fell": np.array([False, False, False]),
         "max_angle": np.array([0.5, 0.5, 0.5]), "folded": np.array([False, True, False])}
    kw = dict(max_overshoot_pct=5.0, max_angle=0.45, push_limit=None)
    terms = cost_terms(q, sc, "settle", **kw)
    assert np.allclose(sum(terms.values()), costs(q, sc, "settle", **kw))
    angle = next(k for k in terms if k.startswith("motor angle past"))
    assert terms[angle][0] == pytest.approx(PENALTY * 0.05 / 0.45) and "25.8" in angle
    assert terms["linkage folded"][1] == PENALTY * 10.0 and terms["linkage folded"][0] == 0.0
    assert terms["not settled"][2] == PENALTY        # entered its band 10 ms before the first push


# --- holes -----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_hil_with_no_controller_answers_in_json_and_says_so(run_cli):
    rc, out, err = run_cli("hil", "--udp", "127.0.0.1:9", "--duration", "0.3", "--json")
    assert rc == 1 and "Traceback" not in err and "no controller answered" in err
    assert json.loads(out)["hil"]["missing_frames"] == 301


def test_sweep_specs_that_raised_are_refused_in_one_line():
    from ballplate.sweep.spec import spec_from_dict
    grid = {"dist": "grid", "values": [float(i) for i in range(10_000)]}
    with pytest.raises(InputError, match="runs"):
        spec_from_dict({"vary": {"gains.kp": grid, "gains.kd": dict(grid)}})
    with pytest.raises(InputError, match="high - low must be a finite number"):
        spec_from_dict({"vary": {"gains.kp": {"dist": "uniform", "low": -1e308, "high": 1e308}}})


@pytest.mark.parametrize("args, field", [
    (("--hil-only", "--hil-seconds", "nan"), "--hil-seconds"),
    (("--hmi-seconds", "nan"), "--hmi-seconds"),
    (("--batch-runs", str(10**400)), "--batch-runs"),
])
@pytest.mark.slow
def test_bench_refuses_what_it_cannot_run(run_cli, args, field):
    rc, out, err = run_cli("bench", *args)
    assert rc == 2 and err.startswith(f"ballplate: error: {field}") and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("bad", [0.0, float("nan")])
def test_an_export_with_no_usable_sample_time_is_refused(tmp_path, bad):
    from ballplate.control import law
    from ballplate.export.ccode import exported
    from ballplate.export.sil import record_from_manifest
    fields = {n: np.zeros(law.CONTROLLER_DTYPE[n].shape).tolist() for n in exported("cascade")}
    fields["sample_time"] = bad
    with pytest.raises(InputError, match="sample_time must be from 0.0001 to 0.05 s"):
        record_from_manifest({"law": "cascade", "record": fields})
    fields["sample_time"] = 1e-3
    assert record_from_manifest({"law": "cascade", "record": fields})[0]["sample_time"] == 1e-3


# --- the HMI's guard, at the ASGI level -----------------------------------------------------------
TOKEN = "s3cret-token-for-the-test"


def _ask(path="/", *, query=b"", headers=(), token=TOKEN, method="GET", pages_open=None):
    from ballplate.hmi.guard import Guard
    seen = {}

    async def app(scope, receive, send):
        seen["app"] = True
        seen["query"] = scope["query_string"]
        await send({"type": "http.response.start", "status": 200, "headers": [(b"content-type", b"text/html")]})
        await send({"type": "http.response.body", "body": b"page"})

    sent = []

    async def send(msg):
        sent.append(msg)

    async def receive():
        return {"type": "http.request", "body": b"", "more_body": False}

    scope = {"type": "http", "method": method, "path": path, "query_string": query,
             "headers": [(b"host", b"127.0.0.1:8080"), *headers]}
    asyncio.run(Guard(app, allowed_hosts={"127.0.0.1", "localhost"}, token=token,
                      pages_open=pages_open)(scope, receive, send))
    start = next(m for m in sent if m["type"] == "http.response.start")
    _ask.seen = seen
    return start["status"], {k.decode(): v.decode() for k, v in start["headers"]}, seen.get("app", False)


def test_a_token_of_any_text_is_refused_not_a_crash():
    for q in ("token=%C3%A9", "token=%E2%80%A6%F0%9F%98%80", "token=%FF"):
        status, _, reached = _ask("/api/state", query=q.encode())
        assert status == 401 and not reached


def test_every_answer_forbids_framing():
    for kw in ({"headers": [(b"authorization", f"Bearer {TOKEN}".encode())]}, {}):   # let in, and refused
        _, h, _ = _ask("/api/state", **kw)
        assert h["x-frame-options"] == "DENY" and "frame-ancestors 'none'" in h["content-security-policy"]


def test_what_is_behind_the_guard_never_sees_the_token():
    # NiceGUI logged a 404 with its whole URL, the token in it
    status, _, reached = _ask("/nope", query=f"a=1&token={TOKEN}&b=token".encode())
    assert status == 200 and reached and _ask.seen["query"] == b"a=1&b=token"


def test_no_more_pages_than_the_limit_are_held():
    from ballplate.hmi.guard import MAX_PAGES
    assert _ask("/", token=None, pages_open=lambda: MAX_PAGES - 1)[0] == 200
    status, _, reached = _ask("/", token=None, pages_open=lambda: MAX_PAGES)
    assert status == 503 and not reached
    # the API is not a page: it is answered whatever the pages
    assert _ask("/api/state", token=None, pages_open=lambda: MAX_PAGES)[0] == 200


def test_the_token_leaves_the_address_bar():
    status, h, reached = _ask("/", query=f"token={TOKEN}".encode())
    assert status == 303 and h["location"] == "/" and f"ballplate_token={TOKEN}" in h["set-cookie"] and not reached
    status, _, reached = _ask("/", headers=[(b"cookie", f"ballplate_token={TOKEN}".encode())])
    assert status == 200 and reached


def test_a_repeated_checked_header_is_refused():
    status, _, reached = _ask("/api/state", headers=[(b"host", b"attacker.example"),
                                                     (b"authorization", f"Bearer {TOKEN}".encode())])
    assert status == 400 and not reached
    status, _, reached = _ask("/api/state", headers=[(b"authorization", b"Bearer wrong"),
                                                     (b"authorization", f"Bearer {TOKEN}".encode())])
    assert status == 400 and not reached


@pytest.mark.slow
@pytest.mark.parametrize("token", ["é" * 20, "…" * 20, "short", "with space inside it!!"])
def test_the_hmi_refuses_a_token_it_could_not_carry(run_cli, token):
    rc, out, err = run_cli("hmi", "--port", "8765", "--token", token)
    assert rc == 2 and err.startswith("ballplate: error: --token: 16 to 256 of the characters") and len(err.splitlines()) == 1


@pytest.mark.slow
@pytest.mark.parametrize("name", ["\x1b[2Jcleared", "nul\x00byte", ""])
def test_a_scenario_name_with_control_characters_is_refused(tmp_path, run_cli, name):
    f = tmp_path / "s.toml"
    f.write_text(f"name = {json.dumps(name)}\nduration = 1.0\n")
    rc, out, err = run_cli("simulate", str(f))
    assert rc == 2 and "name: expected 1 to 200 printable characters" in err and "\x1b" not in out + err


@pytest.mark.slow
def test_a_fifo_as_params_is_refused_not_waited_on(tmp_path, run_cli):
    import os
    fifo = tmp_path / "params.toml"
    os.mkfifo(fifo)
    rc, out, err = run_cli("simulate", "test1", "--params", str(fifo), timeout=60)
    assert rc == 2 and "is not a regular file" in err and len(err.splitlines()) == 1


def test_a_byte_order_mark_is_not_content(tmp_path):
    from ballplate.params import load_params
    f = tmp_path / "p.toml"
    f.write_bytes(b"\xef\xbb\xbf[ball]\nmass = 0.05\n")
    assert load_params(f).ball.mass == 0.05


@pytest.mark.slow
def test_ctrl_c_while_the_cli_starts_ends_quietly():
    """SIGINT once the CLI is inside its parser (which imports the plants: numba's library is mapped),
    and 1.5 s later (the run's kernels load or compile): exit 130, one line, no traceback."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path
    interrupted = 0
    for extra in (0.0, 1.5):
        proc = subprocess.Popen([sys.executable, "-m", "ballplate.cli", "simulate", "test1", "--duration", "1"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        proc_dir = Path(f"/proc/{proc.pid}")
        deadline = time.time() + 60
        # until the child has exec'd (before that it is a fork of this process, numba mapped and all),
        # then until it has mapped numba itself
        while time.time() < deadline and proc.poll() is None and b"ballplate.cli" not in (proc_dir / "cmdline").read_bytes():
            time.sleep(0.005)
        while time.time() < deadline and proc.poll() is None and "numba" not in (proc_dir / "maps").read_text():
            time.sleep(0.01)
        time.sleep(extra)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        # it finished first: nothing to interrupt (a signal in the interpreter's last moments, after the
        # run printed all it had, ends it as a shell's Ctrl-C does, silently: -2, no traceback)
        if proc.returncode == 0 or (proc.returncode == -signal.SIGINT and out.strip() and not err.strip()):
            continue
        interrupted += 1
        # 130, or killed by the signal after the line was written (seen once in 5 fresh-clone runs: the
        # interpreter's shutdown met the signal again); a shell reports both as 130, and the user sees
        # the same one line either way
        assert proc.returncode in (130, -signal.SIGINT), (proc.returncode, err)
        assert "Traceback" not in err and err.strip() == "ballplate: interrupted", err
    assert interrupted


def _small_spec():
    from ballplate.sweep.spec import spec_from_dict
    return spec_from_dict({"runs": 4, "chunk": 2, "duration": 0.3,
                           "vary": {"gains.kd": {"dist": "uniform", "low": 8.0, "high": 12.0}}})


def test_a_sweep_that_failed_before_its_first_part_starts_over(tmp_path):
    from ballplate.sweep.core import _prepare_parts
    spec = _small_spec()
    parts = tmp_path / "out" / "parts"
    parts.mkdir(parents=True)
    (parts / "sweep.json").write_text("{}")          # what a sweep left whose scheduler was out of reach
    assert _prepare_parts(spec, parts, resume=False) == set()
    assert json.loads((parts / "sweep.json").read_text())["n_runs"] == 4


def test_resume_reruns_a_damaged_part_instead_of_failing(tmp_path):
    from ballplate.sweep.core import run_sweep
    spec = _small_spec()
    whole = run_sweep(spec, tmp_path / "a", progress=False)
    parts = tmp_path / "a" / "parts"
    (parts / "part-00001.parquet").write_bytes(b"PAR1 cut short")
    again = run_sweep(spec, tmp_path / "a", resume=True, progress=False)
    assert again.column_names == whole.column_names and again.num_rows == whole.num_rows == 4
    for name in whole.column_names:
        np.testing.assert_array_equal(again.column(name).to_numpy(), whole.column(name).to_numpy())


@pytest.mark.slow
def test_an_inner_plant_file_without_the_identified_motor_is_refused(tmp_path, run_cli):
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    rc, out, err = run_cli("design", "--inner-plant", str(empty))
    assert rc == 2 and "has no [identified_motor] section" in err and len(err.splitlines()) == 1
    good = tmp_path / "motor.toml"
    good.write_text("[identified_motor]\ngain = 300.0\npole = 40.0\n")
    rc, out, err = run_cli("design", "--inner-plant", str(good))
    assert rc == 0 and "300/(s^2+40s)" in out, err


def test_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    import errno

    from ballplate import cli
    from ballplate.report import figures

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "out" / "timeseries.csv"))
    monkeypatch.setattr(figures, "write_outputs", full)
    rc = cli.main(["simulate", "test1", "--duration", "0.2", "--out", str(tmp_path / "out")])
    # (a cold cache's note that the kernels compile comes first: it is about the cache, not the disk)
    err = "".join(ln for ln in capsys.readouterr().err.splitlines(keepends=True) if not ln.startswith("ballplate: compiling "))
    assert rc == 1 and err.startswith("ballplate: error: cannot write") and "No space left" in err
    assert len(err.splitlines()) == 1 and not (tmp_path / "out").exists()
    assert not list(tmp_path.glob(".ballplate-*"))        # the staged folder went too


def test_a_page_on_the_same_host_but_another_port_is_another_origin():
    # another server on this machine (a dev server on :3000) is another web page: for the websocket
    # the Origin check is the only barrier (no CORS preflight), so it must compare the port too
    auth = (b"authorization", f"Bearer {TOKEN}".encode())
    for origin in (b"http://127.0.0.1:3000", b"http://127.0.0.1", b"http://127.0.0.1:80", b"http://localhost:8080"):
        status, _, reached = _ask("/api/state", headers=[auth, (b"origin", origin)])
        assert status == 403 and not reached, origin
    status, _, reached = _ask("/api/state", headers=[auth, (b"origin", b"http://127.0.0.1:8080")])
    assert status == 200 and reached
    # the socket, at the ASGI level: closed before the app sees it
    from ballplate.hmi.guard import Guard
    seen, sent = {}, []

    async def app(scope, receive, send):
        seen["app"] = True

    async def send(msg):
        sent.append(msg)

    async def receive():
        return {"type": "websocket.connect"}
    scope = {"type": "websocket", "path": "/_nicegui_ws/socket.io/", "query_string": b"",
             "headers": [(b"host", b"127.0.0.1:8080"), (b"origin", b"http://127.0.0.1:3000"), auth]}
    asyncio.run(Guard(app, allowed_hosts={"127.0.0.1", "localhost"}, token=TOKEN)(scope, receive, send))
    assert not seen and sent and sent[0]["type"] == "websocket.close"


def test_a_push_is_judged_until_the_next_reference_step():
    # a push at 4 s, then the reference moves 100 mm at 7 s: the push's peak is its own deviation, not the
    # step's (it was 116.5 mm, the step counted in; found following the scenario how-to)
    sc = scenario_from_dict({"name": "corner", "duration": 12.0, "plant": "nonlinear",
                             "reference": [{"t": 0.0, "x": 0.06, "y": 0.06}, {"t": 7.0, "x": -0.04, "y": 0.0}],
                             "push": [{"t": 4.0, "duration": 0.1, "fx": -0.1, "fy": 0.0}],
                             "controller": {"name": "pid"}})
    r = simulate(sc)
    (push,) = r.metrics()["disturbances"]
    t, e = r.t, np.hypot(r.col("x") - r.col("x_ref"), r.col("y") - r.col("y_ref"))
    own = e[(t >= 4.0) & (t < 7.0)].max() * 1e3
    assert push["peak_deviation_mm"] == pytest.approx(own, rel=1e-9) and own < 20.0
