"""The browser HMI (Fig. 23, and more) and its JSON API, on NiceGUI.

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
import json
import math
import time

from fastapi import Request  # at module level: the route's annotation is resolved from here
from fastapi.responses import JSONResponse

from ..errors import InputError
from .live import LIVE_PLANTS, MAX_DRAWN, MPC_LIVE, PUSH_FORCE, LiveSim
from .scope import APPEND_JS, DEFAULT_SPAN, SCOPE_ACK_S, SCOPE_S, SPANS, chart, scope_payload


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
        _page(sim, ui)

    app.on_startup(sim.start)
    app.on_shutdown(sim.stop)


def _testid(el, name: str):
    return el.props(f'data-testid="{name}"')


def _label(el, text: str):
    """An accessible name for a control that shows no text of its own (a knob, a field, a group)."""
    return el.props(f'aria-label="{text}"')


def _real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _pad_svg(points, side: float, reach: float, closed: bool = False) -> str:
    """The draw pad's picture: the plate's outline, the square the ball may be asked to reach (dashed)
    and ``points`` (plate m) as a line. Only numbers of ours go into it."""
    def px(x, y):
        return (x / side + 0.5) * PAD_PX, (0.5 - y / side) * PAD_PX
    r0, r1 = px(-reach, reach)
    w = 2 * reach / side * PAD_PX
    out = [f'<rect x="1" y="1" width="{PAD_PX - 2}" height="{PAD_PX - 2}" fill="#f8fafc" stroke="#475569"/>',
           f'<rect x="{r0:.1f}" y="{r1:.1f}" width="{w:.1f}" height="{w:.1f}" fill="none" stroke="#94a3b8" '
           'stroke-dasharray="4 3"/>',
           f'<circle cx="{PAD_PX / 2}" cy="{PAD_PX / 2}" r="2" fill="#475569"/>']
    if len(points) >= 2:
        d = " ".join(f"{a:.1f},{b:.1f}" for a, b in (px(float(x), float(y)) for x, y in points))
        tag = "polygon" if closed else "polyline"
        out.append(f'<{tag} points="{d}" fill="none" stroke="#0f766e" stroke-width="2"/>')
    return "".join(out)


def _guarded(cls, accepts):
    """``cls`` whose value from a browser event is kept only if ``accepts(element, value)``: a value no
    page of ours sends (a crafted socket message: a string for a knob, an index past a toggle's
    options) leaves the control as it is, instead of raising in NiceGUI or in our handlers."""
    class Guarded(cls):
        def _event_args_to_value(self, e):
            try:
                v = super()._event_args_to_value(e)
            except Exception:   # NiceGUI's own conversion failed on it (float("x"), a bad index)
                return self.value
            return v if accepts(self, v) else self.value
    Guarded.__name__ = f"Guarded{cls.__name__}"
    return Guarded


def _controls(ui):
    """The page's control classes, each guarded (:func:`_guarded`)."""
    def in_range(el, v):
        return _real(v) and el.props["min"] <= v <= el.props["max"]

    class Knob(_guarded(ui.knob, in_range)):
        # the browser's knob keeps the value it was turned to: NiceGUI's default echoes every
        # change back from the server, and an echo that arrives while keys are still being pressed
        # resets the knob to an older value (40 quick ArrowUps gave 5-34 steps)
        LOOPBACK = False

    one_of = lambda el, v: v in el._values   # noqa: E731  (the options' values, as NiceGUI keeps them)
    return {"knob": Knob,
            "number": _guarded(ui.number, lambda el, v: v is None or in_range(el, v)),
            "switch": _guarded(ui.switch, lambda el, v: isinstance(v, bool)),
            "select": _guarded(ui.select, one_of),
            "toggle": _guarded(ui.toggle, one_of)}


