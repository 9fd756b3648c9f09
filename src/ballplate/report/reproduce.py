"""``ballplate reproduce``: §IV-§V end to end, every printed number beside ours.

Each step runs guarded: a failing step is recorded (and shown in the report) and the run goes on.
Rows of ``results.json`` are built from whatever the steps produced; a row whose step failed says
so (status ``error``). Nothing here types in a measured value: every ``measured`` comes from a run.

Status values: ``match`` (a number within its tolerance), ``differs`` (a number outside it: the
note says why), ``holds`` / ``fails`` (a claim in words, checked), ``error`` (its step failed).
"""

from __future__ import annotations

import base64
import html
import json
import re
import math
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from .. import paper
from ..params import Params, default_params

TESTS = tuple(f"test{i}" for i in range(1, 7))

#: Fig. 27's "almost non-existent difference", in numbers: the identified tf's largest errors over the
#: 12 V step as a share of the final speed and of the final angle
SPEED_ERROR_SHARE = 0.05
ANGLE_ERROR_SHARE = 0.01


@dataclass
class Row:
    quantity: str
    paper: object
    measured: object
    unit: str
    status: str
    note: str = ""
    criterion: str = ""   # a claim's test in numbers: what "holds" was decided by


def _rel(a, b) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def num_row(quantity, paper_value, measured, unit, tol, note="", *, abs_tol: bool = False) -> Row:
    """A number: ``match`` within ``tol`` (relative, or absolute with abs_tol), else ``differs``."""
    if isinstance(paper_value, (list, tuple)):
        err = max((abs(m - q) if abs_tol else _rel(m, q)) for m, q in zip(measured, paper_value))
    else:
        err = abs(measured - paper_value) if abs_tol else _rel(measured, paper_value)
    crit = (f"within {100 * tol:g} % of the paper's" if not abs_tol else
            f"within {tol:g} percentage points of the paper's" if unit == "%" else f"within {tol:g} {unit} of the paper's")
    return Row(quantity, paper_value, measured, unit, "match" if err <= tol else "differs", note, crit)


def claim_row(quantity, paper_text, measured, unit, holds: bool, note="", *, criterion: str) -> Row:
    """A claim the paper makes in words, checked by ``criterion`` (the threshold applied, stated in the
    report and in results.json beside the verdict)."""
    if not criterion:
        raise ValueError(f"{quantity}: a claim needs its criterion")
    return Row(quantity, paper_text, measured, unit, "holds" if holds else "fails", note, criterion)


def input_row(quantity, paper_value, used, unit, note="") -> Row:
    """A number we take as given (from the datasheet or the paper's table): shown, never counted as a
    match, flagged ``differs`` only if the value the models use is not the one printed."""
    return Row(quantity, paper_value, used, unit, "input" if _rel(used, paper_value) <= 2e-3 else "differs", note,
               "an input: the value used is the printed one (within 0.2 %)")


# --- the steps ------------------------------------------------------------------------------------
def _step_models(ctx):
    from ..models.ball import ball_plant_gain
    from ..models.linkage import LinkageGeometry
    from ..models.motor import motor_first_order
    p = ctx["params"]
    geom = LinkageGeometry.from_params(p)
    k, tau = motor_first_order(p.motor)
    ctx["models"] = {"plant_gain": ball_plant_gain(p), "motor_k": k, "motor_tau": tau,
                     "linkage_error": geom.linear_error(p.linkage.max_motor_angle),
                     "toggle_deg": math.degrees(geom.toggle_angle()), "motor": asdict(p.motor)}


def _table_i_in_the_models(p) -> dict:
    """Table I as the models actually hold it: read back from the compiled MuJoCo model (masses,
    geom sizes, joint and site positions), not from the parameters that built it."""
    import mujoco
    from ..plants.multibody import MultibodyPlant
    mj = MultibodyPlant(p).model

    def body(name):
        return mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, name)

    def geom(name):
        return mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, name)

    site = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "attach_x")
    link = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "coupler_x")   # at the driving link's tip
    plate = geom("plate")
    return {"lever_arm": float(mj.site_pos[site][0]), "driving_link": float(mj.body_pos[link][0]),
            "ball_radius": float(mj.geom_size[geom("ball_geom")][0]),
            "coupler": float(mj.eq_data[0][0:3][2]) if mj.neq else float("nan"),
            "platform_mass": float(mj.body_mass[body("platform")]),
            "driving_link_mass": float(mj.body_mass[body("link_x")]),
            "ball_mass": float(mj.body_mass[body("ball")]), "coupler_mass": float(mj.body_mass[body("coupler_x")]),
            "plate_side": 2 * float(mj.geom_size[plate][0])}


def _step_limits(ctx):
    """The paper's two claims about limits, measured on the multibody plant: test 3's reference is the
    largest the design gains survive (bisection on the diagonal reference, pushes included), and test
    4's gains let the ball sit at the very edge of the plate (reference at the usable edge)."""
    from ..params import limits
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    p = ctx["params"]
    lim = limits(p)
    sc3 = load_scenario("test3")
    if ctx["quick"]:
        sc3 = replace(sc3, duration=15.0, pushes=sc3.pushes[:1])

    def survives(r):
        run = simulate(replace(sc3, references=((0.0, r, -r),)), plant="multibody", params=p)
        return run.fell_at is None and run.metrics()["stable"]

    lo, hi = 0.03, lim.reference
    if survives(hi):
        lo = hi
    else:
        for _ in range(4 if ctx["quick"] else 6):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if survives(mid) else (lo, mid)
    edge = lim.reference
    sc4 = replace(load_scenario("test4").without_pushes(), references=((0.0, edge, edge),), duration=10.0)
    r4 = simulate(sc4, plant="multibody", params=p)
    r1 = simulate(replace(sc4, gains=None), plant="multibody", params=p)
    ctx["limits"] = {"test3_largest_reference_m": lo, "test3_bracket_m": [lo, hi], "edge_m": edge,
                     "test4_gains_at_edge_on_plate": r4.fell_at is None, "test4_gains_at_edge_fell_at_s": r4.fell_at,
                     "design_gains_at_edge_on_plate": r1.fell_at is None, "design_gains_at_edge_fell_at_s": r1.fell_at,
                     "table_i_in_models": _table_i_in_the_models(p)}


def _step_plant(ctx):
    from ..validate import validate_plant
    from .figures import plant_validation_figure
    v = validate_plant(ctx["params"])
    ctx["figures"]["plant"] = [plant_validation_figure(v, ctx["out"] / "fig24_plant_validation.png")]
    v["soft_joints_max_error_mm"] = validate_plant(ctx["params"], rigid_joints=False)["max_error_mm"]
    ctx["plant_validation"] = v


def _step_motor(ctx):
    from ..validate import validate_motor
    from .figures import motor_figures
    v = validate_motor(ctx["params"])
    paths = motor_figures(v, ctx["out"])
    names = ["fig25_motor_identification.png", "fig27_motor_validation.png", "motor_loaded.png",
             "fig28_inner_loop_step.png"]
    renamed = []
    for src, name in zip(paths, names):
        dst = ctx["out"] / name
        src.replace(dst)
        renamed.append(dst)
    ctx["figures"]["motor"] = renamed
    import control as ct
    import numpy as np
    from ..models.motor import motor_speed_tf
    from ..models.constants import motor_side_inertia, platform_inertia
    p = ctx["params"]
    poles = np.sort(np.real(ct.poles(motor_speed_tf(p.motor))))
    k = p.linkage.driving_link / p.platform.lever_arm
    v["extras"] = {"poles": [float(poles[-1]), float(poles[0])], "tau_e_ms": p.motor.inductance / p.motor.resistance * 1e3,
                   "paper_dc_gain": paper.IDENTIFIED_MOTOR_GAIN / paper.IDENTIFIED_MOTOR_POLE,
                   "one_over_kb": 1.0 / p.motor.back_emf_constant,
                   "inertia_ratio": k * k * platform_inertia(p) / motor_side_inertia(p)}
    ctx["motor_validation"] = v


def _step_design(ctx):
    from ..analysis import cascade_max_real_part, tilt_zeros
    from ..control import CascadeGains
    from ..design import Gains, analyse_outer_gains, design_cascade
    p = ctx["params"]
    d = design_cascade(p)
    d["inner_error"] = design_cascade(p, derivative="error")["outer_with_actual_inner"]
    cg = CascadeGains.designed(p)
    d["tuned"] = {name: analyse_outer_gains(Gains(*g), p) for name, g in paper.TUNED_GAINS.items()}
    d["coupled"] = {
        sensor: {name: cascade_max_real_part(Gains(*g), cg.inner, p, sensor=sensor)
                 for name, g in {"design": cg.outer.as_tuple(), **paper.TUNED_GAINS}.items()}
        for sensor in ("world", "platform")}
    d["tilt_zeros"] = tilt_zeros(p)
    d["pi_zero"] = -cg.outer.ki / cg.outer.kp
    kp4, _, kd4 = paper.TUNED_GAINS["test4"]
    d["test4_error_zero"] = -kp4 / kd4
    ctx["design"] = d


