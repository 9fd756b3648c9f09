"""The HMI: the live simulation and its validation (no server), the JSON API on a real server, and
the page in a real browser (Playwright driving Debian's chromium)."""

import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from ballplate.errors import InputError
from ballplate.hmi.app import is_loopback
from ballplate.hmi.live import HISTORY_DT, HISTORY_S, LiveSim
from ballplate.hmi.mechanism import mechanism_points, plate_rotation
from ballplate.hmi.scope import SCOPE_PIXELS, scope_payload, scope_stride
from ballplate.params import limits

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"


# --- the live simulation, no server ---------------------------------------------------------------
def test_reference_change_reaches_the_ball():
    sim = LiveSim()
    sim.control({"x_ref": 0.04, "y_ref": -0.02})
    sim.step(6000)
    s = sim.state()
    assert abs(s["x"] - 0.04) < 1.5e-3 and abs(s["y"] + 0.02) < 1.5e-3
    m = sim.step_metrics()
    assert m["x"]["settling_time_s"] is not None and m["x"]["overshoot_pct"] > 0


def test_control_is_all_or_nothing():
    sim = LiveSim()
    before = sim.state()
    for bad in ([1, 2], "x", {"x_ref": 0.5}, {"x_ref": 0.01, "kp": -1}, {"kd": float("nan")}, {"kp": 1e6},
                {"ki": "7"}, {"nope": 1}, {"push": {"fx": 0.1, "fz": 1}}, {"push": 3}, {"plant": "real"},
                {"pause": "yes"}, {"x_ref": 0.01, "disturbances": 1}):
        with pytest.raises(InputError):
            sim.control(bad)
    assert sim.state() == before


def test_the_live_reference_follows_a_path_until_a_reference_is_set():
    from ballplate.sim.paths import path_from_dict
    sim = LiveSim(controller="pid")
    sim.step(500)
    st = sim.control({"path": {"kind": "circle", "size": 0.04, "period": 4.0}})
    assert st["path"] == {"kind": "circle", "size": 0.04, "period": 4.0}
    t0 = sim.t
    circle = path_from_dict({"path": "circle", "radius": 0.04, "period": 4.0}, "p", 0.09)
    sim.step(9000)                                   # two laps and a quarter
    h = sim.scope()
    lap = h[h[:, 0] > t0 + 0.1]
    want = np.column_stack(circle.sample(lap[:, 0] - t0 - 1e-3)[:2])   # the reference of the step before
    assert np.allclose(lap[:, 3:5], want, atol=1e-9)  # the scope's reference columns are the circle's
    m = sim.step_metrics()["path"]
    # with the path's feedforward (as simulate's): the ball stays on it, no lag to speak of
    assert 0 < m["rms_mm"] < 1.0 and m["lag_s"] < 0.02 and sim.state()["ball_on_plate"], m
    # the figure-8's size is its half width (its half height half that); a bad path changes nothing
    before = sim.state()
    for bad in ({"kind": "spiral"}, {"kind": "circle", "size": 0.5}, {"kind": "square", "period": 0.1},
                {"kind": "circle", "colour": 1}, "circle"):
        with pytest.raises(InputError, match="^path"):
            sim.control({"path": bad})
    with pytest.raises(InputError, match="not both"):
        sim.control({"path": {"kind": "circle"}, "x_ref": 0.01})
    assert sim.state()["path"] == before["path"]
    sim.control({"x_ref": 0.02, "y_ref": 0.0})        # a reference set by hand ends it
    sim.step(10)
    assert sim.state()["path"] is None and sim.state()["x_ref"] == 0.02


def test_push_and_disturbances_perturb_the_ball():
    sim = LiveSim()
    sim.step(500)
    sim.control({"push": {"fx": 0.1, "fy": 0.0}})
    sim.step(400)
    assert abs(sim.state()["x"]) > 2e-3
    sim = LiveSim()
    sim.control({"disturbances": True})
    peak = 0.0
    for _ in range(30):
        sim.step(100)
        peak = max(peak, math.hypot(sim.state()["x"], sim.state()["y"]))
    assert peak > 2e-3


def test_gains_reach_the_controller_and_pause_stops_time():
    sim = LiveSim()
    sim.control({"kp": 16.49, "ki": 0.0, "kd": 6.5})
    assert sim.ctrl.record["outer_kd"] == 6.5     # what the compiled step reads
    sim.control({"pause": True})
    t = sim.state()["t"]
    sim.step(100)
    assert sim.state()["t"] == t


