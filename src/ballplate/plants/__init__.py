"""Plants behind one interface (:class:`Plant`): ``reset(state)`` and ``step(volts, force, dt)`` ->
:class:`Measurement`. The controller never knows which plant it drives.

- ``linear``: exactly the transfer functions (21)-(24) in the loop of Fig. 19.
- ``nonlinear``: the mechanism as derived in ``models.derivation`` (Kane's method): the ball rolling
  on the universal-joint plate (both axes, every coupling term), the two 3-D motor-link-coupler
  chains, rotors, armature circuits and the datasheet's friction -- compiled.
- ``multibody``: the mechanism in MuJoCo (§IV-C), ``plants.multibody``.
"""

from .base import Measurement, Plant
from .compiled import MAX_SUBSTEP
from .compiled_plant import LinearPlant, NonlinearPlant
from .registry import BATCH_PLANTS, PLANTS, check_plant_name, make_plant, recording_multibody_plant

__all__ = ["BATCH_PLANTS", "PLANTS", "MAX_SUBSTEP", "Measurement", "Plant", "LinearPlant", "NonlinearPlant",
           "check_plant_name", "make_plant", "recording_multibody_plant"]