def _run_tests(ctx, plant: str):
    from ..sim.runner import simulate
    from .figures import describe_run, test_figure
    res = {}
    figs = []
    for name in TESTS:
        from ..sim.scenario import load_scenario
        sc = load_scenario(name)
        if ctx["quick"]:
            sc = replace(sc, duration=15.0, pushes=sc.pushes[:1])
        r = simulate(sc, plant=plant, params=ctx["params"], controller=ctx.get("controller", "paper"))
        res[name] = r.metrics()
        fig_no = 28 + int(name[-1])
        path = test_figure(r, ctx["out"] / f"fig{fig_no}_{name}_{plant}.png",
                           title=f"Fig. {fig_no}: {name} on the {plant} plant")
        ctx.setdefault("captions", {})[path.name] = f"Fig. {fig_no} - " + describe_run(r)
        figs.append(path)
        ctx["tick"]()
    ctx["tests"][plant] = res
    ctx["figures"][f"tests_{plant}"] = figs


def _step_tests_multibody(ctx):
    _run_tests(ctx, "multibody")
    # measured what-ifs for the discussion: the platform-axes sensor, and test 5 at a 50 mm step
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    p = ctx["params"]
    plat = replace(p, sensor=replace(p.sensor, frame="platform"))
    r = simulate(load_scenario("test1").without_pushes(), plant="multibody", params=plat, duration=8.0)
    r5 = simulate(replace(load_scenario("test5"), references=((0.0, 0.05, 0.05),)), plant="multibody", params=p,
                  duration=8.0)
    ctx.setdefault("whatif", {}).update({"platform_sensor_fell_at_s": r.fell_at, "test5_50mm_fell_at_s": r5.fell_at})


def _step_tests_nonlinear(ctx):
    _run_tests(ctx, "nonlinear")
    # two what-ifs the discussion leans on, measured: test 4 without motor friction, test 3 at ±40°
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    p = ctx["params"]
    nofric = p.with_overrides({"motor": {"friction_torque": 0.0}})
    m4 = simulate(load_scenario("test4"), plant="nonlinear", params=nofric).metrics()
    wide = p.with_overrides({"linkage": {"max_motor_angle": math.radians(40.0)}})
    r3 = simulate(load_scenario("test3"), plant="nonlinear", params=wide)
    from ..control import ControllerOptions
    lin = {dp: simulate(load_scenario("test4"), plant="linear", params=p,
                        options=ControllerOptions(derivative=dp)).metrics()["axes"]["x"]["overshoot_pct"]
           for dp in ("measurement", "error")}
    ctx.setdefault("whatif", {}).update({
        "test4_no_friction_overshoot_pct": max(a["overshoot_pct"] or 0.0 for a in m4["axes"].values()),
        "test4_linear_overshoot_pct": lin,
        "test3_at_40deg_left_plate": r3.fell_at is not None, "test3_at_40deg_fell_at_s": r3.fell_at})


def _step_agreement(ctx):
    from ..validate import friction_sensitivity, plant_agreement, strip_series
    from .figures import agreement_figure
    p = ctx["params"]
    agree = plant_agreement(p, duration=15.0 if ctx["quick"] else None)
    ctx["figures"]["agreement"] = [agreement_figure(agree, ctx["out"] / "plants_agreement.png")]
    ctx["agreement"] = {case: {n: strip_series(r) for n, r in rows.items()} for case, rows in agree.items()}
    ctx["friction_sensitivity"] = friction_sensitivity(p, tests=("test1", "test4") if ctx["quick"] else
                                                       ("test1", "test2", "test3", "test4", "test6"))


def _render_video(args) -> str:
    """Worker: simulate tests on the multibody plant with capture, render them into one MP4 with the
    test and the clock on every frame, and write its poster (a frame from the first test) beside it."""
    names, path, quick, fps, size, controller = args
    import imageio.v2 as imageio
    from ..plants.multibody import MultibodyPlant, render_frames
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    poster = None
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=6, macro_block_size=8,
                            ffmpeg_log_level="error") as w:
        for name in names:
            plant = MultibodyPlant(capture_fps=fps)
            sc = load_scenario(name)
            simulate(sc, plant=plant, duration=3.0 if quick else None, controller=controller)
            for i, frame in enumerate(render_frames(plant, width=size[0], height=size[1], shadows=False,
                                                    caption=f"{name}, multibody plant, {controller} controller")):
                if poster is None and i == min(len(plant.frames) - 1, 2 * fps):
                    poster = frame
                w.append_data(frame)
    if poster is not None:
        imageio.imwrite(str(Path(path).with_suffix(".png")), poster)
    return path


VIDEO_SIZES = {"normal": (640, 480), "high": (1280, 720)}


def _step_videos(ctx):
    jobs = [(("test1", "test2", "test3"), str(ctx["out"] / "video_tests_1-3.mp4")),
            (("test4", "test5", "test6"), str(ctx["out"] / "video_tests_4-6.mp4"))]
    fps = 10 if ctx["quick"] else 15
    size = (320, 240) if ctx["quick"] else VIDEO_SIZES[ctx.get("video_quality", "normal")]
    import multiprocessing
    from concurrent.futures import as_completed
    done = []
    # fresh interpreters: a forked child would inherit this process's OpenGL and thread state
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as ex:
        futures = [ex.submit(_render_video, (n, p, ctx["quick"], fps, size, ctx.get("controller", "paper")))
                   for n, p in jobs]
        for fut in as_completed(futures):
            done.append(fut.result())
            ctx["tick"]()          # one tick per finished video
    ctx["videos"] = sorted(Path(p) for p in done)


def _step_controllers(ctx):
    """paper, pid and lqr on test 1 on the multibody plant with the datasheet friction: the table and
    the figure of the report's controller section."""
    from ..sim.controllers import CONTROLLERS, design_controller
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    from .figures import controllers_figure
    import numpy as np
    p = ctx["params"]
    sc = load_scenario("test1")
    runs, rows = {}, {}
    for name in CONTROLLERS:
        r = simulate(sc, plant="multibody", params=p, controller=name)
        m = r.metrics()
        runs[name] = r
        ax = m["axes"]["x"]
        v = np.abs(r.data[:, [9, 10]])
        rows[name] = {"settling_time_s": ax["settling_time_s"], "overshoot_pct": ax["overshoot_pct"],
                      "push_peaks_mm": [d["peak_deviation_mm"] for d in m["disturbances"]],
                      "recovery_s": [d["recovery_time_s"] for d in m["disturbances"]],
                      "max_voltage_v": m["max_voltage_v"], "rms_voltage_v": float(np.sqrt(np.mean(v**2))),
                      "motor_ripple_deg": ax["motor_ripple_deg"], "ball_ripple_mm": ax["ball_ripple_mm"],
                      "ball_on_plate": m["ball_on_plate"], "stability": m["stability"],
                      "max_motor_angle_deg": m["max_motor_angle_deg"], "fold_angle_deg": m["fold_angle_deg"],
                      "linkage_folded_at_s": m["linkage_folded_at_s"],
                      "design": design_controller(name, p).describe()}
    ctx["controllers"] = rows
    ctx["figures"]["controllers"] = [controllers_figure(runs, ctx["out"] / "controllers_test1_multibody.png")]


def _step_paths(ctx):
    from .paths import step_paths
    step_paths(ctx)


def _step_analysis(ctx):
    """``ballplate analyze`` for the paper's controller and for pid: margins, stability maps confirmed
    by nonlinear runs, the friction limit cycle predicted and simulated."""
    import control as ct
    from ..analysis import cascade_max_real_part
    from ..analyze import TEST5_SLICES, analyze, loop_spec, public, summary_text
    from ..analyze.figures import write_figures
    from ..sim.identify import loaded_motor_tf
    p = ctx["params"]
    k, pole, _ = loaded_motor_tf(p)
    loaded = ct.tf([k], [1.0, pole, 0.0])
    texts, docs, figs = {}, {}, []
    for name in ("paper",) if ctx["quick"] else ("paper", "pid"):   # quick: no pid, no batch runs
        spec = loop_spec(p, name, loaded_motor=loaded)
        # the paper's maps pass through test 5 (the verge §V discusses), pid's through its own gains
        res = analyze(p, spec, loaded_motor=loaded, batch=(name == "paper" and not ctx["quick"]),
                      **(TEST5_SLICES if name == "paper" else {"label": name}),
                      coupled_max_real_part=lambda o, i: cascade_max_real_part(o, i, p))
        res["controller"], res["inner_plant_name"] = name, "paper" if name == "paper" else "loaded"
        texts[name], docs[name] = summary_text(res), public(res)
        folder = ctx["out"] / f"analysis_{name}"
        folder.mkdir(exist_ok=True)
        out = [f.rename(f.with_name(f"{name}_{f.name}")) or f.with_name(f"{name}_{f.name}")
               for f in write_figures(spec, res, folder, limit_cycle_spec=replace(spec, inner_plant=loaded))]
        figs += out
        for f in out:
            ctx.setdefault("captions", {})[f.name] = f"{name} controller: " + f.stem.split("_", 1)[1].replace("_", " ")
    ctx["analysis"] = {"text": texts, "json": docs}
    ctx["figures"]["analysis"] = figs


