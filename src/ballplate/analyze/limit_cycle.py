"""The motors' dry friction against the cascade's integrators: a describing-function prediction of
the hunting (amplitude, frequency) beside what the nonlinear plant does.

Derivation. The motor (eq. 8-11) with the dry friction torque τ_f on its shaft:
J ω̇ = K_t i - b ω - τ_load - τ_f,  L di/dt = V - R i - K_b ω. The armature's pole R/L (1400 rad/s) is
far above the few hertz of the hunting, so i = (V - K_b ω)/R, and then
J ω̇ = (K_t/R)(V - (R/K_t) τ_f - K_b ω) - b ω - τ_load: the friction enters exactly as the voltage
v_f = (R/K_t)·τ_f subtracted at the motor's input, whatever the load (it acts on the same shaft). With
θ/V = M(s), the motor as identified (eq. 24, or driving the platform, which puts the load in M),
θ = M·(V - v_f).

Holding the references, the cascade gives V = -C_eff(s)·θ, where the outer loop closes through the
ball (b/s², +b as in ``design``): θ_ref = -C_out·(b/s²)·θ, and the inner PID acts on θ_ref - θ except
for its derivative when that is on the measurement, so
C_eff = C_in + (K_P + K_I/s)_in·C_out·b/s² (derivative on the measurement), C_in·(1 + C_out·b/s²) (on
the error). Then θ = -M/(1 + C_eff·M)·v_f, and the motor speed ω = s·θ = -G(s)·v_f with
G(s) = s·M/(1 + C_eff·M).

Coulomb friction is τ_f = T_f·sign(ω) (while the motor turns): a relay of height V_f = R·T_f/K_t
acting on ω. For ω = A_ω sin Ωt its first harmonic is (4V_f/π) sin Ωt, so the describing function is
N(A_ω) = 4V_f/(π A_ω) (in the motor angle's amplitude A = A_ω/Ω and torque units: 4T_f/(π A Ω)).
Harmonic balance, ω = -G(jΩ)·N·ω, needs 1 + N(A_ω)·G(jΩ) = 0, i.e. G(jΩ) = -1/N = -π A_ω/(4V_f): G is
real and negative, Ω is a phase crossover of G, and A_ω = 4V_f·|G(jΩ)|/π = 4V_f/(π·g) with g = 1/|G(jΩ)|
the gain margin python-control finds there. The motor angle swings ±A_ω/Ω (first harmonic).

The cycle is stable when a slightly larger swing (smaller N) meets a stable loop 1 + N·G and a
slightly smaller one an unstable loop (Loeb's criterion, checked here on the poles). What the describing
function leaves out: the harmonics of the relay's square wave, and stiction (the shaft sticking at the
turn, which the plants model and a sinusoidal ω never does).
"""

from __future__ import annotations

import math
from dataclasses import replace

import control as ct
import numpy as np

from ..design import pid_tf
from ..params import Params
from .loops import LoopSpec, ball_tf, outer_pid_tf, stability_margins


def relay_describing_function(height: float, amplitude: float) -> float:
    """N(A) = 4h/(πA): the first harmonic of a relay of height h driven by A·sin (module docstring)."""
    return 4.0 * height / (math.pi * amplitude)


def relay_limit_cycles(g: ct.TransferFunction, height: float) -> list[dict]:
    """Limit cycles of y = -G(s)·relay(y), relay of height ``height``, by harmonic balance: at each
    phase crossover Ω of G (from ``control.stability_margins``), amplitude A = 4h/(π·g) of y, with g
    the gain margin there; ``stable`` by perturbing N (module docstring)."""
    if height <= 0.0:
        return []          # no relay, no cycle
    gms, _, _, wpcs, _, _ = stability_margins(g, returnall=True)
    out = []
    for gm, w in zip(gms, wpcs):
        if not (math.isfinite(gm) and gm > 0 and w > 0):
            continue
        amp = 4.0 * height / (math.pi * float(gm))
        n0 = relay_describing_function(height, amp)            # = gm
        def stable_at(k):
            return bool(np.max(np.real(ct.poles(ct.feedback(g, k)))) < 0)
        out.append({"omega_rad_s": float(w), "frequency_hz": float(w) / (2 * math.pi), "amplitude": amp,
                    "stable": stable_at(0.95 * n0) and not stable_at(1.05 * n0)})
    return out


def effective_controller(spec: LoopSpec) -> ct.TransferFunction:
    """C_eff with V = -C_eff·θ, references held (module docstring)."""
    c_in, c_out = pid_tf(spec.inner), outer_pid_tf(spec)
    if spec.derivative == "measurement":
        pi_in = pid_tf(replace(spec.inner, kd=0.0))
        return c_in + pi_in * c_out * ball_tf(spec)
    return c_in * (1 + c_out * ball_tf(spec))


