"""Figures like the paper's (Fig. 24-34), SI data in, mm and degrees on the axes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

if TYPE_CHECKING:
    from ..sim.runner import SimResult

DPI = 110


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _mark_pushes(ax, res):
    for i, p in enumerate(res.scenario.pushes):
        if p.t > res.t[-1]:
            break
        ax.axvspan(p.t, p.t + p.duration, color="tab:red", alpha=0.25, lw=0, label="push" if i == 0 else None)
        ax.axvline(p.t, color="tab:red", lw=0.6, ls=":")


def position_figure(res, path: Path, title: str | None = None) -> Path:
    """Ball x and y against their references, pushes shaded (Fig. 29-34)."""
    t = res.t
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.2), sharex=True)
    for ax, axis, color in zip(axs, ("x", "y"), ("tab:blue", "tab:green")):
        ax.plot(t, res.col(f"{axis}_ref") * 1e3, "k--", lw=1, label=f"{axis} reference")
        ax.plot(t, res.col(axis) * 1e3, color=color, lw=1.4, label=f"{axis} ball")
        _mark_pushes(ax, res)
        ax.set_ylabel(f"{axis} [mm]")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    if res.fell_at is not None:
        for ax in axs:
            ax.axvline(res.fell_at, color="k", lw=1.5)
        axs[0].set_title(f"ball left the plate at t = {res.fell_at:.2f} s", fontsize=9, color="tab:red")
    axs[-1].set_xlabel("time [s]")
    fig.suptitle(title or f"{res.scenario.name} on the {res.plant} plant: ball position (pushes shaded)", fontsize=10)
    return _save(fig, path)


def motor_figure(res, path: Path) -> Path:
    """Motor angles and platform tilts (degrees); on the three-arm plate its arms' angles and commands."""
    if res.actuators is not None:
        return _arms_figure(res, path)
    t = res.t
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for axis, c in (("x", "tab:blue"), ("y", "tab:green")):
        ax.plot(t, np.degrees(res.col(f"theta_{axis}")), color=c, lw=1.2, label=f"motor θ{axis}")
        ax.plot(t, np.degrees(res.col(f"alpha_{axis}")), color=c, lw=0.9, ls="--", label=f"platform α{axis}")
    _mark_pushes(ax, res)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle [deg]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=4)
    ax.set_title(f"{res.scenario.name}: motor angles and platform tilt", fontsize=10)
    return _save(fig, path)


ARM_COLOURS = ("tab:blue", "tab:green", "tab:purple")


def _arms_figure(res, path: Path) -> Path:
    """The three-arm plate: each arm's angle and the command its servo holds, and the plate's tilts (deg)."""
    a = res.actuators
    fig, (top, low) = plt.subplots(2, 1, figsize=(8, 4.6), sharex=True)
    for i, c in enumerate(ARM_COLOURS):
        top.plot(a[:, 0], np.degrees(a[:, 1 + i]), color=c, lw=1.1, label=f"arm {i + 1}")
        top.step(a[:, 0], np.degrees(a[:, 4 + i]), color=c, lw=0.7, ls=":", where="post", label=f"command {i + 1}")
    for axis, c in (("x", "tab:red"), ("y", "tab:orange")):
        low.plot(res.t, np.degrees(res.col(f"alpha_{axis}")), color=c, lw=1.0, label=f"plate α{axis}")
    for ax in (top, low):
        _mark_pushes(ax, res)
        ax.set_ylabel("angle [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=6)
    low.set_xlabel("time [s]")
    top.set_title(f"{res.scenario.name}: the servos' arms (their commands dotted) and the plate's tilt", fontsize=10)
    return _save(fig, path)


def voltage_figure(res, path: Path) -> Path:
    t = res.t
    fig, ax = plt.subplots(figsize=(8, 3.0))
    if res.actuators is not None:   # the three-arm plate: each servo's drive
        for i, c in enumerate(ARM_COLOURS):
            ax.plot(res.actuators[:, 0], res.actuators[:, 7 + i], lw=0.8, color=c, label=f"V_{i + 1}")
    else:
        ax.plot(t, res.col("volt_x"), lw=1, label="V_x")
        ax.plot(t, res.col("volt_y"), lw=1, label="V_y")
    _mark_pushes(ax, res)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("motor voltage [V]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{res.scenario.name}: motor voltages", fontsize=10)
    return _save(fig, path)


def _plate_axes(ax, half_mm: float, title: str, legend_size: int, title_size: int, round_plate: bool = False) -> None:
    """A top view of the plate: its outline (half side ``half_mm``; a disc of that radius on the
    three-arm plate), equal axes in mm, a legend."""
    if round_plate:
        ax.add_patch(plt.Circle((0.0, 0.0), half_mm, fill=False, lw=1.4))
    else:
        ax.add_patch(plt.Rectangle((-half_mm, -half_mm), 2 * half_mm, 2 * half_mm, fill=False, lw=1.4))
    ax.set_xlim(-half_mm * 1.05, half_mm * 1.05)
    ax.set_ylim(-half_mm * 1.05, half_mm * 1.05)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=legend_size, loc="upper left")
    ax.set_title(title, fontsize=title_size)