def _step_learned(ctx):
    """A linear policy trained by augmented random search (``gym.ars``) on test 1, beside the named
    controllers on tests 1-3 (nonlinear plant): what a learned controller does on the same tests."""
    from ..gym.ars import train
    from ..gym.policy import evaluate_policy
    from ..sim.controllers import CONTROLLERS
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    p = ctx["params"]
    quick = ctx["quick"]          # quick: a few iterations, test 1 only (the path, not the result)
    policy, info = train(iterations=5 if quick else 60, directions=16, top=8, step=0.05, noise=0.05, seconds=12.0,
                         frame_skip=10, seed=0, log=lambda *_: None)
    rows = {}
    for test in ("test1",) if quick else ("test1", "test2", "test3"):
        def row(m):
            ax = m["axes"]
            err = max(abs(m_) for m_ in (ax["x"]["steady_state_error_mm"], ax["y"]["steady_state_error_mm"]))
            st = [ax[a]["settling_time_s"] for a in "xy" if ax[a]["reference_mm"]]
            return {"ball_on_plate": m["ball_on_plate"], "stability": m["stability"],
                    "settling_s": max(st) if st and None not in st else None, "error_before_push_mm": err,
                    "push_peaks_mm": [d["peak_deviation_mm"] for d in m["disturbances"]]}
        rows[test] = {"ars": row(evaluate_policy(policy, test, plant="nonlinear", params=p))}
        for name in CONTROLLERS:
            rows[test][name] = row(simulate(load_scenario(test), plant="nonlinear", params=p, controller=name).metrics())
    ctx["learned"] = {"training": info, "tests": rows}


def _step_hmi(ctx):
    """Fig. 23: the running HMI, photographed. ``hmi.screenshot`` runs as a program: report and hmi
    are one layer (import-linter forbids imports between them), and the HMI serves from its own
    process. Without chromium or Playwright the report says so instead (exit status 3)."""
    import os
    import subprocess
    import sys
    path = ctx["out"] / "fig23_hmi.png"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    r = subprocess.run([sys.executable, "-m", "ballplate.hmi.screenshot", str(path)], capture_output=True,
                       text=True, env=env, timeout=300)
    if r.returncode == HMI_UNAVAILABLE:
        ctx["hmi"] = {"screenshot": None, "note": r.stderr.strip().removeprefix("no screenshot: ") or "no browser"}
        return
    if r.returncode != 0:
        raise RuntimeError((r.stderr.strip() or f"exit status {r.returncode}").splitlines()[-1])
    info = json.loads(r.stdout.strip().splitlines()[-1])
    ctx["hmi"] = {"screenshot": path.name, **{k: v for k, v in info.items() if k != "path"}}
    ctx["figures"]["hmi"] = [path]
    ctx.setdefault("captions", {})[path.name] = (
        f"Fig. 23 - the ballplate HMI (ballplate hmi, {info['plant']} plant) in Debian's chromium at "
        f"{info['width']}x{info['height']} px, {info['t_s'] - info['step_at_s']:.1f} s after the reference stepped to "
        f"({info['x_ref_m'] * 1e3:.0f}, {info['y_ref_m'] * 1e3:.0f}) mm at t = {info['step_at_s']:.1f} s (the ball is at "
        f"({info['x_m'] * 1e3:.1f}, {info['y_m'] * 1e3:.1f}) mm): knobs and typed fields for the reference and the "
        "outer gains, the mechanism in 3-D as the multibody model builds it, and four scopes of the last 10 s")


HMI_UNAVAILABLE = 3   # hmi.screenshot's exit status when there is no browser to take the picture with


STEPS = [
    ("parameters and models (§IV-B)", _step_models),
    ("plant validation (Fig. 24)", _step_plant),
    ("motor validation and identification (Fig. 25-28)", _step_motor),
    ("control design (eq. 25-35) and loop analysis", _step_design),
    ("tests 1-6 on the multibody plant (Fig. 29-34)", _step_tests_multibody),
    ("tests 1-6 on the nonlinear plant", _step_tests_nonlinear),
    ("nonlinear against multibody, friction sensitivity", _step_agreement),
    ("the paper's limits: test 3's reference, test 4 at the edge", _step_limits),
    ("controllers paper, pid, lqr on the mechanism", _step_controllers),
    ("paths: a circle and a figure-8, with and without feedforward", _step_paths),
    ("loop analysis, stability maps, friction limit cycles", _step_analysis),
    ("a learned controller (augmented random search) beside them", _step_learned),
    ("videos of tests 1-3 and 4-6", _step_videos),
    ("the HMI, photographed (Fig. 23)", _step_hmi),
]


# --- the comparison rows --------------------------------------------------------------------------
def _guard(rows, what, fn):
    try:
        rows.extend(fn())
    except Exception as exc:  # a row group whose step failed: say so, keep going
        rows.append(Row(what, None, None, "", "error", f"{type(exc).__name__}: {exc}"))


