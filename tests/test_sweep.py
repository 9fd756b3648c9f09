"""ballplate sweep: spec checks, the batch's ripple column, executors that agree, resume, replays."""


import numpy as np
import pyarrow.parquet as pq
import pytest

from ballplate.errors import InputError
from ballplate.params import default_params
from ballplate.sim import loop
from ballplate.sim.runner import batch_simulate, simulate
from ballplate.sim.scenario import load_scenario
from ballplate.sweep import core
from ballplate.sweep.spec import draw, spec_from_dict

SPEC = {"scenario": "test1", "plant": "nonlinear", "controller": "paper", "runs": 64, "seed": 7,
        "chunk": 16, "duration": 6.0,
        "vary": {"motor.friction_torque": {"dist": "uniform", "low": 0.0, "high": 0.04},
                 "ball.mass": {"dist": "normal", "mean": 0.032882, "std": 0.003}}}


def _spec(**kw):
    d = {**SPEC, **kw}
    return spec_from_dict(d)


def test_batch_ripple_equals_simulate():
    sc = load_scenario("test1")
    p = default_params().with_overrides({"motor": {"friction_torque": 0.03}})
    s = batch_simulate(sc, params=p, duration=12.0)
    m = simulate(sc, params=p, duration=12.0).metrics()
    for axis in ("x", "y"):
        got = s[0, loop.SUMMARY.index(f"ripple_{axis}")] * 1e3
        assert got > 0.05     # friction leaves the ball moving: a ripple worth comparing
        assert got == pytest.approx(m["axes"][axis]["ball_ripple_mm"], rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("bad, words", [
    ({"runz": 3}, "spec.runz: unknown key"),
    ({"vary": {"ball.weight": {"dist": "uniform", "low": 0, "high": 1}}}, "vary.ball.weight: unknown"),
    ({"vary": {"gains.kq": {"dist": "uniform", "low": 0, "high": 1}}}, "vary.gains.kq: unknown gain"),
    ({"vary": {"ball.mass": {"dist": "beta", "a": 1}}}, "vary.ball.mass.dist: must be one of"),
    ({"vary": {"ball.mass": {"dist": "uniform", "low": 0.03}}}, "missing high"),
    ({"runs": 0}, "spec.runs: must be a whole number"),
    ({"plant": "rigid"}, "spec.plant: must be one of"),
])
def test_bad_spec_refused_in_one_line(bad, words):
    with pytest.raises(InputError) as e:
        spec_from_dict({**SPEC, **bad})
    assert words in str(e.value) and "\n" not in str(e.value)


def test_out_of_range_draw_refused_before_running(tmp_path, monkeypatch):
    spec = _spec(vary={"ball.mass": {"dist": "normal", "mean": 0.001, "std": 0.01}})
    monkeypatch.setattr(core, "run_chunk", lambda *a: pytest.fail("ran"))
    with pytest.raises(InputError, match=r"vary: run \d+ .*ball.mass: must be"):
        core.run_sweep(spec, tmp_path / "o", progress=False)
    assert not (tmp_path / "o").exists()


def test_draws_do_not_depend_on_chunking():
    a, b = draw(_spec(chunk=16)), draw(_spec(chunk=5))
    assert np.array_equal(a, b) and a.shape == (64, 2)
    assert not np.array_equal(a, draw(_spec(seed=8)))
    g = draw(_spec(runs=3, vary={"gains.kd": {"dist": "grid", "values": [7.0, 8.0]},
                                  "ball.mass": {"dist": "uniform", "low": 0.03, "high": 0.035}}))
    assert g[:, 0].tolist() == [7.0] * 3 + [8.0] * 3 and np.array_equal(g[:3, 1], g[3:, 1])


def test_run_i_is_the_same_whatever_the_sweeps_size():
    small, big = draw(_spec(runs=32)), draw(_spec(runs=64))
    assert np.array_equal(small, big[:32])
    # and the draws follow their distributions: the uniform within its bounds, the normal about its mean
    s = _spec(runs=2000)
    d = draw(s)
    lo, hi = s.vary[0].args
    assert lo <= d[:, 0].min() and d[:, 0].max() <= hi and abs(d[:, 0].mean() - (lo + hi) / 2) < 0.03 * (hi - lo)
    mean, std = s.vary[1].args
    assert abs(d[:, 1].mean() - mean) < 4 * std / np.sqrt(2000) and abs(d[:, 1].std() - std) < 0.1 * std


def _same_rows(a, b, rtol: float = 0.0) -> bool:
    """Same columns, types and values (NaN equal to NaN), whatever the parts' chunking; floats to
    ``rtol`` (0: bitwise)."""
    def same(n):
        x, y = a.column(n).to_numpy(), b.column(n).to_numpy()
        if a.column(n).type in ("bool", "int64") or rtol == 0.0:
            return np.array_equal(x, y, equal_nan=a.column(n).type not in ("bool", "int64"))
        return np.allclose(x, y, rtol=rtol, atol=0.0, equal_nan=True)
    return a.schema == b.schema and all(same(n) for n in a.column_names)


@pytest.mark.slow
def test_local_and_dask_give_identical_rows(tmp_path):
    local = core.run_sweep(_spec(chunk=64), tmp_path / "local", progress=False)
    dask = core.run_sweep(_spec(chunk=16), tmp_path / "dask", executor="dask", workers=2, progress=False)
    assert local.num_rows == 64 and local.column_names[:3] == ["run", "motor.friction_torque", "ball.mass"]
    # the same draws and the same kernel: equal to 1e-12. Not always to the bit: a numba function
    # compiled in this process and the same function loaded from numba's cache by a worker can round
    # one ulp apart (measured: 4e-13 in overshoot_pct on a cold cache; bitwise once it is warm)
    assert _same_rows(local, dask, rtol=1e-12)
    st = local.column("settling_time_s").to_numpy()
    assert np.isfinite(st).sum() > 10 and len(np.unique(st[np.isfinite(st)])) > 5   # the runs differ


def test_resume_runs_only_missing_chunks(tmp_path, monkeypatch):
    spec = _spec(runs=8, chunk=4, duration=2.0)
    out = tmp_path / "o"
    full = core.run_sweep(spec, out, progress=False)
    (out / "parts" / "part-00001.parquet").unlink()          # the interruption
    with pytest.raises(InputError, match="--resume"):
        core.run_sweep(spec, out, progress=False)
    with pytest.raises(InputError, match="another spec"):
        core.run_sweep(_spec(runs=8, chunk=4, duration=2.0, seed=9), out, resume=True, progress=False)
    calls = []
    real = core.run_chunk
    monkeypatch.setattr(core, "run_chunk", lambda s, x, lo: calls.append(lo) or real(s, x, lo))
    again = core.run_sweep(spec, out, resume=True, progress=False)
    assert calls == [4] and _same_rows(again, full)


@pytest.mark.slow
def test_cli_sweep_writes_results_and_replays_the_worst(tmp_path, run_cli):
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "test1"\nruns = 6\nseed = 2\nchunk = 3\nduration = 12.0\n[vary]\n'
                    '"motor.friction_torque" = { dist = "uniform", low = 0.0, high = 0.04 }\n')
    out = tmp_path / "out"
    rc, so, se = run_cli("sweep", str(spec), "--out", str(out), "--json")
    assert rc == 0, se
    import json
    s = json.loads(so)
    names = {p.name for p in out.iterdir()}
    assert {"runs.parquet", "summary.json", "summary.txt", "success_rate.png", "settling_time.png",
            "worst_runs.png", "worst_1.toml"} <= names and "parts" not in names
    rows = pq.read_table(out / "runs.parquet")
    assert rows.num_rows == 6 and rows.column("fell").type == "bool"
    w = s["worst"][0]
    assert w["settling_time_s"] == max(rows.column("settling_time_s").to_pylist())
    args = w["replay"].split()[1:] + ["--json"]
    rc, so2, se2 = run_cli(*args)
    assert rc == 0, se2
    m = json.loads(so2)
    assert max(a["settling_time_s"] for a in m["axes"].values()) == pytest.approx(w["settling_time_s"], abs=1e-9)
    assert max(a["ball_ripple_mm"] for a in m["axes"].values()) == pytest.approx(w["ball_ripple_mm"], rel=1e-9)
    rc, _, se = run_cli("sweep", str(spec), "--out", str(tmp_path / "x"), "--workers", "2")
    assert rc == 2 and se.count("\n") == 1 and "--executor dask" in se
    spec.write_text('runs = 6\n[vary]\n"ball.mass" = { dist = "uniform", low = -1.0, high = 0.0 }\n')
    rc, _, se = run_cli("sweep", str(spec), "--out", str(tmp_path / "y"))
    assert rc == 2 and se.count("\n") == 1 and "ball.mass" in se and not (tmp_path / "y").exists()


