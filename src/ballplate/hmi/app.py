"""The browser HMI (Fig. 23, and more) and its JSON API, on NiceGUI: the routes, the page
(``hmi.page``), the guard (``hmi.guard``) and the server.

- ``GET /api/state``: the live state (SI units).
- ``POST /api/control``: any of ``x_ref, y_ref, kp, ki, kd, disturbances, push: {fx, fy}, pause,
  reset, plant, controller, path: {kind: none|circle|figure8|square, size (m), period (s)} or {kind:
  drawn, points: [[x, y], ...] (m), period (s)}, mpc_motor_angle_limit_deg, mpc_tilt_limit_deg,
  mpc_tilt_rate_limit_deg_s`` (the MPC's limits, live; refused for another law), as
  ``application/json``. A bad body is answered 422 with ``{"error": ...}`` (which
  never repeats the body) and changes nothing.

Every request passes ``hmi.guard.Guard`` first: Host, Origin, content type, size, and a token
beyond loopback.

No endpoint evaluates or opens anything the request names. Every control of the page has a
``data-testid`` (x-ref, y-ref, kp, ki, kd, mpc-motor-angle-limit-deg, mpc-tilt-limit-deg,
mpc-tilt-rate-limit-deg-s and their fields x-ref-value ... mpc-tilt-rate-limit-deg-s-value, disturbances,
push, plant, pause, reset, preset-*, path, path-size, path-period, path-pad, scope, scope-freeze, scope-span, scene,
tilt-x5) and an
accessible name.
"""

from __future__ import annotations

import ipaddress

from fastapi import Request  # at module level: the route's annotation is resolved from here
from fastapi.responses import JSONResponse

from ..errors import InputError
from .live import LiveSim
from .page import Page


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def register(sim: LiveSim) -> None:
    """Add the API routes and the page for ``sim`` to NiceGUI's app."""
    from nicegui import app, ui

    @app.get("/api/state")
    def api_state():
        return sim.state()

    @app.post("/api/control")
    async def api_control(request: Request):
        try:
            body = await request.json()
        except Exception:
            return JSONResponse({"error": "body: not valid JSON"}, status_code=422)
        try:
            return sim.control(body)
        except InputError as exc:
            return JSONResponse({"error": str(exc)}, status_code=422)

    @ui.page("/")
    def index():
        Page(sim, ui).build()

    app.on_startup(sim.start)
    app.on_shutdown(sim.stop)


RECONNECT_S = 10.0   # s NiceGUI keeps a disconnected page's state (its default: 3 s)
PAGE_CONNECT_S = 15.0   # s a served page has to open its socket before it is let go
PRUNE_EVERY_S = 2.0     # s between looks for such pages


def allowed_hosts(host: str, extra=()) -> set[str]:
    """The names the server answers to: loopback, the address it is bound to (unless a wildcard),
    and ``extra`` (``--allow-host``)."""
    from .guard import LOOPBACK_NAMES
    names = set(LOOPBACK_NAMES) | {h.lower() for h in extra}
    if host not in ("0.0.0.0", "::", ""):
        names.add(host.lower())
    return names


def serve(sim: LiveSim, host: str = "127.0.0.1", port: int = 8080, *, allow_hosts=(), token: str | None = None) -> None:
    """Run the HMI until interrupted, behind ``hmi.guard.Guard``."""
    from nicegui import Client, app, ui

    from .guard import Guard
    app.add_middleware(Guard, allowed_hosts=allowed_hosts(host, allow_hosts), token=token,
                       pages_open=lambda: len(Client.instances))
    register(sim)
    # a page that never opened its socket (a script fetching "/") is let go after PAGE_CONNECT_S,
    # not NiceGUI's 60 s: with the guard's page limit, page loads in a loop cannot hold the server's memory
    app.timer(PRUNE_EVERY_S, lambda: Client.prune_instances(client_age_threshold=PAGE_CONNECT_S))
    # a tab whose browser is starved of CPU for a few seconds misses the socket's pings; within
    # RECONNECT_S it gets its page back as it was, later the page reloads (and loses what was typed)
    ui.run(host=host, port=port, reload=False, show=False, title="ballplate HMI", show_welcome_message=False,
           uvicorn_logging_level="warning", reconnect_timeout=RECONNECT_S)