def test_the_mpc_limits_are_live_fields():
    sim = LiveSim(controller="lqr")
    with pytest.raises(InputError, match="mpc_motor_angle_limit_deg: the lqr controller has no limits"):
        sim.control({"mpc_motor_angle_limit_deg": 30.0})
    with pytest.raises(InputError, match="mpc_motor_angle_limit_deg: must be below the linkage's fold"):
        sim.control({"controller": "mpc", "mpc_motor_angle_limit_deg": 70.0})
    assert sim.state()["controller"] == "lqr"          # all or nothing
    st = sim.control({"controller": "mpc", "x_ref": 0.03})
    assert st["mpc_limits"] and st["mpc_motor_angle_limit_deg"] == 40.0
    sim.step(200)
    est = sim.ctrl.cs["mpc"]["est"].copy()
    st = sim.control({"mpc_motor_angle_limit_deg": 12.0})
    # what the compiled step reads changed (the back-off inside it); the estimate went on
    assert sim.ctrl.record["mpc_lim"][0] == pytest.approx(math.radians(12.0 - 1.0))
    assert np.array_equal(sim.ctrl.cs["mpc"]["est"], est)
    sim.control({"push": {"fx": -0.1, "fy": 0.0}})   # towards the centre (a 3 deg tilt cannot stop it outwards)
    sim.step(3000)
    assert np.degrees(np.max(np.abs(sim.scope()[-3000:, 5]))) <= 12.0 and sim.state()["ball_on_plate"]


def test_ball_off_the_plate_and_reset():
    sim = LiveSim()
    sim.control({"push": {"fx": 2.0, "fy": 0.0}})
    sim.step(3000)
    s = sim.state()
    assert not s["ball_on_plate"] and s["fell_at"] is not None
    sim.control({"reset": True})
    s = sim.state()
    assert s["ball_on_plate"] and s["t"] == 0.0


def test_plant_switch_to_multibody():
    sim = LiveSim()
    sim.control({"plant": "multibody", "x_ref": 0.03})
    sim.step(5000)
    s = sim.state()
    assert s["plant"] == "multibody" and abs(s["x"] - 0.03) < 1.5e-3


def test_simulated_time_follows_the_wall_clock():
    # a synthetic clock, so the pacing logic is checked without timing anything
    sim = LiveSim()
    assert sim.catch_up(100.0) == 0                 # the clock starts here
    for now in (100.3, 100.6, 101.0):
        sim.catch_up(now)
    assert sim.state()["t"] == pytest.approx(1.0)
    sim.catch_up(101.25)
    assert sim.state()["t"] == pytest.approx(1.25)
    sim.control({"pause": True})
    sim.catch_up(105.0)
    assert sim.state()["t"] == pytest.approx(1.25)   # paused: time stands still
    sim.control({"pause": False})
    sim.catch_up(106.0)
    sim.catch_up(106.5)
    assert sim.state()["t"] == pytest.approx(1.75)   # and goes on from where it stopped
    sim.catch_up(200.0)                              # far behind: at most 0.5 s is made up, then live
    assert sim.state()["t"] == pytest.approx(2.25)
    sim.catch_up(200.1)
    assert sim.state()["t"] == pytest.approx(2.35)


def test_loopback_and_plate_geometry():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0")
    x, y, z = plate_rotation(0.1, 0.0) @ [0.0, 0.0, 10.0]   # tilting +x up leans the normal towards -x
    assert x < 0 and z == pytest.approx(10 * math.cos(0.1))


def test_the_3d_view_draws_the_multibody_mechanism():
    # the view's joints against MuJoCo's own bodies and sites, at tilted states of a running plant
    import mujoco

    from ballplate.plants.multibody import MultibodyPlant
    plant = MultibodyPlant()
    m, d = plant.model, plant.data

    def body(n):
        return d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)]
    for theta, volts in (((0.35, -0.25), (1.0, -0.5)), ((-0.2, 0.45), (-0.8, 0.3))):
        plant.reset({"theta_x": theta[0], "theta_y": theta[1], "x": 0.03, "y": -0.02})
        for _ in range(40):
            plant.step(volts, (0.0, 0.0), 1e-3)
        m_ = plant.measure()
        ax, ay = plant.platform_angles()
        assert min(abs(ax), abs(ay)) > math.radians(3)          # really tilted, both ways
        pts = mechanism_points(plant.params, m_.theta_x, m_.theta_y, ax, ay, ball=plant.plate_position())
        for a in "xy":
            site = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"attach_{a}")]
            assert pts[f"shaft_{a}"] == pytest.approx(body(f"link_{a}"), abs=1e-3)
            assert pts[f"tip_{a}"] == pytest.approx(body(f"coupler_{a}"), abs=1e-3)
            assert pts[f"attach_{a}"] == pytest.approx(site, abs=1e-3)
            # ... and the coupler drawn between them is the model's coupler
            assert float(np.linalg.norm(pts[f"attach_{a}"] - pts[f"tip_{a}"])) == pytest.approx(
                plant.params.linkage.coupler, abs=1e-3)
        assert pts["ball"] == pytest.approx(body("ball"), abs=1e-3)
        assert pts["pivot"] == pytest.approx(body("platform"), abs=1e-6)


