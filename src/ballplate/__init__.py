"""ballplate: model, design, simulate, validate and operate a two-axis ball-balancing platform.

Implements "Control Design and Simulation of a Ball Balancing Platform System" in Python.
"""

import os as _os

__version__ = "0.1.0"


def _wide_simd() -> None:
    """Let numba's LLVM use 512-bit vectors where the processor has AVX-512.

    LLVM prefers 256-bit vectors on AVX-512 processors by default. The batch's lockstep plant
    (``plants.lanes``) is SIMD code over runs: 8 lanes instead of 4 make the 10,000-run batch about
    1.25x faster (measured on a Sapphire Rapids core). Left alone when the user sets
    ``NUMBA_CPU_FEATURES`` (or ``BALLPLATE_SIMD=256``), when numba was imported before us (its
    configuration is read then), or on processors without AVX-512.
    """
    import sys
    if "NUMBA_CPU_FEATURES" in _os.environ or _os.environ.get("BALLPLATE_SIMD") == "256" or "numba" in sys.modules:
        return
    try:
        import llvmlite.binding as ll
        features = ll.get_host_cpu_features()
    except Exception:  # noqa: BLE001 - no feature list: numba's own default stands
        return
    if features.get("avx512f"):
        _os.environ["NUMBA_CPU_FEATURES"] = features.flatten() + ",-prefer-256-bit"


_wide_simd()

from .errors import InputError  # noqa: E402
from .params import Params, default_params, load_params, motor_preset  # noqa: E402

#: the public API beyond the parameters: name -> the module that defines it. They load on first use
#: (``ballplate.simulate`` imports the simulation then), so that ``import ballplate`` and the CLI's
#: start stay light (numba, MuJoCo and python-control load with what needs them).
#: (``tune`` and ``analyze`` are not among them: those names are the subpackages ``ballplate.tune`` and
#: ``ballplate.analyze``, which an import of either would put in their place: ``ballplate.tune.tune``.)
_LAZY = {
    "Scenario": "sim.scenario", "load_scenario": "sim.scenario", "list_scenarios": "sim.scenario",
    "simulate": "sim.runner", "batch_simulate": "sim.runner", "SimResult": "sim.runner",
    "design_controller": "sim.controllers", "ControllerDesign": "sim.controllers",
    "CONTROLLER_NAMES": "sim.controllers",
    "ControllerOptions": "control.cascade", "CascadeGains": "control.cascade",
    "Gains": "design", "Spec": "design", "design_cascade": "design",
    "make_plant": "plants.registry", "PLANTS": "plants.registry",
    "identify_motor": "sim.identify", "validate_plant": "validate",
    "run_sweep": "sweep.core", "export_c": "export.ccode", "run_sil": "export.sil",
    "BallPlateEnv": "gym.env", "evaluate_policy": "gym.policy", "reproduce": "report.reproduce",
    "run_bench": "bench",
}

__all__ = ["InputError", "Params", "default_params", "load_params", "motor_preset", "__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        from importlib import import_module
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value     # once: later lookups are plain attributes
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
