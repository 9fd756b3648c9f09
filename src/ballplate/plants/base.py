"""What a plant is: the :class:`Plant` Protocol and the :class:`Measurement` it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from ..params import Params


@dataclass(frozen=True)
class Measurement:
    """What the controller may see, SI: the ball position as the sensor reports it (``Params.sensor``)
    and the motor angles (on the three-arm plate, ``plants.three_arm``: the plate's tilts α, β, and its
    arms' angles in ``angles``)."""
    x: float
    y: float
    theta_x: float
    theta_y: float
    angles: tuple[float, ...] = ()   # every actuator's angle, rad, where a plant has more than two


@runtime_checkable
class Plant(Protocol):
    """Everything the runner, the HMI and the validations use of a plant.

    Attributes
    ----------
    name : the registry name ('linear', 'nonlinear', 'multibody') or your own.
    kind : which compiled loop the runner may use ('linear', 'nonlinear', 'multibody'); any other
        value runs the generic loop, which calls only the methods below.
    timestep : the plant's own integration step (s) that a sample time must be a whole multiple
        of, or None when any sample time will do.
    params : the :class:`Params` it was built from.
    reset_keys : optional, the keys of ``reset``'s ``state`` the plant reads; where a plant names them,
        ``simulate`` refuses any other key (a start the plant would silently not take).
    """

    name: str
    params: Params

    @property
    def kind(self) -> str: ...

    @property
    def timestep(self) -> float | None: ...

    def reset(self, state: dict | None = None) -> Measurement:
        """Back to rest; ``state`` may set ``x``, ``y`` (m, plate axes), ``theta_x``, ``theta_y`` (rad)."""

    def step(self, volts, force, dt: float) -> Measurement:
        """Advance ``dt`` s holding the actuators' commands ``volts`` and a push ``force`` on the ball (N):
        the motors' voltages (V), or on RC servos (``[actuator] kind = "rc-servo"``) their angle commands
        (rad). A plant may also have ``motor_volts(commands)``: the motors' voltages now for these
        commands, which the generic loop then records."""

    def platform_angles(self) -> tuple[float, float]:
        """The universal joint's angles (α, β), rad."""

    def plate_position(self) -> tuple[float, float]:
        """The ball centre in the plate's axes, m (what decides whether it is on the plate)."""

    def ball_on_plate(self) -> bool:
        """False once the ball is off the plate or the plant's state has diverged."""

    def gap(self) -> float:
        """The ball's height above touching the plate, along the plate's normal, m (0 or a little below
        while it touches; positive in flight). NaN where a plant cannot tell."""

    def normal_force(self, volts, force, dt: float) -> float:
        """The plate's normal force on the ball now (N), with these inputs about to be held for ``dt``;
        at or below zero the ball is leaving the surface. NaN where a plant cannot tell."""
