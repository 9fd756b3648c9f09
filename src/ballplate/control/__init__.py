"""The cascade PID of Fig. 19/22, per axis, for both axes (§IV-E, §IV-F).

Outer: ball position -> motor-angle reference; inner: motor angle -> voltage. Sign convention:
X/θ = -5gd/(7L)/s² is negative (eq. 6), so θ_ref = -PID_outer(x_ref - x); a ball short of its
reference (x < x_ref) asks for θ < 0, which tilts the plate so that ẍ = -bθ > 0.

Derivative placement: ``measurement`` (default) or ``error``. On the measurement, a reference step
gives no derivative kick, and the closed loop keeps the poles of the design without the PID's zeros
K_D s² + K_P s + K_I. With the tuned gains of test 4 (16.49, 0, 6.5) the ideal loop's poles are real
(-3.82, -7.57): with the derivative on the measurement there is no zero, so no overshoot, as the
paper reports (Fig. 32); on the error, the zero at -K_P/K_D = -2.54 lies right of both poles and
overshoots anyway. That is why the measurement placement is the default; ``error`` is kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..design import Gains, design_cascade
from ..errors import InputError
from ..params import Params, check_number, default_params
from ..sim import kernel as K

DERIVATIVES = ("measurement", "error")


@dataclass(frozen=True)
class ControllerOptions:
    """PID options shared by all four loops.

    derivative : 'measurement' or 'error'.
    filter_n : derivative filter N of the inner (motor) loops, rad/s (None: the ideal derivative of
        §IV-F).
    outer_filter_n : derivative filter N of the outer (ball) loops, rad/s (None: ideal).
    sample_time : controller period, s (the plant is integrated between samples, inputs held).
    saturate : clip the voltage to ±supply and θ_ref to ±max motor angle, with anti-windup.
    """
    derivative: str = "measurement"
    filter_n: float | None = None
    outer_filter_n: float | None = None
    sample_time: float = 1e-3
    saturate: bool = True

    def __post_init__(self):
        if self.derivative not in DERIVATIVES:
            raise InputError(f"derivative: must be one of {', '.join(DERIVATIVES)}, got {self.derivative!r}")
        for name in ("filter_n", "outer_filter_n"):
            if getattr(self, name) is not None:
                check_number(name, getattr(self, name), unit="rad/s")
        check_number("sample_time", self.sample_time, unit="s", maximum=0.05)
        if not isinstance(self.saturate, bool):
            raise InputError(f"saturate: expected true or false, got {self.saturate!r}")


@dataclass(frozen=True)
class CascadeGains:
    outer: Gains
    inner: Gains

    @classmethod
    def designed(cls, p: Params | None = None) -> "CascadeGains":
        """The gains of §IV-E (pole placement with the paper's specs)."""
        d = design_cascade(p)
        return cls(Gains(d["outer"]["kp"], d["outer"]["ki"], d["outer"]["kd"]),
                   Gains(d["inner"]["kp"], d["inner"]["ki"], d["inner"]["kd"]))


def pack_controller_params(g: CascadeGains, opts: ControllerOptions, p: Params) -> np.ndarray:
    cp = np.zeros(K.NCP)
    cp[K.C_KPO], cp[K.C_KIO], cp[K.C_KDO] = g.outer.as_tuple()
    cp[K.C_KPI], cp[K.C_KII], cp[K.C_KDI] = g.inner.as_tuple()
    cp[K.C_DMEAS] = 1.0 if opts.derivative == "measurement" else 0.0
    cp[K.C_N] = opts.filter_n or 0.0
    cp[K.C_NO] = opts.outer_filter_n or 0.0
    cp[K.C_TS] = opts.sample_time
    cp[K.C_SAT] = 1.0 if opts.saturate else 0.0
    cp[K.C_THMAX] = p.linkage.max_motor_angle
    cp[K.C_VMAX] = p.motor.supply_voltage
    return cp


@dataclass
class CascadeController:
    """Both axes' cascade, sampled every ``options.sample_time``; the compiled ``cascade_step`` inside."""
    gains: CascadeGains
    options: ControllerOptions = field(default_factory=ControllerOptions)
    params: Params = field(default_factory=default_params)

    def __post_init__(self):
        self.cp = pack_controller_params(self.gains, self.options, self.params)
        self.cs = np.zeros(K.NCS)
        self._out = np.zeros(4)

    def set_outer_gains(self, g: Gains) -> None:
        """Change the outer gains on the fly (the HMI knobs); integrator state is kept."""
        self.gains = CascadeGains(g, self.gains.inner)
        self.cp[K.C_KPO], self.cp[K.C_KIO], self.cp[K.C_KDO] = g.as_tuple()

    def reset(self, m) -> None:
        K.controller_reset(self.cs, self.cp, m.x, m.y, m.theta_x, m.theta_y)

    def step(self, m, x_ref: float, y_ref: float) -> np.ndarray:
        """[V_x, V_y, θref_x, θref_y] for measurement ``m`` and the references (m)."""
        K.cascade_step(self.cs, self.cp, m.x, m.y, m.theta_x, m.theta_y, x_ref, y_ref, self._out)
        return self._out.copy()