def test_sensor_and_driver_models_are_seeded_and_shared_by_every_loop():
    sc = load_scenario("test1")
    p0 = default_params()
    noisy = p0.with_overrides({"sensor": {"touch_noise": 5e-5, "seed": 3}})
    r1, r2 = simulate(sc, params=noisy, duration=10.0), simulate(sc, params=noisy, duration=10.0)
    assert np.array_equal(r1.data, r2.data, equal_nan=True)                      # reproducible
    r3 = simulate(sc, params=noisy.with_overrides({"sensor": {"seed": 4}}), duration=10.0)
    r0 = simulate(sc, params=p0, duration=10.0)
    rip = [r.metrics()["axes"]["x"]["ball_ripple_mm"] for r in (r0, r1, r3)]
    assert rip[1] > 1.5 * rip[0] and rip[1] != rip[2]                              # noise acts, per seed
    # batch = one run, the sensor model included. At 50 µm of noise the paper's motors slam and the ball
    # chatters in micro-flights (76 lift-offs), each decided on a force within rounding of 0: there the
    # lockstep lanes (a polynomial sine, SIMD) and the one-run kernel part by rounding, and the chatter
    # amplifies it (measured 1.426 against 1.465 mm; in another process whose kernels compiled in
    # another order, 2.05 against 1.46). So the comparison is made where the ball keeps touching: 10 µm
    # (no lift-off; measured equal to 1e-13 relative), for both batch kernels. The one-run batch kernel
    # at 50 µm agreed to 1e-9 in most processes but not all (CI: 2.05 against 1.43 mm, the same
    # chatter), so there it is held only to the noise acting, as in the single runs.
    quiet = p0.with_overrides({"sensor": {"touch_noise": 1e-5, "seed": 3}})
    rq = simulate(sc, params=quiet, duration=10.0).metrics()["axes"]["x"]["ball_ripple_mm"]
    b = batch_simulate(sc, params=p0, param_sets=[p0, quiet], duration=10.0)
    assert b[1, loop.SUMMARY.index("lift_offs")] == 0 and rq != rip[0]
    assert b[1, loop.SUMMARY.index("ripple_x")] * 1e3 == pytest.approx(rq, rel=1e-9)
    assert b[0, loop.SUMMARY.index("ripple_x")] * 1e3 == pytest.approx(rip[0], rel=1e-9)
    one = batch_simulate(sc, params=p0, param_sets=[quiet, noisy], duration=10.0, lockstep=False)
    assert one[0, loop.SUMMARY.index("ripple_x")] * 1e3 == pytest.approx(rq, rel=1e-9)
    assert one[1, loop.SUMMARY.index("ripple_x")] * 1e3 > 1.5 * rip[0]
    pwm = simulate(sc, params=p0.with_overrides({"driver": {"pwm_bits": 8, "dead_band": 0.2},
                                                 "sensor": {"encoder_counts": 1024}}), duration=3.0)
    v = pwm.col("volt_x")
    step = 12.0 / 255
    assert np.allclose(v / step, np.round(v / step), atol=1e-9) and not np.any((np.abs(v) > 0) & (np.abs(v) < 0.2 - step))
    assert len(np.unique(v)) > 5