def build_rows(ctx) -> list[Row]:
    rows: list[Row] = []

    def design_rows():
        d = ctx["design"]
        out = []
        for loop, ref, eqs in (("inner", paper.INNER, ("25", "27", "28", "30")),
                               ("outer", paper.OUTER, ("31", "32", "33", "35"))):
            x = d[loop]
            out += [num_row(f"{loop} loop ζ (eq. {eqs[0]})", ref["zeta"], x["zeta"], "-", 2e-3),
                    num_row(f"{loop} loop ω_n (eq. {eqs[0]})", ref["wn"], x["wn"], "rad/s", 2e-3),
                    num_row(f"{loop} loop quadratic (eq. {eqs[1]})", ref["quadratic"], x["quadratic"], "-", 2e-3),
                    num_row(f"{loop} loop desired polynomial (eq. {eqs[2]})", ref["poly"], x["poly"], "-", 2e-3,
                            "the paper rounds ζω_n before multiplying out" if loop == "outer" else "")]
            for k in ("kp", "ki", "kd"):
                out.append(num_row(f"{loop} loop {k.upper()} (eq. {eqs[3]})", ref[k], x[k], "-", 2e-3))
        out.append(num_row("outer loop non-dominant pole (s + 11.43)", paper.OUTER["extra_pole"],
                           -d["outer"]["extra_pole"], "rad/s", 2e-3))
        out.append(num_row("ball plant gain 5gd/(7L), eq. (34)-(35)", paper.BALL_PLANT_GAIN_EQ34,
                           d["plant_gain"], "m/s²/rad", 1e-4, "standard gravity 9.80665 m/s²"))
        out.append(num_row("ball plant gain, eq. (21)-(22)", paper.BALL_PLANT_GAIN_EQ21, d["plant_gain"],
                           "m/s²/rad", 2e-4,
                           "eq. (21) prints 1.7519, eq. (34) 1.75119: the same quantity, 0.04 % apart; we "
                           "compute 1.75119 (g = 9.81 would give 1.7518)"))
        t5 = d["tuned"]["test5"]
        out.append(claim_row("test 5 gains (16.49, 17.6, 0.6) at the verge of instability (§V)", "at the verge",
                             {"max_re_ideal_inner": t5["ideal_inner"]["max_real_part"],
                              "max_re_actual_inner": t5["actual_inner"]["max_real_part"],
                              "critical_ki": t5["critical_ki_ideal_inner"]}, "1/s",
                             0 < t5["ideal_inner"]["max_real_part"] < 0.05,
                             f"Routh: K_I beyond {t5['critical_ki_ideal_inner']:.2f} is unstable with the ideal "
                             f"inner loop; 17.6 is {100 * (17.6 / t5['critical_ki_ideal_inner'] - 1):.1f} % past it",
                             criterion="the loop's rightmost pole (ideal inner loop) has 0 < Re < 0.05 1/s"))
        return out

    def motor_rows():
        v = ctx["motor_validation"]
        m = ctx["models"]["motor"]
        e = v["extras"]
        note = (f"the paper's DC gain 1796/61.41 = {e['paper_dc_gain']:.3f} rad/s/V equals 1/K_b = "
                f"{e['one_over_kb']:.3f}: its Simscape motor had no viscous damping; ours keeps the datasheet's, "
                f"and the armature's {e['tau_e_ms']:.2f} ms lag makes the true response second order (poles "
                f"{e['poles'][0]:.1f} and {e['poles'][1]:.0f} 1/s), which a one-pole fit absorbs by a slower pole")
        return [
            input_row("back-EMF constant (Table II)", paper.TABLE_II["back_emf_constant"], m["back_emf_constant"],
                      "V/(rad/s)", "from the datasheet's 3.58 V/KRPM"),
            input_row("rotor inertia (Table II)", paper.TABLE_II["rotor_inertia"], m["rotor_inertia"], "kg·m²"),
            input_row("armature resistance (Table II)", paper.TABLE_II["resistance"], m["resistance"], "Ω"),
            input_row("armature inductance (Table II)", paper.TABLE_II["inductance"], m["inductance"], "H"),
            num_row("identified motor gain (eq. 23)", paper.IDENTIFIED_MOTOR_GAIN, v["gain"], "rad/s²/V", 0.01, note),
            num_row("identified motor pole (eq. 23)", paper.IDENTIFIED_MOTOR_POLE, v["pole"], "1/s", 0.01, note),
            num_row("identification best fit (Fig. 25)", paper.IDENTIFICATION_FIT_PCT, v["fit_percent"], "%", 0.5,
                    "NRMSE fit of a one-pole model to the 12 V step of eq. (8)-(11) over 0.4 s; "
                    "the unmodelled armature lag costs the few percent", abs_tol=True),
            claim_row("the motor tf reproduces the motor's speed and angle (Fig. 27)", "almost non-existent difference",
                      {"max_speed_error_rad_s": v["max_speed_error_rad_s"], "max_angle_error_deg":
                       math.degrees(v["max_angle_error_rad"])}, "",
                      v["max_speed_error_rad_s"] < SPEED_ERROR_SHARE * v["final_speed_rad_s"]
                      and v["max_angle_error_rad"] < ANGLE_ERROR_SHARE * v["final_angle_rad"],
                      "largest in the first milliseconds (the armature lag); the errors over time are panel c "
                      "of Fig. 27",
                      criterion=f"speed error < {100 * SPEED_ERROR_SHARE:g} % of the final speed "
                                f"({SPEED_ERROR_SHARE * v['final_speed_rad_s']:.1f} rad/s) and angle error < "
                                f"{100 * ANGLE_ERROR_SHARE:g} % of the final angle "
                                f"({math.degrees(ANGLE_ERROR_SHARE * v['final_angle_rad']):.1f}°), over the whole 0.4 s"),
            claim_row("inner loop meets its spec Mp 5 %, ts 0.2 s (Fig. 28)", "performs according to what was planned",
                      {"overshoot_pct": v["inner_loop_on_identified_motor"]["overshoot_pct"],
                       "settling_time_s": v["inner_loop_on_identified_motor"]["settling_time_s"],
                       "overshoot_on_loaded_motor_pct": v["inner_loop_on_loaded_motor"]["overshoot_pct"]}, "",
                      v["inner_loop_on_identified_motor"]["overshoot_pct"] <= 5.5
                      and (v["inner_loop_on_identified_motor"]["settling_time_s"] or 9) <= 0.2,
                      "the poles are where eq. (28) puts them, but the PID's zeros are not in the "
                      "spec's second-order model: the step overshoots; on the motor loaded by the "
                      "platform the overshoot grows further",
                      criterion="on the identified motor: overshoot <= 5.5 % (the spec's 5 % and a tenth) and "
                                "settling (2 % band) <= 0.2 s"),
        ]

    def plant_rows():
        v = ctx["plant_validation"]
        return [num_row("plant validation max error, multibody vs eq. (21) (Fig. 24b)", paper.VALIDATION_MAX_ERROR_M * 1e3,
                        v["max_error_mm"], "mm", 0.5,
                        "our joints are near-rigid and the ball rolls without slipping; with MuJoCo's default "
                        "(soft) equality constraints the linkage gives way under the ball and the error is "
                        f"{v['soft_joints_max_error_mm']:.2f} mm - a compliant joint or contact in the paper's "
                        "Simscape model would explain its 2.5 mm",
                        abs_tol=True)]

    def test_rows(plant):
        from ..sim.runner import SETTLE_MARGIN

        def rows_():
            t = ctx["tests"][plant]
            out = []
            for name in ("test1", "test2", "test3"):
                m = t[name]
                ts_ = [a["settling_time_s"] for a in m["axes"].values()]
                worst = None if None in ts_ else max(ts_)
                out.append(claim_row(f"{name} ({plant}): settles in less than 5 s (§VI)", "< 5 s", worst, "s",
                                     worst is not None and worst < paper.SETTLING_CLAIM_S,
                                     "2 % band (at least 1 mm) around the reference, before the first push",
                                     criterion=f"both axes settled (in the band {SETTLE_MARGIN:g} s before the "
                                               f"first push at the latest) in < {paper.SETTLING_CLAIM_S:g} s"))
                sse = max(abs(a["steady_state_error_mm"]) for a in m["axes"].values())
                out.append(claim_row(f"{name} ({plant}): reaches its reference (§VI)", "stationary error reached",
                                     sse, "mm", sse < 1.0,
                                     criterion="|ball - reference| < 1 mm on both axes just before the first push"))
                peaks = [round(d["peak_deviation_mm"], 1) for d in m["disturbances"]]
                hl = m.get("hop_list", [])
                hop_note = "" if not hl else (
                    "; the plate dropped away faster than the ball falls and the ball hopped "
                    + ", ".join(f"at {h['t_s']:.2f} s ({h['height_mm']:.1f} mm)" for h in hl)
                    + ": the paper's assumption that the ball always touches the platform does not hold there, "
                    "and this plant flies it and lands it (models.contact)")
                out.append(claim_row(f"{name} ({plant}): rejects the pushes, ball stays on (§VI)",
                                     "reacts promptly to disturbances", peaks, "mm",
                                     m["ball_on_plate"] and m["stable"], "peak deviation per push" + hop_note,
                                     criterion="the ball stays on the plate, the linkage never folds and the run's "
                                               "verdict after the last push is settled"))
            m1, m4, m5, m6 = t["test1"], t["test4"], t["test5"], t["test6"]
            st1 = max(a["settling_time_s"] or math.inf for a in m1["axes"].values())
            pi_zero = ctx["design"]["pi_zero"] if "design" in ctx else float("nan")
            out.append(claim_row(f"test1 ({plant}): settling near the designed 3.5 s (§VI-VII)", "3.5 s achieved",
                                 st1 if math.isfinite(st1) else "not settled", "s", st1 <= paper.DESIGN_SETTLING_OUTER_S * 1.1,
                                 f"the design's poles assume no zeros; the PI zero at -K_I/K_P = {pi_zero:.2f} 1/s "
                                 "sits by the dominant poles and slows the tail",
                                 criterion=f"settling time <= {paper.DESIGN_SETTLING_OUTER_S * 1.1:.2f} s "
                                           f"(the designed {paper.DESIGN_SETTLING_OUTER_S:g} s and a tenth)"))
            os1 = m1["axes"]["x"]["overshoot_pct"]
            out.append(num_row(f"test1 ({plant}): overshoot against the 5 % spec", 5.0, os1, "%", 1.0,
                               "same reason: the PID's zeros (derivative on the measurement leaves K_P s + K_I)",
                               abs_tol=True))
            os4 = max(a["overshoot_pct"] or 0.0 for a in m4["axes"].values())
            nofric = ctx.get("whatif", {}).get("test4_no_friction_overshoot_pct", float("nan"))
            out.append(claim_row(f"test4 ({plant}): no overshoot at all (Fig. 32)", "0 %", os4, "%", os4 < 0.1,
                                 f"{os4 * abs(m4['axes']['x']['reference_mm']) / 100:.2f} mm, "
                                 f"{'inside' if os4 * abs(m4['axes']['x']['reference_mm']) / 100 <= 1.0 else 'outside'} "
                                 "the 1 mm band: the motors' dry friction (datasheet) makes the loop hunt (stick-slip); "
                                 f"{nofric:.2f} % on the nonlinear plant without friction",
                                 criterion="overshoot < 0.1 % on both axes"))
            st4 = max(a["settling_time_s"] or math.inf for a in m4["axes"].values())
            rip4 = max(a["ball_ripple_mm"] or 0.0 for a in m4["axes"].values())
            mrip4 = max(a["motor_ripple_deg"] or 0.0 for a in m4["axes"].values())
            out.append(claim_row(f"test4 ({plant}): much faster than the design gains", "faster",
                                 st4 if math.isfinite(st4) else "not settled", "s", st4 < st1,
                                 "" if st4 < st1 else
                                 f"the motors' dry friction (datasheet) makes this loop hunt: {rip4:.2f} mm of ball "
                                 f"and {mrip4:.1f}° of motor ripple (peak to peak) before the first push, so the ball "
                                 "leaves the 1 mm band again and again",
                                 criterion="test 4 settles sooner than test 1 (settling time, worse axis)"))
            out.append(claim_row(f"test5 ({plant}): at the verge of destabilising (Fig. 33)", "verge", m5["stability"], "",
                                 not m5["stable"], "reference 20 mm: a 50 mm step throws the ball off",
                                 criterion="the run's verdict is anything but settled (oscillating, diverging, lost)"))
            r6, r4 = m6["axes"]["x"]["rise_time_s"], m4["axes"]["x"]["rise_time_s"]
            out.append(claim_row(f"test6 ({plant}): fast underdamped, overshoots (Fig. 34)", "fast, with overshoot",
                                 {"rise_time_s": r6, "overshoot_pct": m6["axes"]["x"]["overshoot_pct"]}, "",
                                 r6 is not None and r4 is not None and r6 < r4
                                 and (m6["axes"]["x"]["overshoot_pct"] or 0.0) > 5,
                                 criterion="rise time shorter than test 4's and overshoot > 5 %"))
            st6 = max(a["settling_time_s"] or math.inf for a in m6["axes"].values())
            re6, im6 = max(ctx["design"]["tuned"]["test6"]["ideal_inner"]["poles"]) if "design" in ctx else (math.nan, 0)
            zeta6 = -re6 / math.hypot(re6, im6)
            rip6 = max(a["ball_ripple_mm"] or 0.0 for a in m6["axes"].values())
            mrip6 = max(a["motor_ripple_deg"] or 0.0 for a in m6["axes"].values())
            why6 = (f"the ideal loop's poles {re6:.2f} ± {abs(im6):.2f}j predict 4/|Re| = {4 / -re6:.1f} s"
                    + ("" if math.isfinite(st6) else
                       f"; here the motors' dry friction makes the loop hunt ({rip6:.2f} mm of ball and "
                       f"{mrip6:.1f}° of motor ripple, peak to peak, before the first push) and the ball never "
                       "stays inside the 1 mm band"))
            out.append(claim_row(f"test6 ({plant}): settling time of around 3 s (§VI)", "about 3 s",
                                 st6 if math.isfinite(st6) else "never settles", "s", 2.0 <= st6 <= 4.0, why6,
                                 criterion="settling time between 2 and 4 s"))
            os6 = m6["axes"]["x"]["overshoot_pct"]
            out.append(claim_row(f"test6 ({plant}): overshoot slightly smaller than the original (§VI)",
                                 "smaller than test 1", {"test6_pct": os6, "test1_pct": os1}, "%", os6 < os1,
                                 f"K_D = 2.4 leaves the loop with ζ = {zeta6:.2f} "
                                 f"({100 * math.exp(-zeta6 * math.pi / math.sqrt(1 - zeta6**2)):.0f} % for a pure "
                                 "second-order loop); the design gains overshoot through their PI zero instead",
                                 criterion="test 6's overshoot < test 1's"))
            return out
        return rows_

    def limit_rows():
        lm = ctx["limits"]
        t1 = lm["table_i_in_models"]
        names = {"lever_arm": ("platform arm L (Table I)", "m"), "driving_link": ("driving link d (Table I)", "m"),
                 "ball_radius": ("ball radius r (Table I)", "m"), "coupler": ("coupler l (Table I)", "m"),
                 "platform_mass": ("platform mass (Table I)", "kg"),
                 "driving_link_mass": ("driving link mass (Table I)", "kg"),
                 "ball_mass": ("ball mass (Table I)", "kg"), "coupler_mass": ("coupler mass (Table I)", "kg")}
        # inputs, as Table II's rows are: read back from the compiled MuJoCo model to show the model holds
        # the printed values (a result of ours they are not, so they are never counted as matches)
        out = [input_row(label, paper.TABLE_I[k], t1[k], unit, "an input, read back from the compiled MuJoCo model")
               for k, (label, unit) in names.items()]
        out.append(input_row("plate 200 x 200 mm (§IV-A)", paper.PLATE_SIDE, t1["plate_side"], "m",
                             "an input, read back from the compiled MuJoCo model"))
        r = lm["test3_largest_reference_m"]
        out.append(claim_row("test3: 75 mm is the limiting reference for the design gains (§V)",
                             paper.REFERENCE_LIMIT_TEST3 * 1e3, r * 1e3, "mm",
                             abs(r - paper.REFERENCE_LIMIT_TEST3) <= 0.1 * paper.REFERENCE_LIMIT_TEST3,
                             f"the largest diagonal reference (x = -y) whose ball survives test 3's pushes and "
                             f"settles, by bisection on the multibody plant: between {lm['test3_bracket_m'][0] * 1e3:.1f} "
                             f"and {lm['test3_bracket_m'][1] * 1e3:.1f} mm (the usable edge is {lm['edge_m'] * 1e3:.0f} mm)",
                             criterion=f"the largest reference within 10 % of {paper.REFERENCE_LIMIT_TEST3 * 1e3:g} mm"))
        out.append(claim_row("test4 gains: the ball can sit at the very edge of the platform (§VI)", "at the edge",
                             {"test4_gains_on_plate": lm["test4_gains_at_edge_on_plate"],
                              "design_gains_on_plate": lm["design_gains_at_edge_on_plate"]}, "",
                             lm["test4_gains_at_edge_on_plate"],
                             f"reference at the usable edge ({lm['edge_m'] * 1e3:.0f} mm, both axes), multibody plant",
                             criterion="with test 4's gains the ball stays on the plate for the whole run"))
        return out

    _guard(rows, "control design", design_rows)
    _guard(rows, "motor validation", motor_rows)
    _guard(rows, "plant validation", plant_rows)
    _guard(rows, "tests on the multibody plant", test_rows("multibody"))
    _guard(rows, "tests on the nonlinear plant", test_rows("nonlinear"))
    _guard(rows, "the paper's limits and Table I", limit_rows)
    return rows