def path_figure(res, path: Path, side: float = 0.2) -> Path:
    """The ball's path on the plate seen from above; on a moving reference (a scenario's path) also
    the reference's curve, the tracking window in bold, and the error over time."""
    track = res.scenario.path is not None
    if track:
        fig, (ax, ae) = plt.subplots(1, 2, figsize=(10.5, 4.6), gridspec_kw={"width_ratios": [1, 1.25]})
    else:
        fig, ax = plt.subplots(figsize=(4.6, 4.6))
    h = side / 2 * 1e3
    t = res.t
    x, y = res.col("x") * 1e3, res.col("y") * 1e3
    xr, yr = res.col("x_ref") * 1e3, res.col("y_ref") * 1e3
    if track:
        from ..sim.tracking import tracking
        tr = tracking(t, res.col("x"), res.col("y"), res.scenario.path)
        lo, hi = tr["window_s"]
        win = (t >= lo) & (t <= hi)
        ax.plot(xr, yr, "--", color="tab:red", lw=1.2, label="reference")
        ax.plot(x, y, lw=0.7, color="tab:blue", alpha=0.45, label="ball")
        ax.plot(x[win], y[win], lw=1.4, color="tab:blue", label=f"ball, {lo:.1f}-{hi:.1f} s")
    else:
        ax.plot(x, y, lw=1, color="tab:blue")
        refs = np.unique(np.c_[xr, yr], axis=0)
        ax.plot(refs[:, 0], refs[:, 1], "x", color="tab:red", ms=10, mew=2, label="reference")
    ax.plot(x[0], y[0], "o", color="k", label="start")
    _plate_axes(ax, h, f"{res.scenario.name}: path on the plate (top view)", 8, 10, round_plate=res.actuators is not None)
    if track:
        err = np.hypot(x - xr, y - yr)
        ae.plot(t, err, lw=1, color="tab:blue")
        ae.axvspan(lo, hi, color="tab:blue", alpha=0.08, lw=0)
        rms = "-" if tr["rms_mm"] is None else f"{tr['rms_mm']:.2f}"
        lag = "-" if tr["lag_s"] is None else f"{tr['lag_s'] * 1e3:.0f}"
        ae.set_title(f"distance from the reference\nRMS {rms} mm over the shaded window, lag {lag} ms", fontsize=9)
        ae.set_xlabel("time [s]")
        ae.set_ylabel("|ball - reference| [mm]")
        ae.grid(alpha=0.3)
        _mark_pushes(ae, res)
    return _save(fig, path)


