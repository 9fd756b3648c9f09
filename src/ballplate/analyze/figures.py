"""Figures of the loop analysis: Bode, Nyquist, root loci, stability maps, the friction limit cycle.
SI inside; frequencies in rad/s, phases in degrees, the motor angle in degrees on the axes."""

from __future__ import annotations

import math
from pathlib import Path

import control as ct
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .limit_cycle import friction_path  # noqa: E402
from .loops import GAIN_NAMES, LoopSpec, inner_loop_tf, outer_loop_tf, root_locus  # noqa: E402
from .maps import LABELS, UNITS  # noqa: E402

DPI = 110
LOOP_NAMES = (("inner", "inner loop C_in·M"), ("outer_ideal_inner", "outer loop, ideal inner loop"),
              ("outer_actual_inner", "outer loop, actual inner loop"))


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _loops(spec: LoopSpec) -> dict:
    return {"inner": inner_loop_tf(spec), "outer_ideal_inner": outer_loop_tf(spec, "ideal"),
            "outer_actual_inner": outer_loop_tf(spec, "actual")}


def _margin_label(m: dict) -> str:
    gm = m["gain_margin_db"]
    gm = "inf" if not math.isfinite(gm) else f"{gm:.1f} dB"
    return f"GM {gm}, PM {m['phase_margin_deg']:.1f}° at {m['crossover_rad_s']:.3g} rad/s"


def bode_figure(spec: LoopSpec, result: dict, path: Path) -> Path:
    """|L(jω)| (dB) and ∠L(jω) (deg) of the three loops (``control.frequency_response``), crossovers marked."""
    w = np.logspace(-2, 4, 2000)
    fig, (am, ap) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for (key, name), color in zip(LOOP_NAMES, ("tab:purple", "tab:blue", "tab:orange")):
        resp = ct.frequency_response(_loops(spec)[key], w)
        mag, ph = np.abs(resp.complex).ravel(), np.unwrap(np.angle(resp.complex).ravel())
        # the branch that starts at the low-frequency asymptote in (-360°, 0]: 1/s³ at -270°, not +90°
        ph -= 2 * np.pi * np.ceil(ph[0] / (2 * np.pi))
        m = result[key] if key == "inner" else result[key]["margins"]
        am.semilogx(w, 20 * np.log10(mag), color=color, label=f"{name}: {_margin_label(m)}")
        ap.semilogx(w, np.degrees(ph), color=color)
        if math.isfinite(m["crossover_rad_s"]):
            am.plot(m["crossover_rad_s"], 0.0, "o", color=color, ms=5)
    am.axhline(0, color="k", lw=0.7)
    ap.axhline(-180, color="k", lw=0.8, ls=":")
    ap.set_yticks(np.arange(-360, 1, 45))
    am.set_ylabel("|L(jω)| [dB]")
    am.set_ylim(-80, 120)
    ap.set_ylabel("∠L(jω) [deg]")
    ap.set_xlabel("ω [rad/s]")
    am.legend(fontsize=7, loc="lower left")
    am.grid(alpha=0.3, which="both")
    ap.grid(alpha=0.3, which="both")
    am.set_title("Loop transfer functions (broken at the plant input; the same for either derivative placement)",
                 fontsize=9)
    return _save(fig, path)


def nyquist_figure(spec: LoopSpec, result: dict, path: Path) -> Path:
    """``control.nyquist_plot`` of each loop (poles on the imaginary axis indented around), with
    the encirclement count python-control finds."""
    fig, axs = plt.subplots(2, 3, figsize=(13, 8.4))
    for col, (key, name) in enumerate(LOOP_NAMES):
        resp = ct.nyquist_response(_loops(spec)[key], warn_encirclements=False, warn_nyquist=False)
        m = result[key] if key == "inner" else result[key]["margins"]
        for row, ax in enumerate(axs[:, col]):
            ct.nyquist_plot(resp, ax=ax, title="", unit_circle=True)
            ax.set_xlabel("Re L(jω)")
            ax.set_ylabel("Im L(jω)")
            if row == 0:
                ax.set_title(f"{name}\nencirclements of -1: {resp.count} (curve compressed where |L| is large)",
                             fontsize=8)
            else:
                ax.set_xlim(-2.5, 1.0)
                ax.set_ylim(-1.75, 1.75)
                ax.set_aspect("equal")
                ax.set_title(f"near -1: {_margin_label(m)}", fontsize=8)
    fig.suptitle("Nyquist plots (python-control; -1 marked +, unit circle dashed)", fontsize=10)
    return _save(fig, path)


