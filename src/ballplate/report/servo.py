"""The report's hobby rigs: the paper's mechanism on RC servos (``[actuator] preset = "MG996R"``), test 1,
and Project Moab's three-arm plate (``params.presets.MOAB``), ``moab-test1``, each under ``pid`` and
``lqr`` on the compiled and the multibody plant: the tables, the agreement of the two plants and the
figures of that section. Not in the paper (its rig has DC motors)."""

from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

from .context import Context

SERVO = "MG996R"
CONTROLLERS = ("pid", "lqr")
PLANTS = ("nonlinear", "multibody")


def step_servo(ctx: Context) -> None:
    """Run them (quick: the first 12 s, the first push included) and keep the rows and the figure."""
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    p = ctx.params.with_overrides({"actuator": {"preset": SERVO}})
    sc = load_scenario("test1", p)
    duration = 12.0 if ctx.quick else None
    rows, runs = [], {}
    for c in CONTROLLERS:
        for plant in PLANTS:
            r = simulate(sc, plant=plant, params=p, controller=c, duration=duration)
            runs[c, plant] = r
            m = r.metrics()
            ax = m["axes"]["x"]
            ts = float(r.t[1] - r.t[0])
            tilt = r.cols("alpha_x", "alpha_y")
            rows.append({"controller": c, "plant": plant, "sample_time_s": ts, "stability": m["stability"],
                         "ball_on_plate": m["ball_on_plate"], "settling_time_s": ax["settling_time_s"],
                         "overshoot_pct": ax["overshoot_pct"], "max_tilt_deg": m["max_tilt_deg"],
                         "max_tilt_rate_deg_s": math.degrees(float(np.max(np.abs(np.diff(tilt, axis=0))))) / ts,
                         "max_motor_angle_deg": m["max_motor_angle_deg"], "command_rate_hz": p.actuator.frame_rate,
                         "push_peaks_mm": [d["peak_deviation_mm"] for d in m["disturbances"]],
                         "recovery_s": [d["recovery_time_s"] for d in m["disturbances"]], "hops": m["hops"],
                         "motor_ripple_deg": ax["motor_ripple_deg"]})
        a, b = runs[c, PLANTS[0]], runs[c, PLANTS[1]]
        n = min(len(a.data), len(b.data))
        dev = float(np.max(np.abs(a.cols("x", "y")[:n] - b.cols("x", "y")[:n])))
        for row in rows[-2:]:
            row["plants_max_deviation_mm"] = dev * 1e3
    ctx.servo = {"servo": SERVO, "motor": p.motor.name, "duration_s": float(runs[CONTROLLERS[0], PLANTS[0]].t[-1]),
                 "rows": rows}
    name = "servo_test1.png"
    ctx.figures["servo"] = [servo_figure(runs, ctx.out / name)]
    ctx.captions[name] = (f"Test 1 on the paper's mechanism driven by {SERVO} servos: the ball and the x servo's "
                          "angle, pid and lqr, the compiled plant (dashed) over MuJoCo (solid); the pushes shaded")
    ctx.servo["three_arm"] = _three_arm(ctx)