def _page(sim: LiveSim, ui) -> None:
    from ..params import limits
    from .mechanism import EXAGGERATION, MechanismView
    p = sim.params
    lim = limits(p)                       # the same ranges as the API, the scenarios and the CLI
    half_mm = lim.reference * 1e3
    st = sim.state()
    c = _controls(ui)
    Knob = c["knob"]
    # set while update() writes the simulation's state into this page's controls: a change that
    # comes from the server is shown, never sent back (it would round the gains to the knobs' step)
    from_server = [False]
    touched: dict = {}   # key -> when this page's user last changed it (monotonic s)

    def control(**kw):
        try:
            sim.control(kw)
        except InputError as exc:
            ui.notify(str(exc), type="negative")

    def user_value(key: str, value) -> None:
        """A value this page's user set (SI): sent as it is, whatever the simulation has now."""
        if from_server[0] or value is None:
            return
        touched[key] = time.monotonic()
        control(**{key: value})

    ui.page_title("ballplate HMI")
    with ui.header().classes("items-center gap-x-4 gap-y-1 bg-slate-800 flex-wrap px-3 py-2"):
        ui.label("ballplate - ball-balancing platform").classes("text-lg font-bold")
        plant = _testid(c["select"](list(LIVE_PLANTS), value=st["plant"], label="plant"), "plant")
        _label(plant.classes("w-36").props("dark dense options-dense"), "plant model")
        from ..sim.controllers import CONTROLLER_NAMES
        ctl = _testid(c["select"](list(CONTROLLER_NAMES), value=st["controller"], label="controller"), "controller")
        _label(ctl.classes("w-28").props("dark dense options-dense"), "named controller: " + ", ".join(CONTROLLER_NAMES))
        pause = _label(_testid(ui.button("pause"), "pause"), "pause or resume the simulation")
        _label(_testid(ui.button("reset", on_click=lambda: control(reset=True)), "reset"), "reset the simulation")
        status = ui.label().classes("text-base").props('aria-live="polite"')

    plant.on_value_change(lambda e: from_server[0] or e.value == sim.state()["plant"] or control(plant=e.value))
    ctl.on_value_change(lambda e: from_server[0] or e.value == sim.state()["controller"] or control(controller=e.value))
    gains_on = [True]   # the LQR has no PID gains: their knobs and fields are disabled while it runs
    limits_on = [True]  # ... and only the MPC has limits
    pause.on_click(lambda: control(pause=not sim.state()["paused"]))

    knobs, fields, editing = {}, {}, set()   # a field being typed into is not overwritten

    def add_control(key: str, label: str, short: str, scale: float, step: float, lo: float, hi: float, fmt: str,
                    **style):
        """A knob and a numeric field for ``key`` (shown in SI x ``scale``); ``label`` names both for
        screen readers, ``short`` is the field's visible label."""
        with ui.column().classes("items-center gap-1"):
            k = Knob(round(st[key] * scale, 2), min=lo, max=hi, step=step, show_value=True,
                     track_color="grey-3", **style)
            _label(_testid(k, key.replace("_", "-")), label)
            k.on_value_change(lambda e: user_value(key, e.value / scale))
            n = c["number"](label=short, value=round(st[key] * scale, 3), min=lo,
                          max=hi, step=step, format=fmt).classes("w-20").props("dense")
            _label(_testid(n, key.replace("_", "-") + "-value"), label + ", typed")
            n.on("focus", lambda e: editing.add(key))
            n.on("blur", lambda e: editing.discard(key))
            # the event's own value: what was typed, whatever the server-side copy holds by then
            n.on("change", lambda e: user_value(key, _typed(e.args, scale)))
            knobs[key] = (k, scale, step)
            fields[key] = (n, scale, 0.5 * 10 ** -int(fmt[-2]))   # half the field's last digit

    with ui.row().classes("w-full gap-3 items-start flex-wrap"):
        with ui.card().classes("items-center w-full sm:w-80 p-3"):
            ui.label("reference [mm]").classes("font-bold")
            with ui.row().classes("gap-4"):
                for key, axis in (("x_ref", "x"), ("y_ref", "y")):
                    add_control(key, f"{axis} reference in mm", f"{axis} [mm]", 1e3, 1.0, -half_mm, half_mm, "%.1f",
                                size="90px")
            ui.label("outer PID gains").classes("font-bold mt-2")
            with ui.row().classes("gap-2"):
                for key in ("kp", "ki", "kd"):
                    add_control(key, f"outer {key.upper()}", key.upper(), 1.0, 0.01, 0.0, lim.max_gain, "%.3f",
                                size="70px", color="teal")
            with ui.row().classes("gap-1"):
                for label, g in _presets(sim).items():
                    b = ui.button(label, on_click=lambda g=g: control(kp=g[0], ki=g[1], kd=g[2]))
                    _label(_testid(b.props("dense flat no-caps size=sm"), "preset-" + label.replace(" ", "-")),
                           f"gains of {label}")
            ui.label("MPC limits [deg, deg/s]").classes("font-bold mt-2")
            with ui.row().classes("gap-2"):
                for key, label, short, lo, hi, step in (
                        ("mpc_motor_angle_limit_deg", "MPC motor angle limit in degrees", "motor", 5.0, 65.0, 1.0),
                        ("mpc_tilt_limit_deg", "MPC plate tilt limit in degrees", "tilt", 1.0, 20.0, 0.5),
                        ("mpc_tilt_rate_limit_deg_s", "MPC tilt rate limit in degrees per second", "rate", 10.0,
                         1000.0, 10.0)):
                    add_control(key, label, short, 1.0, step, lo, hi, "%.1f", size="70px", color="orange")
            ui.label("path to follow").classes("font-bold mt-2")
            with ui.row().classes("items-center gap-2"):
                pkind = c["select"]({"none": "none", "circle": "circle", "figure8": "figure-8", "square": "square",
                                     "drawn": "drawn"}, value="none", label="path")
                _label(_testid(pkind.classes("w-28"), "path"), "path for the ball to follow")
                psize = c["number"](label="size [mm]", value=50.0, min=5.0, max=2 * half_mm, step=1.0,
                                    format="%.0f").classes("w-20").props("dense")
                _label(_testid(psize, "path-size"),
                       "path size in mm: a circle's radius, a figure-8's half width, a square's side")
                pperiod = c["number"](label="lap [s]", value=6.0, min=1.0, max=60.0, step=0.5,
                                      format="%.1f").classes("w-20").props("dense")
                _label(_testid(pperiod, "path-period"), "time of one lap in s")

            def on_path(_=None):
                if from_server[0] or psize.value is None or pperiod.value is None:
                    return
                if pkind.value == "drawn":   # drawn on the pad below; the select only shows it
                    if stroke:
                        send_stroke()
                    return
                control(path={"kind": pkind.value, "size": float(psize.value) / 1e3, "period": float(pperiod.value)})
            pkind.on_value_change(on_path)
            psize.on("change", on_path)
            pperiod.on("change", on_path)
            # the pad: the plate seen from above (x right, y up); a stroke drawn on it becomes a closed
            # path (LiveSim._validate_drawn), one lap in the lap time above
            side = p.platform.side
            stroke: list = []
            drawing = [False]
            shown_path = [None]

            def send_stroke():
                r = lim.reference
                pts = [[min(max(x, -r), r), min(max(y, -r), r)] for x, y in stroke]
                control(path={"kind": "drawn", "points": pts, "period": float(pperiod.value or 6.0)})

            def on_pad(e):
                x, y = e.image_x, e.image_y
                if not (_real(x) and _real(y) and 0.0 <= x <= PAD_PX and 0.0 <= y <= PAD_PX):
                    return            # not a pad of ours that sent it
                pt = ((x / PAD_PX - 0.5) * side, (0.5 - y / PAD_PX) * side)
                if e.type == "mousedown":
                    drawing[0] = True
                    stroke[:] = [pt]
                elif e.type == "mousemove" and drawing[0]:
                    if len(stroke) < MAX_DRAWN:
                        stroke.append(pt)
                    if len(stroke) % 4:
                        return        # the pad redrawn every 4th point: a stroke is 60 events a second
                elif e.type in ("mouseup", "mouseleave") and drawing[0]:
                    drawing[0] = False
                    if len(stroke) >= 3:
                        send_stroke()
                else:
                    return
                pad.content = _pad_svg(stroke, side, lim.reference)

            ui.label("or draw a loop on the plate:").classes("text-sm")
            pad = ui.interactive_image(size=(PAD_PX, PAD_PX), content=_pad_svg([], side, lim.reference),
                                       events=["mousedown", "mousemove", "mouseup", "mouseleave"], on_mouse=on_pad,
                                       sanitize=False).classes("border rounded").style(
                                           f"width: {PAD_PX}px; height: {PAD_PX}px; cursor: crosshair")
            _label(_testid(pad, "path-pad"), "draw a closed path for the ball with the mouse")
            ui.separator()
            dist = _testid(c["switch"]("periodic disturbances", value=st["disturbances"]), "disturbances")
            _label(dist, "periodic disturbances")
            dist.on_value_change(lambda e: from_server[0] or control(disturbances=bool(e.value)))
            with ui.row().classes("items-center"):
                direction = c["select"]({0: "+x", 90: "+y", 180: "-x", 270: "-y", 45: "+x +y"}, value=180,
                                      label="push towards").classes("w-32")
                _label(direction, "push direction")
                push = _label(_testid(ui.button("push"), "push"), "push the ball")

                def on_push():
                    a = math.radians(direction.value)
                    control(push={"fx": PUSH_FORCE * math.cos(a), "fy": PUSH_FORCE * math.sin(a)})
                push.on_click(on_push)
            metrics = ui.label().classes("text-xs whitespace-pre font-mono")
        with ui.card().classes("items-center p-2 gap-1"):
            scene = _testid(ui.scene(width=300, height=270, grid=False, background_color="#f4f6fa",
                                     fps=round(1 / SCENE_S)), "scene")
            _label(scene, "3-D view of the mechanism").props('role="img"')
            view = MechanismView(scene, p)
            # from the +x, -y side and above, like the multibody videos: both links and couplers show
            scene.move_camera(x=150, y=-165, z=125, look_at_x=15, look_at_y=10, look_at_z=58)
            x5 = _testid(c["switch"](f"tilt x{EXAGGERATION:g}", value=False), "tilt-x5")
            _label(x5, f"exaggerate the tilt {EXAGGERATION:g} times")
            with x5:
                ui.tooltip(f"plate, ball, reference and motor angles drawn {EXAGGERATION:g} times larger; the "
                           "couplers are stretched to meet the plate, so the linkage only approximately closes")
            ui.label().classes("text-xs text-gray-600 max-w-[290px] text-center").bind_text_from(
                x5, "value", lambda on: (f"angles x{EXAGGERATION:g}: the couplers only approximately attach"
                                         if on else "the mechanism as the multibody model builds it"))
        with _testid(ui.column().classes("grow basis-[320px] min-w-0 max-w-[600px] gap-1"), "scope"):
            with ui.row().classes("items-center gap-3"):
                freeze = _label(_testid(c["switch"]("freeze", value=False), "scope-freeze"), "freeze the scopes")
                span = c["toggle"]({s_: f"{s_:g} s" for s_ in SPANS}, value=DEFAULT_SPAN).props("dense no-caps")
                _label(_testid(span, "scope-span"), "time span of the scopes").props('role="group"')
            charts = [chart(ui, "ball position [mm]", ["x", "x ref", "y", "y ref"]),
                      chart(ui, "motor angle [deg]", ["θx", "θy"]),
                      chart(ui, "platform tilt [deg]", ["αx", "αy"]),
                      chart(ui, "motor voltage [V]", ["Vx", "Vy"])]

    # what this page's scopes hold: the newest time sent, and whether they must be filled afresh
    scope = {"t": None, "full": True, "last": -math.inf}
    # unfrozen, or another span: the span afresh (less than all that was missed, after a long freeze)
    freeze.on_value_change(lambda e: scope.update(full=True))
    span.on_value_change(lambda e: scope.update(full=True))
    ui.add_body_html(APPEND_JS)
    next_metrics, next_scene = [0.0], [0.0]

    def show(el, value):
        from_server[0] = True
        try:
            el.set_value(value)
        finally:
            from_server[0] = False

    async def update():
        s = sim.state()
        status.set_text(
            (f"t = {s['t']:.2f} s" + ("  (paused)" if s["paused"] else "")) if s["ball_on_plate"]
            else f"THE BALL LEFT THE PLATE at t = {s['fell_at']:.2f} s - press reset")
        status.classes(replace="text-base text-red-300 font-bold" if not s["ball_on_plate"] else "text-base")
        pause.set_text("resume" if s["paused"] else "pause")
        now = time.monotonic()
        for key, (k, scale, step) in knobs.items():   # another tab or the API may have changed it
            # ... but not a knob this page's user is turning: their keys may still be on the way
            if now - touched.get(key, -math.inf) > TOUCH_HOLD_S and abs(k.value - s[key] * scale) > 0.5 * step:
                show(k, round(s[key] * scale, 2))
        for key, (n, scale, tol) in fields.items():
            if key not in editing and (n.value is None or abs(float(n.value) - s[key] * scale) > tol):
                show(n, round(s[key] * scale, 3))
        if dist.value != s["disturbances"]:
            show(dist, s["disturbances"])
        want = s["path"]["kind"] if s["path"] else "none"   # another tab, the API or a typed reference
        if pkind.value != want:
            show(pkind, want)
        drawn = s["path"]["points"] if s["path"] and s["path"]["kind"] == "drawn" else None
        if drawn != shown_path[0] and not drawing[0]:   # the loop being followed, on the pad
            shown_path[0] = drawn
            pad.content = _pad_svg([tuple(q) for q in drawn] if drawn else [], side, lim.reference, closed=True)
        if plant.value != s["plant"]:
            show(plant, s["plant"])
        if ctl.value != s["controller"]:
            show(ctl, s["controller"])
        if gains_on[0] != s["pid_gains"]:
            gains_on[0] = s["pid_gains"]
            for key in ("kp", "ki", "kd"):
                for el in (knobs[key][0], fields[key][0]):
                    el.enable() if gains_on[0] else el.disable()
        if limits_on[0] != s["mpc_limits"]:   # the limits are the MPC's: disabled for the other laws
            limits_on[0] = s["mpc_limits"]
            for key in MPC_LIVE:
                for el in (knobs[key][0], fields[key][0]):
                    el.enable() if limits_on[0] else el.disable()
        if now >= next_scene[0]:         # as often as the view renders
            next_scene[0] = now + SCENE_S
            view.update(s, EXAGGERATION if x5.value else 1.0)
        if now >= next_metrics[0]:       # the metrics panel is read, not watched: a few times a second
            next_metrics[0] = now + METRICS_S
            metrics.set_text(_metrics_text(sim.step_metrics()))
        if freeze.value or now - scope["last"] < SCOPE_S:
            return
        payload = scope_payload(sim, scope, float(span.value), [c.id for c in charts])
        if payload is None:
            return
        scope["last"] = now
        try:
            # waiting for the browser to have drawn it paces this page's updates to what its browser
            # keeps up with: a tab starved of CPU gets fewer updates, not a queue that grows until
            # its socket times out and the page reloads (losing what was being typed)
            await ui.run_javascript(f"ballplateAppend({json.dumps(payload, separators=(',', ':'))})",
                                    timeout=SCOPE_ACK_S)
        except TimeoutError:   # a browser that slow is not waited for any longer; it has the data
            pass

    ui.timer(UPDATE_S, update)


