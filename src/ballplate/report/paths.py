"""The report's paths: a circle and a figure-8 followed on the mechanism (multibody plant, the
datasheet's motor friction) by ``pid`` and ``lqr``, with and without the feedforward from the plant's
inverse (``sim.feedforward``); the table and the figure of that section. Not in the paper: the paper
steps its references only."""

from __future__ import annotations

import html

from .context import Context

PATHS = ("circle", "figure8")
CONTROLLERS = ("pid", "lqr")


def step_paths(ctx: Context) -> None:
    """Run them (quick: the circle on the nonlinear plant, 12 s) and keep the rows and the figure."""
    from dataclasses import replace

    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    p = ctx.params
    quick = ctx.quick
    plant = "nonlinear" if quick else "multibody"
    rows, runs = [], {}
    for name in PATHS[:1] if quick else PATHS:
        sc = load_scenario(name, p)
        if quick:
            sc = replace(sc, duration=12.0)
        for c in CONTROLLERS:
            for ff in (True, False):
                s = replace(sc, options=replace(sc.options, feedforward=ff))
                r = simulate(s, plant=plant, params=p, controller=c)
                m = r.metrics()
                tr = m["tracking"]
                assert sc.path is not None   # a path scenario
                rows.append({"path": name, "description": sc.path.describe(), "controller": c, "feedforward": ff,
                             "plant": plant, "stability": m["stability"], "rms_mm": tr["rms_mm"],
                             "max_mm": tr["max_mm"], "lag_s": tr["lag_s"], "window_s": tr["window_s"],
                             "max_tilt_deg": m["max_tilt_deg"], "max_motor_angle_deg": m["max_motor_angle_deg"],
                             "max_voltage_v": m["max_voltage_v"]})
                runs[name, c, ff] = r
    ctx.paths = rows
    from .figures import paths_figure
    ctx.figures["paths"] = [paths_figure(runs, ctx.out / "paths_multibody.png", PATHS)]
    ctx.captions["paths_multibody.png"] = (
        "Paths on the plate (top view) and the distance from them over time, pid and lqr, with and without "
        "the feedforward; the shaded span is the tracking window (the last two laps)")


def paths_section(ctx: Context, img) -> str:
    rows = ctx.paths
    if not rows:
        return ""

    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)
    body = "".join(
        f"<tr><td>{html.escape(r['description'])}</td><td><b>{r['controller']}</b></td>"
        f"<td>{'on' if r['feedforward'] else 'off'}</td><td>{html.escape(r['stability'])}</td>"
        f"<td>{f(r['rms_mm'])}</td><td>{f(r['max_mm'])}</td><td>{f(r['lag_s'] * 1e3 if r['lag_s'] is not None else None, '{:.0f}')}</td>"
        f"<td>{f(r['max_tilt_deg'], '{:.1f}')}</td><td>{f(r['max_motor_angle_deg'], '{:.1f}')}</td></tr>"
        for r in rows)
    plant = rows[0]["plant"]
    ratio = []
    for name in dict.fromkeys(r["path"] for r in rows):
        for c in CONTROLLERS:
            on = next((r for r in rows if r["path"] == name and r["controller"] == c and r["feedforward"]), None)
            off = next((r for r in rows if r["path"] == name and r["controller"] == c and not r["feedforward"]), None)
            if on and off and on["rms_mm"] and off["rms_mm"]:
                ratio.append(f"{name} {c}: {off['rms_mm'] / on['rms_mm']:.0f}x")
    return ("<h2>Paths: following a circle and a figure-8</h2><p>Not in the paper (it steps its references). "
            f"The {plant} plant with the datasheet's motor friction; each path grows from the centre over its first "
            "lap; the error is the distance from the reference over the last two laps. Without feedforward both "
            "controllers lag the path by most of a second; with the feedforward from the plant's inverse "
            "(<code>sim.feedforward</code>: the linearised mechanism solved backwards, ball to motor angle to "
            "current to voltage) the error falls by " + ", ".join(ratio) + ".</p>"
            "<table><tr><th>path</th><th>controller</th><th>feedforward</th><th>verdict</th><th>RMS [mm]</th>"
            "<th>max [mm]</th><th>lag [ms]</th><th>max tilt [°]</th><th>max motor angle [°]</th></tr>"
            + body + "</table>" + "".join(img(p_) for p_ in ctx.figures.get("paths", [])))