@pytest.mark.slow
def test_history_holds_the_longest_span_and_stays_bounded():
    sim = LiveSim()
    sim.control({"x_ref": 0.03})
    sim.step(int(round((HISTORY_S + 8.0) / 1e-3)))
    h = sim.scope()
    assert len(h) == sim.history.maxlen and h[-1, 0] - h[0, 0] == pytest.approx(HISTORY_S)
    sim.step(3000)
    assert len(sim.scope()) == sim.history.maxlen                 # bounded: old samples leave
    # what a page is sent: its span, thinned to no more samples than the scope has pixels
    for span in (5.0, 10.0, 30.0):
        page = {"t": None, "full": True}
        p = scope_payload(sim, page, span, ["a", "b", "c", "d"])
        t = np.array(p["t"])
        assert p["reset"] and t[-1] - t[0] == pytest.approx(span, abs=scope_stride(span) * HISTORY_DT)
        assert len(t) <= SCOPE_PIXELS + 1 and len(t) >= span / HISTORY_DT / scope_stride(span)
        sim.step(1000)                                           # the stream goes on on the same grid
        q = scope_payload(sim, page, span, ["a", "b", "c", "d"])
        assert not q["reset"] and q["t"][0] > t[-1]
        dt = np.diff(np.r_[t, q["t"]])
        assert dt == pytest.approx(scope_stride(span) * HISTORY_DT, abs=1.5e-3)   # times sent to the ms


# --- a real server ---------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(*extra, params=None):
    port = _free_port()
    # a plain environment: NiceGUI switches to its own test mode when it sees pytest's variables
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    # its output to a file: a pipe nobody reads fills up and then stops the server mid-test
    ARTIFACTS.mkdir(exist_ok=True)
    log = open(ARTIFACTS / f"hmi-server-{port}.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "ballplate.cli", "hmi", "--port", str(port), *extra],
                            stdout=log, stderr=subprocess.STDOUT, text=True, env=env)
    proc.log_path = log.name
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            httpx.get(url + "/api/state", timeout=1, params=params)
            break
        except httpx.HTTPError:
            time.sleep(0.3)
    else:
        proc.kill()
        pytest.fail("the HMI server did not come up: " + Path(proc.log_path).read_text())
    return proc, url


@pytest.fixture(scope="module")
def server():
    proc, url = _start_server()
    yield url
    assert proc.poll() is None, "the HMI server died: " + Path(proc.log_path).read_text()[-2000:]
    _stop_server(proc)


def _stop_server(proc):
    proc.terminate()
    proc.wait(timeout=10)
    Path(proc.log_path).unlink()   # kept only when something went wrong


