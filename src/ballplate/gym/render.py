"""``render_mode="rgb_array"``: the MuJoCo model of ``plants.multibody`` drawn offscreen (OSMesa where
there is no display: ``plants.multibody`` sets ``MUJOCO_GL=osmesa`` unless it is set), from the
videos' camera, the reference marked on the plate.

The MuJoCo plant is drawn as it is; the compiled plants' state is drawn on a model built from the
same parameters, posed at their motor angles, plate angles and ball position (``MultibodyPlant.pose``).
"""

from __future__ import annotations

import numpy as np


class Renderer:
    """Frames of one environment, (height, width, 3) uint8."""

    def __init__(self, params, width: int, height: int, plant=None):
        # mujoco as plants.multibody imports it: after it chose the offscreen GL (MUJOCO_GL), which
        # mujoco reads once, at its import (imported here first, it would look for a display)
        from ..plants.multibody import MultibodyPlant, mujoco
        from ..plants.video import camera
        self._own = plant is None
        self.plant = MultibodyPlant(params) if plant is None else plant
        self.plant.model.vis.quality.shadowsize = 0   # software OpenGL: twice as fast without shadows
        self.plant.model.light_castshadow[:] = 0
        self._renderer = mujoco.Renderer(self.plant.model, height=height, width=width)
        self._camera = camera()

    def frame(self, ref: tuple[float, float], pose=None) -> np.ndarray:
        """Draw the MuJoCo plant as it is, or (``pose``: θ, (α, β), ball plate position) the pose."""
        from ..plants.video import mark_reference
        if pose is not None:
            self.plant.pose(*pose)
        mark_reference(self.plant.model, *ref)
        self._renderer.update_scene(self.plant.data, camera=self._camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