# --- the report -----------------------------------------------------------------------------------
CAPTIONS = {"fig24_plant_validation.png": "Fig. 24 - the x motor held at 1°: the multibody ball against eq. (21)",
            "fig25_motor_identification.png": "Fig. 25 - 12 V step of the full motor model and the identified first-order fit",
            "fig27_motor_validation.png": "Fig. 27 - the identified motor tf against the full motor model (speed, angle, and both errors over the run)",
            "fig28_inner_loop_step.png": "Fig. 28 - the inner loop's step response, design motor and loaded motor",
            "motor_loaded.png": "the motor driving the platform: identification of the loaded motor",
            "plants_agreement.png": "the nonlinear plant against the multibody plant, tests 1-6"}


def _img(path: Path, captions: dict | None = None) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    cap = (captions or {}).get(path.name) or CAPTIONS.get(path.name) or path.stem.replace("_", " ")
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(cap)}">'
            f'<figcaption>{html.escape(cap)}</figcaption></figure>')


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.5g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return ", ".join(f"{k}: {_fmt(x)}" for k, x in v.items())
    return html.escape(str(v))


def discussion(ctx) -> list[str]:
    """Plain-words discussion; every number in it comes from this run."""
    out = []
    d, mv, pv = ctx.get("design"), ctx.get("motor_validation"), ctx.get("plant_validation")
    if d:
        worst = max(abs(d[lp][k] / getattr(paper, lp.upper())[k] - 1) for lp in ("inner", "outer")
                    for k in ("kp", "ki", "kd"))
        out.append(
            "<b>Design.</b> The pole-placement design of §IV-E is reproduced: ζ, ω<sub>n</sub>, both polynomials and all "
            f"six gains agree with the paper within {100 * worst:.2g} % (outer K<sub>P</sub> {d['outer']['kp']:.3f} "
            f"against {paper.OUTER['kp']}). "
            "The small differences are the paper's rounding of ζω<sub>n</sub> and of 5gd/(7L) before multiplying out. "
            "Standard gravity gives 5gd/(7L) = 1.75119, the value of eq. (34); eq. (21)'s 1.7519 is 0.04 % off it.")
    if pv:
        out.append(
            f"<b>Plant validation.</b> With the x motor held at 1° the multibody ball follows eq. (21) to within "
            f"{pv['max_error_mm']:.3f} mm over 2.5 s (paper: about 2.5 mm). We made MuJoCo's equality constraints "
            "near-rigid, like Simscape's ideal joints; with MuJoCo's default impedance the linkage gives way under "
            f"the ball's weight, and that alone brings the error to {pv['soft_joints_max_error_mm']:.2f} mm. A compliant "
            "element in the paper's model (its penalty contact, say) would account for its larger error; we cannot "
            "check which.")
    if mv:
        out.append(
            f"<b>Motor identification.</b> From a 12 V step of the full motor model we identify "
            f"{mv['gain']:.0f}/(s + {mv['pole']:.2f}) with a {mv['fit_percent']:.2f} % fit (paper: 1796/(s + 61.41), "
            f"99.13 %). The paper's DC gain, 1796/61.41 = {mv['extras']['paper_dc_gain']:.3f} rad/s/V, equals "
            f"1/K<sub>b</sub> = {mv['extras']['one_over_kb']:.3f}: its simulated motor had "
            f"no viscous damping. Ours keeps the datasheet's damping (DC gain {mv['dc_gain_rad_s_per_v']:.2f}). The "
            f"armature's {mv['extras']['tau_e_ms']:.2f} ms time constant makes the real response second order (poles "
            f"{mv['extras']['poles'][0]:.1f} and {mv['extras']['poles'][1]:.0f} 1/s); a one-pole fit trades the initial "
            "lag against the slope, which explains both the slower pole and the lower fit. Our estimator (ARX start, "
            "output-error refinement) recovers a true first-order system exactly (a test checks it).")
        out.append(
            f"<b>The loaded motor.</b> Driving the platform, the motor sees the plate's inertia through the linkage, "
            f"(d/L)² times it, {mv['extras']['inertia_ratio']:.1f} times the rotor's and links'. Identified under load "
            f"(with the datasheet's friction) it is {mv['loaded']['gain']:.0f}/(s + "
            f"{mv['loaded']['pole']:.1f}), and the inner loop designed on the unloaded motor overshoots "
            f"{mv['inner_loop_on_loaded_motor']['overshoot_pct']:.0f} % instead of "
            f"{mv['inner_loop_on_identified_motor']['overshoot_pct']:.0f} %, settling in "
            f"{mv['inner_loop_on_loaded_motor']['settling_time_s']:.2f} s instead of "
            f"{mv['inner_loop_on_identified_motor']['settling_time_s']:.2f} s. Even on the design motor the step "
            "overshoots more than the 5 % spec: the poles are placed, but the PID's zeros are not part of the "
            "second-order spec.")
    if d and "coupled" in d:
        c = d["coupled"]
        out.append(
            "<b>Why the sensor frame matters.</b> A rolling ball on a plate that pivots below it is pushed by the "
            "plate's angular acceleration (a term c·α̈ that the paper's equation drops). Measured in the platform's "
            f"own axes, the ball's response to the tilt has zeros at ±{d['tilt_zeros']:.1f} rad/s, and the ideal outer "
            "derivative, whose gain rises without bound, makes the paper's cascade unstable: the linearised loop's "
            f"largest real part is {c['platform']['design']:+.2f} 1/s with the design gains. Measured in world axes, "
            "which is what a Simscape Transform Sensor reports unless told otherwise, most of that term cancels: "
            f"{c['world']['design']:+.3f} 1/s (the design places {max(z[0] for z in d['outer']['poles']):+.3f}), and test 5's gains sit at {c['world']['test5']:+.3f} "
            "1/s, the verge the paper describes. The multibody plant behaves so: with the platform-axes sensor "
            + (f"the ball of test 1 leaves the plate at {ctx['whatif']['platform_sensor_fell_at_s']:.2f} s. "
               if ctx.get("whatif", {}).get("platform_sensor_fell_at_s") is not None
               else "test 1 (run without pushes) keeps the ball on the plate, against the analysis. ")
            + "We therefore measure in world axes, as the paper most "
            "likely did; `[sensor] frame = \"platform\"` gives the other reading, and a derivative filter on the outer "
            "loop (`--outer-filter-n`) is then needed. Our nonlinear plant keeps the c·α̈ term, so it and the "
            "multibody plant agree.")
    if ctx.get("tests"):
        t = ctx["tests"]
        mb = t.get("multibody", {})
        if mb:
            st = [max(a["settling_time_s"] or math.inf for a in mb[n]["axes"].values()) for n in ("test1", "test2", "test3")]
            os1 = mb["test1"]["axes"]["x"]["overshoot_pct"]
            pz = d["pi_zero"] if d else float("nan")
            out.append(
                f"<b>Tests 1-3.</b> On the multibody plant the ball reaches all three references and settles in "
                f"{min(st):.1f}-{max(st):.1f} s (paper: less than 5 s), and takes "
                f"{', '.join(str(len(mb[n]['disturbances'])) for n in ('test1', 'test2', 'test3'))} pushes. Test 1 does not "
                f"settle in the designed 3.5 s, and it overshoots {os1:.0f} %, not 5 %: the design places the poles of "
                "an ideal inner loop and ignores the zeros that the PID puts into the closed loop (the PI zero at "
                f"-K<sub>I</sub>/K<sub>P</sub> = {pz:.2f} 1/s lies right beside the dominant poles).")
            os4 = max(a["overshoot_pct"] or 0.0 for a in mb["test4"]["axes"].values())
            wi = ctx.get("whatif", {})
            st6 = max(a["settling_time_s"] or math.inf for a in mb["test6"]["axes"].values())
            rises = {n: mb[n]["axes"]["x"]["rise_time_s"] or math.inf for n in ("test1", "test4", "test6")}
            r6_fastest = rises["test6"] < min(rises["test1"], rises["test4"])
            t4_real = bool(d) and all(abs(z[1]) < 1e-9 for z in d["tuned"]["test4"]["ideal_inner"]["poles"])
            out.append(
                "<b>Tests 4-6.</b> Test 4 (K<sub>I</sub> = 0) is "
                + ("overdamped" if t4_real else "underdamped") + " in the design's model (its ideal-inner-loop "
                + ("poles are all real" if t4_real else "poles are complex") + ") and without friction overshoots "
                + f"{wi.get('test4_no_friction_overshoot_pct', float('nan')):.2f} % on the nonlinear plant. "
                "With the datasheet's dry friction (stiction and Coulomb, 3 oz-in) the motor sticks until the inner "
                "loop's integrator winds up past the friction torque, then slips: a stick-slip limit cycle of "
                f"{max(a['motor_ripple_deg'] or 0 for a in mb['test4']['axes'].values()):.1f}° of motor angle and "
                f"{max(a['ball_ripple_mm'] or 0 for a in mb['test4']['axes'].values()):.2f} mm of ball (peak to peak, "
                f"multibody), which leaves {os4:.1f} % overshoot and keeps the ball from staying in the 1 mm band. "
                "The paper's simulated motor had none. Test 5 oscillates without settling; "
                + (f"with a 50 mm step the ball leaves the plate at {wi['test5_50mm_fell_at_s']:.2f} s, so it runs at "
                   "20 mm. " if wi.get("test5_50mm_fell_at_s") is not None else "it runs at 20 mm. ")
                + f"Test 6 {'rises fastest' if r6_fastest else 'does not rise fastest'} and "
                + ("overshoots, as in the paper, " if mb["test6"]["axes"]["x"]["overshoot_pct"] > 5 else
                   "hardly overshoots, unlike the paper, ")
                + (f"but it settles in {st6:.1f} s rather than 'around 3 s'" if math.isfinite(st6) else
                   "but the same friction limit cycle keeps it from settling at all (paper: 'around 3 s')")
                + ", and overshoots "
                f"{mb['test6']['axes']['x']['overshoot_pct']:.0f} % against the design gains' {os1:.0f} %.")
        out.append(
            "<b>Choices the paper leaves open.</b> The derivative acts on the measurement (the default; `--derivative "
            "error` is kept): on the linear plant test 4 overshoots "
            f"{ctx.get('whatif', {}).get('test4_linear_overshoot_pct', {}).get('measurement', float('nan')):.2f} % that way, and "
            f"{ctx.get('whatif', {}).get('test4_linear_overshoot_pct', {}).get('error', float('nan')):.1f} % with the "
            "derivative on the error, whose zero at -K<sub>P</sub>/K<sub>D</sub> = "
            f"{(d or {}).get('test4_error_zero', float('nan')):.2f} 1/s overshoots even an overdamped loop. "
            "The paper says test 4 has no overshoot at all, so the measurement it is. The outer loop's output is "
            f"limited to ±{math.degrees(ctx['params'].linkage.max_motor_angle):.0f}° of motor angle: the linkage of "
            f"Table I folds at {ctx['models']['toggle_deg']:.1f}°" if ctx.get("models") else "")
        if ctx.get("models"):
            wi = ctx.get("whatif", {})
            fell = wi.get("test3_at_40deg_left_plate")
            out[-1] += (", and the loaded inner loop overshoots its reference, so a wider limit lets the motor run "
                        "past the fold, where tilting it further tilts the plate back"
                        + (f" (test 3 with ±40° loses the ball at {wi['test3_at_40deg_fell_at_s']:.1f} s)" if fell else "")
                        + ". Pushes: " + _push_summary() + ". The paper gives none of these numbers.")
    return out