def friction_path(spec: LoopSpec) -> ct.TransferFunction:
    """G(s) = s·M/(1 + C_eff·M): motor speed per volt of friction-equivalent input (module docstring)."""
    m = spec.inner_plant
    s = ct.tf([1.0, 0.0], [1.0])
    return ct.minreal(s * m / (1 + effective_controller(spec) * m), verbose=False)


def friction_limit_cycle(spec: LoopSpec, friction_torque: float, resistance: float, torque_constant: float) -> dict:
    """The describing-function prediction of the hunting: the stable cycle of largest amplitude (None
    when G never crosses the negative real axis), in SI and with the motor angle in degrees."""
    v_f = resistance * friction_torque / torque_constant
    cycles = relay_limit_cycles(friction_path(spec), v_f)
    stable = [c for c in cycles if c["stable"]]
    out = {"friction_torque_nm": friction_torque, "equivalent_voltage_v": v_f, "cycles": cycles}
    if not stable:
        return {**out, "predicted": None}
    c = max(stable, key=lambda d: d["amplitude"])
    a_theta = c["amplitude"] / c["omega_rad_s"]
    return {**out, "predicted": {"frequency_hz": c["frequency_hz"], "omega_rad_s": c["omega_rad_s"],
                                 "speed_amplitude_rad_s": c["amplitude"], "motor_amplitude_rad": a_theta,
                                 "motor_amplitude_deg": math.degrees(a_theta),
                                 "motor_peak_to_peak_deg": 2 * math.degrees(a_theta)}}


def dominant_oscillation(t: np.ndarray, y: np.ndarray) -> dict:
    """Frequency (Hz) and first-harmonic amplitude of the largest spectral line of ``y`` (linear trend
    removed, Hann window, 16-fold zero padding)."""
    y = y - np.polyval(np.polyfit(t, y, 1), t)
    w = np.hanning(len(y))
    nfft = 16 * len(y)
    spec = np.abs(np.fft.rfft(y * w, nfft))
    f = np.fft.rfftfreq(nfft, t[1] - t[0])
    k = int(np.argmax(spec[1:]) + 1)
    return {"frequency_hz": float(f[k]), "amplitude": float(2.0 * spec[k] / w.sum())}


def simulated_limit_cycle(p: Params, spec: LoopSpec, *, scenario: str = "test1",
                          window: tuple[float, float] = (5.0, 10.0)) -> dict:
    """The scenario on the nonlinear plant with the motors' dry friction of ``p``: the motor ripple of
    the metrics (peak to peak, last 2 s before the first push) and the x motor angle's dominant
    oscillation over ``window`` (after the step has settled, before the first push)."""
    from ..sim.runner import simulate
    from ..sim.scenario import load_scenario
    from .maps import controller_design
    q = p
    sc = load_scenario(scenario, q)
    res = simulate(sc, plant="nonlinear", params=q, controller=controller_design(spec),
                   options=replace(sc.options, derivative=spec.derivative))
    m = res.metrics()
    t, th = res.t, res.col("theta_x")
    sel = (t >= window[0]) & (t < window[1])
    dom = dominant_oscillation(t[sel], th[sel])
    return {"scenario": sc.name, "window_s": list(window), "friction_torque_nm": q.motor.friction_torque,
            "motor_ripple_deg": {a: m["axes"][a]["motor_ripple_deg"] for a in ("x", "y")},
            "ball_ripple_mm": {a: m["axes"][a]["ball_ripple_mm"] for a in ("x", "y")},
            "frequency_hz": dom["frequency_hz"], "motor_amplitude_deg": math.degrees(dom["amplitude"]),
            "motor_peak_to_peak_deg": math.degrees(float(np.ptp(th[sel]))),
            "_series": {"t": t[sel], "theta_x": th[sel]}}


def compare(pred: dict | None, sim: dict) -> dict:
    """How far the prediction is off the simulation (percent of the simulated value)."""
    if pred is None:
        return {"predicted": False}
    pr = pred["predicted"]
    if pr is None:
        return {"predicted": False}
    pct = lambda a, b: 100.0 * (a - b) / b  # noqa: E731
    return {"predicted": True,
            "frequency_error_pct": pct(pr["frequency_hz"], sim["frequency_hz"]),
            "amplitude_error_pct": pct(pr["motor_amplitude_deg"], sim["motor_amplitude_deg"]),
            "peak_to_peak_error_pct": pct(pr["motor_peak_to_peak_deg"], sim["motor_peak_to_peak_deg"])}
