"""``ballplate scenarios`` and ``simulate``: one run of a scenario, its metrics and outputs."""

from __future__ import annotations

import json
import sys

from ..errors import InputError
from .args import float_arg, gains_arg
from .show import print_metrics


def _cmd_scenarios(args) -> int:
    from ..sim.scenario import list_scenarios
    for sc in list_scenarios():
        refs = sc.path.describe() if sc.path is not None else ", ".join(
            f"({x * 1e3:g}, {y * 1e3:g}) mm from {t:g} s" for t, x, y in sc.references)
        g = "design gains" if sc.gains is None else f"outer gains {sc.gains.kp:g}, {sc.gains.ki:g}, {sc.gains.kd:g}"
        start = "" if sc.start == (0.0, 0.0) else f"the ball placed at ({sc.start[0] * 1e3:g}, {sc.start[1] * 1e3:g}) mm; "
        print(f"{sc.name:7s} {start}{refs}; {len(sc.pushes)} pushes; {g}; {sc.duration:g} s")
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
        return replace(sc.options, **kw) if kw else sc.options
    except InputError as exc:
        raise InputError(f"--{str(exc).split(':', 1)[0].replace('_', '-')}:{str(exc).split(':', 1)[1]}") from None


def _cmd_simulate(args) -> int:
    from pathlib import Path

    from ..params import check_number, load_params
    from ..report.figures import write_outputs
    from ..report.outdir import check_out_dir, staged
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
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
    gains = gains_arg(args.gains) if args.gains else None
    plant = args.plant or sc.plant
    if args.video:
        if plant != "multibody":
            raise InputError("--video: needs --plant multibody (the video renders the MuJoCo model)")
        vp = Path(args.video)
        if vp.suffix != ".mp4" or not vp.stem:
            raise InputError("--video: expected a file name ending in .mp4, e.g. run.mp4")
        if vp.is_dir():
            raise InputError(f"--video: {args.video!r} is a folder; give a file name ending in .mp4")
        from ..plants import recording_multibody_plant
        plant = video_plant = recording_multibody_plant(p, 30.0)
    from ..sim.controllers import check_controller_name, has_pid_gains, refuse_pid_gains
    from ..sim.user import is_python_spec, load_user_controller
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
    rendered = p.camera.mode == "rendered"
    if args.video and rendered:       # the frames the controller saw, beside the run's own video
        with staged(Path(args.video).parent, "--video") as tmp:
            cam_video = Path(args.video).with_name(Path(args.video).stem + "_camera.mp4")
            res = simulate(sc, plant=plant, params=p, gains=gains, options=opts, duration=args.duration,
                           disturbances=not args.no_disturbances, controller=controller,
                           camera_video=tmp / cam_video.name)
            from ..plants.video import render_video
            render_video(video_plant, tmp / Path(args.video).name)
    else:
        res = simulate(sc, plant=plant, params=p, gains=gains, options=opts, duration=args.duration,
                       disturbances=not args.no_disturbances, controller=controller)
    m = res.metrics()
    if args.out:
        with staged(args.out, "--out") as tmp:
            write_outputs(res, tmp, m, record_every=args.record_every)
    if args.video and not rendered:
        from ..plants.video import render_video
        with staged(Path(args.video).parent, "--video") as tmp:
            render_video(video_plant, tmp / Path(args.video).name)
    if args.json:
        from ..report.figures import json_safe
        json.dump(json_safe(m), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print_metrics(m)
        if args.out:
            extra = (", frames.csv, detection.png" if res.frames else "") + (", arms.csv" if res.actuators is not None else "")
            print(f"  wrote {args.out}/timeseries.csv, metrics.json, position.png, motor.png, voltage.png, path.png{extra}")
        if args.video:
            also = f" and {Path(args.video).with_name(Path(args.video).stem + '_camera.mp4')}" if rendered else ""
            print(f"  wrote {args.video}{also}")
    return 0


def register(sub) -> None:
    sp = sub.add_parser("scenarios", help="list the built-in scenarios (tests 1-6 of §V)")
    sp.set_defaults(func=_cmd_scenarios)
    sp = sub.add_parser("simulate", help="run a scenario in closed loop",
                        description="Run a scenario in closed loop and print its step and push metrics "
                                    "(SI inside; mm, degrees at the edges).")
    sp.add_argument("scenario", metavar="SCENARIO|FILE",
                    help="test1..test6, the paths circle, figure8, square, the three-arm plate's centre and moab-test1..3, "
                         "or a scenario TOML file")
    sp.add_argument("--params", metavar="FILE", help="parameter overrides (TOML, any subset of `ballplate params`)")
    from ..plants.registry import PLANTS
    sp.add_argument("--plant", choices=tuple(PLANTS),
                    help="; ".join(f"{k}: {v[1]}" for k, v in PLANTS.items()) + " (default: the scenario's)")
    sp.add_argument("--derivative", choices=("measurement", "error"),
                    help="what the PIDs differentiate (default: the scenario's, else measurement)")
    sp.add_argument("--sample-time", type=float_arg("--sample-time"), metavar="S",
                    help="controller period in s (default: the scenario's, else 0.001)")
    sp.add_argument("--filter-n", type=float_arg("--filter-n"), metavar="N",
                    help="inner loops' derivative filter, rad/s (default: none, the ideal derivative)")
    sp.add_argument("--outer-filter-n", type=float_arg("--outer-filter-n"), metavar="N",
                    help="outer loops' derivative filter, rad/s (default: none)")
    sp.add_argument("--no-feedforward", action="store_true",
                    help="on a path, leave out the feedforward from the plant's inverse (default: on)")
    from ..sim.controllers import CONTROLLER_NAMES
    sp.add_argument("--controller", metavar="NAME|MODULE:CLASS",
                    help=f"a named controller ({', '.join(CONTROLLER_NAMES)}: `ballplate controllers`; default: the "
                         "scenario's, paper for test1-6), or your own class as package.module:ClassName, with "
                         "reset(m) and step(k, m, ref) -> (V_x, V_y) (see ballplate.sim.user)")
    sp.add_argument("--controller-params", metavar="FILE",
                    help="a TOML table of keyword arguments for your own class (--controller MODULE:CLASS)")
    sp.add_argument("--gains", metavar="KP,KI,KD", help="outer-loop gains (default: the scenario's, else the controller's)")
    sp.add_argument("--duration", type=float_arg("--duration"), metavar="S", help="run length in s (default: the scenario's)")
    sp.add_argument("--no-disturbances", action="store_true", help="leave the scenario's pushes out")
    sp.add_argument("--out", metavar="DIR", help="write timeseries.csv, metrics.json and figures")
    sp.add_argument("--record-every", type=int, default=1, metavar="N",
                    help="write every Nth sample to timeseries.csv (default: 1; the metrics use every sample)")
    sp.add_argument("--video", metavar="FILE.mp4", help="render the run (multibody plant)")
    sp.add_argument("--json", action="store_true", help="print the metrics as JSON instead of a table")
    sp.set_defaults(func=_cmd_simulate)
