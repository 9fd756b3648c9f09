"""The one registry of plant names that the CLI, scenarios, the batch API and the HMI all read."""

from __future__ import annotations

from ..errors import InputError
from ..params import Params
from .base import Plant


def _linear(p):
    from ..params import refuse_servo
    refuse_servo(p, "the linear plant", "its motor is the identified C23 of eq. (23)")
    from .compiled_plant import LinearPlant
    return LinearPlant(p)


def _nonlinear(p):
    if p.mechanism.kind == "three-arm":
        from .three_arm import ThreeArmPlant
        return ThreeArmPlant(p)
    from .compiled_plant import NonlinearPlant
    return NonlinearPlant(p)


def _multibody(p):
    if p.mechanism.kind == "three-arm":
        from .multibody_three_arm import ThreeArmMultibodyPlant
        return ThreeArmMultibodyPlant(p)
    from .multibody import MultibodyPlant
    return MultibodyPlant(p)


#: the registry: name -> (factory, one-line description)
PLANTS = {
    "linear": (_linear, "eq. (21)-(24) in the loop of Fig. 19, nothing saturates"),
    "nonlinear": (_nonlinear, "the derived mechanism (models.derivation), compiled"),
    "multibody": (_multibody, "the mechanism in MuJoCo (§IV-C)"),
}
#: plants the batch API runs compiled and in parallel
BATCH_PLANTS = ("linear", "nonlinear")
#: plants the HMI runs in real time (the linear plant has no plate edge, voltage limit or mechanism to show)
LIVE_PLANTS = ("nonlinear", "multibody")


def recording_multibody_plant(p: Params, fps: float):
    """The multibody plant of ``p``'s mechanism, keeping ``fps`` snapshots a second for a video."""
    if p.mechanism.kind == "three-arm":
        from .multibody_three_arm import ThreeArmMultibodyPlant
        return ThreeArmMultibodyPlant(p, capture_fps=fps)
    from .multibody import MultibodyPlant
    return MultibodyPlant(p, capture_fps=fps)


def check_plant_name(name, where: str = "--plant", allowed=None) -> str:
    """``name`` if it is a registered plant (or one of ``allowed``), else an :class:`InputError`."""
    allowed = tuple(allowed or PLANTS)
    if not isinstance(name, str) or name not in allowed:
        shown = repr(name) if len(repr(name)) <= 40 else repr(name)[:40] + "..."
        raise InputError(f"{where}: unknown plant {shown}; allowed: {', '.join(allowed)}")
    return name


def make_plant(name: str, params: Params | None = None) -> Plant:
    """A fresh plant by registry name."""
    from ..params import default_params
    check_plant_name(name)
    return PLANTS[name][0](params or default_params())
