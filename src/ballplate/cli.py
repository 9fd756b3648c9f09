"""The ``ballplate`` command line: a thin layer over the Python API.

Bad input anywhere ends in one line ``ballplate: error: <field>: <what is allowed>`` and exit code 2.
"""

from __future__ import annotations

import argparse
import errno
import json
import re
import signal
import sys

from . import __version__
from .errors import InputError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other bad input
        self.exit(2, f"ballplate: error: {message}\n")


def _float(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number, got {text!r}") from None
        return v
    return conv


def _law(flag):
    """argparse type: a compiled law's name (a Python class is refused, saying why)."""
    def conv(text):
        from .sim.controllers import check_controller_name
        try:
            return check_controller_name(text, flag)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return conv


def _cmd_params(args) -> int:
    from .params import load_params, params_toml
    sys.stdout.write(params_toml(load_params(args.params)))
    return 0


def _fmt_poly(c) -> str:
    n = len(c) - 1
    terms = []
    for i, v in enumerate(c):
        k = n - i
        s = f"{v:.6g}" if (v != 1.0 or k == 0) else ""
        terms.append(s + ("s" if k >= 1 else "") + (f"^{k}" if k > 1 else ""))
    return " + ".join(terms)


def _spec(loop: str, mp: float, ts: float, pole_factor: float):
    from .design import Spec
    try:
        return Spec(mp, ts, pole_factor)
    except InputError as exc:
        flag = {"overshoot": f"--{loop}-mp", "settling time": f"--{loop}-ts", "pole factor": "--pole-factor"}
        field = str(exc).split(":", 1)[0]
        raise InputError(f"{flag.get(field, loop)}: {loop} {exc}") from None


def _cmd_design(args) -> int:
    from . import paper
    from .design import design_cascade
    from .params import load_params
    p = load_params(args.params)
    inner_plant, inner_source = _inner_plant(args.inner_plant, p)
    res = design_cascade(p, _spec("inner", args.inner_mp, args.inner_ts, args.pole_factor),
                         _spec("outer", args.outer_mp, args.outer_ts, args.pole_factor),
                         derivative=args.derivative, inner_plant=inner_plant)
    res["inner_plant"] = inner_source
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    i, o = res["inner"], res["outer"]
    pi, po = paper.INNER, paper.OUTER
    fp = lambda ps: ", ".join(f"{a:.4g}{b:+.4g}j" if b else f"{a:.4g}" for a, b in ps)  # noqa: E731
    # one table per loop, ours beside the paper's: fits 100 columns
    for name, d, ref, spec_paper, plant_paper in (
            ("inner (motor)" if args.inner_plant == "paper" else f"inner (motor: {args.inner_plant})", i, pi,
             "5 % / 0.2 s", "1796/(s^2+61.41s)"),
            ("outer (ball)", o, po, "5 % / 3.5 s", "-1.75119/s^2")):
        plant = (f"{d['plant']['b']:.6g}/(s^2+{d['plant']['a']:.6g}s)" if name.startswith("inner")
                 else f"-{d['plant']['b']:.6g}/s^2")
        rows = [(name, "ballplate", "paper"),
                ("spec Mp / ts", f"{d['spec']['overshoot_pct']:g} % / {d['spec']['settling_time']:g} s", spec_paper),
                ("plant", plant, plant_paper),
                ("zeta", f"{d['zeta']:.5g}", f"{ref['zeta']:g}"),
                ("w_n [rad/s]", f"{d['wn']:.5g}", f"{ref['wn']:g}"),
                ("desired poly", _fmt_poly(d["poly"]), _fmt_poly(ref["poly"]))]
        rows += [(k.upper(), f"{d[k]:.5g}", f"{ref[k]:g}") for k in ("kp", "ki", "kd")]
        rows.append(("closed-loop poles", fp(d["poles"]), ""))
        widths = [max(len(r[c]) for r in rows) for c in range(3)]
        for r in rows:
            print("  ".join(x.ljust(w) for x, w in zip(r, widths)).rstrip())
        print()
    a = res["outer_with_actual_inner"]
    print(f"ball plant gain 5gd/(7L) = {res['plant_gain']:.6g} m/s^2/rad (paper eq. 21: 1.7519, eq. 34: 1.75119)")
    print(f"outer loop around the actual inner loop (derivative on {res['derivative']}): {a['verdict']}, poles")
    print(f"  {fp(a['poles'])}")
    return 0


def _inner_plant(choice: str, p):
    """(θ/V transfer function, words) for ``design --inner-plant``."""
    import control as ct
    from .params import load_params
    if choice == "paper":
        im = p.identified_motor
        return None, f"{im.gain:g}/(s (s + {im.pole:g})): the identified motor (eq. 23)"
    if choice == "loaded":
        from .sim.identify import loaded_motor_tf
        k, pole, fit = loaded_motor_tf(p)
        return ct.tf([k], [1.0, pole, 0.0]), f"{k:.4g}/(s (s + {pole:.4g})): the motor loaded by the platform (fit {fit:.1f} %)"
    if not choice.strip():
        raise InputError("--inner-plant: expected paper, loaded or a params file, got nothing")
    import tomllib
    from .params import read_text_file
    try:
        text = read_text_file(choice, "--inner-plant")
        if "identified_motor" not in tomllib.loads(text):
            # a file without the section would silently be the defaults, labelled as if identified
            raise InputError(f"--inner-plant: {choice} has no [identified_motor] section (gain, pole)")
        im = load_params(choice).identified_motor
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"--inner-plant: {choice} is not valid TOML: {exc}") from None
    except InputError as exc:
        raise InputError("--inner-plant: " + str(exc).split(": ", 1)[-1]) from None
    return ct.tf([im.gain], [1.0, im.pole, 0.0]), f"{im.gain:.4g}/(s (s + {im.pole:.4g})): [identified_motor] of {choice}"


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="ballplate", description="Ball-balancing platform: model, design, simulate, validate.")
    ap.add_argument("--version", action="version", version=f"ballplate {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sp = sub.add_parser("params", help="print the complete parameter file (TOML, SI units, commented)")
    sp.add_argument("--params", metavar="FILE", help="TOML file overriding any subset of the defaults")
    sp.set_defaults(func=_cmd_params)

    sp = sub.add_parser("design", help="cascade PID gains by pole placement (§IV-E)")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--inner-mp", type=_float("--inner-mp"), default=5.0, metavar="PCT")
    sp.add_argument("--inner-ts", type=_float("--inner-ts"), default=0.2, metavar="S")
    sp.add_argument("--outer-mp", type=_float("--outer-mp"), default=5.0, metavar="PCT")
    sp.add_argument("--outer-ts", type=_float("--outer-ts"), default=3.5, metavar="S")
    sp.add_argument("--pole-factor", type=_float("--pole-factor"), default=10.0, metavar="N")
    sp.add_argument("--derivative", choices=("measurement", "error"), default="measurement",
                    help="derivative placement used for the actual-inner-loop analysis")
    sp.add_argument("--inner-plant", default="paper", metavar="paper|loaded|FILE",
                    help="the motor the inner loop is designed on: the paper's identified motor (eq. 23), the "
                         "motor loaded by the platform (identified now, nonlinear plant), or the "
                         "[identified_motor] of a params file such as `ballplate identify motor --out` writes")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_design)

    for register in _EXTRA:
        register(sub)
    return ap


def _gains(text: str):
    from .design import Gains
    from .params import check_number, limits
    parts = text.split(",")
    if len(parts) != 3:
        raise InputError(f"--gains: expected KP,KI,KD (three numbers), got {text!r}")
    vals = []
    for name, part in zip(("KP", "KI", "KD"), parts):
        try:
            v = float(part)
        except ValueError:
            raise InputError(f"--gains: {name} must be a number, got {part!r}") from None
        vals.append(check_number(f"--gains {name}", v, positive=False, minimum=0.0, maximum=limits().max_gain))
    return Gains(*vals)


