"""The browser HMI (Fig. 23, and more) and its JSON API, on NiceGUI.

- ``GET /api/state``: the live state (SI units).
- ``POST /api/control``: any of ``x_ref, y_ref, kp, ki, kd, disturbances, push: {fx, fy}, pause,
  reset, plant``, as ``application/json``. A bad body is answered 422 with ``{"error": ...}`` (which
  never repeats the body) and changes nothing.

Every request passes ``hmi.guard.Guard`` first: Host, Origin, content type, size, and a token
beyond loopback.

No endpoint evaluates or opens anything the request names. Every control of the page has a
``data-testid``: x-ref, y-ref, kp, ki, kd, disturbances, push, plant, scope, scene.
"""

from __future__ import annotations

import ipaddress
import json
import math

import numpy as np

from fastapi import Request  # at module level: the route's annotation is resolved from here
from fastapi.responses import JSONResponse

from ..errors import InputError
from .live import LIVE_PLANTS, PUSH_FORCE, LiveSim

UPDATE_S = 0.04  # page refresh: 25 Hz asked, so that at least 20 Hz arrive
METRICS_EVERY = 10  # page refreshes between updates of the step-metrics panel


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


def _page(sim: LiveSim, ui) -> None:
    from ..params import limits
    p = sim.params
    lim = limits(p)                       # the same ranges as the API, the scenarios and the CLI
    half_mm = lim.reference * 1e3
    st = sim.state()
    ui.page_title("ballplate HMI")
    with ui.header().classes("items-center gap-4 bg-slate-800 flex-wrap"):
        ui.label("ballplate - ball-balancing platform").classes("text-lg font-bold")
        plant = _testid(ui.select(list(LIVE_PLANTS), value=st["plant"], label="plant"), "plant")
        plant.classes("w-40").props("dark dense options-dense")
        pause = _testid(ui.button("pause"), "pause")
        _testid(ui.button("reset", on_click=lambda: sim.control({"reset": True})), "reset")
        status = ui.label().classes("text-base")

    def control(**kw):
        try:
            sim.control(kw)
        except InputError as exc:
            ui.notify(str(exc), type="negative")

    def on_plant(e):
        if e.value != sim.state()["plant"]:
            control(plant=e.value)
    plant.on_value_change(on_plant)

    def on_pause():
        control(pause=not sim.state()["paused"])
    pause.on_click(on_pause)

    knobs, fields, editing = {}, {}, set()   # a field being typed into is not overwritten
    with ui.row().classes("w-full gap-4 items-start flex-wrap"):
        with ui.card().classes("items-center w-full sm:w-80"):
            ui.label("reference [mm]").classes("font-bold")
            with ui.row():
                for key, label in (("x_ref", "x"), ("y_ref", "y")):
                    with ui.column().classes("items-center"):
                        k = ui.knob(st[key] * 1e3, min=-half_mm, max=half_mm, step=1.0, show_value=True,
                                    size="90px", track_color="grey-3")
                        _testid(k, key.replace("_", "-")).props(f'aria-label="{label} reference in mm"')
                        # a knob moves in 1 mm steps: a difference under half a step is its own rounding
                        k.on_value_change(lambda e, key=key: _knob_to_sim(sim, key, e.value * 1e-3, control,
                                                                           tol=0.5e-3))
                        n = ui.number(label=f"{label} [mm]", value=round(st[key] * 1e3, 2), min=-half_mm, max=half_mm,
                                      step=0.1, format="%.1f").classes("w-24").props("dense")
                        _testid(n, key.replace("_", "-") + "-value")
                        n.on("focus", lambda e, key=key: editing.add(key))
                        n.on("blur", lambda e, key=key: editing.discard(key))
                        n.on("change", lambda e, key=key, n=n: n.value is not None and _knob_to_sim(
                            sim, key, float(n.value) * 1e-3, control))
                        knobs[key] = (k, 1e3, 1.0)
                        fields[key] = (n, 1e3, 0.05)
            ui.label("outer PID gains").classes("font-bold mt-2")
            with ui.row():
                for key, step in (("kp", 0.01), ("ki", 0.01), ("kd", 0.01)):
                    with ui.column().classes("items-center"):
                        k = ui.knob(round(st[key], 2), min=0.0, max=lim.max_gain, step=step, show_value=True,
                                    size="70px", color="teal", track_color="grey-3")
                        _testid(k, key).props(f'aria-label="outer {key.upper()}"')
                        k.on_value_change(lambda e, key=key: _knob_to_sim(sim, key, e.value, control,
                                                                           tol=0.5 * step))
                        n = ui.number(label=key.upper(), value=st[key], min=0.0, max=lim.max_gain, step=0.01,
                                      format="%.3f").classes("w-20").props("dense")
                        _testid(n, key + "-value")
                        n.on("focus", lambda e, key=key: editing.add(key))
                        n.on("blur", lambda e, key=key: editing.discard(key))
                        n.on("change", lambda e, key=key, n=n: n.value is not None and _knob_to_sim(
                            sim, key, float(n.value), control))
                        knobs[key] = (k, 1.0, step)
                        fields[key] = (n, 1.0, 5e-4)
            with ui.row().classes("gap-1"):
                for label, g in _presets(sim).items():
                    _testid(ui.button(label, on_click=lambda g=g: control(kp=g[0], ki=g[1], kd=g[2]))
                            .props("dense flat no-caps size=sm"), "preset-" + label.replace(" ", "-"))
            ui.separator()
            dist = _testid(ui.switch("periodic disturbances", value=st["disturbances"]), "disturbances")
            dist.on_value_change(lambda e: control(disturbances=bool(e.value)))
            with ui.row().classes("items-center"):
                direction = ui.select({0: "+x", 90: "+y", 180: "-x", 270: "-y", 45: "+x +y"}, value=180,
                                      label="push towards").classes("w-32")
                push = _testid(ui.button("push"), "push")

                def on_push():
                    a = math.radians(direction.value)
                    control(push={"fx": PUSH_FORCE * math.cos(a), "fy": PUSH_FORCE * math.sin(a)})
                push.on_click(on_push)
            metrics = ui.label().classes("text-xs whitespace-pre font-mono")
        with ui.card():
            scene = _testid(ui.scene(width=340, height=300, grid=False, background_color="#f4f6fa"), "scene")
            with scene:
                plate = scene.box(p.platform.side * 1e3, p.platform.side * 1e3, p.platform.thickness * 1e3)
                plate.material("#7fb8e6", opacity=0.8)
                ball = scene.sphere(p.ball.radius * 1e3).material("#b8b8c8")
                ref = scene.cylinder(6, 6, 1).material("#e53935").rotate(math.pi / 2, 0, 0)
                scene.box(240, 240, 8).move(0, 0, -80).material("#444a55")
            scene.move_camera(x=-170, y=-210, z=170, look_at_x=0, look_at_y=0, look_at_z=-25)
        with _testid(ui.column().classes("grow basis-[420px] min-w-[300px] max-w-[600px]"), "scope"):
            charts = [_chart(ui, "ball position [mm]", ["x", "x ref", "y", "y ref"]),
                      _chart(ui, "motor angle [deg]", ["θx", "θy"]),
                      _chart(ui, "platform tilt [deg]", ["αx", "αy"]),
                      _chart(ui, "motor voltage [V]", ["Vx", "Vy"])]

    h_ball = (p.platform.thickness / 2 + p.ball.radius) * 1e3
    sent, first, ticks = {"t": None}, [True], [0]
    ui.add_body_html(APPEND_JS)

    def update():
        s = sim.state()
        status.set_text(
            (f"t = {s['t']:.2f} s" + ("  (paused)" if s["paused"] else "")) if s["ball_on_plate"]
            else f"THE BALL LEFT THE PLATE at t = {s['fell_at']:.2f} s - press reset")
        status.classes(replace="text-base text-red-300 font-bold" if not s["ball_on_plate"] else "text-base")
        pause.set_text("resume" if s["paused"] else "pause")
        for key, (k, scale, step) in knobs.items():   # another tab or the API may have changed it
            if abs(k.value - s[key] * scale) > 0.5 * step:
                k.set_value(round(s[key] * scale, 2))
        for key, (n, scale, tol) in fields.items():
            if key not in editing and (n.value is None or abs(float(n.value) - s[key] * scale) > tol):
                n.set_value(round(s[key] * scale, 3))
        if dist.value != s["disturbances"]:
            dist.set_value(s["disturbances"])
        if plant.value != s["plant"]:
            plant.set_value(s["plant"])
        ax, ay = s["alpha_x"], s["alpha_y"]
        plate.rotate(ay, -ax, 0)
        # the ball and the reference ride on the tilted plate
        for obj, px, py, z in ((ball, s["x"] * 1e3, s["y"] * 1e3, h_ball),
                               (ref, s["x_ref"] * 1e3, s["y_ref"] * 1e3, p.platform.thickness * 500 + 0.6)):
            obj.move(*plate_to_world(px, py, z, ax, ay))
        ball.visible(s["ball_on_plate"])
        # the scopes get only the samples they have not seen (the browser keeps the last 10 s)
        h = sim.scope(since=sent["t"])
        reset = len(h) > 0 and sent["t"] is not None and h[-1, 0] < sent["t"]
        if reset:
            h = sim.scope()
        new = h
        if len(new):
            sent["t"] = float(new[-1, 0])
            deg = 180 / math.pi
            cols = [[new[:, 1] * 1e3, new[:, 3] * 1e3, new[:, 2] * 1e3, new[:, 4] * 1e3],
                    [new[:, 5] * deg, new[:, 6] * deg], [new[:, 7] * deg, new[:, 8] * deg], [new[:, 9], new[:, 10]]]
            payload = {"ids": [c.id for c in charts], "t": new[:, 0].round(3).tolist(), "now": sent["t"],
                       "reset": bool(reset or first[0]), "span": HISTORY_SPAN,
                       "series": [[np.round(c, 3).tolist() for c in chart] for chart in cols]}
            first[0] = False
            ui.run_javascript(f"ballplateAppend({json.dumps(payload)})")
        ticks[0] += 1
        if ticks[0] % METRICS_EVERY:       # the metrics panel is read, not watched: a few times a second
            return
        m = sim.step_metrics()
        lines = []
        for axis in ("x", "y"):
            a = m[axis]
            lines.append(f"{axis}  error {a['error_mm']:+6.2f} mm")
            if "settling_time_s" in a:
                ts_ = "-" if a["settling_time_s"] is None else f"{a['settling_time_s']:.2f} s"
                lines.append(f"   rise {a['rise_time_s']:.2f} s, settling {ts_}")
                lines.append(f"   overshoot {a['overshoot_pct']:.1f} %")
        metrics.set_text("step since the last reference change\n" + "\n".join(lines))

    ui.timer(UPDATE_S, update)


