"""ballplate: model, design, simulate, validate and operate a two-axis ball-balancing platform.

Implements "Control Design and Simulation of a Ball Balancing Platform System" in Python.
"""

import os as _os

__version__ = "0.1.0"

# MuJoCo picks its OpenGL platform when it is first imported: offscreen unless the user chose one
_os.environ.setdefault("MUJOCO_GL", "osmesa")

from .errors import InputError  # noqa: E402
from .params import Params, default_params, load_params, motor_preset  # noqa: E402

__all__ = ["InputError", "Params", "default_params", "load_params", "motor_preset", "__version__"]
