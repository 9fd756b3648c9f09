"""A screenshot of the running HMI (our Fig. 23): ``python -m ballplate.hmi.screenshot OUT.png``.

Starts ``ballplate hmi`` on a free loopback port in a subprocess, opens the page in Debian's
chromium through Playwright, steps the reference so that the scopes and the 3-D view show a
response, waits, photographs the page and stops the server.

``ballplate reproduce`` runs this module as a program: the report and the HMI are one layer of the
package and may not import each other, and the HMI serves from its own process anyway. The last
line on stdout is a JSON object describing the picture. Exit status: 0 written; 3 chromium or
Playwright is missing (stderr says which, and how to get it); 1 anything else went wrong.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

UNAVAILABLE = 3          # exit status: no browser to take it with
SIZE = (1280, 900)       # px, the viewport photographed
BEFORE_STEP_S = 1.0      # s of rest on the scopes before the step
AFTER_STEP_S = 3.0       # s of response after it
STEP = (0.05, -0.03)     # m, the reference stepped to (x, y)


class Unavailable(RuntimeError):
    """No chromium or no Playwright: the picture cannot be taken on this machine."""


def find_chromium() -> str:
    """The browser: $BALLPLATE_CHROMIUM if set, else Debian's chromium; Unavailable if either is missing."""
    path = os.environ.get("BALLPLATE_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not os.path.exists(path):
        raise Unavailable(f"chromium not found at {path} (Debian: apt-get install chromium; or set BALLPLATE_CHROMIUM)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        raise Unavailable("the Python package playwright is not installed (pip install playwright)") from None
    return path


def take_screenshot(path, *, plant: str = "nonlinear", chromium: str | None = None, size=SIZE) -> dict:
    """Photograph the HMI serving ``plant`` into ``path`` (PNG); returns what it shows."""
    import httpx
    chromium = chromium or find_chromium()
    from playwright.sync_api import sync_playwright
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    # a plain environment: NiceGUI switches to its own test mode when it sees pytest's variables
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    log = tempfile.TemporaryFile("w+")   # not a pipe: one nobody reads can fill up and stop the server
    proc = subprocess.Popen([sys.executable, "-m", "ballplate.cli", "hmi", "--port", str(port), "--plant", plant],
                            stdout=subprocess.DEVNULL, stderr=log, text=True, env=env)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                httpx.get(url + "/api/state", timeout=1)
                break
            except httpx.HTTPError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    log.seek(0)
                    raise RuntimeError("the HMI server did not come up: " + log.read()[-500:])
                time.sleep(0.3)
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu"])
            try:
                page = browser.new_page(viewport={"width": size[0], "height": size[1]})
                page.goto(url + "/")
                page.get_by_test_id("scene").wait_for()
                page.wait_for_timeout(BEFORE_STEP_S * 1000)
                stepped = httpx.post(url + "/api/control", json={"x_ref": STEP[0], "y_ref": STEP[1]}).json()
                page.wait_for_timeout(AFTER_STEP_S * 1000)
                state = httpx.get(url + "/api/state").json()
                page.screenshot(path=str(path))
            finally:
                browser.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
    return {"path": str(path), "width": size[0], "height": size[1], "plant": plant, "step_at_s": stepped["t"],
            "t_s": state["t"], "x_ref_m": STEP[0], "y_ref_m": STEP[1], "x_m": state["x"], "y_m": state["y"]}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) not in (1, 2):
        print("usage: python -m ballplate.hmi.screenshot OUT.png [PLANT]", file=sys.stderr)
        return 2
    try:
        info = take_screenshot(argv[0], **({"plant": argv[1]} if len(argv) == 2 else {}))
    except Unavailable as exc:
        print(f"no screenshot: {exc}", file=sys.stderr)
        return UNAVAILABLE
    except Exception as exc:  # one line for the report, not a traceback
        print(f"no screenshot: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    sys.exit(main())