def _presets(sim: LiveSim) -> dict:
    """One-click outer gains: the §IV-E design and the tuned gains of tests 4-6 (§V)."""
    from ..paper import TUNED_GAINS
    from ..control import CascadeGains
    d = (sim._designed or CascadeGains.designed(sim.params)).outer   # the running cascade's design
    return {"design": (d.kp, d.ki, d.kd), **{f"test {n[-1]}": g for n, g in TUNED_GAINS.items()}}


def plate_to_world(px: float, py: float, pz: float, ax: float, ay: float) -> tuple[float, float, float]:
    """A point given in plate coordinates, in world axes: R = Ry(-α_x)·Rx(α_y) (the universal joint
    turns α_x about -y outside α_y about x, as in the multibody model)."""
    y1 = py * math.cos(ay) - pz * math.sin(ay)
    z1 = py * math.sin(ay) + pz * math.cos(ay)
    return (px * math.cos(ax) - z1 * math.sin(ax), y1, px * math.sin(ax) + z1 * math.cos(ax))


def _knob_to_sim(sim: LiveSim, key: str, value: float, control, tol: float = 1e-9) -> None:
    """Send a control's value unless the simulation already has it to within ``tol``: a knob shows
    the state rounded to its step, and echoing that rounding back would rewrite the controller."""
    if abs(sim.state()[key] - value) > tol:
        control(**{key: value})