def test_server_refuses_what_it_does_not_expect(server):
    before = httpx.get(server + "/api/state").json()
    api = server + "/api/control"
    # what a page on another origin can send without asking: text/plain and forms
    r = httpx.post(api, content=b'{"x_ref": 0.05}', headers={"content-type": "text/plain"})
    assert r.status_code == 415
    r = httpx.post(api, data={"x_ref": "0.05"})
    assert r.status_code == 415
    # another origin, even with the right content type
    r = httpx.post(api, json={"x_ref": 0.05}, headers={"origin": "http://attacker.example"})
    assert r.status_code == 403
    r = httpx.get(server + "/api/state", headers={"origin": "http://attacker.example"})
    assert r.status_code == 403
    # a name the server does not answer to (DNS rebinding)
    r = httpx.get(server + "/api/state", headers={"host": "attacker.example"})
    assert r.status_code == 421
    # a huge body, announced or not, is not read and not echoed
    big = b'{"x_ref": "' + b"A" * 10_000_000 + b'"}'
    r = httpx.post(api, content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and len(r.content) < 200
    r = httpx.post(api, content=iter([big[:5_000], big[5_000:20_000]]), headers={"content-type": "application/json"})
    assert r.status_code == 413
    # numbers beyond a float, and an error message that does not repeat the input
    r = httpx.post(api, content=b'{"kp": ' + b"9" * 400 + b"}", headers={"content-type": "application/json"})
    assert r.status_code == 422 and "999" not in r.text
    r = httpx.post(api, json={"plant": "<script>alert(1)</script>"})
    assert r.status_code == 422 and "script" not in r.text
    after = httpx.get(server + "/api/state").json()
    assert after["x_ref"] == before["x_ref"] and after["kp"] == before["kp"]
    # the page's own origin is fine
    r = httpx.post(api, json={"x_ref": before["x_ref"]}, headers={"origin": server})
    assert r.status_code == 200


@pytest.mark.slow
def test_a_token_guards_everything():
    secret = "s3cret-token-for-the-test"
    proc, url = _start_server("--token", secret, params={"token": secret})
    try:
        assert httpx.get(url + "/api/state").status_code == 401
        assert httpx.get(url + "/").status_code == 401
        assert httpx.get(url + "/api/state", params={"token": "wrong-token-wrong-token"}).status_code == 401
        # the page opened with the token: the cookie, and the address without the token
        r = httpx.get(url + "/", params={"token": secret})
        assert r.status_code == 303 and r.headers["location"] == "/" and "ballplate_token" in r.headers["set-cookie"]
        assert httpx.get(url + "/", cookies={"ballplate_token": secret}).status_code == 200
        assert httpx.get(url + "/api/state", headers={"authorization": f"Bearer {secret}"}).status_code == 200
        assert httpx.get(url + "/api/state", cookies={"ballplate_token": secret}).status_code == 200
        # the page's socket needs it too
        r = httpx.get(url + "/_nicegui_ws/socket.io/", params={"EIO": "4", "transport": "polling"})
        assert r.status_code == 401
    finally:
        _stop_server(proc)


def test_pushes_are_capped_in_total():
    from ballplate.params import limits
    sim = LiveSim()
    cap = limits().push_force
    for _ in range(50):
        sim.control({"push": {"fx": cap, "fy": 0.0}})
    assert sim._force() == (pytest.approx(cap), 0.0)


def test_api_state_fields(server):
    s = httpx.get(server + "/api/state").json()
    for k in ("t", "x", "y", "x_ref", "y_ref", "theta_x", "theta_y", "alpha_x", "alpha_y", "volt_x", "volt_y",
              "kp", "ki", "kd", "disturbances", "plant", "ball_on_plate"):
        assert k in s


def test_api_control_and_refusals(server):
    r = httpx.post(server + "/api/control", json={"x_ref": 0.02})
    assert r.status_code == 200 and r.json()["x_ref"] == 0.02
    for body in ([1], {"x_ref": 1.0}, {"kp": -3}, {"kp": 1e9}, {"unknown": 1}, {"push": {"fx": "hard"}},
                 {"disturbances": "on"}):
        r = httpx.post(server + "/api/control", json=body)
        assert r.status_code == 422 and "error" in r.json()
    r = httpx.post(server + "/api/control", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422
    r = httpx.post(server + "/api/control", content=b"NaN", headers={"content-type": "application/json"})
    assert r.status_code == 422
    s = httpx.get(server + "/api/state").json()   # the server lives on, nothing changed
    assert s["x_ref"] == 0.02 and s["kp"] > 0


# --- the page in a real browser --------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser():
    if not os.path.exists(CHROMIUM):
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        yield b
        b.close()


def _wait(pred, timeout=15.0, every=0.25):
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(every)
    return pred()


@pytest.mark.slow
def test_page_knob_moves_the_ball(server, browser):
    httpx.post(server + "/api/control", json={"reset": True, "x_ref": 0.0, "y_ref": 0.0, "disturbances": False})
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    for tid in ("x-ref", "y-ref", "kp", "ki", "kd", "disturbances", "push", "plant", "scope", "scene"):
        assert page.get_by_test_id(tid).count() == 1, tid
    # turn the x-reference knob: a click at 9 o'clock sets three quarters of its range
    box = page.get_by_test_id("x-ref").bounding_box()
    page.mouse.click(box["x"] + 0.12 * box["width"], box["y"] + 0.5 * box["height"])
    x_ref = _wait(lambda: (lambda v: v if abs(v) > 0.01 else None)(httpx.get(server + "/api/state").json()["x_ref"]), 5)
    assert x_ref is not None and 0.02 < x_ref < 0.09
    # the ball gets there and stays (the step settles in about 4 s), in the state and on the page's scope
    t_set = httpx.get(server + "/api/state").json()["t"]

    def settled():
        s = httpx.get(server + "/api/state").json()
        return s["t"] - t_set > 6.0 and abs(s["x"] - x_ref) < 2e-3
    assert _wait(settled, 15)
    last = page.evaluate("""() => {
        const el = document.querySelector('[data-testid="scope"] .nicegui-echart');
        const chart = getElement(el.id.replace(/^[^0-9]+/, "")).chart;   // NiceGUI's handle on the ECharts instance
        const d = chart.getOption().series[0].data;
        return d[d.length - 1][1];
    }""")
    assert abs(last - x_ref * 1e3) < 2.5   # mm: the scope's newest sample, 20 Hz behind the state
    ARTIFACTS.mkdir(exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "hmi.png"))
    # the disturbance switch perturbs it
    page.get_by_test_id("disturbances").click()
    # (behaviour, not latency: that is `ballplate bench --hmi-browsers`; a loaded machine needs seconds)
    assert _wait(lambda: httpx.get(server + "/api/state").json()["disturbances"], 10)
    assert _wait(lambda: abs(httpx.get(server + "/api/state").json()["x"] - x_ref) > 2e-3, 8)
    page.get_by_test_id("disturbances").click()
    assert _wait(lambda: not httpx.get(server + "/api/state").json()["disturbances"], 10)
    # a bad body from the page's origin is refused too
    r = page.request.post(server + "/api/control", data=json.dumps({"y_ref": 5}),
                          headers={"content-type": "application/json"})
    assert r.status == 422
    page.close()


@pytest.mark.slow
def test_two_tabs_see_the_same_simulation(server, browser):
    a, b = browser.new_page(), browser.new_page()
    a.goto(server + "/")
    b.goto(server + "/")
    httpx.post(server + "/api/control", json={"y_ref": -0.03})
    for page in (a, b):   # each page shows it within a few refreshes (seconds on a loaded machine)
        assert _wait(lambda: "-30" in page.get_by_test_id("y-ref").inner_text(), 10)
    a.close()
    b.close()


@pytest.mark.slow
def test_page_shows_the_fall_and_reset_brings_the_ball_back(server, browser):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    httpx.post(server + "/api/control", json={"reset": True})
    httpx.post(server + "/api/control", json={"push": {"fx": 2.0, "fy": 0.0}})
    page.get_by_text("THE BALL LEFT THE PLATE").wait_for(timeout=8000)
    assert not httpx.get(server + "/api/state").json()["ball_on_plate"]
    page.get_by_test_id("reset").click()
    assert _wait(lambda: httpx.get(server + "/api/state").json()["ball_on_plate"], 10)
    page.get_by_text("t = ").wait_for(timeout=3000)
    page.close()


@pytest.mark.slow
def test_opening_the_page_changes_nothing(server, browser):
    # gains at the API's limit: the page's knobs span the same range, so loading it rewrites nothing
    from ballplate.params import limits
    top = limits().max_gain
    httpx.post(server + "/api/control", json={"reset": True, "kp": top, "ki": top, "kd": top, "pause": True})
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    page.wait_for_timeout(1500)
    s = httpx.get(server + "/api/state").json()
    assert (s["kp"], s["ki"], s["kd"]) == (top, top, top)
    # gains between the knobs' 0.01 steps are not rounded by a page that shows them
    httpx.post(server + "/api/control", json={"kp": 16.4831, "kd": 7.8314})
    page.wait_for_timeout(1500)
    s = httpx.get(server + "/api/state").json()
    assert (s["kp"], s["kd"]) == (16.4831, 7.8314)
    # a typed value arrives exactly
    field = page.get_by_test_id("kd-value")
    field.click()
    field.fill("0.6")
    field.press("Enter")
    assert _wait(lambda: httpx.get(server + "/api/state").json()["kd"] == 0.6, 5)
    page.close()
    httpx.post(server + "/api/control", json={"reset": True, "kp": 16.483, "ki": 17.898, "kd": 7.831, "pause": False})


@pytest.mark.slow
def test_another_origin_cannot_drive_it(server, browser):
    # a page served from another origin tries what a browser lets any page do without asking
    import http.server
    import threading
    before = httpx.get(server + "/api/state").json()
    html = f"""<!doctype html><script>
      const body = JSON.stringify({{x_ref: 0.07, kp: 40}});
      fetch("{server}/api/control", {{method: "POST", mode: "no-cors", body: body,
                                     headers: {{"content-type": "text/plain"}}}}).catch(() => {{}});
      navigator.sendBeacon("{server}/api/control", body);
      navigator.sendBeacon("{server}/api/control", new Blob([body], {{type: "application/json"}}));
      document.title = "sent";
    </script>""".encode()

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200)
            self.send_header("content-type", "text/html")
            self.end_headers()
            self.wfile.write(html)

        def log_message(self, *a):
            pass
    evil = http.server.HTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        page = browser.new_page()
        page.goto(f"http://127.0.0.1:{evil.server_address[1]}/")
        page.wait_for_function("document.title === 'sent'")
        page.wait_for_timeout(1000)
        page.close()
    finally:
        evil.shutdown()
    after = httpx.get(server + "/api/state").json()
    assert after["x_ref"] == before["x_ref"] and after["kp"] == before["kp"]


