"""argparse's side of the CLI: the parser that errs in one line, and the argument types shared by the
commands.
"""

from __future__ import annotations

import argparse

from ..errors import InputError


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other bad input
        self.exit(2, f"ballplate: error: {message}\n")


def float_arg(name):
    def conv(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected a number, got {text!r}") from None
        return v
    return conv


def law_arg(flag):
    """argparse type: a compiled law's name (a Python class is refused, saying why)."""
    def conv(text):
        from ..sim.controllers import check_controller_name
        try:
            return check_controller_name(text, flag)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return conv


def gains_arg(text: str):
    from ..design import Gains
    from ..params import check_number, limits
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