def _three_arm(ctx: Context) -> dict:
    """Project Moab's three-arm plate (``params.presets.MOAB``) on ``moab-test1``, pid and lqr, both plants."""
    from ..params.presets import moab_params
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    p = moab_params(ctx.params)
    sc = load_scenario("moab-test1", p)
    duration = 12.0 if ctx.quick else None
    rows, runs = [], {}
    for c in CONTROLLERS:
        for plant in PLANTS:
            r = simulate(sc, plant=plant, params=p, controller=c, duration=duration)
            runs[c, plant] = r
            m = r.metrics()
            ts = float(r.t[1] - r.t[0])
            tilt = r.cols("alpha_x", "alpha_y")
            rows.append({"controller": c, "plant": plant, "sample_time_s": ts, "stability": m["stability"],
                         "ball_on_plate": m["ball_on_plate"],
                         "settling_time_s": [m["axes"][a]["settling_time_s"] for a in "xy"],
                         "overshoot_pct": [m["axes"][a]["overshoot_pct"] for a in "xy"],
                         "max_tilt_deg": m["max_tilt_deg"],
                         "max_tilt_rate_deg_s": math.degrees(float(np.max(np.abs(np.diff(tilt, axis=0))))) / ts,
                         "max_arm_angle_deg": m["max_motor_angle_deg"], "max_arm_rate_deg_s": m["max_arm_rate_deg_s"],
                         "command_rate_hz": p.actuator.frame_rate,
                         "push_peaks_mm": [d["peak_deviation_mm"] for d in m["disturbances"]],
                         "hops": m["hops"], "max_hop_height_mm": m["max_hop_height_mm"]})
        a, b = runs[c, PLANTS[0]], runs[c, PLANTS[1]]
        n = min(len(a.data), len(b.data))
        dev = np.max(np.abs(a.cols("x", "y")[:n] - b.cols("x", "y")[:n]), axis=0)
        for row in rows[-2:]:
            row["plants_max_deviation_mm"] = [float(v) * 1e3 for v in dev]
    name = "three_arm_moab.png"
    ctx.figures["three_arm"] = [servo_figure(runs, ctx.out / name, angle="the plate's tilt α_x [°]")]
    ctx.captions[name] = ("The paper's test 1 scaled to Project Moab's three-arm plate (a 50 mm diagonal step, pushes "
                          "of 0.31 times the ping-pong ball's weight): the ball and the plate's tilt, pid and lqr, the "
                          "compiled plant (dashed) over MuJoCo (solid); the pushes shaded")
    return {"scenario": sc.name, "duration_s": float(runs[CONTROLLERS[0], PLANTS[0]].t[-1]), "rows": rows}


