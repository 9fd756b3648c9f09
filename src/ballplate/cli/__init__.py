"""The ``ballplate`` command line: a thin layer over the Python API, one module per command group
(``cli.design``, ``cli.simulate``, ``cli.sweep``, ``cli.tune``, ``cli.analyze``, ``cli.calibrate``, ``cli.check``,
``cli.hmi``, ``cli.export``), each with its ``register(sub)`` (the arguments) and its commands (the
work and what they print; ``cli.show`` holds what several print, ``cli.args`` the shared argument
types).

Bad input anywhere ends in one line ``ballplate: error: <field>: <what is allowed>`` and exit code 2.
"""

from __future__ import annotations

import argparse
import errno
import signal
import sys

from .. import __version__
from ..errors import InputError
from . import analyze, calibrate, check, design, export, hmi, simulate, sweep, tune
from .args import Parser

__all__ = ["build_parser", "main"]

#: the command groups, in the order the help lists them
GROUPS = (simulate, sweep, design, tune, analyze, calibrate, check, hmi, export)


def build_parser() -> argparse.ArgumentParser:
    ap = Parser(prog="ballplate", description="Ball-balancing platform: model, design, simulate, validate.")
    ap.add_argument("--version", action="version", version=f"ballplate {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=Parser)
    design.register_params(sub)
    for group in GROUPS:
        group.register(sub)
    return ap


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