@pytest.mark.slow
def test_step_metrics_only_for_an_axis_that_stepped():
    sim = LiveSim()
    sim.step(200)
    sim.control({"x_ref": 0.04})          # y keeps its reference: no metrics for it, however it wobbles
    sim.step(5000)
    m = sim.step_metrics()
    assert "settling_time_s" in m["x"] and "settling_time_s" not in m["y"]
    sim.control({"x_ref": 0.0402})        # under the 1 mm band: not a step, the metrics stay
    assert "settling_time_s" in sim.step_metrics()["x"]
    sim.step(int(HISTORY_S * 1e3) + 2000)   # the step's start has left the history: no metrics
    assert "settling_time_s" not in sim.step_metrics()["x"]


# --- the page under load: three tabs, key bursts, the scopes' controls, names and narrow screens ---
def _state(server):
    return httpx.get(server + "/api/state", timeout=30).json()


@pytest.mark.slow
def test_a_typed_gain_arrives_with_three_pages_open(server, browser):
    # three tabs of one browser share its CPU; before the page paced itself they fell behind, lost
    # their sockets and reloaded, and what was typed into one of them never arrived
    httpx.post(server + "/api/control", json={"reset": True, "kp": 16.483, "ki": 17.898, "kd": 7.831})
    pages = [browser.new_page(viewport={"width": 1400, "height": 900}) for _ in range(3)]
    for page in pages:
        page.goto(server + "/")
    for value, key in ((13.37, "Enter"), (21.234, "Tab")):
        field = pages[1].get_by_test_id("kp-value")
        field.click()
        field.fill(str(value))
        field.press(key)
        assert _wait(lambda: _state(server)["kp"] == value, 10), (value, _state(server)["kp"])
        for page in (pages[0], pages[2]):   # the other pages show it, to their fields' three decimals
            shown = _wait(lambda: (lambda v: v if abs(float(v or "nan") - value) < 5e-4 else None)(
                page.get_by_test_id("kp-value").input_value()), 10)
            assert shown, (value, page.get_by_test_id("kp-value").input_value())
    for page in pages:
        page.close()