def root_locus_figure(spec: LoopSpec, result: dict, path: Path) -> Path:
    """Root loci of the outer loop against K_P, K_I, K_D (the others held), ideal and actual inner
    loop (``control.root_locus_map``); the analysed gains' poles marked."""
    fig, axs = plt.subplots(2, 3, figsize=(13, 8))
    for row, inner in enumerate(("ideal", "actual")):
        key = f"outer_{inner}_inner"
        poles = np.array(result[key]["poles"])
        for col, g in enumerate(GAIN_NAMES):
            ax = axs[row, col]
            rl = root_locus(spec, g, inner)
            loci = rl.loci
            for k in range(loci.shape[1]):
                ax.plot(loci[:, k].real, loci[:, k].imag, lw=1.2)
            ax.plot(rl.poles.real, rl.poles.imag, "kx", ms=6, label=f"{LABELS[g]} = 0")
            if len(rl.zeros):
                ax.plot(rl.zeros.real, rl.zeros.imag, "ko", mfc="none", ms=6, label="zeros (K → ∞)")
            ax.plot(poles[:, 0], poles[:, 1], "r*", ms=9, label=f"{LABELS[g]} = {getattr(spec.outer, g):.4g}")
            for i, c in enumerate(result[key]["critical_gains"][g]):
                ax.plot([0, 0], [c["omega_rad_s"], -c["omega_rad_s"]], "s", color="tab:red", mfc="none", ms=7,
                        label="crossing of the jω axis" if i == 0 else None)
            crit = ", ".join(f"{c['gain']:.4g}" for c in result[key]["critical_gains"][g]) or "none"
            ax.axvline(0, color="k", lw=0.7)
            ax.axhline(0, color="k", lw=0.4)
            span = max(6.0, 2.0 * float(np.max(np.abs(poles[np.abs(poles[:, 0]) < 20]))) if
                       np.any(np.abs(poles[:, 0]) < 20) else 6.0)
            ax.set_xlim(-min(span, 40.0), min(span, 40.0) / 2)
            ax.set_ylim(-min(span, 40.0), min(span, 40.0))
            ax.set_title(f"vary {LABELS[g]} [{UNITS[g]}], {inner} inner loop\n"
                         f"crosses jω axis at {LABELS[g]} = {crit}", fontsize=8)
            ax.set_xlabel("Re s [1/s]")
            ax.set_ylabel("Im s [rad/s]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6, loc="lower left")
    go = spec.outer
    fig.suptitle(f"Outer-loop root loci, 1 + K·G(s) = 0, around K_P, K_I, K_D = {go.kp:.4g}, {go.ki:.4g}, {go.kd:.4g}",
                 fontsize=10)
    return _save(fig, path)


_OUTCOME_STYLE = {"settles": ("o", "tab:green", "settles"),
                  "oscillates": ("^", "tab:orange", "oscillates / not settled in the window"),
                  "falls": ("X", "tab:red", "ball falls off")}


def stability_map_figure(maps: list[dict], path: Path) -> Path:
    """Each map: the actual-inner-loop max real part shaded, both boundaries, the nonlinear batch
    coloured by outcome, the labelled points."""
    fig, axs = plt.subplots(1, len(maps), figsize=(6.5 * len(maps), 5.6), squeeze=False)
    for ax, m in zip(axs[0], maps):
        gr = m["_grid"]
        xs, ys = gr["x"], gr["y"]
        mrp = np.clip(gr["actual"], -3, 3)
        im = ax.pcolormesh(xs, ys, mrp, cmap="RdBu_r", vmin=-3, vmax=3, shading="auto", alpha=0.55)
        fig.colorbar(im, ax=ax, label="max Re(pole), actual inner loop [1/s] (clipped at ±3)")
        ax.contour(xs, ys, gr["ideal"], levels=[0.0], colors="k", linestyles="--", linewidths=1.6)
        ax.contour(xs, ys, gr["actual"], levels=[0.0], colors="k", linestyles="-", linewidths=1.6)
        ax.plot([], [], "k--", label="boundary, ideal inner loop")
        ax.plot([], [], "k-", label="boundary, actual inner loop")
        ix, iy = ("kp", "ki", "kd").index(m["x"]), ("kp", "ki", "kd").index(m["y"])
        if "batch" in m:
            for kind, (mk, color, label) in _OUTCOME_STYLE.items():
                pts = np.array([r["gains"] for r in m["batch"]["runs"] if r["outcome"] == kind]).reshape(-1, 3)
                ax.scatter(pts[:, ix], pts[:, iy], marker=mk, c=color, s=28, edgecolors="k", linewidths=0.4,
                           label=f"nonlinear: {label}", zorder=3)
        for name, pt in m["points"].items():
            if not pt["on_slice"]:
                continue
            g = pt["gains"]
            verdict = "stable" if pt["stable_actual"] else "unstable"
            nl = f", nonlinear {pt['nonlinear']}" if "nonlinear" in pt else ""
            ax.plot(g[ix], g[iy], "*", color="gold", mec="k", ms=15, zorder=4)
            ax.annotate(f"{name} ({verdict}{nl})", (g[ix], g[iy]), xytext=(6, 6), textcoords="offset points",
                        fontsize=8, zorder=5, bbox=dict(boxstyle="round,pad=0.2", fc="white", alpha=0.8, lw=0))
        pad = [0.015 * (r[1] - r[0]) for r in (m["x_range"], m["y_range"])]   # room for the stars on an edge
        ax.set_xlim(m["x_range"][0] - pad[0], m["x_range"][1])
        ax.set_ylim(m["y_range"][0] - pad[1], m["y_range"][1])
        ax.set_xlabel(f"{LABELS[m['x']]} [{UNITS[m['x']]}]")
        ax.set_ylabel(f"{LABELS[m['y']]} [{UNITS[m['y']]}]")
        fr = "" if not m.get("batch") else (" (batch without motor friction)" if not m["batch"]["motor_friction"]
                                            else " (batch with motor friction)")
        ax.set_title(f"{LABELS[m['held']]} = {m['held_value']:.4g} {UNITS[m['held']]}{fr}", fontsize=9)
    handles, labels = axs[0, 0].get_legend_handles_labels()
    fig.suptitle("Outer-loop stability maps: linear boundary (max Re = 0) and nonlinear runs", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def limit_cycle_figure(spec_lc: LoopSpec, lc: dict, path: Path) -> Path:
    """Left: G(jω) of the friction path with -1/N(A) on the negative real axis and the predicted
    intersection; right: the simulated x motor angle with the predicted first-harmonic swing."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6))
    g = friction_path(spec_lc)
    w = np.logspace(0, 3, 3000)
    h = np.asarray(g(1j * w)).ravel()
    a1.plot(h.real, h.imag, color="tab:blue", label="G(jω), ω = 1 … 1000 rad/s")
    pred = lc["predicted"].get("loaded_motor") or next(iter(lc["predicted"].values()))
    lim = 1.3 * max(float(np.max(np.abs(h))), 1e-9)
    a1.plot([-lim, 0], [0, 0], color="tab:red", lw=2.5, alpha=0.6, label="-1/N(A) (A from ∞ to 0)")
    if pred["predicted"]:
        pr = pred["predicted"]
        x0 = -math.pi * pr["speed_amplitude_rad_s"] / (4 * pred["equivalent_voltage_v"])
        a1.plot(x0, 0, "ko", ms=7, label=f"intersection: {pr['frequency_hz']:.2f} Hz, ±{pr['motor_amplitude_deg']:.1f}°")
    a1.set_xlim(-lim, lim)
    a1.set_ylim(-lim, lim)
    a1.set_aspect("equal")
    a1.set_xlabel("Re G(jω) [rad/s per V]")
    a1.set_ylabel("Im G(jω) [rad/s per V]")
    a1.axhline(0, color="k", lw=0.4)
    a1.axvline(0, color="k", lw=0.4)
    a1.grid(alpha=0.3)
    a1.legend(fontsize=7, loc="upper left")
    a1.set_title("Describing function: motor speed per friction-equivalent volt", fontsize=9)
    sim = lc["simulated"]
    s = sim["_series"]
    th = np.degrees(s["theta_x"])
    a2.plot(s["t"], th, color="tab:blue", lw=1, label=f"nonlinear plant: {sim['frequency_hz']:.2f} Hz, "
            f"first harmonic ±{sim['motor_amplitude_deg']:.1f}°, p-p {sim['motor_peak_to_peak_deg']:.1f}°")
    if pred["predicted"]:
        mid = float(np.mean(th))
        tt = np.linspace(s["t"][0], s["t"][-1], 2000)
        a2.plot(tt, mid + pr["motor_amplitude_deg"] * np.sin(pr["omega_rad_s"] * tt), color="tab:red", lw=1,
                alpha=0.7, label=f"describing function: {pr['frequency_hz']:.2f} Hz, ±{pr['motor_amplitude_deg']:.1f}° "
                f"(phase arbitrary)")
    a2.set_xlabel("time [s]")
    a2.set_ylabel("x motor angle θ_x [deg]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=7, loc="lower right")
    a2.set_title(f"{sim['scenario']}, motor dry friction {sim['friction_torque_nm'] * 1e3:.1f} mN·m", fontsize=9)
    return _save(fig, path)


def write_figures(spec: LoopSpec, result: dict, out: Path, *, limit_cycle_spec: LoopSpec | None = None) -> list[Path]:
    """All the PNGs of one analysis into ``out``."""
    out = Path(out)
    paths = [bode_figure(spec, result, out / "bode.png"), nyquist_figure(spec, result, out / "nyquist.png"),
             root_locus_figure(spec, result, out / "root_locus.png"),
             stability_map_figure(result["stability_map"]["maps"], out / "stability_map.png")]
    if result.get("limit_cycle", {}).get("simulated"):
        paths.append(limit_cycle_figure(limit_cycle_spec or spec, result["limit_cycle"], out / "limit_cycle.png"))
    return paths
