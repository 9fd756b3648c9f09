"""The HMI: the live simulation and its validation (no server), the JSON API on a real server, and
the page in a real browser (Playwright driving Debian's chromium)."""

import json
import math
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from ballplate.errors import InputError
from ballplate.hmi.app import is_loopback, plate_to_world
from ballplate.hmi.live import LiveSim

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
    x, y, z = plate_to_world(0.0, 0.0, 10.0, 0.1, 0.0)   # tilting +x up leans the normal towards -x
    assert x < 0 and z == pytest.approx(10 * math.cos(0.1))


# --- a real server ---------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(*extra, params=None):
    port = _free_port()
    # a plain environment: NiceGUI switches to its own test mode when it sees pytest's variables
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    proc = subprocess.Popen([sys.executable, "-m", "ballplate.cli", "hmi", "--port", str(port), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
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
        pytest.fail("the HMI server did not come up: " + (proc.stdout.read() if proc.stdout else ""))
    return proc, url


@pytest.fixture(scope="module")
def server():
    proc, url = _start_server()
    yield url
    proc.terminate()
    proc.wait(timeout=10)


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


def test_a_token_guards_everything():
    secret = "s3cret-token-for-the-test"
    proc, url = _start_server("--token", secret, params={"token": secret})
    try:
        assert httpx.get(url + "/api/state").status_code == 401
        assert httpx.get(url + "/").status_code == 401
        assert httpx.get(url + "/api/state", params={"token": "wrong-token-wrong-token"}).status_code == 401
        r = httpx.get(url + "/", params={"token": secret})
        assert r.status_code == 200 and "ballplate_token" in r.headers.get("set-cookie", "")
        assert httpx.get(url + "/api/state", headers={"authorization": f"Bearer {secret}"}).status_code == 200
        assert httpx.get(url + "/api/state", cookies={"ballplate_token": secret}).status_code == 200
        # the page's socket needs it too
        r = httpx.get(url + "/_nicegui_ws/socket.io/", params={"EIO": "4", "transport": "polling"})
        assert r.status_code == 401
    finally:
        proc.terminate()
        proc.wait(timeout=10)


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
        const chart = getElement(el.id.slice(1)).chart;   // NiceGUI's handle on the ECharts instance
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


def test_two_tabs_see_the_same_simulation(server, browser):
    a, b = browser.new_page(), browser.new_page()
    a.goto(server + "/")
    b.goto(server + "/")
    httpx.post(server + "/api/control", json={"y_ref": -0.03})
    for page in (a, b):   # each page shows it within a few refreshes (seconds on a loaded machine)
        assert _wait(lambda: "-30" in page.get_by_test_id("y-ref").inner_text(), 10)
    a.close()
    b.close()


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


def test_step_metrics_only_for_an_axis_that_stepped():
    sim = LiveSim()
    sim.step(200)
    sim.control({"x_ref": 0.04})          # y keeps its reference: no metrics for it, however it wobbles
    sim.step(5000)
    m = sim.step_metrics()
    assert "settling_time_s" in m["x"] and "settling_time_s" not in m["y"]
    sim.control({"x_ref": 0.0402})        # under the 1 mm band: not a step, the metrics stay
    assert "settling_time_s" in sim.step_metrics()["x"]
    sim.step(12000)                        # the step's start has left the 10 s history: no metrics
    assert "settling_time_s" not in sim.step_metrics()["x"]
