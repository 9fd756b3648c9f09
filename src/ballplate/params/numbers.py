"""The parameters' field declaration: each number with its unit, its meaning and its allowed range,
read by the validation (``params.checks``) and written into ``ballplate params``' commented file."""

from __future__ import annotations

from dataclasses import field
from typing import Any


def number_field(unit: str, doc: str, *, positive: bool = True, minimum: float | None = None,
                 maximum: float | None = None, **kw) -> Any:
    """A dataclass field holding one number in ``unit``; ``positive``/``minimum``/``maximum`` are what
    the validation allows (checked at the door: TOML, overrides, API)."""
    return field(metadata={"unit": unit, "doc": doc, "positive": positive, "min": minimum,
                           "max": maximum}, **kw)
