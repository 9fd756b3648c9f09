"""The named controllers, one interface: ``design_controller(name, p)`` -> a :class:`ControllerDesign`
whose ``records`` every loop (fused, batch, multibody, generic, HMI) runs through ``control.law``.

- ``paper``: the cascade PID of §IV-E exactly (inner loop on the paper's identified motor
  1796/(s(s+61.41)), outer loop on the ideal inner loop, set-point weight 1). Tests 1-6 keep it.
- ``pid``: the same pole placement with the inner loop designed on the motor *loaded by the
  platform* (identified from the nonlinear plant, ``sim.identify.loaded_motor_tf``), and a
  two-degree-of-freedom outer PID: set-point weight 0 on the P term (I-PD), so that a reference step
  sees the designed poles without the PID's zero; θ_ref within the motor-angle limit and its rate
  within :data:`PID_OUTER_RATE_LIMIT`, V within the supply, clamping anti-windup. Its outer spec leaves room for the real inner loop's lag: see
  :data:`PID_OUTER_SPEC`.
- ``lqr``: per axis a discrete LQR with integral action and a stationary Kalman filter on the
  derived mechanism linearised at the centre (``design.design_lqr_axis``); the filter also estimates
  the shaft torque (dry friction) and the voltage cancels it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, NoReturn

import control as ct
import numpy as np

from ..control import CascadeGains, ControllerOptions, controller_records, hardware, law
from ..control import lqr as lqr_law
from ..control import mpc as mpc_law
from ..design import Gains, KalmanNoise, LqrWeights, Spec, design_cascade, design_loop, design_lqr_axis
from ..design import mpc as mpc_design
from ..design.mpc import design_mpc_axis, mpc_limits
from ..errors import InputError
from ..params import Params, refuse_servo, short_text
from ..plants.linearise import axis_model, servo_axis_model, three_arm_axis_model
from .identify import loaded_motor_tf

# The inner spec of `pid`: Coulomb friction is a dead zone of V_f = R·T_f/K_t (0.43 V here) in the
# inner loop's voltage, so the motor stops up to V_f/K_P short of θ_ref and the outer integrator
# drives a limit cycle through it. On the loaded motor, 0.2 s gives K_P = 28 V/rad and the motor
# hunts 1.0° peak to peak at 2.5 Hz (test 1, nonlinear plant); 0.1 s gives K_P = 113 V/rad, 0.15°.
PID_INNER_SPEC = Spec(5.0, 0.1, 10.0)
# The outer loop of `pid`: poles placed for Mp 5 %, t_s 2.6 s on the ideal inner loop (the paper asks
# 3.5 s of it and the real inner loop's lag then costs it), and θ_ref's rate limited to 20 rad/s.
# Why the limit: a push gives the ball a velocity kick, K_D turns it into a θ_ref step, and the stiff
# inner loop whips the plate so hard that the ball loses contact; on the multibody plant, test 3 (the
# ball 75 mm out on both axes) then throws it off. A derivative filter (N = 60 rad/s) keeps the ball
# but slows every response (test 1's push peaks 16.6 mm); the rate limit acts only on such kicks:
# test 1's push peaks 15.4 mm, test 3 kept (multibody plant; 40 rad/s loses test 3, 8 rad/s gives 21 mm).
PID_OUTER_SPEC = Spec(5.0, 2.6, 10.0)
PID_OUTER_RATE_LIMIT = 20.0   # rad/s


@dataclass(frozen=True)
class ControllerDesign:
    """What a run needs of a controller: its law, gains or matrices, and how it was designed."""
    name: str
    law: str                                  # a law of control.law.LAWS ('cascade', 'lqr', a plug-in's)
    gains: CascadeGains | None = None         # cascade: outer and inner PID gains
    setpoint_weight: float = 1.0              # cascade: outer P on w·x_ref - x
    lqr: tuple | None = None                  # lqr: the x and y axes' design_lqr_axis dicts
    notes: dict = field(default_factory=dict)
    outer_filter_n: float | None = None       # cascade: the design's outer derivative filter, rad/s
    outer_rate_limit: float | None = None     # cascade: the limit of θ_ref's rate, rad/s
    #: the values of the law's own record fields a design sets (the LQR's matrices, a plug-in's gains):
    #: name -> number or array of the field's shape
    fields: dict = field(default_factory=dict)
    #: a design made for one sample time only (the LQR on RC servos: the RC frame's), which a run then takes
    sample_time: float | None = None
    #: on RC servos, the law's output is their command (rad; a design on the servos' own loop, the LQR's)
    #: rather than its motor-angle reference (the cascade's θ_ref)
    servo_command: bool = False

    @property
    def has_pid_gains(self) -> bool:
        """A cascade, whose outer PID gains a run, a tune or a sweep may set."""
        return self.gains is not None

    @property
    def pid_gains(self) -> CascadeGains:
        """The cascade's gains; a controller without them is refused in one line (callers that can meet
        one ask :attr:`has_pid_gains` first)."""
        if self.gains is None:
            refuse_pid_gains(self.name, "controller")
        return self.gains

    @property
    def keeps_limits(self) -> bool:
        """A law made from ``[mpc]`` (it reads the record's ``mpc_lim``): its limits the HMI sets live,
        its weights ``tune`` searches, its loop ``analyze`` reads as unconstrained."""
        return "mpc_lim" in {n for n, *_ in law.LAWS[self.law].fields}

    def options_for(self, options: ControllerOptions) -> ControllerOptions:
        """``options`` as a run of this design takes them: its own outer derivative filter where they name
        none, its own sample time where it has one (the LQR on RC servos: the RC frame's), and no path
        feedforward for a law that commands servos (the feedforward is in volts)."""
        if options.outer_filter_n is None and self.outer_filter_n is not None:
            options = replace(options, outer_filter_n=self.outer_filter_n)
        if self.sample_time is not None and options.sample_time != self.sample_time:
            options = replace(options, sample_time=self.sample_time)
        if self.servo_command and options.feedforward:
            options = replace(options, feedforward=False)   # a path's feedforward is in volts: none here
        return options

    def records(self, options: ControllerOptions, p: Params, n: int = 1) -> np.ndarray:
        """``n`` records of ``control.law.CONTROLLER_DTYPE`` for this controller."""
        servo = p.actuator.kind == "rc-servo"
        if servo and not (self.servo_command or law.LAWS[self.law].motor_angle_reference):
            refuse_servo(p, f"the law {self.law}", "its output is a voltage, not a motor-angle reference")
        if self.servo_command and not servo:
            raise InputError(f"controller: the {self.name} design commands RC servos; this rig's actuator.kind is "
                             f"{p.actuator.kind}")
        options = self.options_for(options)
        g = self.gains or CascadeGains(Gains(0.0, 0.0, 0.0), Gains(0.0, 0.0, 0.0))
        rec = controller_records([(g, self.options_for(options))] * n, p)
        rec["outer_setpoint_weight"] = self.setpoint_weight
        rec["outer_rate_limit"] = self.outer_rate_limit or 0.0
        hardware.fill(rec, p)     # the sensors and the driver of p (ideal by default)
        rec["law"] = law.code(self.law)
        for name, v in self.fields.items():
            rec[name] = v
        if self.servo_command:
            rec["hw_servo"] = hardware.SERVO_FROM_OUTPUT
            # the law's output limit: here a command, rad (on the three-arm plate the tilt's)
            rec["max_voltage"] = p.mechanism.max_tilt if p.mechanism.kind == "three-arm" else p.linkage.max_motor_angle
        return rec

    def with_outer_gains(self, g: Gains) -> "ControllerDesign":
        if not self.has_pid_gains:
            refuse_pid_gains(self.name, "gains")
        return replace(self, gains=CascadeGains(g, self.pid_gains.inner))

    def describe(self) -> dict:
        """JSON-ready: the law, gains or the closed-loop poles, the design notes."""
        d = {"name": self.name, "law": self.law, **self.notes}
        if self.gains is not None:
            d["outer"] = dict(zip(("kp", "ki", "kd"), self.gains.outer.as_tuple()))
            d["inner"] = dict(zip(("kp", "ki", "kd"), self.gains.inner.as_tuple()))
            d["setpoint_weight"] = self.setpoint_weight
            d["outer_filter_n"] = self.outer_filter_n
            d["outer_rate_limit"] = self.outer_rate_limit
        if self.fields and self.lqr is None and self.gains is None:   # another law's numbers, as set
            d["fields"] = {k: (np.asarray(v).tolist() if np.ndim(v) else float(v)) for k, v in self.fields.items()}
        if self.lqr is not None:
            d["axes"] = {ax: {"k": a["k"].tolist(), "poles_s": _s_plane(a["poles"], a["ts"]),
                              "observer_poles_s": _s_plane(a["observer_poles"], a["ts"])}
                         for ax, a in zip("xy", self.lqr)}
        return d


def _s_plane(z, ts: float) -> list:
    """z-plane poles as s = ln(z)/T_s, [re, im] rad/s (easier to read against the PID's)."""
    s = np.log(np.asarray(z, dtype=complex)) / ts
    return [[float(v.real), float(v.imag)] for v in np.sort_complex(s)]


def _paper(p: Params, options: ControllerOptions) -> ControllerDesign:
    refuse_servo(p, "the paper controller", "its §IV-E gains are the C23 rig's")
    return ControllerDesign("paper", "cascade", CascadeGains.designed(p), 1.0,
                            notes={"inner_plant": f"{p.identified_motor.gain:g}/(s (s + {p.identified_motor.pole:g})) "
                                                  "(the identified motor, eq. 23)", "outer_spec": "Mp 5 %, ts 3.5 s"})


def _pid(p: Params, options: ControllerOptions) -> ControllerDesign:
    if p.mechanism.kind == "three-arm":
        return _pid_three_arm(p)
    if p.actuator.kind == "rc-servo":
        return _pid_servo(p)
    k, pole, fit = loaded_motor_tf(p)
    inner = design_loop(ct.tf([k], [1.0, pole, 0.0]), PID_INNER_SPEC).gains
    outer = design_cascade(p, outer=PID_OUTER_SPEC)["outer"]
    return ControllerDesign("pid", "cascade", CascadeGains(Gains(outer["kp"], outer["ki"], outer["kd"]), inner), 0.0,
                            notes={"inner_plant": f"{k:.4g}/(s (s + {pole:.4g})) (the motor loaded by the platform, "
                                                  f"identified from the nonlinear plant, fit {fit:.1f} %)",
                                   "inner_spec": f"Mp {PID_INNER_SPEC.overshoot_pct:g} %, ts {PID_INNER_SPEC.settling_time:g} s",
                                   "outer_spec": f"Mp {PID_OUTER_SPEC.overshoot_pct:g} %, ts "
                                                 f"{PID_OUTER_SPEC.settling_time:g} s on the ideal inner loop"},
                            outer_rate_limit=PID_OUTER_RATE_LIMIT)


def _pid_servo(p: Params) -> ControllerDesign:
    """``pid`` on RC servos: the inner loop is each servo's own (``models.servo``: its proportional drive
    of supply / proportional band, inside the plant at 1 kHz), which follows θ_ref within tens of
    milliseconds; the outer loop is ``pid``'s, placed on the ideal inner loop, its output θ_ref the
    servos' command (``control.servo_signal``). The record's inner gains state the servo's drive; the
    law's inner PID is not what drives the motor here."""
    servo_kp = p.motor.supply_voltage / p.actuator.proportional_band
    outer = design_cascade(p, outer=PID_OUTER_SPEC)["outer"]
    return ControllerDesign("pid", "cascade", CascadeGains(Gains(outer["kp"], outer["ki"], outer["kd"]),
                                                           Gains(servo_kp, 0.0, 0.0)), 0.0,
                            notes={"inner_plant": f"the RC servo's own loop ({p.motor.name}): {servo_kp:.4g} V/rad, "
                                                  "inside the plant (models.servo)",
                                   "outer_spec": f"Mp {PID_OUTER_SPEC.overshoot_pct:g} %, ts "
                                                 f"{PID_OUTER_SPEC.settling_time:g} s on the ideal inner loop",
                                   "command": f"theta_ref, sent at {p.actuator.frame_rate:g} Hz (control.servo_signal)"},
                            outer_rate_limit=PID_OUTER_RATE_LIMIT)


THREE_ARM_TILT_RATE = math.radians(300.0)   # rad/s: Project Moab's plate (15 deg in 3/60 s)


def _pid_three_arm(p: Params) -> ControllerDesign:
    """``pid`` on the three-arm plate: the outer loop of ``pid``'s specification placed on the ball's own
    model ẍ = -(g/(1 + k))·α (``models.three_arm``: the ball on the tilted plate, the tilt the input),
    its output the plate's tilt reference, within ``mechanism.max_tilt`` and Moab's 300 deg/s; the
    servos' commands are that tilt's inverse kinematics (``control.arm_mixer``), each servo's own loop
    the inner loop. The law's inner PID is not what drives the motors here."""
    b = p.environment.gravity / (1.0 + p.ball.inertia_factor)
    outer = design_loop(ct.tf([-b], [1.0, 0.0, 0.0]), PID_OUTER_SPEC).gains
    servo_kp = p.motor.supply_voltage / p.actuator.proportional_band
    lim = p.mechanism.max_tilt
    return ControllerDesign("pid", "cascade", CascadeGains(outer, Gains(servo_kp, 0.0, 0.0)), 0.0,
                            notes={"plant": f"ball on the plate: -{b:.4g}/s^2 per rad of tilt (g/(1 + k), k = "
                                            f"{p.ball.inertia_factor:.4g})",
                                   "inner_plant": f"the three RC servos' own loops ({p.motor.name}): {servo_kp:.4g} V/rad "
                                                  "each, inside the plant (models.servo); the outer loop's output is "
                                                  "the plate's tilt",
                                   "outer_spec": f"Mp {PID_OUTER_SPEC.overshoot_pct:g} %, ts "
                                                 f"{PID_OUTER_SPEC.settling_time:g} s on an ideal tilt",
                                   "command": f"the plate's tilt (within {math.degrees(lim):g} deg) -> three arm "
                                              f"angles (inverse kinematics), sent at {p.actuator.frame_rate:g} Hz"},
                            outer_rate_limit=THREE_ARM_TILT_RATE,
                            # the law's θ_ref is the tilt here (its frames: control.hardware's servo fields)
                            fields={"max_motor_angle": lim})


def _mpc(p: Params, options: ControllerOptions, noise: KalmanNoise = KalmanNoise()) -> ControllerDesign:
    refuse_servo(p, "the mpc controller", "its model's input is the motor voltage")
    ts = options.sample_time
    lim = mpc_limits(p)
    axes = [design_mpc_axis(axis_model(p, axis=axis), ts, p, noise) for axis in ("x", "y")]
    m = p.mpc
    pen = np.full(mpc_law.NQ, m.soft_penalty)
    pen[mpc_design.Q_VOLT] *= mpc_design.VOLT_PENALTY
    per_axis = {"mpc_ad": [d["ad"] for d in axes], "mpc_bd": [d["bd"] for d in axes], "mpc_cm": [d["cm"] for d in axes],
              "mpc_m": [d["m"] for d in axes], "mpc_kxi": [d["k_xi"] for d in axes],
              "mpc_xss": [d["xss"] for d in axes], "mpc_uss": [d["uss"] for d in axes],
              "mpc_phi": [d["phi_m"] for d in axes], "mpc_sc": [d["s_c"] for d in axes],
              "mpc_sr": [d["s_r"] for d in axes], "mpc_phi1": [d["phi"] for d in axes],
              "mpc_sc1": [d["b"] for d in axes], "mpc_sr1": [d["e_r"] for d in axes]}
    fields: dict[str, Any] = {k: np.stack([np.asarray(v, dtype=float) for v in vs]) for k, vs in per_axis.items()}
    fields.update({"mpc_lim": mpc_design.limit_field(lim),
                   "mpc_w1": pen, "mpc_w2": pen.copy(), "mpc_block": m.block, "mpc_every": m.solve_every, "mpc_nc": m.horizon,
                   "mpc_np": m.constraint_horizon, "mpc_iters": m.iterations})
    block_s = m.block * ts
    return ControllerDesign("mpc", "mpc", None, 0.0, tuple(axes), fields=fields,
                            notes={"model": "the derived mechanism linearised at the centre (plants.linearise), "
                                            "the LQR of [mpc]'s weights wherever no limit binds",
                                   "block_s": block_s, "horizon_s": m.horizon * block_s,
                                   "constraint_horizon_s": m.constraint_horizon * block_s,
                                   "limits": {"motor_angle_deg": math.degrees(lim["theta_limit"]), "bound_by": lim["theta_by"],
                                              "predicted_motor_angle_deg": math.degrees(lim["theta"]),
                                              "motor_speed_deg_s": math.degrees(lim["theta_rate"]),
                                              "tilt_deg": m.tilt_limit_deg, "tilt_rate_deg_s": m.tilt_rate_limit_deg_s,
                                              "ball_m": lim["ball"], "voltage_v": lim["voltage"]},
                                   "kalman_noise": {k: getattr(noise, k) for k in noise.__dataclass_fields__}})


def _lqr_axes(models: list, ts: float, weights: LqrWeights, noise: KalmanNoise) -> tuple[list[dict], dict]:
    """The x and y axes' ``design_lqr_axis`` on their models, and the law's record fields from them: per
    field the two axes' matrices (``control.lqr.FIELDS``: ``lqr_ad`` is ``d["ad"]``, ...)."""
    axes = []
    for model in models:
        d = design_lqr_axis(model, ts, weights, noise)
        d["ts"] = ts
        axes.append(d)
    return axes, {name: np.stack([d[name[len("lqr_"):]] for d in axes]) for name, *_ in lqr_law.FIELDS}


def _lqr_servo(p: Params, weights: LqrWeights, noise: KalmanNoise) -> ControllerDesign:
    """``lqr`` on RC servos: the same design on the mechanism with each servo's own loop closed
    (``plants.linearise.servo_axis_model``: its input the command, rad), sampled once per RC frame (the
    command is held a frame: a faster law's estimate would assume inputs the servo never got). The input's
    Bryson weight is the outer loop's limit on the command, as the voltage's is the supply."""
    ts = 1.0 / p.actuator.frame_rate
    if ts > 0.05:
        raise InputError(f"actuator.frame_rate: the lqr controller samples once per RC frame, at most 0.05 s; "
                         f"give 20 Hz or more, got {p.actuator.frame_rate:g} Hz")
    three = p.mechanism.kind == "three-arm"
    w = replace(weights, voltage=p.mechanism.max_tilt if three else p.linkage.max_motor_angle)
    axis_of = three_arm_axis_model if three else servo_axis_model
    axes, fields = _lqr_axes([axis_of(p, axis=a) for a in ("x", "y")], ts, w, noise)
    return ControllerDesign("lqr", "lqr", None, 0.0, tuple(axes), fields=fields, sample_time=ts, servo_command=True,
                            notes={"model": ("the three-arm plate linearised at the centre with the servos' loops closed "
                                             "on the linearised mixer (plants.linearise.three_arm_axis_model); input: "
                                             "the tilt command") if three else
                                            ("the derived mechanism linearised at the centre with each RC servo's own "
                                             "loop closed (plants.linearise.servo_axis_model); input: the command"),
                                   "sample_time_s": ts,
                                   "weights": {k: getattr(w, k) for k in w.__dataclass_fields__},
                                   "kalman_noise": {k: getattr(noise, k) for k in noise.__dataclass_fields__}})


def _lqr(p: Params, options: ControllerOptions, weights: LqrWeights = LqrWeights(),
         noise: KalmanNoise = KalmanNoise()) -> ControllerDesign:
    if p.actuator.kind == "rc-servo":
        return _lqr_servo(p, weights, noise)
    axes, fields = _lqr_axes([axis_model(p, axis=a) for a in ("x", "y")], options.sample_time, weights, noise)
    # the reference enters through the integral alone (weight 0): with the defaults a 50 mm step then
    # settles in 2.2 s without overshoot; at weight 1 the same gains overshoot 16 % (test 1, nonlinear)
    return ControllerDesign("lqr", "lqr", None, 0.0, tuple(axes), fields=fields,
                            notes={"model": "the derived mechanism linearised at the centre (plants.linearise)",
                                   "weights": {k: getattr(weights, k) for k in weights.__dataclass_fields__},
                                   "kalman_noise": {k: getattr(noise, k) for k in noise.__dataclass_fields__}})


CONTROLLERS = {
    "paper": ("the cascade PID of §IV-E exactly (the paper's gains; tests 1-6 use it)", _paper),
    "pid": ("the same pole placement on the motor loaded by the platform, 2-DOF (set-point weight 0), "
            "anti-windup", _pid),
    "lqr": ("LQR with integral action and a Kalman filter on the linearised mechanism", _lqr),
    "mpc": ("constrained MPC: that LQR plus the least correction keeping motor angle, tilt rate, ball and voltage "
            "within [mpc]'s limits", _mpc),
}
# the plug-in laws' named controllers (control.law: by entry point or $BALLPLATE_LAWS)
for _lw in law.LAWS.values():
    for _name, _entry in _lw.controllers.items():
        if _name in CONTROLLERS:
            raise InputError(f"{law.ENV}: the law {_lw.name} names a controller {_name!r} that exists already")
        CONTROLLERS[_name] = _entry
CONTROLLER_NAMES = tuple(CONTROLLERS)
#: the named controllers whose design is a cascade of PIDs (outer gains may be given, tuned, swept)
WITH_PID_GAINS = ("paper", "pid")


def has_pid_gains(name: str) -> bool:
    """Whether the named controller takes outer PID gains (the registry's answer; no design is made)."""
    return name in WITH_PID_GAINS


def refuse_pid_gains(name: str, where: str, what: str = "no PID gains") -> NoReturn:
    """The one-line refusal of gains for a controller without them (``where``: the field or flag)."""
    raise InputError(f"{where}: the {name} controller has {what} (choose {' or '.join(WITH_PID_GAINS)})")


def check_controller_name(name, where: str = "controller") -> str:
    """A compiled law's name, or an InputError (one that says why for a Python class, ``module:Class``:
    the batch, tune, sweep, the HMI and ``export c`` run compiled laws only)."""
    if isinstance(name, str) and ":" in name:
        raise InputError(f"{where}: {short_text(name)} is a Python controller; this runs compiled laws only "
                         f"({', '.join(CONTROLLERS)}): use `ballplate simulate --controller MODULE:CLASS` or the "
                         "API's simulate() for your own class")
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise InputError(f"{where}: must be one of {', '.join(CONTROLLERS)}, got {short_text(name)}")
    return name


def design_controller(name: str, p: Params, options: ControllerOptions | None = None, *,
                      outer_gains: Gains | None = None) -> ControllerDesign:
    """The named controller designed for ``p`` (and the sample time in ``options``); ``outer_gains``
    replaces a cascade's outer gains (an InputError for the LQR)."""
    check_controller_name(name)
    d = CONTROLLERS[name][1](p, options or ControllerOptions())
    return d.with_outer_gains(outer_gains) if outer_gains is not None else d
