"""The host C toolchain the export is checked with: which compiler, which flags."""

from __future__ import annotations

import shutil

#: what the generated code must compile under, warnings being errors (the SIL and the Makefile use these)
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")


def find_compiler() -> str | None:
    """The system C compiler (``cc``, else ``gcc``), or None."""
    return shutil.which("cc") or shutil.which("gcc")