def _sensed(p, ts, n):
    """What the controller reads over n samples of sample time ts when the true position is x_k = k mm
    (y_k = -k mm), through hardware.sense with the fields Params p gives."""
    import numba as nb

    from ballplate.control import hardware, law
    from ballplate.control.cascade import CascadeGains, controller_record
    c = controller_record(CascadeGains.designed(p), load_scenario("test1").options, p)
    c["sample_time"] = ts
    hardware.fill(c, p)

    @nb.njit
    def run(c, n):
        cs = np.zeros(1, law.STATE_DTYPE)[0]
        law.controller_reset(cs, 0.0, 0.0, 0.0, 0.0)
        out = np.empty((n, 2))
        for k in range(n):
            x, y, _, _ = hardware.sense(k, c, cs, k * 1e-3, -k * 1e-3, 0.0, 0.0)
            out[k] = x, y
        return out
    return run(c[0], n)


@pytest.mark.parametrize("rate, latency, ts", [(100.0, 0, 1e-3), (60.0, 2, 1e-3), (30.0, 3, 1e-3), (250.0, 1, 2e-3),
                                               (2000.0, 3, 1e-3)])
@pytest.mark.slow
def test_sensor_frames_arrive_at_their_rate_and_latency(rate, latency, ts):
    p0 = default_params()
    p = (p0.with_overrides({"sensor": {"touch_rate": rate}}) if latency == 0 else
         p0.with_overrides({"camera": {"frame_rate": rate, "latency_frames": latency}}))
    k = np.arange(2000)
    got = _sensed(p, ts, k.size)
    # frame f is the measurement at the first sample at or after f/rate s; the controller holds the
    # newest frame that is `latency` frames old; before any, the start position (0)
    f = np.floor(k * ts * rate + 1e-9) - latency
    taken_at = np.ceil(f / (ts * rate) - 1e-9)
    want = np.where(f >= 0, taken_at * 1e-3, 0.0)
    np.testing.assert_allclose(got[:, 0], want, atol=1e-15)
    np.testing.assert_allclose(got[:, 1], -want, atol=1e-15)


