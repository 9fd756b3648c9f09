"""The HMI's JSON API on a real server (a subprocess): what it refuses (content type, origin, host,
size), the token, the state's fields, the controls, page loads in a loop."""


import httpx
import pytest
from hmi_web import PATIENCE_S, start_server, stop_server, wait_for
from hmi_web import get as http_get
from hmi_web import post as http_post


def test_server_refuses_what_it_does_not_expect(server):
    before = http_get(server + "/api/state").json()
    api = server + "/api/control"
    # what a page on another origin can send without asking: text/plain and forms
    r = http_post(api, content=b'{"x_ref": 0.05}', headers={"content-type": "text/plain"})
    assert r.status_code == 415
    r = http_post(api, data={"x_ref": "0.05"})
    assert r.status_code == 415
    # another origin, even with the right content type
    r = http_post(api, json={"x_ref": 0.05}, headers={"origin": "http://attacker.example"})
    assert r.status_code == 403
    r = http_get(server + "/api/state", headers={"origin": "http://attacker.example"})
    assert r.status_code == 403
    # a name the server does not answer to (DNS rebinding)
    r = http_get(server + "/api/state", headers={"host": "attacker.example"})
    assert r.status_code == 421
    # a huge body, announced or not, is not read and not echoed
    big = b'{"x_ref": "' + b"A" * 10_000_000 + b'"}'
    r = http_post(api, content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and len(r.content) < 200
    r = http_post(api, content=iter([big[:5_000], big[5_000:20_000]]), headers={"content-type": "application/json"})
    assert r.status_code == 413
    # numbers beyond a float, and an error message that does not repeat the input
    r = http_post(api, content=b'{"kp": ' + b"9" * 400 + b"}", headers={"content-type": "application/json"})
    assert r.status_code == 422 and "999" not in r.text
    r = http_post(api, json={"plant": "<script>alert(1)</script>"})
    assert r.status_code == 422 and "script" not in r.text
    after = http_get(server + "/api/state").json()
    assert after["x_ref"] == before["x_ref"] and after["kp"] == before["kp"]
    # the page's own origin is fine
    r = http_post(api, json={"x_ref": before["x_ref"]}, headers={"origin": server})
    assert r.status_code == 200


@pytest.mark.slow
def test_a_token_guards_everything():
    secret = "s3cret-token-for-the-test"
    proc, url = start_server("--token", secret, params={"token": secret})
    try:
        assert http_get(url + "/api/state").status_code == 401
        assert http_get(url + "/").status_code == 401
        assert http_get(url + "/api/state", params={"token": "wrong-token-wrong-token"}).status_code == 401
        # the page opened with the token: the cookie, and the address without the token
        r = http_get(url + "/", params={"token": secret})
        assert r.status_code == 303 and r.headers["location"] == "/" and "ballplate_token" in r.headers["set-cookie"]
        assert http_get(url + "/", cookies={"ballplate_token": secret}).status_code == 200
        assert http_get(url + "/api/state", headers={"authorization": f"Bearer {secret}"}).status_code == 200
        assert http_get(url + "/api/state", cookies={"ballplate_token": secret}).status_code == 200
        # the page's socket needs it too
        r = http_get(url + "/_nicegui_ws/socket.io/", params={"EIO": "4", "transport": "polling"})
        assert r.status_code == 401
    finally:
        stop_server(proc)


def test_api_state_fields(server):
    s = http_get(server + "/api/state").json()
    for k in ("t", "x", "y", "x_ref", "y_ref", "theta_x", "theta_y", "alpha_x", "alpha_y", "volt_x", "volt_y",
              "kp", "ki", "kd", "disturbances", "plant", "ball_on_plate"):
        assert k in s


def test_api_control_and_refusals(server):
    r = http_post(server + "/api/control", json={"x_ref": 0.02})
    assert r.status_code == 200 and r.json()["x_ref"] == 0.02
    for body in ([1], {"x_ref": 1.0}, {"kp": -3}, {"kp": 1e9}, {"unknown": 1}, {"push": {"fx": "hard"}},
                 {"disturbances": "on"}):
        r = http_post(server + "/api/control", json=body)
        assert r.status_code == 422 and "error" in r.json()
    r = http_post(server + "/api/control", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422
    r = http_post(server + "/api/control", content=b"NaN", headers={"content-type": "application/json"})
    assert r.status_code == 422
    s = http_get(server + "/api/state").json()   # the server lives on, nothing changed
    assert s["x_ref"] == 0.02 and s["kp"] > 0


@pytest.mark.slow
def test_page_loads_in_a_loop_are_capped_and_let_go():
    from ballplate.hmi.app import PAGE_CONNECT_S, PRUNE_EVERY_S
    from ballplate.hmi.guard import MAX_PAGES
    proc, url = start_server()
    try:
        with httpx.Client(timeout=PATIENCE_S) as c:
            codes = [c.get(url + "/").status_code for _ in range(MAX_PAGES + 8)]
            assert codes.count(200) == MAX_PAGES and codes[MAX_PAGES:] == [503] * 8
            assert "pages: at most" in c.get(url + "/").json()["error"]
            assert c.get(url + "/api/state").status_code == 200
            # none of them opened its socket: let go after PAGE_CONNECT_S, and pages are served again
            assert wait_for(lambda: c.get(url + "/").status_code == 200, PAGE_CONNECT_S + 3 * PRUNE_EVERY_S + 5, 1.0)
    finally:
        stop_server(proc)