def describe_run(res) -> str:
    """What a run is, in one line: scenario, plant, reference, gains, derivative, pushes."""
    sc = res.scenario
    refs = sc.path.describe() if sc.path is not None else "; ".join(
        f"({x * 1e3:.0f}, {y * 1e3:.0f}) mm from {t:g} s" for t, x, y in sc.references)
    if res.gains is None:
        return f"{sc.name} on the {res.plant} plant: reference {refs}; controller {res.controller}"
    g = res.gains.outer
    pushes = (f"{len(sc.pushes)} push{'es' if len(sc.pushes) != 1 else ''} of "
              f"{max(np.hypot(p.fx, p.fy) for p in sc.pushes):.2g} N" if sc.pushes else "no pushes")
    return (f"{sc.name} on the {res.plant} plant: reference {refs}; outer gains K_P {g.kp:.4g}, K_I {g.ki:.4g}, "
            f"K_D {g.kd:.4g}, derivative on the {res.options.derivative}; {pushes}")


def test_figure(res, path: Path, title: str) -> Path:
    """One test on one page: ball position against the reference, motor angles with the platform's
    tilt, and motor voltages (where a controller that hunts shows), pushes shaded."""
    t = res.t
    fig, axs = plt.subplots(4, 1, figsize=(9, 9.5), sharex=True, gridspec_kw={"height_ratios": [1, 1, 1, 0.8]})
    for ax, axis, color in zip(axs[:2], ("x", "y"), ("tab:blue", "tab:green")):
        ax.plot(t, res.col(f"{axis}_ref") * 1e3, "k--", lw=1, label=f"{axis} reference")
        ax.plot(t, res.col(axis) * 1e3, color=color, lw=1.3, label=f"{axis} ball")
        _mark_pushes(ax, res)
        ax.set_ylabel(f"{axis} [mm]")
    ax = axs[2]
    for axis, c in (("x", "tab:blue"), ("y", "tab:green")):
        ax.plot(t, np.degrees(res.col(f"theta_{axis}")), color=c, lw=1.0, label=f"motor θ{axis}")
        ax.plot(t, np.degrees(res.col(f"alpha_{axis}")), color=c, lw=0.9, ls="--", label=f"platform α{axis}")
    _mark_pushes(ax, res)
    ax.set_ylabel("angle [deg]")
    ax = axs[3]
    ax.plot(t, res.col("volt_x"), lw=0.9, color="tab:blue", label="V_x")
    ax.plot(t, res.col("volt_y"), lw=0.9, color="tab:green", label="V_y")
    _mark_pushes(ax, res)
    ax.set_ylabel("voltage [V]")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=9, ncol=5)
        ax.tick_params(labelsize=10)
    if res.fell_at is not None:
        for ax in axs:
            ax.axvline(res.fell_at, color="k", lw=1.5)
    axs[-1].set_xlabel("time [s]", fontsize=11)
    fig.suptitle(title + ("" if res.fell_at is None else f" - the ball left the plate at {res.fell_at:.2f} s"),
                 fontsize=12)
    return _save(fig, path)


def simulation_figures(res, out: Path) -> list[Path]:
    return [position_figure(res, out / "position.png"), motor_figure(res, out / "motor.png"),
            voltage_figure(res, out / "voltage.png"),
            path_figure(res, out / "path.png", side=res.params.platform.side if res.params is not None else 0.2)]


def plant_validation_figure(v: dict, path: Path) -> Path:
    """Fig. 24: (a) multibody and tf positions, (b) their error."""
    s = v["_series"]
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axs[0].plot(s["t"], s["x"] * 1e3, lw=1.6, label="multibody (MuJoCo)")
    axs[0].plot(s["t"], s["x_tf"] * 1e3, "--", lw=1.4, label="tf, eq. (21)")
    axs[0].set_ylabel("x [mm]")
    axs[0].legend(fontsize=8)
    axs[0].set_title(f"a) ball position, x motor held at {v['theta_deg']:g}°", fontsize=9)
    axs[1].plot(s["t"], (s["x"] - s["x_tf"]) * 1e3, color="tab:red", lw=1.2)
    axs[1].set_ylabel("error [mm]")
    axs[1].set_xlabel("time [s]")
    axs[1].set_title(f"b) multibody - tf: max |error| {v['max_error_mm']:.3f} mm (paper: about 2.5 mm)", fontsize=9)
    for ax in axs:
        ax.grid(alpha=0.3)
    return _save(fig, path)