@pytest.mark.slow
def test_a_burst_of_keys_on_a_knob_loses_none(server, browser):
    httpx.post(server + "/api/control", json={"reset": True, "kp": 12.0, "x_ref": 0.0})
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    for tid, key, step in (("kp", "kp", 0.01), ("x-ref", "x_ref", 1e-3)):
        knob = page.get_by_test_id(tid)
        start = _state(server)[key]
        assert _wait(lambda: abs(float(knob.inner_text()) * (1e-3 if key == "x_ref" else 1.0) - start) < 1e-9, 10)
        knob.focus()
        for _ in range(40):
            page.keyboard.press("ArrowUp")
        assert _wait(lambda: _state(server)[key] == pytest.approx(start + 40 * step, abs=1e-9), 5), \
            (tid, start, _state(server)[key])
        page.wait_for_timeout(700)       # and nothing comes back to undo some of it
        assert _state(server)[key] == pytest.approx(start + 40 * step, abs=1e-9)
    page.close()
    httpx.post(server + "/api/control", json={"reset": True, "kp": 16.483, "x_ref": 0.0})


SCOPE_JS = """() => {
    const el = document.querySelector('[data-testid="scope"] .nicegui-echart');
    const o = getElement(el.id.replace(/^[^0-9]+/, "")).chart.getOption();
    const d = o.series[0].data;
    return {n: d.length, first: d.length ? d[0][0] : null, last: d.length ? d[d.length - 1][0] : null,
            min: o.xAxis[0].min, max: o.xAxis[0].max};
}"""


@pytest.mark.slow
def test_scopes_freeze_and_span_30_s(server, browser):
    httpx.post(server + "/api/control", json={"reset": True, "x_ref": 0.02})
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    assert _wait(lambda: (page.evaluate(SCOPE_JS)["last"] or 0) > 1.0, 10)
    page.get_by_test_id("scope-freeze").click()
    page.wait_for_timeout(500)                       # what was on the way has arrived
    before, t0 = page.evaluate(SCOPE_JS), _state(server)["t"]
    page.wait_for_timeout(1500)
    assert page.evaluate(SCOPE_JS) == before           # frozen: not one sample more
    assert _state(server)["t"] > t0 + 1.0             # ... while the simulation runs on
    # unfrozen: the span is fetched afresh (not all that was missed), and the scope is up to date
    page.evaluate("""() => { window.fills = []; const append = window.ballplateAppend;
                             window.ballplateAppend = p => { fills.push(p.reset); return append(p); }; }""")
    page.get_by_test_id("scope-freeze").click()
    assert _wait(lambda: page.evaluate(SCOPE_JS)["last"] > _state(server)["t"] - 0.5, 5)
    assert page.evaluate("() => fills")[0] is True
    page.get_by_test_id("scope-span").get_by_text("30 s").click()
    assert _wait(lambda: (lambda s: abs(s["max"] - s["min"] - 30.0) < 1e-9)(page.evaluate(SCOPE_JS)), 5)
    s = page.evaluate(SCOPE_JS)
    assert s["max"] == pytest.approx(s["last"], abs=1e-9) and s["first"] >= s["max"] - 30.0
    assert s["n"] <= SCOPE_PIXELS + 1                 # no more samples than the scope has pixels
    page.close()


@pytest.mark.slow
def test_every_control_is_named_and_fits_360_px(server, browser):
    from playwright.sync_api import expect
    page = browser.new_page(viewport={"width": 360, "height": 800})
    page.goto(server + "/")
    page.get_by_test_id("tilt-x5").wait_for()
    ids = page.evaluate("() => [...document.querySelectorAll('[data-testid]')].map(e => e.dataset.testid)")
    for tid in ("x-ref", "x-ref-value", "kp", "kp-value", "ki-value", "kd-value", "mpc-motor-angle-limit-deg",
                "mpc-tilt-limit-deg-value", "mpc-tilt-rate-limit-deg-s-value", "plant", "pause", "reset", "push",
                "disturbances", "scene", "scope-freeze", "scope-span", "tilt-x5", "preset-design"):
        assert tid in ids, tid
    # every focusable control, whatever made it, has a name a screen reader can say
    controls = page.locator("button, input:not([type=checkbox]), [role=slider], [role=switch], [role=combobox], "
                            "[role=img], [role=group]")
    assert controls.count() >= 25
    for i in range(controls.count()):
        expect(controls.nth(i)).to_have_accessible_name(re.compile(r"[A-Za-z]"))
    # nothing wider than the screen, and every control on it
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 360
    for tid in ids:
        box = page.get_by_test_id(tid).first.bounding_box()
        assert box and box["x"] >= 0 and box["x"] + box["width"] <= 360, tid
    # the tilt x5 view says what it does
    x5 = page.get_by_test_id("tilt-x5")
    x5.click()
    page.get_by_text("only approximately attach").wait_for(timeout=3000)
    page.close()


