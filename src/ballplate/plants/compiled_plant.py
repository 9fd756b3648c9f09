"""The compiled plants as objects (``plants.Plant``): the state of one run and the compiled functions
of ``plants.compiled`` (the same the fused and batch loops call) stepping it; what the runner's
generic loop, the HMI and the validations use."""

from __future__ import annotations

import numpy as np

from ..models.constants import plant_records
from ..params import default_params
from .base import Measurement
from .compiled import (
    LINEAR,
    NONLINEAR,
    NS,
    S_AIR,
    S_GAP,
    measure,
    motor_volts,
    normal_force,
    on_plate,
    plant_step,
    platform_angles,
    substeps,
)


class CompiledPlant:
    """A plant whose dynamics are the compiled functions of ``plants.compiled`` (shared with the fused and batch loops)."""

    kind_code: int = -1
    name = ""
    timestep = None  # any sample time: the integrator substeps it

    def __init__(self, params=None):
        self.params = params or default_params()
        self._rec = plant_records([self.params])
        self.record = self._rec[0]
        self.state = np.zeros(NS)
        self.t = 0.0

    @property
    def kind(self) -> str:
        return self.name

    @property
    def reset_keys(self) -> tuple[str, ...]:
        """What :meth:`reset` reads: the linear plant keeps the ball on the plate (no ``gap``)."""
        return ("x", "y", "theta_x", "theta_y") + (("gap",) if self.kind_code == NONLINEAR else ())

    def reset(self, state: dict | None = None):
        """Start from rest; ``state`` may set ``x``, ``y`` (m, plate axes), ``theta_x``, ``theta_y`` (rad),
        and ``gap`` (m: the ball held that high above the plate, let go at rest; nonlinear plant)."""
        self.state[:] = 0.0
        self.t = 0.0
        for key, idx in (("x", 0), ("y", 2), ("theta_x", 4), ("theta_y", 7)):
            if state and key in state:
                self.state[idx] = float(state[key])
        if state and float(state.get("gap", 0.0)) > 0.0 and self.kind_code == NONLINEAR:
            self.state[S_GAP] = float(state["gap"])
            self.state[S_AIR] = 1.0
        return self.measure()

    def n_sub(self, dt: float) -> int:
        return substeps(dt)

    def motor_volts(self, commands) -> tuple[float, float]:
        """The motors' voltages now for these inputs (V): the inputs, or an RC servo's drive for these
        angle commands (``plants.compiled.motor_volts``)."""
        if self.record["servo"] == 0.0:
            return float(commands[0]), float(commands[1])
        vx, vy = motor_volts(float(commands[0]), float(commands[1]), self.state[4], self.state[7], self.record)
        return float(vx), float(vy)

    def step(self, volts, force, dt: float):
        """Advance ``dt`` s with motor voltages ``volts`` (V), or on RC servos (``[actuator]``) their angle
        commands (rad), and the push ``force`` (N, plate axes) held."""
        plant_step(self.kind_code, self.state, float(volts[0]), float(volts[1]), float(force[0]),
                   float(force[1]), float(dt), self.n_sub(dt), self.record)
        self.t += dt
        return self.measure()

    def measure(self):
        x, y = measure(self.kind_code, self.state, self.record)
        return Measurement(float(x), float(y), float(self.state[4]), float(self.state[7]))

    def platform_angles(self) -> tuple[float, float]:
        a, b = platform_angles(self.kind_code, self.state, self.record)
        return float(a), float(b)

    def gap(self) -> float:
        """The ball's height above touching the plate, along its normal, m (0 while it rolls)."""
        return float(self.state[S_GAP])

    def plate_position(self) -> tuple[float, float]:
        return float(self.state[0]), float(self.state[2])

    def ball_on_plate(self) -> bool:
        return bool(on_plate(self.state, self.record))

    def normal_force(self, volts, force, dt: float) -> float:
        return float(normal_force(self.kind_code, self.state, float(volts[0]), float(volts[1]), float(force[0]),
                                  float(force[1]), float(dt), self.n_sub(dt), self.record))


class LinearPlant(CompiledPlant):
    """Eq. (21)-(24) in the loop of Fig. 19: X/θ = -5gd/(7L)/s², θ/V = 1796/(s(s + 61.41))."""
    kind_code = LINEAR
    name = "linear"


class NonlinearPlant(CompiledPlant):
    """The whole mechanism of ``models.derivation``: ball rolling on the universal-joint plate, both
    3-D linkages, rotors, armature circuits (eq. 8-11), the datasheet's friction (``models.friction``)."""
    kind_code = NONLINEAR
    name = "nonlinear"