def _fit_figure(t, data, fit, data_label: str, fit_label: str, title: str, path: Path) -> Path:
    """Measured speed against an identified model's."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    ax.plot(t, data, lw=2, label=data_label)
    ax.plot(t, fit, "--", lw=1.4, label=fit_label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [rad/s]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def motor_figures(v: dict, out: Path) -> list[Path]:
    """Fig. 25 (identification), Fig. 27 (speed and angle), the loaded motor, Fig. 28 (inner loop)."""
    s = v["_series"]
    paths = [_fit_figure(s["t"], s["speed"], s["tf_speed"], "full motor model, eq. (8)-(11)",
                         f"identified {v['gain']:.0f}/(s + {v['pole']:.2f}), fit {v['fit_percent']:.2f} %",
                         "12 V step: system identification (paper: 1796/(s + 61.41), fit 99.13 %)",
                         out / "motor_identification.png")]
    fig, axs = plt.subplots(4, 1, figsize=(7, 8.4), sharex=True)
    axs[0].plot(s["t"], s["speed"], lw=2, label="model")
    axs[0].plot(s["t"], s["tf_speed"], "--", label="identified tf")
    axs[0].set_ylabel("speed [rad/s]")
    axs[0].set_title("a) angular velocity", fontsize=9)
    axs[1].plot(s["t"], np.degrees(s["angle"]), lw=2, label="model")
    axs[1].plot(s["t"], np.degrees(s["tf_angle"]), "--", label="identified tf")
    axs[1].set_ylabel("angle [deg]")
    axs[1].set_title("b) angular position", fontsize=9)
    # c, d) what "almost non-existent difference" amounts to: both errors over the whole run
    e_speed = s["tf_speed"] - s["speed"]
    e_angle = np.degrees(s["tf_angle"] - s["angle"])
    axs[2].plot(s["t"], e_speed, color="C3")
    axs[2].set_ylabel("speed error [rad/s]")
    axs[2].set_title(f"c) tf - model, speed: largest {np.max(np.abs(e_speed)):.1f} rad/s "
                     f"({100 * np.max(np.abs(e_speed)) / abs(s['speed'][-1]):.1f} % of the final "
                     f"{s['speed'][-1]:.0f} rad/s)", fontsize=9)
    axs[3].plot(s["t"], e_angle, color="C3")
    axs[3].set_ylabel("angle error [deg]")
    axs[3].set_xlabel("time [s]")
    axs[3].set_title(f"d) tf - model, angle: largest {np.max(np.abs(e_angle)):.1f}° "
                     f"({100 * np.max(np.abs(e_angle)) / abs(np.degrees(s['angle'][-1])):.2f} % of the final "
                     f"{np.degrees(s['angle'][-1]):.0f}°)", fontsize=9)
    for ax in axs[:2]:
        ax.legend(fontsize=8)
    for ax in axs[2:]:
        ax.axhline(0.0, color="k", lw=0.6)
    for ax in axs:
        ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "motor_validation.png"))
    ld = s["loaded"]
    paths.append(_fit_figure(ld["t"], ld["speed"], s["loaded_hat"], "motor driving the platform (nonlinear plant)",
                             f"identified {v['loaded']['gain']:.0f}/(s + {v['loaded']['pole']:.1f}), "
                             f"fit {v['loaded']['fit_percent']:.1f} %", "loaded motor, ±1 V square wave",
                             out / "motor_loaded.png"))
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for key, label in (("step_design", "on the identified motor (the design)"),
                       ("step_loaded", "on the loaded motor")):
        st = s[key]
        ax.plot(st["t"], st["y"] * 100, lw=1.5,
                label=f"{label}: overshoot {st['overshoot_pct']:.1f} %, settles {st['settling_time_s'] or float('nan'):.3f} s")
    ax.axhline(100, color="k", ls=":", lw=1)
    ax.set_xlim(0, 0.6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("motor angle [% of step]")
    ax.set_title("inner loop step response, design gains (Fig. 28)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "inner_loop_step.png"))
    return paths


def agreement_figure(agreement: dict, path: Path) -> Path:
    """|nonlinear - multibody| over time for tests 1-6 and the harder pushes, without and with motor
    friction (log scale), each marked where the ball first hops (both plants model the flight)."""
    cases = [c for c in ("no_friction", "datasheet_friction") if c in agreement]
    fig, axs = plt.subplots(len(cases), 1, figsize=(8, 2.9 * len(cases)), sharex=True, squeeze=False)
    for ax, case in zip(axs[:, 0], cases):
        for i, (name, r) in enumerate(agreement[case].items()):
            s = r["_series"]
            line, = ax.semilogy(s["t"], np.maximum(s["deviation"] * 1e3, 1e-5), lw=0.8, label=name)
            hop = r["first_hop_s"]["nonlinear"]
            if hop is not None:
                ax.axvline(hop, color=line.get_color(), ls=":", lw=1)
        ax.axhline(0.5, color="k", ls="--", lw=0.8, label="0.5 mm")
        ax.set_ylabel("max(|Δx|, |Δy|) [mm]")
        ax.set_title(f"nonlinear vs multibody, {case.replace('_', ' ')}, whole runs (dotted: the first hop)", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=4, loc="upper left")
    axs[-1, 0].set_xlabel("time [s]")
    return _save(fig, path)


def json_safe(o):
    """JSON has no NaN or infinity: such numbers (\"never\", \"diverged\") become null."""
    import math
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.generic):
        return json_safe(o.item())
    return o


