"""The host C toolchain the export is checked with: which compiler, which flags."""

from __future__ import annotations

import shutil

#: the arithmetic of an export: ``double`` throughout; ``float`` throughout (compensated sums where
#: small increments accumulate); ``mixed``: float interface and gains, the integrals and the LQR's
#: Kalman filter in double (software double on a single-precision FPU)
PRECISIONS = ("double", "float", "mixed")

#: what the generated code must compile under, warnings being errors (the SIL and the Makefile use these)
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")


def find_compiler() -> str | None:
    """The system C compiler (``cc``, else ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")
