"""The three-arm plate's command mixer: the plate tilt a law asks for, as the three servos' commands.

The law's outer loop commands the plate's tilt (α, β) (``sim.controllers._pid_three_arm``), latched
once per RC frame by ``control.servo_signal``; each new frame's tilt goes through the inverse
kinematics (``models.three_arm_kinematics``) to the arms' angles, which are rounded to the pulse
width's step (``actuator.command_step``) and held within the servo's travel, as a servo receives
them. What a three-arm rig's controller computes between its law and its servos.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import jit  # noqa: F401 - its kernel cache (stamped by what each kernel imports) before any njit
from ..models.three_arm_kinematics import inverse_kinematics
from ..models.three_arm_record import three_arm_record
from ..params import Params

#: a mixer's settings, per run (:func:`mixer_settings`): the RC frame rate (Hz), the command's step
#: (rad; 0: none) and the servo's travel (rad)
MIX_RATE, MIX_STEP, MIX_TRAVEL = range(3)
#: a mixer's memory (:func:`new_hold`): the frame last latched, then the three commands it latched
HOLD_FRAME = 0


def mixer_settings(p: Params) -> np.ndarray:
    """The mixer's settings of ``p`` (:data:`MIX_RATE` ...), SI."""
    return np.array([p.actuator.frame_rate, p.actuator.command_step, p.actuator.travel])


@nb.njit(cache=True)
def new_hold():
    """A mixer's memory before its first frame: no frame latched, the commands 0 (compiled: the batch's
    runs make theirs)."""
    hold = np.zeros(4)
    hold[HOLD_FRAME] = -1.0
    return hold


# plain IEEE arithmetic (no fastmath): the frame's floor and the rounding to the command's step are
# decisions, the same whoever calls (the Python loop's mixer, the compiled batch)
@nb.njit(cache=True)
def _command(th, step, travel):
    th = min(max(th, -travel), travel)
    return th if step <= 0.0 else step * math.floor(th / step + 0.5)


@nb.njit(cache=True)
def mix(k, ts, mx, tilt_x, tilt_y, rec, hold):
    """The three servos' commands (rad) at sample ``k`` of ``ts`` s for the law's tilt (α, β), rad: a new
    RC frame (``control.servo_signal``'s frames) latches the tilt's inverse kinematics, held within the
    travel and rounded to the command's step, into ``hold`` (:func:`new_hold`); between frames, and past
    the rods' reach (NaN angles), the last frame's commands stay. ``mx``: :func:`mixer_settings`; ``rec``:
    a three-arm record."""
    frame = math.floor(k * ts * mx[MIX_RATE] + 1e-9)
    if frame != hold[HOLD_FRAME]:
        hold[HOLD_FRAME] = frame
        th1, th2, th3 = inverse_kinematics(tilt_x, tilt_y, rec)
        if math.isfinite(th1) and math.isfinite(th2) and math.isfinite(th3):
            step, travel = mx[MIX_STEP], mx[MIX_TRAVEL]
            hold[1], hold[2], hold[3] = _command(th1, step, travel), _command(th2, step, travel), _command(th3, step, travel)
    return hold[1], hold[2], hold[3]


@nb.njit(cache=True)
def mix_held(k, ts, mx, tilt_x, tilt_y, recs, hold):
    """:func:`mix` on ``recs[0]`` (a plain array of one three-arm record): the call from Python, where
    numba takes an array faster than a record."""
    return mix(k, ts, mx, tilt_x, tilt_y, recs[0], hold)


class ArmMixer:
    """``commands(k, tilt_x, tilt_y)`` -> the three servos' commands (rad) at sample ``k`` of ``ts`` s
    (:func:`mix`, as the compiled batch runs it)."""

    def __init__(self, p: Params, ts: float):
        self.records = np.asarray(three_arm_record(p)).view(np.ndarray)
        self.settings, self.ts = mixer_settings(p), float(ts)
        self.hold = new_hold()

    def reset(self) -> None:
        self.hold = new_hold()

    def commands(self, k: int, tilt_x: float, tilt_y: float) -> tuple[float, float, float]:
        c = mix_held(int(k), self.ts, self.settings, float(tilt_x), float(tilt_y), self.records, self.hold)
        return float(c[0]), float(c[1]), float(c[2])