@pytest.mark.slow
def test_camera_pixels_and_a_panel_at_the_loop_rate():
    p0 = default_params()
    got = _sensed(p0.with_overrides({"camera": {"frame_rate": 1000.0, "pixel": 2.5e-3}}), 1e-3, 100)
    assert np.allclose(got[:, 0] / 2.5e-3, np.round(got[:, 0] / 2.5e-3)) and len(np.unique(got[:, 0])) == 41
    # a panel as fast as the loop is the ideal sensor: the whole run identical
    sc = load_scenario("test1")
    a = simulate(sc, duration=6.0)
    b = simulate(sc, params=p0.with_overrides({"sensor": {"touch_rate": 1000.0}}), duration=6.0)
    assert np.array_equal(a.data, b.data, equal_nan=True)


def test_a_slow_panel_under_a_fast_derivative_loses_the_ball():
    # 100 Hz readings differenced every 1 ms: the paper's ideal derivative sees 10x spikes and throws
    # the ball off; sampled at the panel's rate the same loop settles as without the panel model
    from dataclasses import replace
    sc = load_scenario("test1")
    p = default_params().with_overrides({"sensor": {"touch_rate": 100.0}})
    fast = simulate(sc, params=p, duration=5.0).metrics()
    assert not fast["ball_on_plate"]
    sc10 = replace(sc, options=replace(sc.options, sample_time=0.01))
    slow, ideal = simulate(sc10, params=p, duration=8.0), simulate(sc10, duration=8.0)
    assert slow.metrics()["ball_on_plate"] and np.array_equal(slow.data, ideal.data, equal_nan=True)


@pytest.mark.parametrize("over, words", [
    ({"camera": {"latency_frames": 1.5, "frame_rate": 30.0}}, "camera.latency_frames: must be a whole number"),
    ({"camera": {"latency_frames": 11, "frame_rate": 30.0}}, "camera.latency_frames: must be <= 10"),
    ({"camera": {"latency_frames": 2}}, "camera.frame_rate: latency_frames and pixel describe a camera"),
    ({"camera": {"frame_rate": 0.5}}, "camera.frame_rate: must be 0 (no camera) or 1 to 10000 Hz"),
    ({"camera": {"frame_rate": 30.0}, "sensor": {"touch_noise": 1e-4}}, "camera.frame_rate: a camera replaces"),
    ({"sensor": {"touch_rate": -5}}, "sensor.touch_rate: must be >= 0"),
])
def test_bad_sensor_params_refused(over, words):
    with pytest.raises(InputError) as e:
        default_params().with_overrides(over)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_a_sweep_over_a_path_is_judged_by_its_tracking(tmp_path):
    import json

    from ballplate.cli import main
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "circle"\ncontroller = "pid"\nruns = 4\nseed = 1\nchunk = 2\nduration = 12.0\n'
                    '[vary]\n"ball.mass" = { dist = "uniform", low = 0.02, high = 0.05 }\n')
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    rows = pq.read_table(out / "runs.parquet")
    rms = rows.column("tracking_rms_mm").to_pylist()
    # every run follows the circle (no step, so none "settles"): a success, and none counted unsettled
    assert s["success_rate"] == 1.0 and s["unsettled"] == 0 and "tracking window" in s["success"]
    assert s["tracking_rms_mm"]["n"] == 4 and max(rms) < 1.0 and not any(rows.column("settled").to_pylist())
    assert (out / "tracking.png").exists() and not (out / "settling_time.png").exists()