def agreement_section(ctx) -> str:
    """The two plants against each other, and the friction model's sensitivity to its step."""
    ag, fs = ctx.get("agreement"), ctx.get("friction_sensitivity")
    if not ag:
        return ""

    def f(v, fmt="{:.3f}"):
        return "-" if v is None else fmt.format(v)

    def pair(d):
        return " / ".join(f(v, "{:.2f}") for v in d)

    def settles(d):   # run_metrics gives no settling time to a step not seen to stay in its band
        return " / ".join("not settled" if v is None else f"{v:.2f}" for v in d)

    def kept(d):
        return " / ".join("kept" if d[k] else "lost" for k in ("nonlinear", "multibody"))

    def hopped(r):
        return " / ".join(f"{r['hops'][k]} ({r['max_hop_height_mm'][k]:.1f})" for k in ("nonlinear", "multibody"))

    rows = []
    for case, tests in ag.items():
        for name, r in tests.items():
            rows.append(f"<tr><td>{case.replace('_', ' ')}</td><td>{name}</td><td>{f(r['max_deviation_mm'])}</td>"
                        f"<td>{kept(r['ball_on_plate'])}</td><td>{hopped(r)}</td>"
                        f"<td>{settles(r['settling_time_s']['nonlinear'])} vs "
                        f"{settles(r['settling_time_s']['multibody'])}</td><td>{pair(r['motor_ripple_deg']['nonlinear'])} vs "
                        f"{pair(r['motor_ripple_deg']['multibody'])}</td></tr>")
    table = ("<table><tr><th>motor friction</th><th>run</th><th>max |Δ| whole run [mm]</th>"
             "<th>ball nonlinear / multibody</th><th>hops (highest [mm]) nonlinear / multibody</th>"
             "<th>settling x / y [s] nonlinear vs multibody</th><th>motor ripple x / y [°] nonlinear vs multibody</th>"
             "</tr>" + "".join(rows) + "</table>")
    sens = ""
    if fs:
        srows = "".join(f"<tr><td>{n}</td><td>{settles(a for a, _ in r['settling_time_s'])}</td>"
                        f"<td>{settles(b for _, b in r['settling_time_s'])}</td><td>{f(r['max_relative_change'] and 100 * r['max_relative_change'], '{:.2f}')}</td>"
                        f"<td>{pair(a for a, _ in r['motor_ripple_deg'])}</td><td>{pair(b for _, b in r['motor_ripple_deg'])}</td></tr>"
                        for n, r in fs.items())
        finer = next(iter(fs.values()))["finer"]
        sens = (f"<h3>The friction model's step</h3><p>Dry friction is solved per integration step (no smoothing "
                f"constant); its only numerical parameter is the step. With a {finer}x finer step:</p>"
                "<table><tr><th>test</th><th>settling x / y [s]</th><th>finer step</th><th>largest change [%]</th>"
                "<th>motor ripple [°]</th><th>finer step</th></tr>" + srows + "</table>")
    figs = "".join(_img(p) for p in ctx["figures"].get("agreement", []))
    return ("<h2>The nonlinear plant against the multibody plant</h2><p>The nonlinear plant is the derivation of "
            "<code>models/derivation.py</code> (Kane's method); the multibody plant is MuJoCo, built from the same "
            "parameters. The comparison is closed loop on tests 1-6, and on tests 1-3 with their pushes doubled "
            "and tripled (x2, x3), over the whole of each run. Where the plate drops away faster than the ball "
            "can fall, the ball leaves the surface in both: the derivation's flight phase (the ball free, its spin "
            "kept) and MuJoCo's free body; it lands by the same contact law (<code>models.contact</code>: rolling "
            "re-established, restitution from <code>[contact]</code>, 0 by default). Where one plant keeps the "
            "ball and the other loses it, the deviation is taken up to the loss.</p>"
            + table + figs + sens)


