"""Whole rigs as parameter overrides: what ``examples/*.toml`` hold, for the code that needs them without
the repository's files (the report). A test checks each against its example file."""

from __future__ import annotations

import math

from .core import Params, default_params

#: Project Moab's three-arm plate (``examples/moab.toml``, where each value's source is written)
MOAB: dict[str, dict] = {
    "ball": {"radius": 0.02, "mass": 0.0027, "inertia_factor": 2.0 / 3.0},
    "platform": {"side": 0.225, "mass": 0.142, "thickness": 0.003, "pivot_depth": 0.009},
    "mechanism": {"kind": "three-arm", "attach_radius": 0.05, "arm_length": 0.035, "rod_length": 0.06,
                  "arm_mass": 0.005, "max_tilt": math.radians(22.0)},
    "actuator": {"preset": "MG996R"},
}


def moab_params(base: Params | None = None) -> Params:
    """``base`` (default the paper's) with Project Moab's three-arm plate (:data:`MOAB`)."""
    return (base or default_params()).with_overrides(MOAB)