def _cmd_scenarios(args) -> int:
    from .sim.scenario import list_scenarios
    for sc in list_scenarios():
        refs = sc.path.describe() if sc.path is not None else ", ".join(
            f"({x * 1e3:g}, {y * 1e3:g}) mm from {t:g} s" for t, x, y in sc.references)
        g = "design gains" if sc.gains is None else f"outer gains {sc.gains.kp:g}, {sc.gains.ki:g}, {sc.gains.kd:g}"
        print(f"{sc.name:7s} {refs}; {len(sc.pushes)} pushes; {g}; {sc.duration:g} s")
        import textwrap
        print(textwrap.fill(sc.description, width=100, initial_indent=" " * 8, subsequent_indent=" " * 8))
    return 0


def _simulation_options(args, sc):
    from dataclasses import replace
    kw = {}
    if getattr(args, "derivative", None):
        kw["derivative"] = args.derivative
    if getattr(args, "sample_time", None) is not None:
        kw["sample_time"] = args.sample_time
    if getattr(args, "filter_n", None) is not None:
        kw["filter_n"] = args.filter_n
    if getattr(args, "outer_filter_n", None) is not None:
        kw["outer_filter_n"] = args.outer_filter_n
    if getattr(args, "no_feedforward", False):
        kw["feedforward"] = False
    try:
        return replace(sc.controller, **kw) if kw else sc.controller
    except InputError as exc:
        raise InputError(f"--{str(exc).split(':', 1)[0].replace('_', '-')}:{str(exc).split(':', 1)[1]}") from None


def _print_metrics(m: dict) -> None:
    kept = "kept on the plate" if m["ball_on_plate"] else "lost"
    hopped = f", {m['hops']} hop{'s' if m['hops'] != 1 else ''}" if m.get("hops") else ""
    print(f"{m['scenario']} on the {m['plant']} plant, {m.get('controller', 'paper')} controller: {m['stability']}; "
          f"ball {kept}{hopped}")
    if "left_plate" in m:
        lp = m["left_plate"]
        print(f"  ball left the plate at t = {lp['t_s']:.3f} s at ({lp['x_mm']:.1f}, {lp['y_mm']:.1f}) mm")
    if "linkage_folded" in m:
        lf = m["linkage_folded"]
        print(f"  the {lf['motor']} linkage folded at t = {lf['t_s']:.3f} s: motor angle {lf['angle_deg']:.1f} deg, "
              f"past the toggle at {lf['fold_angle_deg']:.1f} deg (the motor no longer holds the plate's tilt)")
    def fmt(v, f):
        width = int(f.split(".")[0] or 0)
        return "-".rjust(width) if v is None else format(v, f)
    tr = m.get("tracking")
    if tr is not None:
        w = tr["window_s"]
        print(f"  path: {m['path']}; feedforward {'on' if m.get('feedforward') else 'off'}")
        if tr["rms_mm"] is None:
            print(f"  tracking: {tr['verdict']} ({w[1] - w[0]:.2f} s of path)")
        else:
            print(f"  tracking from {w[0]:.2f} to {w[1]:.2f} s: error RMS {tr['rms_mm']:.2f} mm, max {tr['max_mm']:.2f} mm; "
                  f"lag {tr['lag_s'] * 1e3:.0f} ms (RMS {tr['rms_after_lag_mm']:.2f} mm once the lag is taken out)")
    # no step before a path starts: nothing to show for it
    axes = {k: a for k, a in m["axes"].items()
            if tr is None or a["rise_time_s"] is not None or a["settling_time_s"] is not None}
    if axes:
        print("  axis  reference [mm]  final [mm]  rise [s]  settling [s]  overshoot [%]  ss error [mm]")
    for k, a in axes.items():
        print(f"  {k:4s}  {a['reference_mm']:14.2f}  {a['final_mm']:10.2f}  {fmt(a['rise_time_s'], '8.3f')}  "
              f"{fmt(a['settling_time_s'], '12.3f')}  {fmt(a['overshoot_pct'], '13.1f')}  {a['steady_state_error_mm']:13.3f}")
    for i, d in enumerate(m["disturbances"], 1):
        print(f"  push {i} at {d['t_s']:g} s ({d['force_n'][0]:+g}, {d['force_n'][1]:+g}) N: peak deviation "
              f"{d['peak_deviation_mm']:.1f} mm, recovered in {fmt(d['recovery_time_s'], '.2f')} s")
    print(f"  reached: tilt {m['max_tilt_deg']:.2f} deg, motor angle {m['max_motor_angle_deg']:.1f} deg "
          f"(the linkage folds at {m['fold_angle_deg']:.1f}), voltage {m['max_voltage_v']:.2f} V")
    rip = [f"{k} {a['motor_ripple_deg']:.2f} deg / {a['ball_ripple_mm']:.2f} mm" for k, a in m["axes"].items()
           if a.get("motor_ripple_deg") is not None]
    if rip:
        print(f"  ripple before the first push (motor / ball, peak to peak): {', '.join(rip)}")
    for h in m.get("hop_list", []):
        print(f"  hop at t = {h['t_s']:.3f} s: {h['height_mm']:.2f} mm high, {h['airtime_s'] * 1e3:.0f} ms in the air "
              "(the ball left the surface and landed)")
    if m.get("contact", {}).get("lost_at_s") is not None and not m.get("hop_list"):
        print(f"  the plate's push on the ball fell to zero at t = {m['contact']['lost_at_s']:.3f} s "
              "(it touched again before it rose 0.01 mm)")
    if "diverged" in m:
        print(f"  diverged at t = {m['diverged']['t_s']:.3f} s: {m['diverged']['why']}")