def hmi_section(ctx) -> str:
    """Fig. 23 and what it shows; where no browser was at hand, why there is no picture."""
    h = ctx.get("hmi")
    if not h:
        return ""
    head = "<h2>The HMI (Fig. 23)</h2>"
    if not h.get("screenshot"):
        return head + f"<p>Not photographed: {html.escape(h.get('note', ''))}.</p>"
    err = math.hypot(h["x_m"] - h["x_ref_m"], h["y_m"] - h["y_ref_m"]) * 1e3
    text = ("Our counterpart of the paper's HMI: <code>ballplate hmi</code> serves the live simulation to a "
            "browser, with the reference and the outer "
            "gains by knob or typed, presets, pushes and periodic disturbances, the mechanism in 3-D (base, universal "
            "joint, both driving links and couplers, from the multibody model's geometry; a x5 tilt view), and scopes "
            f"of 5, 10 or 30 s that can be frozen. When the picture was taken, {h['t_s'] - h['step_at_s']:.1f} s after "
            f"the step, the ball was {err:.1f} mm from its reference.")
    return head + f"<p>{text}</p>" + "".join(_img(p, ctx.get("captions", {})) for p in ctx["figures"].get("hmi", []))


def _push_summary() -> str:
    from ..sim.scenario import load_scenario
    parts = []
    for name in TESTS:
        sc = load_scenario(name)
        f = max(math.hypot(p.fx, p.fy) for p in sc.pushes)
        parts.append(f"{name} {len(sc.pushes)} x {f:.2g} N for {sc.pushes[0].duration:g} s")
    return "; ".join(parts)


def controllers_section(ctx) -> str:
    rows = ctx.get("controllers")
    if not rows:
        return ""
    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)
    body = "".join(
        f"<tr><td><b>{html.escape(n)}</b></td><td>{f(r['settling_time_s'])}</td><td>{f(r['overshoot_pct'], '{:.1f}')}</td>"
        f"<td>{', '.join(f(v, '{:.1f}') for v in r['push_peaks_mm'])}</td><td>{', '.join(f(v) for v in r['recovery_s'])}</td>"
        f"<td>{f(r['max_voltage_v'], '{:.1f}')} / {f(r['rms_voltage_v'])}</td><td>{f(r['motor_ripple_deg'])}</td>"
        f"<td>{f(r['ball_ripple_mm'], '{:.3f}')}</td><td>{f(r['max_motor_angle_deg'], '{:.1f}')}</td>"
        f"<td>{html.escape(r['stability'])}</td></tr>" for n, r in rows.items())
    fold = next(iter(rows.values())).get("fold_angle_deg")
    pid = rows.get("pid", {}).get("design", {})
    return ("<h2>Controllers on the real mechanism: paper, pid, lqr</h2><p>Test 1 on the multibody plant with "
            "the datasheet's motor friction. <b>paper</b> is §IV-E exactly; <b>pid</b> is the same pole placement "
            f"with the inner loop designed on {html.escape(str(pid.get('inner_plant', 'the loaded motor')))}, "
            f"inner spec {html.escape(str(pid.get('inner_spec', '')))}, outer spec "
            f"{html.escape(str(pid.get('outer_spec', '')))}, set-point weight 0 and θ_ref's rate limited to "
            f"{f(pid.get('outer_rate_limit'), '{:g}')} rad/s (so a push's kick cannot whip the plate off the "
            "ball); <b>lqr</b> is an LQR with integral action and a "
            "Kalman filter that also estimates the shaft's friction torque. Ripple: peak to peak over the 2 s "
            "before the first push.</p><table><tr><th>controller</th><th>settling x [s]</th><th>overshoot x [%]"
            "</th><th>push peaks [mm]</th><th>recovery [s]</th><th>|V| max / rms [V]</th><th>motor ripple [deg]"
            f"</th><th>ball ripple [mm]</th><th>max |θ| [deg] (folds at {f(fold, '{:.1f}')})</th><th>verdict</th></tr>"
            + body + "</table>"
            + "".join(_img(p_, ctx.get("captions", {})) for p_ in ctx["figures"].get("controllers", [])))


