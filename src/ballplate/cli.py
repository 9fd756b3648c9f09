"""The ``ballplate`` command line: a thin layer over the Python API.

Bad input anywhere ends in one line ``ballplate: error: <field>: <what is allowed>`` and exit code 2.
"""

from __future__ import annotations

import argparse
import json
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
    from .design import Spec, design_cascade
    from .params import load_params
    p = load_params(args.params)
    res = design_cascade(p, _spec("inner", args.inner_mp, args.inner_ts, args.pole_factor),
                         _spec("outer", args.outer_mp, args.outer_ts, args.pole_factor),
                         derivative=args.derivative)
    if args.json:
        json.dump(res, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    rows = [("", "inner (motor angle)", "paper", "outer (ball position)", "paper")]
    i, o = res["inner"], res["outer"]
    pi, po = paper.INNER, paper.OUTER
    rows.append(("spec Mp / ts", f"{i['spec']['overshoot_pct']:g} % / {i['spec']['settling_time']:g} s", "5 % / 0.2 s",
                 f"{o['spec']['overshoot_pct']:g} % / {o['spec']['settling_time']:g} s", "5 % / 3.5 s"))
    rows.append(("plant", f"{i['plant']['b']:.6g}/(s^2+{i['plant']['a']:.6g}s)", "1796/(s^2+61.41s)",
                 f"-{o['plant']['b']:.6g}/s^2", "-1.75119/s^2"))
    for key, label in (("zeta", "zeta"), ("wn", "w_n [rad/s]")):
        rows.append((label, f"{i[key]:.5g}", f"{pi[key]:g}", f"{o[key]:.5g}", f"{po[key]:g}"))
    rows.append(("desired poly", _fmt_poly(i["poly"]), _fmt_poly(pi["poly"]), _fmt_poly(o["poly"]), _fmt_poly(po["poly"])))
    for key in ("kp", "ki", "kd"):
        rows.append((key.upper(), f"{i[key]:.5g}", f"{pi[key]:g}", f"{o[key]:.5g}", f"{po[key]:g}"))
    fp = lambda ps: ", ".join(f"{a:.4g}{b:+.4g}j" if b else f"{a:.4g}" for a, b in ps)  # noqa: E731
    rows.append(("closed-loop poles", fp(i["poles"]), "", fp(o["poles"]), ""))
    widths = [max(len(r[c]) for r in rows) for c in range(5)]
    for r in rows:
        print("  ".join(x.ljust(w) for x, w in zip(r, widths)).rstrip())
    a = res["outer_with_actual_inner"]
    print(f"\nball plant gain 5gd/(7L) = {res['plant_gain']:.6g} m/s^2/rad (paper eq. 21: 1.7519, eq. 34: 1.75119)")
    print(f"outer loop closed around the actual inner loop (derivative on {res['derivative']}): "
          f"{a['verdict']}, poles {fp(a['poles'])}")
    return 0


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
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(func=_cmd_design)

    for register in _EXTRA:
        register(sub)
    return ap


_EXTRA: list = []  # later command groups register themselves here (see _register_* below)


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        sys.stderr.write(f"ballplate: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("ballplate: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