PAD_PX = 160         # px: the draw pad's side
UPDATE_S = 0.04      # s, page refresh: 25 Hz asked, so that at least 20 Hz arrive
METRICS_S = 0.4      # s between refreshes of the step-metrics panel
SCENE_S = 0.1        # s between frames of the 3-D view (without a GPU a WebGL frame takes chromium 10-14 ms)
TOUCH_HOLD_S = 0.5   # s after a user's change during which the page does not overwrite that knob
RECONNECT_S = 10.0   # s NiceGUI keeps a disconnected page's state (its default: 3 s)
PAGE_CONNECT_S = 15.0   # s a served page has to open its socket before it is let go
PRUNE_EVERY_S = 2.0     # s between looks for such pages


def _typed(args, scale: float):
    """The number a field's change event carries (a string as typed, or a list holding it), in SI;
    None for an empty or unreadable field."""
    if isinstance(args, list):
        args = args[0] if args else None
    try:
        v = float(args)
    except (TypeError, ValueError):
        return None
    return v / scale if math.isfinite(v) else None


def _metrics_text(m: dict) -> str:
    lines = []
    for axis in ("x", "y"):
        a = m[axis]
        lines.append(f"{axis}  error {a['error_mm']:+6.2f} mm")
        if "settling_time_s" in a:
            ts_ = "-" if a["settling_time_s"] is None else f"{a['settling_time_s']:.2f} s"
            lines.append(f"   rise {a['rise_time_s']:.2f} s, settling {ts_}")
            lines.append(f"   overshoot {a['overshoot_pct']:.1f} %")
    if "path" in m:
        pm = m["path"]
        head = (f"following the path: lap {pm['laps']:.1f}" if "rms_mm" not in pm else
                f"following the path\n  RMS {pm['rms_mm']:.1f} mm, max {pm['max_mm']:.1f} mm\n"
                f"  lag {pm['lag_s'] * 1e3:.0f} ms")
        return head + "\n" + "\n".join(lines)
    return "step since the last reference change\n" + "\n".join(lines)


def _presets(sim: LiveSim) -> dict:
    """One-click outer gains: the §IV-E design and the tuned gains of tests 4-6 (§V)."""
    from ..control import CascadeGains
    from ..paper import TUNED_GAINS
    d = (sim.designed_gains or CascadeGains.designed(sim.params)).outer   # the running cascade's design
    return {"design": (d.kp, d.ki, d.kd), **{f"test {n[-1]}": g for n, g in TUNED_GAINS.items()}}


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