def servo_figure(runs: dict, path: Path, angle: str = "x servo angle [°]") -> Path:
    """The ball's x (mm) and the x servo's angle (°; on the three-arm plate the plate's tilt, its
    ``theta_x``) against time, per controller, both plants."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6.4), sharex=True)
    colours = {"pid": "tab:blue", "lqr": "tab:green"}
    first = next(iter(runs.values()))
    for ax in (top, bottom):
        for push in first.scenario.pushes:
            ax.axvspan(push.t, push.t + push.duration, color="0.85", lw=0, zorder=0)
    top.plot(first.t, first.col("x_ref") * 1e3, "--", color="tab:red", lw=1.2, label="reference")
    for (c, plant), r in runs.items():
        ls = "--" if plant == "nonlinear" else "-"
        lab = f"{c}, {plant}"
        top.plot(r.t, r.col("x") * 1e3, ls=ls, color=colours[c], lw=1.1, label=lab)
        bottom.plot(r.t, np.degrees(r.col("theta_x")), ls=ls, color=colours[c], lw=1.1, label=lab)
    top.set_ylabel("ball x [mm]")
    bottom.set_ylabel(angle)
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.legend(fontsize=8, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def servo_section(ctx: Context, img) -> str:
    s = ctx.servo
    if not s:
        return ""

    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    body = "".join(
        f"<tr><td><b>{r['controller']}</b></td><td>{r['plant']}</td><td>{r['sample_time_s'] * 1e3:g}</td>"
        f"<td>{html.escape(r['stability'])}</td><td>{f(r['settling_time_s'])}</td><td>{f(r['overshoot_pct'], '{:.1f}')}</td>"
        f"<td>{f(r['max_tilt_deg'], '{:.1f}')}</td><td>{f(r['max_tilt_rate_deg_s'], '{:.0f}')}</td>"
        f"<td>{f(r['max_motor_angle_deg'], '{:.1f}')}</td><td>{r['command_rate_hz']:g}</td>"
        f"<td>{', '.join(f(v, '{:.1f}') for v in r['push_peaks_mm'])}</td><td>{r['hops']}</td>"
        f"<td>{f(r['plants_max_deviation_mm'], '{:.3f}')}</td></tr>"
        for r in s["rows"])
    return (f"<h2>A hobby rig: the mechanism on {html.escape(s['servo'])} servos</h2><p>Not in the paper (its rig "
            f"has DC motors). The same mechanism, each driving link turned by an RC servo ({html.escape(s['motor'])}: "
            "its motor from the datasheet, its own proportional loop with dead band and supply limit, commands "
            "sent once per RC frame in pulse-width steps; <code>[actuator] preset</code>). <code>pid</code> "
            "commands the servo with its outer loop's output; <code>lqr</code> is designed on the mechanism with "
            "the servos' loop closed and samples once per frame. Test 1 over "
            f"{s['duration_s']:g} s; the deviation is the largest distance between the ball on the compiled plant "
            "and on MuJoCo at any sample of the run (friction off: the preset has none).</p>"
            "<table><tr><th>controller</th><th>plant</th><th>sample [ms]</th><th>verdict</th><th>settling x [s]</th>"
            "<th>overshoot x [%]</th><th>max tilt [°]</th><th>max tilt rate [°/s]</th><th>max servo angle [°]</th>"
            "<th>commands [Hz]</th><th>push peaks [mm]</th><th>hops</th><th>plants apart [mm]</th></tr>"
            + body + "</table>" + "".join(img(p_) for p_ in ctx.figures.get("servo", []))
            + _three_arm_section(ctx, img))


def _three_arm_section(ctx: Context, img) -> str:
    t = (ctx.servo or {}).get("three_arm")
    if not t:
        return ""

    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)

    def pair(vs, fmt="{:.2f}"):
        return " / ".join(f(v, fmt) for v in vs)

    body = "".join(
        f"<tr><td><b>{r['controller']}</b></td><td>{r['plant']}</td><td>{r['sample_time_s'] * 1e3:g}</td>"
        f"<td>{html.escape(r['stability'])}</td><td>{pair(r['settling_time_s'])}</td>"
        f"<td>{pair(r['overshoot_pct'], '{:.1f}')}</td><td>{f(r['max_tilt_deg'], '{:.1f}')}</td>"
        f"<td>{f(r['max_tilt_rate_deg_s'], '{:.0f}')}</td><td>{f(r['max_arm_rate_deg_s'], '{:.0f}')}</td>"
        f"<td>{r['command_rate_hz']:g}</td><td>{', '.join(f(v, '{:.1f}') for v in r['push_peaks_mm'])}</td>"
        f"<td>{r['hops']} ({f(r['max_hop_height_mm'])} mm)</td><td>{pair(r['plants_max_deviation_mm'], '{:.3f}')}</td></tr>"
        for r in t["rows"])
    return ("<h3>The three-arm plate: Project Moab's layout</h3><p>Not in the paper. Three MG996R servo arms at "
            "120° under a 225 mm round plate, pushrods to the plate, a central joint (<code>[mechanism] kind = "
            "\"three-arm\"</code>: its own Kane derivation, generated code, MuJoCo model and kinematics), a 2.7 g "
            f"ping-pong ball. <code>{html.escape(t['scenario'])}</code> over {t['duration_s']:g} s; the controllers "
            "command the plate's tilt, sent through the inverse kinematics to the three servos once per RC frame; "
            "the plants' distance is the largest at any sample, per axis.</p>"
            "<table><tr><th>controller</th><th>plant</th><th>sample [ms]</th><th>verdict</th><th>settling x / y [s]</th>"
            "<th>overshoot x / y [%]</th><th>max tilt [°]</th><th>max tilt rate [°/s]</th><th>max arm rate [°/s]</th>"
            "<th>commands [Hz]</th><th>push peaks [mm]</th><th>hops (highest)</th><th>plants apart x / y [mm]</th></tr>"
            + body + "</table>" + "".join(img(p_) for p_ in ctx.figures.get("three_arm", [])))