def _cmd_simulate(args) -> int:
    from pathlib import Path
    from .params import load_params
    from .report.figures import write_outputs
    from .sim.runner import simulate
    from .sim.scenario import load_scenario
    from .params import check_number
    from .report.outdir import check_out_dir, staged
    p = load_params(args.params)
    sc = load_scenario(args.scenario, p)
    if args.duration is not None:
        check_number("--duration", args.duration, unit="s", minimum=0.01, maximum=3600.0)
    if not 1 <= args.record_every <= 10**9:
        raise InputError("--record-every: must be a whole number from 1 to 1000000000")
    if args.out:
        check_out_dir(args.out, "--out")
    if args.video:
        check_out_dir(Path(args.video).parent if str(Path(args.video).parent) else ".", "--video")
    opts = _simulation_options(args, sc)
    if args.gains is not None and not args.gains.strip():
        raise InputError("--gains: expected KP,KI,KD (three numbers), got nothing")
    if args.out is not None and not args.out.strip():
        raise InputError("--out: expected a folder name, got nothing")
    gains = _gains(args.gains) if args.gains else None
    plant = args.plant or sc.plant
    if args.video:
        if plant != "multibody":
            raise InputError("--video: needs --plant multibody (the video renders the MuJoCo model)")
        vp = Path(args.video)
        if vp.suffix != ".mp4" or not vp.stem:
            raise InputError("--video: expected a file name ending in .mp4, e.g. run.mp4")
        if vp.is_dir():
            raise InputError(f"--video: {args.video!r} is a folder; give a file name ending in .mp4")
        from .plants.multibody import MultibodyPlant
        plant = MultibodyPlant(p, capture_fps=30.0)
    from .sim.controllers import check_controller_name, has_pid_gains, refuse_pid_gains
    from .sim.user import is_python_spec, load_user_controller
    if args.controller_params is not None and not is_python_spec(args.controller):
        raise InputError("--controller-params: only for --controller package.module:ClassName (your own class)")
    if is_python_spec(args.controller):
        if gains is not None:
            raise InputError("--gains: a controller of your own takes no PID gains (give them in --controller-params)")
        controller = load_user_controller(args.controller, args.controller_params)
    else:
        controller = check_controller_name(args.controller, "--controller") if args.controller else None
    name = controller or sc.controller_name
    if gains is not None and isinstance(name, str) and not has_pid_gains(name):
        refuse_pid_gains(name, "--gains")
    res = simulate(sc, plant=plant, params=p, gains=gains, options=opts, duration=args.duration,
                   disturbances=not args.no_disturbances, controller=controller)
    m = res.metrics()
    if args.out:
        with staged(args.out, "--out") as tmp:
            write_outputs(res, tmp, m, record_every=args.record_every)
    if args.video:
        from .plants.multibody import render_video
        with staged(Path(args.video).parent, "--video") as tmp:
            render_video(plant, tmp / Path(args.video).name)
    if args.json:
        from .report.figures import json_safe
        json.dump(json_safe(m), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        _print_metrics(m)
        if args.out:
            print(f"  wrote {args.out}/timeseries.csv, metrics.json, position.png, motor.png, voltage.png, path.png")
        if args.video:
            print(f"  wrote {args.video}")
    return 0


def _register_sim(sub) -> None:
    sp = sub.add_parser("scenarios", help="list the built-in scenarios (tests 1-6 of §V)")
    sp.set_defaults(func=_cmd_scenarios)
    sp = sub.add_parser("simulate", help="run a scenario in closed loop",
                        description="Run a scenario in closed loop and print its step and push metrics "
                                    "(SI inside; mm, degrees at the edges).")
    sp.add_argument("scenario", metavar="SCENARIO|FILE",
                    help="test1..test6, the paths circle, figure8, square, or a scenario TOML file")
    sp.add_argument("--params", metavar="FILE", help="parameter overrides (TOML, any subset of `ballplate params`)")
    from .plants.registry import PLANTS
    sp.add_argument("--plant", choices=tuple(PLANTS),
                    help="; ".join(f"{k}: {v[1]}" for k, v in PLANTS.items()) + " (default: the scenario's)")
    sp.add_argument("--derivative", choices=("measurement", "error"),
                    help="what the PIDs differentiate (default: the scenario's, else measurement)")
    sp.add_argument("--sample-time", type=_float("--sample-time"), metavar="S",
                    help="controller period in s (default: the scenario's, else 0.001)")
    sp.add_argument("--filter-n", type=_float("--filter-n"), metavar="N",
                    help="inner loops' derivative filter, rad/s (default: none, the ideal derivative)")
    sp.add_argument("--outer-filter-n", type=_float("--outer-filter-n"), metavar="N",
                    help="outer loops' derivative filter, rad/s (default: none)")
    sp.add_argument("--no-feedforward", action="store_true",
                    help="on a path, leave out the feedforward from the plant's inverse (default: on)")
    from .sim.controllers import CONTROLLER_NAMES
    sp.add_argument("--controller", metavar="NAME|MODULE:CLASS",
                    help=f"a named controller ({', '.join(CONTROLLER_NAMES)}: `ballplate controllers`; default: the "
                         "scenario's, paper for test1-6), or your own class as package.module:ClassName, with "
                         "reset(m) and step(k, m, ref) -> (V_x, V_y) (see ballplate.sim.user)")
    sp.add_argument("--controller-params", metavar="FILE",
                    help="a TOML table of keyword arguments for your own class (--controller MODULE:CLASS)")
    sp.add_argument("--gains", metavar="KP,KI,KD", help="outer-loop gains (default: the scenario's, else the controller's)")
    sp.add_argument("--duration", type=_float("--duration"), metavar="S", help="run length in s (default: the scenario's)")
    sp.add_argument("--no-disturbances", action="store_true", help="leave the scenario's pushes out")
    sp.add_argument("--out", metavar="DIR", help="write timeseries.csv, metrics.json and figures")
    sp.add_argument("--record-every", type=int, default=1, metavar="N",
                    help="write every Nth sample to timeseries.csv (default: 1; the metrics use every sample)")
    sp.add_argument("--video", metavar="FILE.mp4", help="render the run (multibody plant)")
    sp.add_argument("--json", action="store_true", help="print the metrics as JSON instead of a table")
    sp.set_defaults(func=_cmd_simulate)


def _short_int(n: int) -> str:
    """A whole number as typed, cut short when it is long (``10**400`` is 401 digits)."""
    s = str(n)
    return s if len(s) <= 20 else f"{s[:8]}... ({len(s)} digits)"


def _cmd_bench(args) -> int:
    from .bench import run_bench
    from .params import load_params
    if not 0 <= args.batch_runs <= 10_000_000:
        raise InputError(f"--batch-runs: must be from 0 to 10000000, got {_short_int(args.batch_runs)}")
    if not 0 <= args.hmi_seconds <= 3600:      # NaN fails too
        raise InputError(f"--hmi-seconds: must be from 0 to 3600, got {args.hmi_seconds:g}")
    if not 0 <= args.vector_envs <= 1_000_000:
        raise InputError(f"--vector-envs: must be 0 (skip) to 1000000, got {args.vector_envs}")
    if not 0 <= args.hil_seconds <= 3600:
        raise InputError(f"--hil-seconds: must be from 0 to 3600, got {args.hil_seconds:g}")
    if args.hil_only and args.hil_seconds <= 0:
        raise InputError("--hil-only: needs --hil-seconds S (e.g. 60)")
    res = run_bench(load_params(args.params), batch_runs=args.batch_runs, multibody=not args.no_multibody,
                    hmi_seconds=args.hmi_seconds, hmi_browsers=args.hmi_browsers, vector_envs=args.vector_envs,
                    progress=lambda msg: print(f"[bench] {msg}", file=sys.stderr, flush=True),
                    hil_seconds=args.hil_seconds, hil_only=args.hil_only, cold=not args.no_cold_start)
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    if "hil" in res:
        h = res["hil"]
        print(f"HIL over loopback UDP, {res['hil_seconds']:g} s at {h['rate_hz']:g} Hz ({res['cores']} cores, load "
              f"{res['load_average_1min']:.1f}): missing {h['missing_frames']} of {h['samples']} "
              f"({h['missed_frame_rate'] * 100:.3f} %), late {h['late_frames']}, corrupt {h['corrupt_frames']}, "
              f"overruns {h['overruns']}; period p50/p99/max {h['period_us']['p50']:.0f}/{h['period_us']['p99']:.0f}/"
              f"{h['period_us']['max']:.0f} us; ball on plate {res['hil_ball_on_plate']}, "
              f"{res['hil_final_error_mm']:.2f} mm from the reference at the end")
        if args.hil_only:
            return 0
    if "cold_start_s" in res:
        print(f"cold start: the first `simulate test1` with an empty kernel cache {res['cold_start_s']:.1f} s, "
              f"again on its cache {res['warm_start_s']:.1f} s ({res['vector_width_bits']}-bit SIMD processor, "
              f"{res['cores']} cores)")
    print(f"nonlinear closed loop, test 1, {res['simulated_s']:g} s at {res['step_s'] * 1e3:g} ms steps:")
    print(f"  ballplate (compiled)                {res['nonlinear_run_ms']:9.2f} ms   "
          f"({res['nonlinear_realtime_factor']:.0f}x real time)")
    print(f"  python-control, model in Python     {res['python_control_run_s'] * 1e3:9.1f} ms   "
          f"speedup {res['nonlinear_speedup_vs_python_control']:.0f}x, max deviation "
          f"{res['max_deviation_vs_python_control_mm']:.2e} mm")
    print(f"  python-control, compiled model step {res['python_control_compiled_model_run_s'] * 1e3:9.1f} ms   "
          f"speedup {res['speedup_vs_python_control_compiled_model']:.0f}x")
    if "batch_runs_per_s" in res:
        print(f"batch: {res['batch_runs']} x {res['simulated_s']:g} s nonlinear runs in {res['batch_s']:.1f} s "
              f"on {res['cores']} cores = {res['batch_runs_per_s']:.0f} runs/s "
              f"({res['batch_ratio_to_one_run']:.2f}x one run's rate; {res['batch_lanes']} runs in lockstep, "
              f"{'512' if res['batch_512_bit_simd'] else '256'}-bit SIMD)")
        print(f"  one run at a time: {res['batch_one_at_a_time_runs_per_s']:.0f} runs/s; lockstep "
              f"{res['batch_lockstep_speedup']:.2f}x faster, summaries within "
              f"{res['batch_max_deviation_vs_one_at_a_time_m']:.1e} m")
    if "vector_env_steps_per_s" in res:
        print(f"Gymnasium vector env: {res['vector_env_n']} nonlinear platforms, {res['vector_env_step_s'] * 1e3:g} ms "
              f"steps: {res['vector_env_steps_per_s']:,.0f} env steps/s on {res['vector_env_threads']} threads "
              f"({res['vector_env_one_thread_steps_per_s']:,.0f} on one; linear plant "
              f"{res['vector_env_linear_steps_per_s']:,.0f})")
    if "hmi_realtime_ratio" in res:
        print(f"HMI: simulated time / wall time = {res['hmi_realtime_ratio']:.4f} over {res['hmi_seconds']:.0f} s")
    if "hmi_knob_latency_median_ms" in res:
        for n in sorted({1, res["hmi_tabs"]}):
            kb = ", ".join(f"{r / 1e3:.1f}" for r in res[f"hmi_bytes_per_s_per_tab_{n}_tabs"])
            print(f"HMI, {n} chromium tab(s): {kb} kB/s per tab, {res[f'hmi_realtime_factor_{n}_tabs']:.3f} of real time")
        kb = ", ".join(f"{r / 1e3:.1f}" for r in res["hmi_bytes_per_s_per_tab_span_30_s"])
        print(f"HMI, {res['hmi_tabs']} tabs with 30 s scopes: {kb} kB/s per tab; typed gain reaches the simulation in "
              f"{res['hmi_knob_latency_median_ms']:.0f} ms (median, max {res['hmi_knob_latency_max_ms']:.0f} ms)")
    if "multibody_realtime_factor" in res:
        print(f"multibody closed loop: {res['multibody_realtime_factor']:.1f}x real time; "
              f"{res['multibody_step_rate_ratio_vs_mj_step']:.2f} of raw mj_step's rate")
    return 0


def _cmd_validate(args) -> int:
    from .params import load_params
    from .validate import strip_series, validate_motor, validate_plant
    from .report.outdir import check_out_dir, staged
    p = load_params(args.params)
    if args.out:
        check_out_dir(args.out)
    if args.what == "plant":
        v = validate_plant(p)
    else:
        v = validate_motor(p)
    if args.out:
        from .report import figures
        with staged(args.out) as out:
            if args.what == "plant":
                figures.plant_validation_figure(v, out / "plant_validation.png")
            else:
                figures.motor_figures(v, out)
            (out / f"validate_{args.what}.json").write_text(json.dumps(strip_series(v), indent=2))
    if args.json:
        json.dump(strip_series(v), sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif args.what == "plant":
        print(f"plant validation (Fig. 24): x motor held at {v['theta_deg']:g} deg for {v['duration_s']:g} s")
        print(f"  tf (eq. 21) final {v['tf_final_mm']:.2f} mm, multibody final {v['multibody_final_mm']:.2f} mm")
        print(f"  max |error| {v['max_error_mm']:.3f} mm (paper: about {v['paper_max_error_mm']:g} mm)")
    else:
        print("motor validation (Fig. 25-27): 12 V step on the full model, 0.4 s")
        print(f"  identified {v['gain']:.1f}/(s + {v['pole']:.3f}), fit {v['fit_percent']:.2f} % "
              f"(paper: 1796/(s + 61.41), 99.13 %)")
        wf = v["with_coulomb_friction"]
        print(f"  with the datasheet's dry friction: {wf['gain']:.1f}/(s + {wf['pole']:.3f}), fit {wf['fit_percent']:.2f} %")
        ld = v["loaded"]
        print(f"  loaded (driving the platform): {ld['gain']:.1f}/(s + {ld['pole']:.2f}), fit {ld['fit_percent']:.1f} %")
        a, b = v["inner_loop_on_identified_motor"], v["inner_loop_on_loaded_motor"]
        print(f"  inner loop, design gains: overshoot / settling {a['overshoot_pct']:.1f} % / "
              f"{a['settling_time_s']:.3f} s on the identified motor,")
        print(f"    {b['overshoot_pct']:.1f} % / {b['settling_time_s']:.3f} s on the loaded one")
    return 0


def _cmd_reproduce(args) -> int:
    from .params import load_params
    from .report.reproduce import reproduce
    from .report.outdir import check_out_dir, staged
    out = check_out_dir(args.out)
    p = load_params(args.params)
    with staged(out) as tmp:
        res = reproduce(tmp, params=p, quick=args.quick, progress=not args.no_progress,
                        video_quality=args.video_quality, controller=args.controller)
    counts = {}
    for r in res["comparisons"]:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    print(f"wrote {out / 'report.html'} and {out / 'results.json'}: {len(res['comparisons'])} comparisons "
          f"({', '.join(f'{v} {k}' for k, v in sorted(counts.items()))}) in {res['elapsed_s']:.0f} s")
    for f in res["failed_steps"]:
        print(f"  step failed: {f['step']}: {f['error']}")
    broken = [r for r in res["comparisons"] if r["status"] == "error"]
    for r in broken:
        print(f"  rows failed: {r['quantity']}: {r['note']}")
    if res["failed_steps"] or broken:
        return 1
    if args.strict and (counts.get("fails") or counts.get("differs")):
        print(f"  --strict: {counts.get('fails', 0)} rows fail and {counts.get('differs', 0)} differ from the paper")
        return 1
    return 0


def _register_validate_reproduce_bench(sub) -> None:
    sp = sub.add_parser("reproduce", help="the whole paper end to end: report.html, results.json, figures, videos")
    sp.add_argument("--out", metavar="DIR", default="ballplate-report")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--quick", action="store_true", help="shortened runs and small videos (what CI checks)")
    from .sim.controllers import CONTROLLER_NAMES
    sp.add_argument("--controller", type=_law("--controller"), default="paper", metavar="|".join(CONTROLLER_NAMES),
                    help="the controller tests 1-6 and the videos run with (default: paper, whose numbers the rows "
                         "compare with)")
    sp.add_argument("--no-progress", action="store_true")
    sp.add_argument("--video-quality", choices=("normal", "high"), default="normal",
                    help="videos at 640x480 (normal) or 1280x720 (high, slower)")
    sp.add_argument("--strict", action="store_true",
                    help="exit 1 when a row fails or differs from the paper (a failed step always exits 1)")
    sp.set_defaults(func=_cmd_reproduce)

    sp = sub.add_parser("validate", help="model validations: plant (Fig. 24) or motor (Fig. 25-27)")
    sp.add_argument("what", choices=("plant", "motor"))
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--out", metavar="DIR")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_validate)

    sp = sub.add_parser("bench", help="speed against python-control (and raw MuJoCo)")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--batch-runs", type=int, default=10000, metavar="N")
    sp.add_argument("--no-multibody", action="store_true")
    sp.add_argument("--vector-envs", type=int, default=4096, metavar="N",
                    help="platforms in the Gymnasium vector env's steps-per-second figure (0: skip)")
    sp.add_argument("--hmi-browsers", action="store_true",
                    help="also serve the HMI to one and three chromium tabs: bytes per tab (10 and 30 s scopes), "
                         "real time, typed-gain latency")
    sp.add_argument("--hmi-seconds", type=_float("--hmi-seconds"), default=0.0, metavar="S",
                    help="also let the HMI's real-time loop run S s and compare its clock (default: skip)")
    sp.add_argument("--hil-seconds", type=_float("--hil-seconds"), default=0.0, metavar="S",
                    help="also run the exported controller over loopback UDP in real time for S s (e.g. 60)")
    sp.add_argument("--hil-only", action="store_true", help="only the HIL measurement")
    sp.add_argument("--no-cold-start", action="store_true",
                    help="skip the cold start (the first simulate with an empty kernel cache, ~30 s)")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_bench)


def _check_port_free(host: str, port: int) -> None:
    """Refuse a busy or unbindable address before anything is printed or started."""
    import socket
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise InputError(f"--host: cannot resolve {host!r}: {exc.strerror}") from None
    fam, _, _, _, addr = infos[0]
    with socket.socket(fam, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(addr)
        except OSError as exc:
            raise InputError(f"--port: cannot listen on {host}:{port}: {exc.strerror} (check --host and --port)") from None


def _cmd_hmi(args) -> int:
    from .hmi.app import is_loopback, serve
    from .hmi.live import LiveSim
    from .params import load_params
    from .sim.scenario import load_scenario
    if not 1 <= args.port <= 65535:
        raise InputError(f"--port: must be 1..65535, got {args.port}")
    p = load_params(args.params)
    kw = {}
    if args.scenario:
        sc = load_scenario(args.scenario, p)
        _, x, y = sc.references[0]
        kw = {"x_ref": x, "y_ref": y, "gains": sc.gains}
    _check_port_free(args.host, args.port)
    token = args.token
    if token is not None and not re.fullmatch(r"[A-Za-z0-9._~-]{16,256}", token):
        raise InputError("--token: 16 to 256 of the characters A-Z a-z 0-9 . _ ~ - (it travels in a URL and a cookie)")
    if token is None and not is_loopback(args.host):
        import secrets
        token = secrets.token_urlsafe(18)   # beyond loopback a token is required
    controller = args.controller or (sc.controller_name if args.scenario else "paper")
    from .sim.controllers import has_pid_gains
    if not has_pid_gains(controller):
        kw.pop("gains", None)       # a scenario's tuned gains belong to its cascade
    sim = LiveSim(p, plant=args.plant, controller=controller, **kw)
    if hasattr(signal, "SIGPIPE"):
        # a server must outlive a browser that hangs up mid-write (main() set SIGPIPE to kill, for `| head`)
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    # a wildcard bind answers to loopback (and the --allow-host names), not to "0.0.0.0"
    name = "localhost" if args.host in ("127.0.0.1", "::1", "0.0.0.0", "::", "") else args.host
    query = f"?token={token}" if token else ""
    if not is_loopback(args.host):
        print(f"note: serving on {args.host}; it answers to the names {', '.join(sorted(args.allow_host or [])) or '(none: add --allow-host NAME)'} "
              "besides loopback, and only with the token below", file=sys.stderr)
    print(f"ballplate HMI: http://{name}:{args.port}/{query} (plant {args.plant}; Ctrl-C stops it)", flush=True)
    serve(sim, host=args.host, port=args.port, allow_hosts=args.allow_host or (), token=token)
    return 0


def _register_hmi(sub) -> None:
    sp = sub.add_parser("hmi", help="the live dashboard in the browser (Fig. 23)")
    sp.add_argument("--host", default="127.0.0.1", help="address to bind (default: loopback only)")
    sp.add_argument("--port", type=int, default=8080)
    sp.add_argument("--allow-host", action="append", metavar="NAME",
                    help="another name the server answers to (the Host header), e.g. the machine's; repeatable")
    sp.add_argument("--token", metavar="SECRET",
                    help="require this token (beyond loopback one is generated and printed if not given)")
    from .plants.registry import LIVE_PLANTS
    sp.add_argument("--plant", choices=LIVE_PLANTS, default="nonlinear")
    sp.add_argument("--scenario", metavar="NAME", help="start from a scenario's reference and gains")
    from .sim.controllers import CONTROLLER_NAMES
    sp.add_argument("--controller", type=_law("--controller"), default=None, metavar="|".join(CONTROLLER_NAMES),
                    help="the named controller it starts with (default: the scenario's, else paper)")
    sp.add_argument("--params", metavar="FILE")
    sp.set_defaults(func=_cmd_hmi)


def _cmd_controllers(args) -> int:
    from .params import load_params
    from .sim.controllers import CONTROLLERS, design_controller
    p = load_params(args.params)
    if args.json:
        json.dump({n: {"summary": CONTROLLERS[n][0], **design_controller(n, p).describe()} for n in CONTROLLERS},
                  sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    for name, (summary, _) in CONTROLLERS.items():
        d = design_controller(name, p).describe()
        print(f"{name:6s} {summary}")
        if "outer" in d:
            o, i = d["outer"], d["inner"]
            print(f"       outer {o['kp']:.4g}, {o['ki']:.4g}, {o['kd']:.4g}; inner {i['kp']:.4g}, {i['ki']:.4g}, "
                  f"{i['kd']:.4g}; set-point weight {d['setpoint_weight']:g}"
                  + (f"; outer derivative filter {d['outer_filter_n']:g} rad/s" if d.get("outer_filter_n") else "")
                  + (f"; θ_ref rate within {d['outer_rate_limit']:g} rad/s" if d.get("outer_rate_limit") else ""))
            print(f"       inner loop designed on {d['inner_plant']}")
        else:
            dom = max(d["axes"]["x"]["poles_s"], key=lambda z: z[0])
            print(f"       slowest closed-loop pole {dom[0]:.3g}{dom[1]:+.3g}j rad/s (x axis); {d['model']}")
    return 0


def _cmd_identify(args) -> int:
    from pathlib import Path
    from .params import load_params
    from .report.outdir import check_out_dir, staged
    from .sim.identify import identify_motor, params_snippet
    p = load_params(args.params)
    if args.csv is not None and args.loaded:
        raise InputError("--loaded: a measured --csv is the motor as it was measured; give one of them")
    if args.out is not None:
        if not args.out.strip():
            raise InputError("--out: expected a folder name, got nothing")
        check_out_dir(args.out, "--out")
    res = identify_motor(p=p, loaded=args.loaded, plant=args.plant, csv_path=args.csv)
    snippet = params_snippet(res)
    if args.out:
        from .report.figures import identification_figure
        with staged(args.out, "--out") as tmp:
            (Path(tmp) / "motor.toml").write_text(snippet)
            identification_figure(res, Path(tmp) / "identification.png")
    if args.json:
        out = {k: res[k] for k in ("source", "first", "second")}
        out["params_snippet"] = snippet
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    f, s2 = res["first"], res["second"]
    print(f"motor identified from {res['source']}")
    print(f"  first order   speed/V = {f['gain']:.5g}/(s + {f['pole']:.5g})   fit {f['fit_percent']:.2f} %")
    print(f"  second order  speed/V = {s2['gain']:.5g}/((s + {s2['poles'][0]:.5g})(s + {s2['poles'][1]:.5g}))   "
          f"fit {s2['fit_percent']:.2f} %")
    if args.out:
        print(f"  wrote {args.out}/motor.toml (use it: ballplate design --inner-plant {args.out}/motor.toml) "
              f"and identification.png")
    else:
        print("\n" + snippet, end="")
    return 0


def _cmd_tune(args) -> int:
    from pathlib import Path
    from .params import load_params
    from .report.outdir import check_out_dir, staged
    from .sim.scenario import load_scenario
    from .tune import scenario_snippet, tune
    p = load_params(args.params)
    sc = load_scenario(args.scenario, p)
    if args.out is not None:
        if not args.out.strip():
            raise InputError("--out: expected a folder name, got nothing")
        check_out_dir(args.out, "--out")
    plant = args.plant or sc.plant
    if not 0 <= args.seed < 2**32:
        raise InputError(f"--seed: must be a whole number from 0 to 4294967295, got {args.seed}")
    try:
        r = tune(sc, plant=plant, controller=args.controller, cost=args.cost, params=p,
                 max_overshoot_pct=args.max_overshoot, popsize=args.popsize, generations=args.generations,
                 seed=args.seed, progress=not args.json)
    except InputError as exc:
        raise InputError("--" + str(exc).replace("max_overshoot", "max-overshoot", 1)) from None
    g = r.gains
    cmd = (f"ballplate simulate {args.scenario} --plant {plant} --controller {args.controller} "
           f"--gains {g[0]:.6g},{g[1]:.6g},{g[2]:.6g}")
    ax = r.metrics["axes"]
    stepped = [a for a in ax.values() if a["reference_mm"] != 0.0] or list(ax.values())
    st = [a["settling_time_s"] for a in stepped]
    settle = max(st) if all(v is not None for v in st) else None
    over = max((a["overshoot_pct"] or 0.0) for a in stepped)
    if args.out:
        with staged(args.out, "--out") as tmp:
            (Path(tmp) / "tuned.toml").write_text(scenario_snippet(sc, args.controller, g))
    out = {"gains": dict(zip(("kp", "ki", "kd"), g)), "settling_time_s": settle, "overshoot_pct": over,
           "cost": r.cost, "cost_name": args.cost, "cost_terms": r.cost_terms, "command": cmd,
           "baseline": {"gains": dict(zip(("kp", "ki", "kd"), r.baseline_gains)), "cost": r.baseline_cost},
           "batch_settling_time_s": r.batch_settling_time_s, "evaluations": r.evaluations,
           "search_plant": r.search_plant, "plant": plant, "controller": args.controller,
           "push_peaks_mm": [d["peak_deviation_mm"] for d in r.metrics["disturbances"]],
           "tracking": r.metrics.get("tracking"),
           "ball_on_plate": r.metrics["ball_on_plate"]}
    if args.json:
        from .report.figures import json_safe
        json.dump(json_safe(out), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
        return 0
    fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
    print(f"tuned {args.controller} on {sc.name} ({r.evaluations} runs on the {r.search_plant} plant, cost {args.cost})")
    print(f"  gains  KP {g[0]:.4g}  KI {g[1]:.4g}  KD {g[2]:.4g}   (design: {r.baseline_gains[0]:.4g}, "
          f"{r.baseline_gains[1]:.4g}, {r.baseline_gains[2]:.4g})")
    if sc.path is not None:   # a path has no step: how it is followed
        tr = r.metrics["tracking"] or {}
        print(f"  replayed on the {plant} plant: tracking RMS {fmt(tr.get('rms_mm'))} mm, max {fmt(tr.get('max_mm'))} mm, "
              f"cost {r.cost:.4g} (design: {r.baseline_cost:.4g})")
    else:
        print(f"  replayed on the {plant} plant: settling {fmt(settle)} s, overshoot {over:.2f} %, cost {r.cost:.4g} "
              f"(design: {r.baseline_cost:.4g})")
    parts = [f"{k} {v:.4g}" for k, v in r.cost_terms.items() if v != 0.0 or k == args.cost]
    print(f"  cost = {' + '.join(parts)}")
    print(f"  replay: {cmd}")
    if args.out:
        print(f"  wrote {args.out}/tuned.toml (ballplate simulate {args.out}/tuned.toml)")
    return 0


def _register_tune(sub) -> None:
    from .tune import COSTS
    sp = sub.add_parser("tune", help="optimise the outer PID gains under constraints (batch runs, differential evolution)")
    sp.add_argument("--scenario", default="test1", metavar="NAME|FILE")
    sp.add_argument("--plant", choices=("linear", "nonlinear", "multibody"),
                    help="the plant to meet the spec on (multibody: searched on nonlinear, replayed on multibody)")
    sp.add_argument("--controller", choices=("pid", "paper"), default="pid")
    sp.add_argument("--cost", choices=tuple(COSTS), default="settle",
                    help="; ".join(f"{k}: {v}" for k, v in COSTS.items()).replace("%", "%%"))
    sp.add_argument("--max-overshoot", type=_float("--max-overshoot"), default=5.0, metavar="PCT")
    sp.add_argument("--popsize", type=int, default=10, metavar="N", help="population per gain (default 10)")
    sp.add_argument("--generations", type=int, default=20, metavar="N")
    sp.add_argument("--seed", type=int, default=1, help="the search's random seed, 0 to 4294967295")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--out", metavar="DIR", help="write tuned.toml: the scenario with the tuned gains")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_tune)


def _register_control(sub) -> None:
    sp = sub.add_parser("controllers", help="the named controllers (paper, pid, lqr) and their designs")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_controllers)
    sp = sub.add_parser("identify", help="identify the motor: unloaded, loaded by the platform, or a measured CSV",
                        description="Fit first- and second-order models of the motor's speed response and "
                                    "write a params snippet ([identified_motor]) the other commands accept.")
    sp.add_argument("what", choices=("motor",))
    sp.add_argument("--loaded", action="store_true", help="the motor driving the platform (from --plant)")
    sp.add_argument("--plant", choices=("nonlinear", "multibody"), default="nonlinear",
                    help="the plant a --loaded identification drives (default nonlinear)")
    sp.add_argument("--csv", metavar="FILE", help="a measured step: columns time_s, voltage_V and speed_rad/s "
                                                  "(or speed_rpm, angle_deg, angle_rad ...), units in the header")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--out", metavar="DIR", help="write motor.toml (the snippet) and identification.png")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_identify)


def _cmd_analyze(args) -> int:
    from dataclasses import replace
    import control as ct
    from .analysis import cascade_max_real_part
    from .analyze import TEST5_SLICES, analyze, loop_spec, public, summary_text
    from .models.motor import identified_motor_tf
    from .params import check_number, limits, load_params
    from .report.figures import json_safe
    from .report.outdir import check_out_dir, staged
    if args.gains is not None and not args.gains.strip():
        raise InputError("--gains: expected KP,KI,KD (three numbers), got nothing")
    if args.out is not None and not args.out.strip():
        raise InputError("--out: expected a folder name, got nothing")
    gains = _gains(args.gains) if args.gains else None
    if args.ki is not None:
        check_number("--ki", args.ki, positive=False, minimum=0.0, maximum=limits().max_gain)
    if args.out:
        check_out_dir(args.out, "--out")
    p = load_params(args.params)
    if not args.no_batch:
        from .sim.scenario import load_scenario
        try:
            load_scenario(args.batch_scenario, p)
        except InputError as exc:
            raise InputError(f"--batch-scenario: {exc}") from None
    controller = args.controller or "paper"
    inner_plant = args.inner_plant or ("loaded" if controller == "pid" else "paper")
    # θ/V of the x motor identified while it drives the platform (what `pid` is designed on)
    from .sim.identify import loaded_motor_tf
    k_l, pole_l, _ = loaded_motor_tf(p)
    loaded = ct.tf([k_l], [1.0, pole_l, 0.0])
    spec = loop_spec(p, controller, gains, loaded if inner_plant == "loaded" else identified_motor_tf(p),
                     loaded_motor=loaded)
    # the paper's maps pass through test 5 (the verge §V discusses); any other gains' through their own
    slices = dict(TEST5_SLICES) if controller == "paper" and gains is None else {"label": controller if gains is None else None}
    if args.ki is not None:
        slices["map_ki"] = args.ki
    res = analyze(p, spec, loaded_motor=loaded, **slices, batch=not args.no_batch,
                  batch_friction=args.batch_friction, batch_scenario=args.batch_scenario, progress=not args.no_batch,
                  coupled_max_real_part=lambda o, i: cascade_max_real_part(o, i, p))
    res["controller"], res["inner_plant_name"] = controller, inner_plant
    doc = json_safe(public(res))
    if args.out:
        from .analyze.figures import write_figures
        with staged(args.out, "--out") as tmp:
            names = [f.name for f in write_figures(spec, res, tmp, limit_cycle_spec=replace(spec, inner_plant=loaded))]
            (tmp / "analysis.json").write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    if args.json:
        json.dump(doc, sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
        return 0
    print(summary_text(res))
    if args.out:
        print(f"  wrote {args.out}/analysis.json, {', '.join(names)}")
    return 0


def _register_analyze(sub) -> None:
    sp = sub.add_parser("analyze", help="loop analysis: margins, Bode, Nyquist, root loci, stability maps, limit cycle",
                        description="Margins, Bode, Nyquist and root loci of the cascade's loops, the outer loop's "
                                    "stability maps over its gains (confirmed by nonlinear runs) and the friction "
                                    "limit cycle by a describing function.")
    which = sp.add_mutually_exclusive_group()
    which.add_argument("--gains", metavar="KP,KI,KD", help="outer-loop gains on the paper's cascade (default: §IV-E's)")
    which.add_argument("--controller", choices=("paper", "pid"),
                       help="paper: §IV-E's design; pid: the inner loop redesigned on the loaded motor, "
                            "outer set-point weight 0 (default: paper)")
    sp.add_argument("--inner-plant", choices=("paper", "loaded"),
                    help="motor the actual inner loop is analysed on: the paper's 1796/(s(s+61.41)) or the one "
                         "identified driving the platform (default: paper for --controller paper, loaded for pid)")
    sp.add_argument("--ki", type=_float("--ki"), default=None, metavar="KI",
                    help="K_I held on the (K_P, K_D) stability map, rad/(m*s) (default: test 5's 17.6 for the "
                         "paper's controller, the analysed gains' own for --controller pid or --gains)")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--out", metavar="DIR", help="write analysis.json and the figures (PNG)")
    sp.add_argument("--json", action="store_true", help="print the analysis as JSON")
    sp.add_argument("--no-batch", action="store_true", help="skip the nonlinear runs on the stability maps")
    sp.add_argument("--batch-scenario", default="test1", metavar="NAME",
                    help="scenario whose references (without pushes) the batch runs, 10 s (default: test1)")
    sp.add_argument("--batch-friction", action="store_true",
                    help="keep the motors' dry friction in the batch runs (default: off, as in the linear maps)")
    sp.set_defaults(func=_cmd_analyze)

def _cmd_export(args) -> int:
    from pathlib import Path
    from .export.ccode import FILES, export_c
    from .params import check_number, load_params
    from .report.outdir import check_out_dir, staged
    from .sim.controllers import check_controller_name
    if not args.out or not args.out.strip():
        raise InputError("--out: expected a folder name, got nothing")
    out = check_out_dir(args.out, "--out")
    there = [f for f in FILES if (out / f).exists()]
    if there and not args.force:   # the board example's hooks are the user's code: never lose them silently
        raise InputError(f"--out: {args.out!r} already holds an export ({', '.join(there[:3])}"
                         f"{', ...' if len(there) > 3 else ''}); pass --force to overwrite it, or choose another folder")
    controller = check_controller_name(args.controller, "--controller")
    check_number("--sample-time", args.sample_time, unit="s", minimum=1e-5, maximum=0.05)
    if args.gains is not None and not args.gains.strip():
        raise InputError("--gains: expected KP,KI,KD (three numbers), got nothing")
    gains = _gains(args.gains) if args.gains else None
    p = load_params(args.params)
    source = str(Path(args.params).resolve()) if args.params else "ballplate's defaults"
    with staged(args.out, "--out") as tmp:
        export_c(tmp, controller, p, params_source=source, gains=gains, sample_time=args.sample_time,
                 precision=args.precision)
    print(f"wrote {args.out}/: {', '.join(FILES)} ({controller}, {args.precision}, "
          f"T_s = {args.sample_time:g} s); build the host test with `make -C {args.out} test`")
    return 0


def _cmd_sil(args) -> int:
    from .export.sil import run_sil
    from .params import check_number, load_params
    from .sim.scenario import load_scenario
    p = load_params(args.params)
    sc = load_scenario(args.scenario, p)
    if args.duration is not None:
        check_number("--duration", args.duration, unit="s", minimum=0.01, maximum=3600.0)
    m = run_sil(args.dir, sc, args.plant or sc.plant, params=p, duration=args.duration)
    if args.json:
        from .report.figures import json_safe
        json.dump(json_safe(m), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        _print_metrics(m)
        print(f"  exported C against the Python controller: max deviation {m['max_deviation_vs_python_mm']:.3e} mm "
              f"over {m['samples_compared']} samples ({m['precision']} build)")
    return 0


def _cmd_hil(args) -> int:
    from .control import ControllerOptions
    from .export.hil import UdpLink, is_loopback, parse_hostport, run_hil
    from .params import check_number, load_params
    from .plants import make_plant
    from .sim.runner import SimResult, check_budget, run_metrics
    from .sim.scenario import load_scenario
    if args.udp is not None:
        host, port = parse_hostport(args.udp, "--udp")
        if port == 0:
            raise InputError("--udp: the controller's port cannot be 0")
        bind = parse_hostport(args.bind, "--bind")
        if not is_loopback(host) and is_loopback(bind[0]):
            raise InputError(f"--udp: {host} is not loopback; the bridge binds 127.0.0.1 unless --bind names "
                             "an address of this machine")
    elif not args.serial.strip():
        raise InputError("--serial: expected a device such as /dev/ttyUSB0, got nothing")
    check_number("--sample-time", args.sample_time, unit="s", minimum=1e-4, maximum=0.05)
    p = load_params(args.params)
    sc = load_scenario(args.scenario, p)
    if args.duration is not None:
        check_number("--duration", args.duration, unit="s", minimum=0.01, maximum=3600.0)
    check_budget(args.duration or sc.duration, args.sample_time)
    plant = make_plant(args.plant, p)
    timing = None
    if args.serial is not None:
        from .export.hil_serial import SerialLink, timing_line, wire_timing
        link = SerialLink(args.serial, args.baud)
        timing = wire_timing(args.baud, args.sample_time)
        # before the run: whether this baud rate can carry this loop at all
        print(timing_line(timing, args.sample_time), file=sys.stderr if args.json else sys.stdout, flush=True)
    else:
        link = UdpLink((host, port), bind)
    data, fell_at, fell_pos, stats = run_hil(link, sc, plant, sample_time=args.sample_time,
                                             duration=args.duration, on_silence=args.on_silence)
    from dataclasses import replace
    res = SimResult(replace(sc, duration=args.duration or sc.duration), args.plant, data, fell_at, fell_pos, None,
                    ControllerOptions(sample_time=args.sample_time), f"external over {link}")
    m = run_metrics(res)
    m["hil"] = h = stats.as_dict()
    h["link"] = str(link)
    if timing is not None:
        h["serial"] = timing
    if args.json:
        from .report.figures import json_safe
        json.dump(json_safe(m), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        _print_metrics(m)
        print(f"  HIL at {h['rate_hz']:g} Hz, {h['samples']} samples: missing {h['missing_frames']} "
              f"({h['missed_frame_rate'] * 100:.3f} %), late {h['late_frames']}, corrupt {h['corrupt_frames']}; "
              f"period p50/p99/max {h['period_us']['p50']:.0f}/{h['period_us']['p99']:.0f}/{h['period_us']['max']:.0f} us")
    if h["samples"] and h["missing_frames"] + h["late_frames"] >= h["samples"]:
        # no voltage frame ever arrived in time: the run says nothing about a controller
        sys.stderr.write(f"ballplate: no controller answered over {link} in time ({h['samples']} samples); "
                         "is it running and sending to this bridge?\n")
        return 1
    return 0


def _register_export(sub) -> None:
    from .plants.registry import PLANTS
    from .sim.controllers import CONTROLLER_NAMES
    sp = sub.add_parser("export", help="the controller as code for a board: `export c` writes a C99 module",
                        description="Write the controller (both axes, gains and matrices baked in) as a C99 module, "
                                    "with the HIL frames, PROTOCOL.md, an Arduino-style example, a host Makefile.")
    sp.add_argument("language", choices=("c",))
    sp.add_argument("--controller", default="paper", help=f"one of {', '.join(CONTROLLER_NAMES)} (default paper)")
    sp.add_argument("--gains", metavar="KP,KI,KD", help="outer-loop gains of a cascade (default: the design's)")
    sp.add_argument("--sample-time", type=_float("--sample-time"), default=1e-3, metavar="S",
                    help="controller period in s (default 0.001)")
    from .export.toolchain import PRECISIONS
    prec = sp.add_mutually_exclusive_group()
    prec.add_argument("--precision", choices=PRECISIONS, default="double",
                      help="double: double throughout (default); float: float throughout, compensated sums "
                           "where increments pile up (a single-precision FPU); mixed: float interface and "
                           "gains, the integrals and the LQR's filter in double")
    prec.add_argument("--float32", dest="precision", action="store_const", const="float",
                      help="the same as --precision float")
    sp.add_argument("--force", action="store_true",
                    help="overwrite an export already in --out (its hooks and edits are lost)")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--out", metavar="DIR", required=True)
    sp.set_defaults(func=_cmd_export)

    sp = sub.add_parser("sil", help="software in the loop: the exported C controller against a plant",
                        description="Compile an export (cc -std=c99 -Wall -Wextra -Werror -pedantic), load it with "
                                    "ctypes and run it in place of the Python controller.")
    sp.add_argument("dir", metavar="DIR", help="a folder written by `ballplate export c`")
    sp.add_argument("scenario", metavar="SCENARIO|FILE")
    sp.add_argument("--plant", choices=tuple(PLANTS), help="default: the scenario's")
    sp.add_argument("--duration", type=_float("--duration"), metavar="S")
    sp.add_argument("--params", metavar="FILE", help="the plant's parameters (default: ballplate's)")
    sp.add_argument("--json", action="store_true", help="simulate's metrics plus max_deviation_vs_python_mm")
    sp.set_defaults(func=_cmd_sil)

    sp = sub.add_parser("hil", help="hardware in the loop: a plant in real time, the controller over UDP or serial",
                        description="Run a plant in real time, sending measurement frames to an external "
                                    "controller and applying the voltages it answers (PROTOCOL.md of an export).")
    to = sp.add_mutually_exclusive_group(required=True)
    to.add_argument("--udp", metavar="HOST:PORT", help="the controller's address")
    to.add_argument("--serial", metavar="DEVICE", help="the controller's serial port (e.g. /dev/ttyUSB0, /dev/ttyACM0)")
    sp.add_argument("--baud", type=int, default=115200, metavar="N",
                    help="the serial line's rate, bit/s, 8N1 (default 115200; a 1 kHz loop needs about 1,000,000)")
    sp.add_argument("--bind", metavar="HOST:PORT", default="127.0.0.1:0",
                    help="the bridge's own address (default 127.0.0.1:0: loopback, any port)")
    sp.add_argument("--plant", choices=tuple(PLANTS), default="nonlinear")
    sp.add_argument("--scenario", default="test1", metavar="NAME|FILE", help="references and pushes (default test1)")
    sp.add_argument("--duration", type=_float("--duration"), metavar="S", help="default: the scenario's")
    sp.add_argument("--sample-time", type=_float("--sample-time"), default=1e-3, metavar="S",
                    help="must be the exported controller's (default 0.001)")
    sp.add_argument("--on-silence", choices=("hold", "zero"), default="hold",
                    help="a missing voltage frame: hold the last voltage (default) or apply 0 V")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--json", action="store_true", help="the run's metrics plus the frame counts and timing")
    sp.set_defaults(func=_cmd_hil)


def _cmd_sweep(args) -> int:
    import time
    from pathlib import Path
    from .report.outdir import check_out_dir, staged
    from .sweep.core import finish, run_sweep
    from .sweep.report import write_results
    from .sweep.spec import load_spec
    if not args.out.strip():
        raise InputError("--out: expected a folder name, got nothing")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise InputError(f"--workers: must be a whole number from 1 to 256, got {args.workers}")
    if args.executor != "dask" and (args.workers is not None or args.scheduler):
        raise InputError("--workers/--scheduler: need --executor dask")
    if args.scheduler is not None and not args.scheduler.strip():
        raise InputError("--scheduler: expected an address like tcp://host:8786, got nothing")
    spec = load_spec(args.spec)
    out = check_out_dir(args.out, "--out")
    t0 = time.perf_counter()
    table = run_sweep(spec, out, executor=args.executor, workers=args.workers or 2, scheduler=args.scheduler,
                      resume=args.resume, progress=not args.quiet)
    wall = time.perf_counter() - t0
    with staged(out, "--out") as tmp:
        s = write_results(spec, table, tmp, Path(args.out), wall_s=wall)
    finish(out)
    if args.json:
        from .report.figures import json_safe
        json.dump(json_safe(s), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        from .sweep.report import summary_text
        sys.stdout.write(summary_text(s))
        hist = "tracking.png" if s.get("tracking_rms_mm") is not None else "settling_time.png"
        print(f"  wrote {args.out}/runs.parquet, summary.json, summary.txt, success_rate.png, {hist}, "
              "worst_runs.png, worst_*.toml")
    return 0


def _register_sweep(sub) -> None:
    sp = sub.add_parser("sweep", help="Monte-Carlo / grid sweep of parameters and gains (runs.parquet, plots)")
    sp.add_argument("spec", help="the sweep's TOML spec (examples/sweep_friction.toml)")
    sp.add_argument("--executor", choices=("local", "dask"), default="local",
                    help="local: the compiled batch in this process; dask: a LocalCluster or --scheduler")
    sp.add_argument("--scheduler", default=None, help="an existing dask scheduler, tcp://host:8786")
    sp.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default 2)")
    sp.add_argument("--out", default="ballplate-sweep", help="output folder (default ./ballplate-sweep)")
    sp.add_argument("--resume", action="store_true", help="skip the chunks an interrupted sweep finished")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=_cmd_sweep)


_EXTRA: list = [_register_sim, _register_sweep, _register_control, _register_tune, _register_analyze,
                _register_validate_reproduce_bench, _register_hmi, _register_export]


def _log_to_stderr() -> None:
    """The library's notes (``logging.getLogger("ballplate")``, e.g. a first compile) as one stderr
    line each, the CLI's way; a library user sees them only with logging configured."""
    import logging
    log = logging.getLogger("ballplate")
    if not log.handlers:
        class _Stderr(logging.StreamHandler):
            # whatever sys.stderr is when a note is written (a caller may have swapped it since)
            stream = property(lambda self: sys.stderr, lambda self, value: None)
        h = _Stderr()
        h.setFormatter(logging.Formatter("ballplate: %(message)s"))
        log.addHandler(h)
        log.setLevel(logging.INFO)
        log.propagate = False


def main(argv: list[str] | None = None) -> int:
    _log_to_stderr()
    if hasattr(signal, "SIGPIPE"):  # `ballplate ... | head` ends quietly, like any other command line tool
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    try:
        # inside the try: building the parser imports the plants' registry (numba, MuJoCo), seconds in
        # which a Ctrl-C must end as quietly as later
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except InputError as exc:
        # one line, whatever a value inside the message held
        msg = str(exc).replace("\r", "\\r").replace("\n", "\\n")
        sys.stderr.write(f"ballplate: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("ballplate: interrupted\n")
        return 130
    except OSError as exc:
        if exc.errno not in _WRITE_ERRORS:
            raise
        # the machine's fault, not the input's: one line, and the staged output was removed whole
        where = f" ({_short_path(exc.filename)})" if exc.filename else ""
        sys.stderr.write(f"ballplate: error: cannot write{where}: {exc.strerror}\n")
        return 1


#: what writing output can meet on a healthy machine: a full disk or quota, a read-only file system
_WRITE_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG}


def _short_path(name) -> str:
    s = str(name)
    return s if len(s) <= 80 else "..." + s[-77:]


if __name__ == "__main__":
    sys.exit(main())
