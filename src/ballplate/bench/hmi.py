"""``ballplate bench``'s HMI figures: the simulation thread's pace, and the HMI as its users see it
(a real server, pages in Debian's chromium through Playwright: bytes per tab, real-time factor with
tabs open, a typed gain's latency)."""

from __future__ import annotations

import os
import time
from typing import Any, Callable

import numpy as np

from ..params import Params


def hmi_realtime(p: Params, seconds: float) -> dict:
    """The HMI's simulation thread left to run for ``seconds``: simulated over wall time."""
    from ..hmi.live import LiveSim
    sim = LiveSim(p, x_ref=0.05, y_ref=-0.03)
    sim.start()
    try:
        time.sleep(0.5)
        t0, w0 = sim.state()["t"], time.perf_counter()
        time.sleep(seconds)
        t1, w1 = sim.state()["t"], time.perf_counter()
    finally:
        sim.stop()
    return {"hmi_seconds": w1 - w0, "hmi_realtime_ratio": (t1 - t0) / (w1 - w0)}


def _frame_counter(box: list[int]) -> Callable[[Any], None]:
    """A page's websocket handler adding the bytes of every frame it receives to ``box[0]``."""
    def on_socket(ws) -> None:
        ws.on("framereceived", lambda f: box.__setitem__(0, box[0] + len(f)))
    return on_socket


def hmi_in_browsers(seconds: float = 10.0, tabs: int = 3, knob_trials: int = 10,
                    chromium: str = "/usr/bin/chromium") -> dict:
    """The HMI as its users see it: a real server, pages in Debian's chromium (Playwright).

    With one tab and then with ``tabs`` tabs open, over ``seconds`` each: the websocket bytes per
    second each tab receives and the simulation's real-time factor (simulated over wall time, from
    ``/api/state``). With ``tabs`` tabs: the bytes per tab again with every scope at its 30 s span,
    and the latency from typing a gain into a page (Enter) until the simulation has it (polled every
    10 ms), median over ``knob_trials``.
    """
    import socket
    import subprocess
    import sys

    import httpx
    from playwright.sync_api import sync_playwright
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    proc = subprocess.Popen([sys.executable, "-m", "ballplate.cli", "hmi", "--port", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    url = f"http://127.0.0.1:{port}"

    def sim_t() -> float:
        return httpx.get(url + "/api/state", timeout=30).json()["t"]

    def measure(pages, received) -> tuple[list[float], float]:
        start = [r[0] for r in received]
        s0, w0 = sim_t(), time.perf_counter()
        pages[0].wait_for_timeout(seconds * 1000)
        s1, w1 = sim_t(), time.perf_counter()
        return [(r[0] - a) / (w1 - w0) for r, a in zip(received, start)], (s1 - s0) / (w1 - w0)

    res: dict = {"hmi_tabs": tabs, "hmi_measured_s": seconds}
    try:
        for _ in range(200):
            try:
                httpx.get(url + "/api/state", timeout=1)
                break
            except httpx.HTTPError:
                time.sleep(0.3)
        # a ball in motion (a step, then the motors' stick-slip cycle): every part of the page updates
        httpx.post(url + "/api/control", json={"x_ref": 0.05, "y_ref": -0.03})
        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu"])
            pages: list[Any] = []
            received: list[list[int]] = []
            for n in sorted({1, tabs}):
                while len(pages) < n:
                    page = b.new_page(viewport={"width": 1400, "height": 900})
                    box = [0]
                    received.append(box)
                    page.on("websocket", _frame_counter(box))
                    page.goto(url + "/")
                    pages.append(page)
                pages[0].wait_for_timeout(3000)
                rates, rt = measure(pages, received)
                res[f"hmi_bytes_per_s_per_tab_{n}_tabs"] = rates
                res[f"hmi_realtime_factor_{n}_tabs"] = rt
            for page in pages:
                page.get_by_test_id("scope-span").get_by_text("30 s").click()
            pages[0].wait_for_timeout(3000)
            res["hmi_bytes_per_s_per_tab_span_30_s"], _ = measure(pages, received)
            lat = []
            field = pages[0].get_by_test_id("kd-value")
            with httpx.Client(base_url=url) as poll:   # one connection: the latency is the page's, not TCP's
                for k in range(knob_trials):
                    value = round(6.0 + 0.1 * (k + 1), 2)
                    field.click()
                    field.fill(str(value))
                    t0 = time.perf_counter()
                    field.press("Enter")
                    while poll.get("/api/state").json()["kd"] != value and time.perf_counter() - t0 < 5:
                        time.sleep(0.01)
                    lat.append(time.perf_counter() - t0)
            b.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    res.update({"hmi_bytes_per_s_per_tab": res[f"hmi_bytes_per_s_per_tab_{tabs}_tabs"],
                "hmi_realtime_factor_with_tabs": res[f"hmi_realtime_factor_{tabs}_tabs"],
                "hmi_knob_latency_median_ms": float(np.median(lat)) * 1e3, "hmi_knob_latency_max_ms": max(lat) * 1e3})
    return res