def detection_figure(res, path: Path) -> Path:
    """A rendered camera's frames: (a) the ball's true x, y and what the detector read of it, (b) the
    reading's error per axis and its distance, per frame (the truth: the ball's mean over the exposure);
    the frames without a ball marked."""
    a = np.asarray(res.frames, dtype=float).reshape(-1, 7)
    t = a[:, 0]
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.6), sharex=True)
    for j, (name, c, ls) in enumerate((("x", "tab:blue", "-"), ("y", "tab:green", "--"))):
        axs[0].plot(t, a[:, 1 + j] * 1e3, ls, lw=1.3, color=c, label=f"{name} true")
        axs[0].plot(t, a[:, 3 + j] * 1e3, "o", ms=2.8, mfc="none", mew=0.7, color=c, alpha=0.7, label=f"{name} read")
        axs[1].plot(t, (a[:, 3 + j] - a[:, 1 + j]) * 1e3, ls, marker=".", ms=3, lw=0.8, color=c, label=f"{name} error")
    err = np.hypot(a[:, 3] - a[:, 1], a[:, 4] - a[:, 2]) * 1e3
    axs[1].plot(t, err, "-", marker=".", ms=3, lw=0.9, color="k", label="distance")
    missed = ~np.isfinite(a[:, 3])
    if missed.any():
        axs[1].plot(t[missed], np.zeros(missed.sum()), "rx", ms=4, label="no ball found")
    for ax in axs:
        _mark_pushes(ax, res)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), fontsize=8, ncol=6, frameon=False)
    axs[0].set_ylabel("position [mm]")
    axs[1].set_ylabel("reading - true [mm]")
    axs[1].set_xlabel("time [s]")
    d = res.detection or {}
    rms, mx = d.get("rms_mm"), d.get("max_mm")
    w, h = d.get("resolution_px", ("?", "?"))
    fig.suptitle(f"rendered camera {w} x {h} at {d.get('frame_rate_hz', 0):g} Hz: {d.get('frames', 0)} frames "
                 f"({d.get('missed', 0)} without a ball), error RMS {rms:.3f} mm, max {mx:.3f} mm" if rms is not None
                 else "rendered camera: no ball found in any frame", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def write_outputs(res: SimResult, out: Path, metrics: dict | None = None, record_every: int = 1) -> list[Path]:
    """timeseries.csv, metrics.json and the figures into ``out`` (and, with a rendered camera, its
    frames' readings: frames.csv, detection.png)."""
    out.mkdir(parents=True, exist_ok=True)
    res.write_csv(out / "timeseries.csv", every=record_every)
    metrics = metrics or res.metrics()
    (out / "metrics.json").write_text(json.dumps(json_safe(metrics), indent=2, allow_nan=False) + "\n")
    files = [out / "timeseries.csv", out / "metrics.json", *simulation_figures(res, out)]
    if res.actuators is not None:   # the three-arm plate: each arm's angle, command and drive
        from ..sim.runner import ARM_COLUMNS
        units = ("s",) + ("rad",) * 6 + ("V",) * 3
        np.savetxt(out / "arms.csv", res.actuators[::record_every], delimiter=",", fmt="%.7g", comments="",
                   header=",".join(f"{c}_{u}" for c, u in zip(ARM_COLUMNS, units)))
        files.append(out / "arms.csv")
    if res.frames:
        np.savetxt(out / "frames.csv", np.asarray(res.frames, dtype=float), delimiter=",", fmt="%.7g", comments="",
                   header="t_s,true_x_m,true_y_m,read_x_m,read_y_m,u_px,v_px")
        files += [out / "frames.csv", detection_figure(res, out / "detection.png")]
    return files


def identification_figure(res: dict, path: Path) -> Path:
    """``ballplate identify``: the data and both fitted models (speed, rad/s), and the input (V)."""
    d = res["data"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True, height_ratios=[3, 1])
    f, s = res["first"], res["second"]
    a1.plot(d["t"], d["speed"], color="k", lw=1.2, label="data")
    a1.plot(d["t"], d["first_hat"], "--", color="#1f77b4",
            label=f"first order {f['gain']:.4g}/(s + {f['pole']:.4g}), fit {f['fit_percent']:.1f} %")
    a1.plot(d["t"], d["second_hat"], ":", color="#d62728", lw=1.6,
            label=f"second order, poles {s['poles'][0]:.4g}, {s['poles'][1]:.4g} rad/s, fit {s['fit_percent']:.1f} %")
    a1.set_ylabel("motor speed [rad/s]")
    a1.set_title(f"motor identification: {res['source']}", fontsize=9)
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    a2.step(d["t"], d["u"], where="post", color="#555")
    a2.set_ylabel("voltage [V]")
    a2.set_xlabel("time [s]")
    a2.grid(alpha=0.3)
    return _save(fig, path)


CONTROLLER_COLOURS = {"paper": "#d62728", "pid": "#1f77b4", "lqr": "#2ca02c", "mpc": "#9467bd"}


def limits_figure(runs: dict, limit_deg: float, fold_deg: float, path: Path) -> Path:
    """What each named controller asks of the mechanism on one scenario: the motor angle θx (against
    the MPC's limit and the linkage's fold), the plate's tilt αx, the ball's height over the plate."""
    fig, axs = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for i, (name, r) in enumerate(runs.items()):
        c = CONTROLLER_COLOURS.get(name, f"C{i}")
        axs[0].plot(r.t, np.degrees(r.col("theta_x")), color=c, lw=0.9, label=name)
        axs[1].plot(r.t, np.degrees(r.col("alpha_x")), color=c, lw=0.9, label=name)
        axs[2].plot(r.t, np.maximum(r.col("gap"), 0.0) * 1e3, color=c, lw=0.9, label=name)
    for sgn in (1, -1):
        axs[0].axhline(sgn * limit_deg, color="#9467bd", ls="--", lw=0.8)
        axs[0].axhline(sgn * fold_deg, color="k", ls=":", lw=0.8)
    first = next(iter(runs.values()))
    axs[0].set_ylabel("motor angle θx [deg]")
    axs[0].text(first.t[-1], limit_deg, f" MPC limit {limit_deg:g}", va="bottom", ha="right", fontsize=8, color="#9467bd")
    axs[0].text(first.t[-1], fold_deg, f" linkage folds {fold_deg:.1f}", va="bottom", ha="right", fontsize=8)
    axs[1].set_ylabel("plate tilt αx [deg]")
    axs[2].set_ylabel("ball above plate [mm]")
    axs[2].set_xlabel("time [s]")
    axs[0].set_title(f"{first.scenario.name} on the {first.plant} plant: what each controller asks of the "
                     "mechanism", fontsize=10)
    for a in axs:
        a.grid(alpha=0.3)
        _mark_pushes(a, first)
    axs[0].legend(fontsize=8, ncol=4)
    return _save(fig, path)


def controllers_figure(runs: dict, path: Path) -> Path:
    """The named controllers on one scenario: ball x and its reference, motor angle θ_x, voltage V_x."""
    fig, axs = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    colours = CONTROLLER_COLOURS
    for i, (name, r) in enumerate(runs.items()):
        c = colours.get(name, f"C{i}")
        axs[0].plot(r.t, r.col("x") * 1e3, color=c, lw=1.2, label=name)
        axs[1].plot(r.t, np.degrees(r.col("theta_x")), color=c, lw=0.9, label=name)
        axs[2].plot(r.t, r.col("volt_x"), color=c, lw=0.8, label=name)
    first = next(iter(runs.values()))
    axs[0].plot(first.t, first.col("x_ref") * 1e3, "k--", lw=1.0, label="x ref")
    axs[0].set_ylabel("ball x [mm]")
    axs[1].set_ylabel("motor angle θx [deg]")
    axs[2].set_ylabel("voltage Vx [V]")
    axs[2].set_xlabel("time [s]")
    axs[0].set_title(f"{first.scenario.name} on the {first.plant} plant: the named controllers", fontsize=10)
    for a in axs:
        a.grid(alpha=0.3)
        _mark_pushes(a, first)
    axs[0].legend(fontsize=8, ncol=4)
    return _save(fig, path)


def paths_figure(runs: dict, path: Path, order=()) -> Path:
    """Paths on the plate (top view, the last two laps) and the distance from them over time; ``runs``
    keyed (path, controller, feedforward on)."""
    from ..sim.tracking import window_start
    names = sorted({k[0] for k in runs}, key=lambda n: list(order).index(n) if n in order else 99)
    fig, axs = plt.subplots(len(names), 2, figsize=(11, 4.6 * len(names)), squeeze=False,
                            gridspec_kw={"width_ratios": [1, 1.4]})
    style = {("pid", True): ("tab:blue", "-", 1.3), ("lqr", True): ("tab:green", "-", 1.3),
             ("pid", False): ("tab:blue", ":", 1.0), ("lqr", False): ("tab:green", ":", 1.0)}
    for row, name in zip(axs, names):
        top, err = row
        first = runs[next(k for k in runs if k[0] == name)]
        w0 = first.t >= window_start(first.scenario.path, float(first.t[-1]))
        top.plot(first.col("x_ref")[w0] * 1e3, first.col("y_ref")[w0] * 1e3, "--", color="tab:red", lw=1.6,
                 label="reference")
        for (n, c, ff), r in runs.items():
            if n != name:
                continue
            col, ls, lw = style[c, ff]
            lab = f"{c}, {'feedforward' if ff else 'no feedforward'}"
            t = r.t
            lo = window_start(r.scenario.path, float(t[-1]))
            w = t >= lo
            top.plot(r.col("x")[w] * 1e3, r.col("y")[w] * 1e3, ls=ls, color=col, lw=lw, label=lab)
            e = np.hypot(r.col("x") - r.col("x_ref"), r.col("y") - r.col("y_ref")) * 1e3
            err.semilogy(t, np.maximum(e, 1e-3), ls=ls, color=col, lw=lw, label=lab)
            err.axvspan(lo, t[-1], color="0.9", lw=0, zorder=0)
        side = first.params.platform.side if first.params is not None else 0.2
        _plate_axes(top, side / 2 * 1e3, f"{first.scenario.path.describe()}: the last two laps", 7, 9)
        err.set_xlabel("time [s]")
        err.set_ylabel("|ball - reference| [mm]")
        err.grid(alpha=0.3, which="both")
        err.set_title(f"{name} on the {first.plant} plant: distance from the path", fontsize=9)
    return _save(fig, path)