@pytest.mark.slow
def test_the_page_follows_the_named_controller(server, browser):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    try:
        assert httpx.post(server + "/api/control", json={"controller": "lqr"}).status_code == 200
        # the select's shown value, from its field (NiceGUI 4 puts the test id on the inner input)
        shown = "e => (e.closest('.q-field') || e).innerText"
        assert _wait(lambda: "lqr" in page.get_by_test_id("controller").evaluate(shown), 10)
        # the LQR has no PID gains: the page disables them, and the API refuses them
        assert _wait(lambda: page.get_by_test_id("kp-value").is_disabled(), 10)
        assert httpx.post(server + "/api/control", json={"kp": 20.0}).status_code == 422
        # ... and only the MPC has limits
        assert page.get_by_test_id("mpc-motor-angle-limit-deg-value").is_disabled()
        assert httpx.post(server + "/api/control", json={"controller": "mpc"}).status_code == 200
        assert _wait(lambda: not page.get_by_test_id("mpc-motor-angle-limit-deg-value").is_disabled(), 10)
        field = page.get_by_test_id("mpc-tilt-limit-deg-value")
        field.fill("8")
        field.press("Enter")
        assert _wait(lambda: httpx.get(server + "/api/state").json()["mpc_tilt_limit_deg"] == 8.0, 10)
        httpx.post(server + "/api/control", json={"controller": "paper"})
        assert _wait(lambda: not page.get_by_test_id("kp-value").is_disabled(), 10)
    finally:
        httpx.post(server + "/api/control", json={"controller": "paper"})
        page.close()


@pytest.mark.slow
def test_a_path_chosen_on_the_page_is_followed(server, browser):
    httpx.post(server + "/api/control", json={"reset": True, "x_ref": 0.0, "y_ref": 0.0, "disturbances": False})
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    try:
        page.get_by_test_id("path-size").fill("30")
        page.get_by_test_id("path-size").press("Tab")
        page.get_by_test_id("path-period").fill("5")
        page.get_by_test_id("path-period").press("Tab")
        page.get_by_test_id("path").click()
        page.get_by_role("option", name="figure-8").click()
        st = _wait(lambda: (lambda s: s if s["path"] else None)(httpx.get(server + "/api/state").json()), 10)
        assert st["path"] == {"kind": "figure8", "size": 0.03, "period": 5.0}
        # the reference moves, and the page says it follows a path
        assert _wait(lambda: abs(httpx.get(server + "/api/state").json()["x_ref"]) > 0.01, 10)
        assert _wait(lambda: "following the path" in page.locator("body").inner_text(), 10)
        # a path set through the API shows on the page's select
        httpx.post(server + "/api/control", json={"path": {"kind": "circle", "size": 0.03, "period": 5.0}})
        shown = "e => (e.closest('.q-field') || e).innerText"
        assert _wait(lambda: "circle" in page.get_by_test_id("path").evaluate(shown), 10)
    finally:
        httpx.post(server + "/api/control", json={"x_ref": 0.0, "y_ref": 0.0})   # ends the path
        page.close()


@pytest.mark.slow
def test_crafted_control_events_change_nothing_and_raise_nothing(browser):
    # what a page's socket can carry that no control of ours sends: a string for a knob, a list for a
    # field, an index past a toggle's options. Emitted through the controls' own Vue components.
    proc, url = _start_server()
    try:
        page = browser.new_page()
        page.goto(url + "/")
        page.wait_for_selector('[data-testid="kp"]')
        before = httpx.get(url + "/api/state").json()
        emit = """([tid, v]) => {
            const el = document.querySelector(`[data-testid="${tid}"]`);
            getElement(el.id.replace(/^[^0-9]+/, "")).$emit("update:modelValue", v); }"""
        # (not the knobs here: the browser's q-knob turns junk into a legal value of its own, 0 or its
        # end, before it is sent; they are below, with the values that must stay within the limits)
        for tid in ("kp-value", "x-ref-value", "plant", "controller", "disturbances", "scope-span", "scope-freeze",
                    "path"):
            for bad in ("abc", [1, 2], {"a": 1}, None, "NaN"):
                page.evaluate(emit, [tid, bad])
        time.sleep(1.5)
        after = httpx.get(url + "/api/state").json()
        for k in ("kp", "ki", "kd", "x_ref", "y_ref", "disturbances", "plant", "controller"):
            assert after[k] == before[k], k
        # values a browser's component turns into legal ones itself (a knob clamps 1e300 to its end):
        # whatever arrives is inside the limits
        for tid in ("kp", "x-ref", "kp-value"):
            for odd in ("abc", [1, 2], {"a": 1}, None, "NaN", 1e300, -1e300, "1e999", True, -5):
                page.evaluate(emit, [tid, odd])
        time.sleep(1.5)
        s = httpx.get(url + "/api/state").json()
        assert 0.0 <= s["kp"] <= limits().max_gain and abs(s["x_ref"]) <= limits().reference
        page.evaluate(emit, ["kp", 20])            # the same path with a value a knob can take
        assert _wait(lambda: httpx.get(url + "/api/state").json()["kp"] == 20.0, 5)
        # the draw pad's mouse events, with coordinates no pad sends: a stroke of them draws nothing
        mouse = """([tid, a]) => { const el = document.querySelector(`[data-testid="${tid}"]`);
            getElement(el.id.replace(/^[^0-9]+/, "")).$emit("mouse", a); }"""
        for x, y in ((80, 80), ("x", 3), ([1], None), ({"a": 1}, 2), (float("nan"), 4), (1e9, -1e9), (-5, 200), (81, 80)):
            page.evaluate(mouse, ["path-pad", {"mouse_event_type": "mousemove" if x not in (80, 81) else
                                               ("mousedown" if x == 80 else "mouseup"), "image_x": x, "image_y": y}])
        time.sleep(1.0)
        assert httpx.get(url + "/api/state").json()["path"] is None
        page.close()
        log = Path(proc.log_path).read_text()
        assert "Traceback" not in log and "Error" not in log, log[-2000:]
    finally:
        _stop_server(proc)