# x blue, y green; a reference is its axis's colour, lighter and dashed (so it reads apart in the legend)
COLOURS = {"x": "#1f77b4", "x ref": "#7fb3d9", "y": "#2ca02c", "y ref": "#8fd18f", "θx": "#1f77b4",
           "θy": "#2ca02c", "Vx": "#1f77b4", "Vy": "#2ca02c", "αx": "#1f77b4", "αy": "#2ca02c"}


def _chart(ui, title: str, names: list[str]):
    series = [{"name": n, "type": "line", "showSymbol": False, "data": [],
               "lineStyle": {"type": "dashed" if "ref" in n else "solid", "width": 2.0 if "ref" in n else 1.5},
               "itemStyle": {"color": COLOURS.get(n)}, "color": COLOURS.get(n)} for n in names]
    return ui.echart({
        "animation": False, "title": {"text": title, "textStyle": {"fontSize": 12}},
        "legend": {"top": 0, "right": 0, "itemWidth": 14, "textStyle": {"fontSize": 10}},
        "grid": {"left": 45, "right": 10, "top": 30, "bottom": 38},
        "xAxis": {"type": "value", "min": -HISTORY_SPAN, "max": 0, "name": "time [s]", "nameLocation": "middle",
                  "nameGap": 22},
        "yAxis": {"type": "value", "scale": True},
        "series": series}).classes("w-full h-44")


HISTORY_SPAN = 10.0  # s shown by the scopes
# appends the new samples to each scope in the browser and drops what is older than the span
APPEND_JS = """<script>
function ballplateAppend(p) {
  p.ids.forEach((id, i) => {
    const el = getElement(id);
    if (!el || !el.chart) return;
    const opt = el.chart.getOption();
    const series = opt.series.map((s, j) => {
      const d = p.reset ? [] : s.data;
      const col = p.series[i][j];
      for (let k = 0; k < p.t.length; k++) d.push([p.t[k], col[k]]);
      let cut = 0;
      while (cut < d.length && d[cut][0] < p.now - p.span) cut++;
      return {data: cut ? d.slice(cut) : d};
    });
    const lo = Math.floor(p.now - p.span);   // whole seconds: clean axis labels
    el.chart.setOption({series: series, xAxis: {min: lo, max: Math.max(lo + p.span, Math.ceil(p.now))}});
  });
}
</script>"""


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
    from nicegui import app, ui
    from .guard import Guard
    app.add_middleware(Guard, allowed_hosts=allowed_hosts(host, allow_hosts), token=token)
    register(sim)
    ui.run(host=host, port=port, reload=False, show=False, title="ballplate HMI", show_welcome_message=False,
           uvicorn_logging_level="warning")