def learned_section(ctx) -> str:
    ld = ctx.get("learned")
    if not ld:
        return ""
    def f(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)
    trs = ""
    for test, by in ld["tests"].items():
        for name, r in by.items():
            trs += (f"<tr><td>{test}</td><td><b>{html.escape(name)}</b></td><td>{r['ball_on_plate']}</td>"
                    f"<td>{html.escape(r['stability'])}</td><td>{f(r['settling_s'])}</td><td>{f(r['error_before_push_mm'], '{:.2f}')}</td>"
                    f"<td>{', '.join(f(v, '{:.1f}') for v in r['push_peaks_mm'])}</td></tr>")
    t = ld["training"]
    return ("<h2>A learned controller beside them</h2><p>A linear policy of motor-angle references at 100 Hz, trained "
            f"by augmented random search on test 1 (nonlinear plant, BallPlate-v0's vector environment): "
            f"{t['iterations']} iterations, {t['env_steps']:,} environment steps, {t['training_s']:.0f} s; "
            "tests 2 and 3 are new to it. Nonlinear plant, datasheet friction."
            + (" Quick mode: 5 iterations only, so the policy is barely trained (the path is checked, not the "
               "result); run without --quick for the trained one." if ctx.get("quick") else "")
            + "</p><table><tr><th>test</th>"
            "<th>controller</th><th>ball on plate</th><th>verdict</th><th>settling [s]</th><th>error before the "
            "first push [mm]</th><th>push peaks [mm]</th></tr>" + trs + "</table>")


def write_report(ctx, rows: list[Row]) -> Path:
    out = ctx["out"]
    counts = {}
    for r in rows:
        counts[r.status] = counts.get(r.status, 0) + 1
    colour = {"match": "#d8f5d8", "holds": "#d8f5d8", "differs": "#fde9c8", "fails": "#f9d0d0", "error": "#e0e0e0"}
    table = "".join(
        f'<tr style="background:{colour.get(r.status, "#fff")}"><td>{html.escape(r.quantity)}</td><td>{_fmt(r.paper)}</td>'
        f"<td>{_fmt(r.measured)}</td><td>{html.escape(r.unit)}</td><td><b>{r.status}</b></td><td>{html.escape(r.criterion)}</td>"
        f"<td>{html.escape(r.note)}</td></tr>"
        for r in rows)
    figs = ctx["figures"]
    sections = [("Plant validation (Fig. 24)", figs.get("plant", [])),
                ("Motor validation, identification and the inner loop (Fig. 25-28)", figs.get("motor", [])),
                ("Tests 1-6 on the multibody plant (Fig. 29-34)", figs.get("tests_multibody", [])),
                ("Tests 1-6 on the nonlinear plant", figs.get("tests_nonlinear", []))]
    caps = ctx.get("captions", {})
    body = hmi_section(ctx) + "".join(f"<h2>{html.escape(t)}</h2>" + "".join(_img(p, caps) for p in ps)
                                      for t, ps in sections if ps)
    body += agreement_section(ctx)
    body += controllers_section(ctx)
    from .paths import paths_section
    body += paths_section(ctx, lambda p_: _img(p_, ctx.get("captions", {})))
    body += learned_section(ctx)
    if ctx.get("analysis"):
        body += ("<h2>Loop analysis (ballplate analyze)</h2><p>Margins by python-control; the stability map's "
                 "boundary from the linearised loop, its points from nonlinear runs; the motors' friction limit "
                 "cycle predicted by a describing function and simulated.</p>"
                 + "".join(f"<h3>{html.escape(n)}</h3><pre>{html.escape(t)}</pre>" for n, t in ctx["analysis"]["text"].items())
                 + "".join(_img(p_, ctx.get("captions", {})) for p_ in figs.get("analysis", [])))
    videos = "".join(f'<h3>{html.escape(v.name)}</h3><video controls width="640" preload="none" '
                     f'poster="{html.escape(v.with_suffix(".png").name)}" src="{html.escape(v.name)}"></video>'
                     for v in ctx.get("videos", []))
    fails = "".join(f"<li><b>{html.escape(n)}</b>: <pre>{html.escape(e)}</pre></li>" for n, e in ctx["failures"])
    if ctx.get("controller", "paper") == "paper":
        disc = "".join("<p>" + re.sub(r"`([^`]+)`", r"<code>\1</code>", p) + "</p>" for p in discussion(ctx) if p)
    else:   # the discussion reasons about the paper's gains and numbers: it would misread another controller's
        disc = (f"<p>The discussion is written for the paper's controller, whose numbers the rows compare with; "
                f"it is left out here: tests 1-6 ran with <b>{html.escape(ctx['controller'])}</b>, and the rows, "
                "figures and the sections below show what that changes.</p>")
    cname = ctx.get("controller", "paper")
    ran_with = (f"Tests 1-6 and the videos ran with the <b>{html.escape(cname)}</b> controller"
                + ("." if cname == "paper" else " (not the paper's: the rows show what it changes)."))
    doc = f"""<!doctype html><html><head><meta charset="utf-8"><title>ballplate reproduction report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45}}table{{border-collapse:collapse;font-size:13px}}
td,th{{border:1px solid #bbb;padding:3px 6px;vertical-align:top}}figure{{display:block;margin:10px 0}}img{{max-width:100%}}
figcaption{{font-size:13px;color:#444}}</style></head><body>
<h1>ballplate: "Control Design and Simulation of a Ball Balancing Platform System", reproduced</h1>
<p>Run {time.strftime('%Y-%m-%d %H:%M')}, {ctx['elapsed']:.0f} s{', quick mode (shortened runs)' if ctx['quick'] else ''}.
Rows: {', '.join(f'{v} {k}' for k, v in sorted(counts.items()))}. {ran_with}</p>
{'<h2>Steps that failed</h2><ul>' + fails + '</ul>' if fails else ''}
<h2>Every printed number beside ours</h2>
<table><tr><th>quantity</th><th>paper</th><th>ballplate</th><th>unit</th><th>status</th><th>decided by</th><th>note</th></tr>{table}</table>
<h2>Discussion</h2>{disc}
{body}
<h2>Videos</h2>{videos or '<p>none</p>'}
</body></html>"""
    path = out / "report.html"
    path.write_text(doc, encoding="utf-8")
    return path


def reproduce(out: str | Path = "ballplate-report", *, params: Params | None = None, quick: bool = False,
              progress: bool = True, steps: list | None = None, video_quality: str = "normal",
              controller: str = "paper") -> dict:
    """Run every step, write report.html, results.json, the figures and the videos into ``out``.

    ``controller``: the named controller tests 1-6 and the videos run with (``paper``: the paper's
    own, whose numbers the rows compare with; any other shows what it changes, row by row)."""
    from tqdm import tqdm
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    steps = steps if steps is not None else STEPS
    # one tick per step, and one per simulated test inside the two test steps
    total = (len(steps) + len(TESTS) * sum(fn in (_step_tests_multibody, _step_tests_nonlinear) for _, fn in steps)
             + 2 * sum(fn is _step_videos for _, fn in steps))
    bar = tqdm(total=total, desc="reproduce", unit="step", disable=not progress, leave=True)
    if video_quality not in VIDEO_SIZES:
        from ..errors import InputError
        raise InputError(f"--video-quality: one of {', '.join(VIDEO_SIZES)}, got {video_quality!r}")
    from ..sim.controllers import check_controller_name
    ctx = {"params": params or default_params(), "out": out, "quick": quick, "figures": {}, "tests": {},
           "controller": check_controller_name(controller, "--controller"),
           "video_quality": video_quality,
           "failures": [], "tick": lambda: bar.update(1)}
    t0 = time.perf_counter()
    for name, fn in steps:
        bar.set_postfix_str(name[:40])
        try:
            fn(ctx)
        except Exception as exc:  # report it, go on with the rest
            ctx["failures"].append((name, "".join(traceback.format_exception_only(type(exc), exc)).strip()))
        bar.update(1)
    bar.close()
    rows = build_rows(ctx)
    ctx["elapsed"] = time.perf_counter() - t0
    from .figures import json_safe
    results = json_safe({"comparisons": [asdict(r) for r in rows],
                       "failed_steps": [{"step": n, "error": e} for n, e in ctx["failures"]],
                       "plant_agreement": ctx.get("agreement"),
                       "friction_sensitivity": ctx.get("friction_sensitivity"),
                       "controllers": ctx.get("controllers"),
                       "paths": ctx.get("paths"),
                       "analysis": (ctx.get("analysis") or {}).get("json"),
                       "learned": ctx.get("learned"),
                       "hmi": ctx.get("hmi"),
                       "elapsed_s": ctx["elapsed"], "quick": quick, "controller": ctx["controller"]})
    (out / "results.json").write_text(json.dumps(results, indent=2, default=_json_default, allow_nan=False))
    write_report(ctx, rows)
    return results


def _json_default(o):
    try:
        import numpy as np
        if isinstance(o, np.generic):
            return o.item()
    except ImportError:
        pass
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)
