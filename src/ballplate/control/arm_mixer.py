"""The three-arm plate's command mixer: the plate tilt a law asks for, as the three servos' commands.

The law's outer loop commands the plate's tilt (α, β) (``sim.controllers._pid_three_arm``), latched
once per RC frame by ``control.servo_signal``; each new frame's tilt goes through the inverse
kinematics (``models.three_arm_kinematics``) to the arms' angles, which are rounded to the pulse
width's step (``actuator.command_step``) and held within the servo's travel, as a servo receives
them. What a three-arm rig's controller computes between its law and its servos.
"""

from __future__ import annotations

import math

import numpy as np

from ..models.three_arm_kinematics import inverse_kinematics
from ..models.three_arm_record import three_arm_record
from ..params import Params


class ArmMixer:
    """``commands(k, tilt_x, tilt_y)`` -> the three servos' commands (rad) at sample ``k`` of ``ts`` s."""

    def __init__(self, p: Params, ts: float):
        self.record = three_arm_record(p)[0]
        self.rate, self.ts = p.actuator.frame_rate, ts
        self.step, self.travel = p.actuator.command_step, p.actuator.travel
        self.frame = -1
        self.hold = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.frame = -1
        self.hold = (0.0, 0.0, 0.0)

    def _command(self, th: float) -> float:
        th = min(max(th, -self.travel), self.travel)
        return th if self.step <= 0.0 else self.step * math.floor(th / self.step + 0.5)

    def commands(self, k: int, tilt_x: float, tilt_y: float) -> tuple[float, float, float]:
        frame = math.floor(k * self.ts * self.rate + 1e-9)   # control.servo_signal's frames
        if frame != self.frame:
            self.frame = frame
            th = inverse_kinematics(float(tilt_x), float(tilt_y), self.record)
            if not np.all(np.isfinite(th)):   # past the rods' reach: the last frame's commands stay
                return self.hold
            self.hold = (self._command(float(th[0])), self._command(float(th[1])), self._command(float(th[2])))
        return self.hold
