"""``ballplate params``, ``design``, ``controllers`` and ``identify``: the parameters, the pole
placement, the named controllers and the motor's identification.
"""

from __future__ import annotations

import json
import sys

from ..errors import InputError
from .args import float_arg


def _cmd_params(args) -> int:
    from ..params import load_params, params_toml
    p = load_params(args.params)
    if args.preset == "moab":   # a whole rig: Project Moab's three-arm plate (params.presets.MOAB)
        from ..params.presets import moab_params
        p = moab_params(p)
    sys.stdout.write(params_toml(p))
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
    from ..design import Spec
    try:
        return Spec(mp, ts, pole_factor)
    except InputError as exc:
        flag = {"overshoot": f"--{loop}-mp", "settling time": f"--{loop}-ts", "pole factor": "--pole-factor"}
        field = str(exc).split(":", 1)[0]
        raise InputError(f"{flag.get(field, loop)}: {loop} {exc}") from None


def _cmd_design(args) -> int:
    from .. import paper
    from ..design import design_cascade
    from ..params import load_params, refuse_servo
    p = load_params(args.params)
    refuse_servo(p, "design", "it is §IV-E's pole placement of the motor's voltage loop; `ballplate controllers` "
                 "shows pid's design on the servos")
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

    from ..params import load_params
    if choice == "paper":
        im = p.identified_motor
        return None, f"{im.gain:g}/(s (s + {im.pole:g})): the identified motor (eq. 23)"
    if choice == "loaded":
        from ..sim.identify import loaded_motor_tf
        k, pole, fit = loaded_motor_tf(p)
        return ct.tf([k], [1.0, pole, 0.0]), f"{k:.4g}/(s (s + {pole:.4g})): the motor loaded by the platform (fit {fit:.1f} %)"
    if not choice.strip():
        raise InputError("--inner-plant: expected paper, loaded or a params file, got nothing")
    import tomllib

    from ..params import read_text_file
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


def _cmd_controllers(args) -> int:
    from ..params import load_params
    from ..sim.controllers import CONTROLLERS, design_controller
    p = load_params(args.params)

    def described(n: str) -> dict:
        try:
            return design_controller(n, p).describe()
        except InputError as exc:     # a controller this rig cannot run (an RC servo's): said, not fatal
            return {"name": n, "refused": str(exc)}

    if args.json:
        json.dump({n: {"summary": CONTROLLERS[n][0], **described(n)} for n in CONTROLLERS}, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    for name, (summary, _) in CONTROLLERS.items():
        d = described(name)
        print(f"{name:6s} {summary}")
        if "refused" in d:
            print(f"       not on this rig: {d['refused']}")
            continue
        if "outer" in d:
            o, i = d["outer"], d["inner"]
            print(f"       outer {o['kp']:.4g}, {o['ki']:.4g}, {o['kd']:.4g}; inner {i['kp']:.4g}, {i['ki']:.4g}, "
                  f"{i['kd']:.4g}; set-point weight {d['setpoint_weight']:g}"
                  + (f"; outer derivative filter {d['outer_filter_n']:g} rad/s" if d.get("outer_filter_n") else "")
                  + (f"; θ_ref rate within {d['outer_rate_limit']:g} rad/s" if d.get("outer_rate_limit") else ""))
            print(f"       inner loop designed on {d['inner_plant']}")
        elif "axes" in d:
            dom = max(d["axes"]["x"]["poles_s"], key=lambda z: z[0])
            print(f"       slowest closed-loop pole {dom[0]:.3g}{dom[1]:+.3g}j rad/s (x axis); {d['model']}")
            if "limits" in d:   # the MPC's: what it keeps, and over what horizon
                lim = d["limits"]
                print(f"       limits |θ| {lim['motor_angle_deg']:.1f} deg ({lim['bound_by']}; predicted within "
                      f"{lim['predicted_motor_angle_deg']:.1f}), tilt {lim['tilt_deg']:g} deg, tilt rate {lim['tilt_rate_deg_s']:g} deg/s, ball "
                      f"{lim['ball_m'] * 1e3:.0f} mm, {lim['voltage_v']:g} V; horizon {d['horizon_s'] * 1e3:.0f} ms "
                      f"in blocks of {d['block_s'] * 1e3:g} ms")
        else:   # another law (a plug-in's): its own fields, as its design sets them
            fields = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in d.get("fields", {}).items())
            print(f"       law {d['law']}" + (f": {fields}" if fields else ""))
    return 0


def _cmd_identify(args) -> int:
    from pathlib import Path

    from ..params import load_params, refuse_servo
    from ..report.outdir import check_out_dir, staged
    from ..sim.identify import identify_motor, params_snippet
    p = load_params(args.params)
    refuse_servo(p, "identify", "it drives the motor by voltage")
    if args.csv is not None and args.loaded:
        raise InputError("--loaded: a measured --csv is the motor as it was measured; give one of them")
    if args.out is not None:
        if not args.out.strip():
            raise InputError("--out: expected a folder name, got nothing")
        check_out_dir(args.out, "--out")
    res = identify_motor(p=p, loaded=args.loaded, plant=args.plant, csv_path=args.csv)
    snippet = params_snippet(res)
    if args.out:
        from ..report.figures import identification_figure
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


def register(sub) -> None:
    sp = sub.add_parser("controllers", help="the named controllers (paper, pid, lqr, mpc) and their designs")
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


def register_params(sub) -> None:
    """``params`` and ``design``: the first commands of the help."""
    sp = sub.add_parser("params", help="print the complete parameter file (TOML, SI units, commented)")
    sp.add_argument("--params", metavar="FILE", help="TOML file overriding any subset of the defaults")
    sp.add_argument("--preset", choices=["moab"], help="a whole rig over those: moab, Project Moab's three-arm plate "
                                                       "and ping-pong ball (examples/moab.toml)")
    sp.set_defaults(func=_cmd_params)

    sp = sub.add_parser("design", help="cascade PID gains by pole placement (§IV-E)")
    sp.add_argument("--params", metavar="FILE")
    sp.add_argument("--inner-mp", type=float_arg("--inner-mp"), default=5.0, metavar="PCT")
    sp.add_argument("--inner-ts", type=float_arg("--inner-ts"), default=0.2, metavar="S")
    sp.add_argument("--outer-mp", type=float_arg("--outer-mp"), default=5.0, metavar="PCT")
    sp.add_argument("--outer-ts", type=float_arg("--outer-ts"), default=3.5, metavar="S")
    sp.add_argument("--pole-factor", type=float_arg("--pole-factor"), default=10.0, metavar="N")
    sp.add_argument("--derivative", choices=("measurement", "error"), default="measurement",
                    help="derivative placement used for the actual-inner-loop analysis")
    sp.add_argument("--inner-plant", default="paper", metavar="paper|loaded|FILE",
                    help="the motor the inner loop is designed on: the paper's identified motor (eq. 23), the "
                         "motor loaded by the platform (identified now, nonlinear plant), or the "
                         "[identified_motor] of a params file such as `ballplate identify motor --out` writes")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_design)
