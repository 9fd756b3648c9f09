"""The cascade's loops as transfer functions, and what python-control says about them: margins,
closed-loop poles, root loci against each outer gain.

Loop structure (Fig. 19, 20, 22; sign convention of ``design``: the ball is written with +b):

- inner loop: L_in(s) = C_in(s)·M(s), C_in = K_P + K_I/s + K_D s (the PID of eq. 29), M = θ/V (eq. 24,
  or the motor identified while it drives the platform);
- outer loop, ideal inner loop (Fig. 20, the design's assumption θ = θ_ref): L(s) = C_out(s)·b/s²
  (eq. 34);
- outer loop, actual inner loop: L(s) = C_out(s)·T_in(s)·b/s², T_in = θ/θ_ref of the closed inner loop.

Where the derivative acts changes the zeros from the reference, never the loop: with the derivative
on the measurement, u = (K_P + K_I/s)(r - y) - K_D s y, so y = P·u and the loop broken at the plant
input is still -C·P (the same 1 + C·P = 0, the same margins); only the numerator from r, (K_P s + K_I)
instead of (K_D s² + K_P s + K_I), differs. That numerator is the inner loop's T_in, though, so the
*inner* loop's derivative placement does change the plant the outer loop sees (``design.inner_closed_loop``).
A set-point weight β on the outer K_P (u = K_P(β r - y) + ...) likewise leaves the loop alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from ..design import Gains, inner_closed_loop, pid_tf
from ..errors import InputError
from ..models.ball import ball_plant_gain
from ..models.motor import identified_motor_tf
from ..params import Params

CONTROLLERS = ("paper", "pid")
GAIN_NAMES = ("kp", "ki", "kd")


@dataclass(frozen=True)
class LoopSpec:
    """One cascade to analyse: the gains, the motor θ/V the inner loop acts on, the ball gain b.

    ``inner_design_plant``: the motor tf the inner gains were designed on (information only: the
    nonlinear runs take ``outer``, ``inner``, the set-point weight and the filter as they are).
    ``outer_filter_n``: the outer derivative's filter N (rad/s; None: ideal), K_D·N s/(s + N).
    """
    outer: Gains
    inner: Gains
    inner_plant: ct.TransferFunction
    ball_gain: float
    derivative: str = "measurement"
    outer_setpoint_weight: float = 1.0
    inner_design_plant: ct.TransferFunction | None = None
    outer_filter_n: float | None = None
    controller: str = "paper"
    outer_rate_limit: float | None = None   # θ_ref's rate limit (rad/s): in the nonlinear runs only; the
    #                                         linear loops are the small-signal loop, which it leaves alone


def loop_spec(p: Params, controller: str = "paper", gains: Gains | None = None,
              inner_plant: ct.TransferFunction | None = None, *,
              loaded_motor: ct.TransferFunction | None = None) -> LoopSpec:
    """The cascade of a named controller of ``sim.controllers`` (outer gains ``gains`` instead of the
    design's, if given), with its set-point weight and outer derivative filter.

    - ``paper``: §IV-E's design on the paper's motor (eq. 24), outer on b/s² (eq. 34);
    - ``pid``: the inner loop designed on the motor identified while it drives the platform
      (``sim.identify.loaded_motor_tf``; ``loaded_motor`` is the tf analysed for it by default).

    ``inner_plant``: the motor the inner loop is analysed on (default: the one it was designed on).
    """
    from ..sim.controllers import design_controller
    if controller not in CONTROLLERS:
        raise InputError(f"controller: must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
    d = design_controller(controller, p, outer_gains=gains)
    b = ball_plant_gain(p)
    if controller == "paper":
        design_plant = identified_motor_tf(p)
    else:
        from ..sim.identify import loaded_motor_tf
        k, pole, _ = loaded_motor_tf(p)
        design_plant = ct.tf([k], [1.0, pole, 0.0])
    analysed = inner_plant if inner_plant is not None else (loaded_motor if (controller == "pid" and loaded_motor
                                                                             is not None) else design_plant)
    return LoopSpec(d.pid_gains.outer, d.pid_gains.inner, analysed, b, outer_setpoint_weight=d.setpoint_weight,
                    inner_design_plant=design_plant, outer_filter_n=d.outer_filter_n, controller=controller,
                    outer_rate_limit=d.outer_rate_limit)


def outer_derivative_tf(spec: LoopSpec) -> ct.TransferFunction:
    """s, or N s/(s + N) with the outer derivative filter (``control.pid``, backward Euler of it)."""
    n = spec.outer_filter_n
    return ct.tf([1.0, 0.0], [1.0]) if not n else ct.tf([n, 0.0], [1.0, n])


def outer_pid_tf(spec: LoopSpec, g: Gains | None = None) -> ct.TransferFunction:
    """C_out = K_P + K_I/s + K_D·D(s), D = ``outer_derivative_tf``."""
    g = g or spec.outer
    c = ct.tf([g.kp], [1.0]) + g.kd * outer_derivative_tf(spec)
    return c + ct.tf([g.ki], [1.0, 0.0]) if g.ki else c


# --- the loops ------------------------------------------------------------------------------------
def ball_tf(spec: LoopSpec) -> ct.TransferFunction:
    """b/s² (eq. 21/34, written with +b: see ``design``)."""
    return ct.tf([spec.ball_gain], [1.0, 0.0, 0.0])


def inner_loop_tf(spec: LoopSpec) -> ct.TransferFunction:
    """L_in = C_in·M (module docstring)."""
    return pid_tf(spec.inner) * spec.inner_plant


def outer_plant_tf(spec: LoopSpec, inner: str = "actual") -> ct.TransferFunction:
    """What the outer PID drives: b/s² (``inner='ideal'``, Fig. 20) or T_in·b/s² (``'actual'``)."""
    if inner == "ideal":
        return ball_tf(spec)
    if inner == "actual":
        return inner_closed_loop(spec.inner, spec.inner_plant, spec.derivative) * ball_tf(spec)
    raise InputError(f"inner: must be 'ideal' or 'actual', got {inner!r}")


def outer_loop_tf(spec: LoopSpec, inner: str = "actual") -> ct.TransferFunction:
    """L = C_out·P (module docstring)."""
    return outer_pid_tf(spec) * outer_plant_tf(spec, inner)


def closed_loop_poles(loop: ct.TransferFunction) -> np.ndarray:
    """Roots of 1 + L(s) = 0: the numerator plus the denominator of L (the same for either
    derivative placement, see the module docstring)."""
    return np.sort_complex(ct.poles(ct.feedback(loop, 1)))


def poles_list(poles) -> list:
    return [[float(z.real), float(z.imag)] for z in np.sort_complex(np.asarray(poles, dtype=complex))]


def _db(g: float) -> float:
    return 20.0 * math.log10(g) if math.isfinite(g) and g > 0 else math.inf


def stability_margins(loop: ct.TransferFunction, returnall: bool = False):
    """``control.stability_margins``, quiet where it compares NaNs (a loop without a phase crossover)."""
    with np.errstate(invalid="ignore"):
        return ct.stability_margins(loop, returnall=returnall)


def margins(loop: ct.TransferFunction) -> dict:
    """Gain margin (dB), phase margin (deg), delay margin (s), gain crossover (rad/s) by
    ``control.stability_margins``, with every crossover it finds.

    python-control's gain margin is the phase crossover whose margin is nearest 1 in log terms; a
    margin below 1 (negative dB) is a *reduction* margin: the loop is conditionally stable and goes
    unstable when its gain drops that much (an outer loop with K_I: L ~ 1/s³ at low frequency).
    Delay margin: a delay τ adds the lag ωτ, so at each gain crossover ω_i the loop goes unstable
    at τ_i = (PM_i mod 360°)/ω_i; the margin is the smallest τ_i (0 if the closed loop is unstable
    already, infinite without a crossover).
    """
    gm, pm, _, wpc, wgc, _ = stability_margins(loop)
    gms, pms, _, wpcs, wgcs, _ = stability_margins(loop, returnall=True)
    stable = bool(np.max(np.real(closed_loop_poles(loop))) < 0)
    taus = [math.radians(float(p) % 360.0) / float(w) for p, w in zip(pms, wgcs) if w > 0]
    delay = (min(taus) if taus else math.inf) if stable else 0.0
    return {"gain_margin_db": _db(float(gm)), "phase_margin_deg": float(pm) if len(pms) else math.inf,
            "delay_margin_s": delay, "crossover_rad_s": float(wgc) if len(wgcs) else math.nan,
            "phase_crossover_rad_s": float(wpc) if len(wpcs) else math.nan,
            "gain_margins_db": [_db(float(g)) for g in gms],
            "phase_crossovers_rad_s": [float(w) for w in wpcs],
            "phase_margins_deg": [float(p) for p in pms], "gain_crossovers_rad_s": [float(w) for w in wgcs],
            "closed_loop_stable": stable}


# --- root loci ------------------------------------------------------------------------------------
def gain_locus_tf(spec: LoopSpec, gain: str, inner: str = "actual") -> ct.TransferFunction:
    """G_k with 1 + L = 1 + K·G_k(s): the outer loop's characteristic equation as a root locus in the
    outer gain ``gain``, the other two held.

    C(s) = C_rest(s) + K·φ(s) with φ = 1 (K_P), 1/s (K_I), s or N s/(s + N) (K_D, filtered), so
    1 + C·P = (1 + C_rest·P)·(1 + K·φ·P/(1 + C_rest·P)): G_k = φ·P/(1 + C_rest·P).
    """
    if gain not in GAIN_NAMES:
        raise InputError(f"gain: must be one of {', '.join(GAIN_NAMES)}, got {gain!r}")
    plant = outer_plant_tf(spec, inner)
    rest = Gains(**{k: (0.0 if k == gain else getattr(spec.outer, k)) for k in GAIN_NAMES})
    shift = {"kp": ct.tf([1.0], [1.0]), "ki": ct.tf([1.0], [1.0, 0.0]), "kd": outer_derivative_tf(spec)}[gain]
    # no minreal: a near-cancellation it removed would take a closed-loop pole out of the locus
    if rest.kp == rest.ki == rest.kd == 0.0:
        return shift * plant
    return shift * ct.feedback(plant, outer_pid_tf(spec, rest))


def critical_gains(spec: LoopSpec, gain: str, inner: str = "actual") -> list[dict]:
    """The values of one outer gain (others held) where closed-loop poles cross the imaginary axis:
    where G_k(jω) is real and negative, K = 1/|G_k(jω)|, i.e. the gain margins of G_k itself."""
    gms, _, _, wpcs, _, _ = stability_margins(gain_locus_tf(spec, gain, inner), returnall=True)
    return sorted(({"gain": float(g), "omega_rad_s": float(w)} for g, w in zip(gms, wpcs)
                   if math.isfinite(g) and g > 0), key=lambda d: d["gain"])


def root_locus(spec: LoopSpec, gain: str, inner: str = "actual", gains=None):
    """python-control's root locus (``control.root_locus_map``) of 1 + K·G_k = 0."""
    g = getattr(spec.outer, gain)
    if gains is None:
        # far enough to pass every crossing of the jω axis (or 3x the gain, or the maps' range)
        crit = [c["gain"] for c in critical_gains(spec, gain, inner) if c["gain"] < 1e4]
        top = max(3.0 * g, {"kp": 60.0, "ki": 40.0, "kd": 15.0}[gain], 1.25 * max(crit, default=0.0))
        gains = np.unique(np.r_[np.linspace(0.0, top, 800), np.geomspace(1e-4, top, 400), g])
    return ct.root_locus_map(gain_locus_tf(spec, gain, inner), gains=np.asarray(gains, float))


# --- everything about one cascade -----------------------------------------------------------------
def analyze_loops(spec: LoopSpec) -> dict:
    """Margins of the inner loop and of the outer loop (ideal and actual inner loop), the closed-loop
    poles of the outer loop both ways, and the critical value of each outer gain."""
    l_in = inner_loop_tf(spec)
    out: dict = {"inner": {**margins(l_in), "poles": poles_list(closed_loop_poles(l_in))}}
    for key, inner in (("outer_ideal_inner", "ideal"), ("outer_actual_inner", "actual")):
        loop = outer_loop_tf(spec, inner)
        poles = closed_loop_poles(loop)
        out[key] = {"poles": poles_list(poles), "max_real_part": float(np.max(np.real(poles))),
                    "stable": bool(np.max(np.real(poles)) < 0), "margins": margins(loop),
                    "critical_gains": {k: critical_gains(spec, k, inner) for k in GAIN_NAMES}}
    # the loop that actually runs: the outer one around the real inner loop
    out["outer"] = {**out["outer_actual_inner"]["margins"], "inner_loop": "actual"}
    out["gains"] = {"outer": list(spec.outer.as_tuple()), "inner": list(spec.inner.as_tuple()),
                    "derivative": spec.derivative, "outer_setpoint_weight": spec.outer_setpoint_weight}
    out["inner_plant"] = tf_text(spec.inner_plant)
    out["ball_gain"] = spec.ball_gain
    return out


def tf_text(tf: ct.TransferFunction) -> str:
    """A transfer function on one line, e.g. '1796 / (s^2 + 61.41 s)'."""
    def poly(c):
        c = np.trim_zeros(np.atleast_1d(np.squeeze(c)).astype(float), "f")
        n = len(c) - 1
        terms = []
        for i, v in enumerate(c):
            k = n - i
            if v == 0.0:
                continue
            s = "s" if k == 1 else (f"s^{k}" if k > 1 else "")
            terms.append(f"{v:.6g}" if not s else (s if v == 1.0 else f"{v:.6g} {s}"))
        return " + ".join(terms) or "0"
    return f"{poly(tf.num[0][0])} / ({poly(tf.den[0][0])})"