@pytest.mark.slow
def test_page_loads_in_a_loop_are_capped_and_let_go():
    from ballplate.hmi.app import PAGE_CONNECT_S, PRUNE_EVERY_S
    from ballplate.hmi.guard import MAX_PAGES
    proc, url = _start_server()
    try:
        with httpx.Client() as c:
            codes = [c.get(url + "/").status_code for _ in range(MAX_PAGES + 8)]
            assert codes.count(200) == MAX_PAGES and codes[MAX_PAGES:] == [503] * 8
            assert "pages: at most" in c.get(url + "/").json()["error"]
            assert c.get(url + "/api/state").status_code == 200
            # none of them opened its socket: let go after PAGE_CONNECT_S, and pages are served again
            assert _wait(lambda: c.get(url + "/").status_code == 200, PAGE_CONNECT_S + 3 * PRUNE_EVERY_S + 5, 1.0)
    finally:
        _stop_server(proc)


@pytest.mark.slow
def test_a_loop_drawn_on_the_pad_is_followed(server, browser):
    httpx.post(server + "/api/control", json={"reset": True, "x_ref": 0.0, "y_ref": 0.0, "disturbances": False})
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    try:
        page.get_by_test_id("path-period").fill("5")
        page.get_by_test_id("path-period").press("Tab")
        pad = page.get_by_test_id("path-pad")
        box = pad.bounding_box()
        cx, cy, r = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2, box["width"] * 0.2
        # an ellipse 2r wide, r high, with a tremor, drawn with the mouse
        page.mouse.move(cx + r, cy)
        page.mouse.down()
        for i in range(1, 61):
            a = 2 * math.pi * i / 60
            page.mouse.move(cx + r * math.cos(a) + 1.5 * math.sin(9 * a), cy - 0.5 * r * math.sin(a))
        page.mouse.up()
        st = _wait(lambda: (lambda s: s if s["path"] else None)(httpx.get(server + "/api/state").json()), 10)
        assert st["path"]["kind"] == "drawn" and st["path"]["period"] == 5.0
        pts = np.array(st["path"]["points"])
        side = 0.2                              # the pad is the plate: 0.2 m across
        half_w = r / box["width"] * side        # m: the ellipse's half width on the plate
        assert 8 <= len(pts) <= 64
        assert np.max(np.abs(pts[:, 0])) == pytest.approx(half_w, rel=0.15)
        assert np.max(np.abs(pts[:, 1])) == pytest.approx(half_w / 2, rel=0.15)
        assert np.all(pts[:, 1] <= np.max(np.abs(pts[:, 1])) + 1e-9)
        # the pad shows the loop being followed, the select says "drawn", and the ball follows it
        assert _wait(lambda: "polygon" in pad.inner_html(), 10)
        shown = "e => (e.closest('.q-field') || e).innerText"
        assert _wait(lambda: "drawn" in page.get_by_test_id("path").evaluate(shown), 10)
        assert _wait(lambda: abs(httpx.get(server + "/api/state").json()["x_ref"]) > 0.01, 10)
        assert _wait(lambda: "following the path" in page.locator("body").inner_text(), 10)
        # a stroke too small for a loop is refused, said on the page, and the path stays
        page.mouse.move(cx, cy)
        page.mouse.down()
        page.mouse.move(cx + 3, cy + 1)
        page.mouse.move(cx + 1, cy + 3)
        page.mouse.move(cx + 4, cy + 4)
        page.mouse.up()
        assert _wait(lambda: "draw a loop of at least" in page.locator("body").inner_text(), 10)
        assert httpx.get(server + "/api/state").json()["path"]["points"] == st["path"]["points"]
    finally:
        httpx.post(server + "/api/control", json={"x_ref": 0.0, "y_ref": 0.0})   # ends the path
        page.close()
