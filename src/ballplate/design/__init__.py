"""Control design of §IV-E: specs to ζ, ω_n (eq. 25, 31), the desired third-order polynomial
(eq. 26-28, 32-33), PID gains by coefficient matching (eq. 29-30, 34-35), and loop analysis.

Sign convention (used everywhere in ballplate): X/θ = -b/s² (eq. 6) has a negative gain, so the
outer PID acts on ``x - x_ref`` (equivalently θ_ref = -PID(x_ref - x)); the loop is then the negative
feedback loop that the design of eq. (34)-(35) assumes with the positive gain b = 5gd/(7L).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import control as ct
import numpy as np

from ..errors import InputError
from ..models.ball import ball_plant_gain
from ..models.motor import identified_motor_tf
from ..params import Params, check_number, default_params


@dataclass(frozen=True)
class Spec:
    """A time-domain spec for one loop: overshoot (percent), 2 % settling time (s), pole factor."""
    overshoot_pct: float
    settling_time: float
    pole_factor: float = 10.0

    def __post_init__(self):
        check_number("overshoot", self.overshoot_pct, positive=True, maximum=99.0, unit="% (between 0 and 99)")
        check_number("settling time", self.settling_time, positive=True, minimum=1e-4, maximum=1e3,
                     unit="s (between 0.0001 and 1000)")
        check_number("pole factor", self.pole_factor, positive=True, maximum=1e3, unit="(between 1 and 1000)")
        if self.pole_factor <= 1.0:
            raise InputError(f"pole factor: must be > 1 (the third pole must be non-dominant), "
                             f"got {self.pole_factor!r}")


@dataclass(frozen=True)
class Gains:
    kp: float
    ki: float
    kd: float

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.kp, self.ki, self.kd)


def damping_ratio(overshoot_pct: float) -> float:
    """ζ = -ln(Mp/100) / sqrt(π² + ln²(Mp/100))  (eq. 25, 31)."""
    lm = math.log(overshoot_pct / 100.0)
    return -lm / math.sqrt(math.pi**2 + lm**2)


def natural_frequency(settling_time: float, zeta: float) -> float:
    """ω_n = 4 / (ζ t_s)  (eq. 25, 31: the 2 % settling-time rule)."""
    return 4.0 / (zeta * settling_time)


def desired_polynomial(zeta: float, wn: float, pole_factor: float) -> np.ndarray:
    """(s² + 2ζω_n s + ω_n²)(s + pole_factor·ζω_n), highest power first (eq. 26-28, 32-33)."""
    return np.polymul([1.0, 2.0 * zeta * wn, wn * wn], [1.0, pole_factor * zeta * wn])


def double_integrator_plant(tf: ct.TransferFunction) -> tuple[float, float]:
    """(b, a) of a plant written b/(s² + a s), the form the coefficient matching of eq. (29)-(30)
    and (34)-(35) needs; a negative b (eq. 6) is returned as its magnitude (see the module docstring)."""
    num = np.trim_zeros(np.atleast_1d(np.squeeze(tf.num[0][0])), "f")
    den = np.atleast_1d(np.squeeze(tf.den[0][0]))
    if len(num) != 1 or len(den) != 3 or abs(den[2]) > 1e-12 * max(1.0, abs(den[1])):
        raise InputError("plant: the pole-placement design needs a plant of the form b/(s^2 + a s)")
    return abs(float(num[0] / den[0])), float(den[1] / den[0])


def design_pid_pole_placement(b: float, a: float, spec: Spec) -> tuple[Gains, dict]:
    """PID gains placing the closed-loop poles of b/(s² + a s) on the desired polynomial.

    The closed loop (eq. 30, 35) has denominator s³ + (a + b K_D) s² + b K_P s + b K_I; matching it
    to the desired polynomial [1, c2, c1, c0] gives K_D = (c2 - a)/b, K_P = c1/b, K_I = c0/b.
    """
    zeta = damping_ratio(spec.overshoot_pct)
    wn = natural_frequency(spec.settling_time, zeta)
    poly = desired_polynomial(zeta, wn, spec.pole_factor)
    gains = Gains(kp=float(poly[2] / b), ki=float(poly[3] / b), kd=float((poly[1] - a) / b))
    info = {"zeta": zeta, "wn": wn, "poly": [float(c) for c in poly], "quadratic": [1.0, 2 * zeta * wn, wn * wn],
            "extra_pole": -spec.pole_factor * zeta * wn}
    return gains, info


# --- loop analysis --------------------------------------------------------------------------------
def pid_tf(g: Gains) -> ct.TransferFunction:
    """Ideal PID, K_P + K_I/s + K_D s, no derivative filter (§IV-F); a PD when K_I = 0."""
    if g.ki == 0.0:
        return ct.tf([g.kd, g.kp], [1.0])
    return ct.tf([g.kd, g.kp, g.ki], [1.0, 0.0])


def _pi_tf(g: Gains) -> ct.TransferFunction:
    return ct.tf([g.kp], [1.0]) if g.ki == 0.0 else ct.tf([g.kp, g.ki], [1.0, 0.0])


def inner_closed_loop(g: Gains, motor: ct.TransferFunction, derivative: str = "measurement") -> ct.TransferFunction:
    """θ/θ_ref of the inner loop; with the derivative on the error this is eq. (29)-(30)."""
    if derivative == "error":
        return ct.minreal(ct.feedback(pid_tf(g) * motor, 1), verbose=False)
    if derivative == "measurement":
        # u = (K_P + K_I/s)(r - y) - K_D s y  ->  y/r = G(K_P + K_I/s) / (1 + G·PID)
        return ct.minreal(_pi_tf(g) * motor / (1 + pid_tf(g) * motor), verbose=False)
    raise InputError(f"derivative: must be 'error' or 'measurement', got {derivative!r}")


def outer_closed_loop(g_out: Gains, ball_gain: float, inner: ct.TransferFunction | None = None,
                      derivative: str = "measurement") -> ct.TransferFunction:
    """x/x_ref of the outer loop around ``inner`` (θ/θ_ref); ``inner=None`` is the ideal inner loop of
    Fig. 20 (θ = θ_ref). The negative ball gain and the outer loop's sign cancel, so the loop is built with +b."""
    plant = ct.tf([ball_gain], [1.0, 0.0, 0.0])
    if inner is not None:
        plant = inner * plant
    if derivative == "error":
        return ct.minreal(ct.feedback(pid_tf(g_out) * plant, 1), verbose=False)
    if derivative == "measurement":
        return ct.minreal(_pi_tf(g_out) * plant / (1 + pid_tf(g_out) * plant), verbose=False)
    raise InputError(f"derivative: must be 'error' or 'measurement', got {derivative!r}")


def closed_loop_poles(g: Gains, b: float, a: float = 0.0) -> np.ndarray:
    """Roots of s³ + (a + b K_D) s² + b K_P s + b K_I (eq. 30, 35).

    With K_I = 0 the controller's pole at s = 0 cancels the closed loop's, so the loop is the
    second-order s² + (a + b K_D) s + b K_P.
    """
    if g.ki == 0.0:
        return np.roots([1.0, a + b * g.kd, b * g.kp])
    return np.roots([1.0, a + b * g.kd, b * g.kp, b * g.ki])


def stability(poles: np.ndarray, tol: float = 1e-9) -> dict:
    """A verdict from the poles: 'stable', 'marginal' (max Re within tol) or 'unstable'."""
    re = float(np.max(np.real(poles)))
    verdict = "stable" if re < -tol else ("marginal" if re <= tol else "unstable")
    return {"verdict": verdict, "max_real_part": re}


def critical_ki(g: Gains, b: float, a: float = 0.0) -> float:
    """K_I at which the third-order loop s³ + c2 s² + c1 s + c0 crosses into instability (Routh:
    c2·c1 = c0), holding K_P and K_D."""
    return (a + b * g.kd) * (b * g.kp) / b


def _poles_list(p: np.ndarray) -> list:
    p = np.sort_complex(np.asarray(p, dtype=complex))
    return [[float(z.real), float(z.imag)] for z in p]


@dataclass(frozen=True)
class LoopDesign:
    spec: Spec
    plant_b: float
    plant_a: float
    zeta: float
    wn: float
    poly: list
    gains: Gains
    poles: list

    def to_dict(self) -> dict:
        d = {"spec": asdict(self.spec), "plant": {"b": self.plant_b, "a": self.plant_a},
             "zeta": self.zeta, "wn": self.wn, "poly": self.poly, "poles": self.poles,
             "quadratic": [1.0, 2 * self.zeta * self.wn, self.wn**2],
             "extra_pole": -self.spec.pole_factor * self.zeta * self.wn}
        d.update(asdict(self.gains))
        return d


def design_loop(plant: ct.TransferFunction, spec: Spec) -> LoopDesign:
    b, a = double_integrator_plant(plant)
    gains, info = design_pid_pole_placement(b, a, spec)
    return LoopDesign(spec, b, a, info["zeta"], info["wn"], info["poly"], gains,
                      _poles_list(closed_loop_poles(gains, b, a)))


def design_cascade(p: Params | None = None, inner: Spec = Spec(5.0, 0.2, 10.0),
                   outer: Spec = Spec(5.0, 3.5, 10.0), *, derivative: str = "measurement",
                   inner_plant: ct.TransferFunction | None = None) -> dict:
    """The paper's cascade design (§IV-E) and what the ideal-inner-loop assumption of Fig. 20 costs.

    Returns a dict with ``inner`` and ``outer`` loop designs, ``plant_gain`` (5gd/7L), and
    ``outer_with_actual_inner``: the poles of the outer loop closed around the designed inner loop.
    """
    p = p or default_params()
    inner_plant = inner_plant if inner_plant is not None else identified_motor_tf(p)
    b_ball = ball_plant_gain(p)
    di = design_loop(inner_plant, inner)
    do = design_loop(ct.tf([-b_ball], [1.0, 0.0, 0.0]), outer)
    t_in = inner_closed_loop(di.gains, inner_plant, derivative)
    cl = outer_closed_loop(do.gains, b_ball, t_in, derivative)
    actual = ct.poles(cl)
    return {"inner": di.to_dict(), "outer": do.to_dict(), "plant_gain": b_ball,
            "derivative": derivative,
            "outer_with_actual_inner": {"poles": _poles_list(actual), **stability(actual)}}


def analyze_outer_gains(gains: Gains, p: Params | None = None, *, inner_gains: Gains | None = None,
                        derivative: str = "measurement") -> dict:
    """Stability of the outer loop with any gain set, ideal and actual inner loop, and the K_I margin."""
    p = p or default_params()
    b = ball_plant_gain(p)
    motor = identified_motor_tf(p)
    if inner_gains is None:
        g = design_cascade(p)["inner"]
        inner_gains = Gains(g["kp"], g["ki"], g["kd"])
    ideal = closed_loop_poles(gains, b)
    actual = ct.poles(outer_closed_loop(gains, b, inner_closed_loop(inner_gains, motor, derivative), derivative))
    return {"gains": asdict(gains), "ideal_inner": {"poles": _poles_list(ideal), **stability(ideal)},
            "actual_inner": {"poles": _poles_list(actual), **stability(actual)},
            "critical_ki_ideal_inner": critical_ki(gains, b)}


# --- LQR with a Kalman filter and integral action ---------------------------------------------------
@dataclass(frozen=True)
class LqrWeights:
    """Bryson's rule: each weight is 1/(the largest acceptable value)², SI units.

    position : ball error, m; speed : ball speed, m/s; motor_angle : rad; motor_speed : rad/s;
    integral : the integral of the ball error, m·s; voltage : V (the effort).
    The defaults give a step response near the paper's outer spec (Mp 5 %, t_s 3.5 s) on the loaded
    mechanism with the voltage well inside the supply.
    """
    position: float = 0.01
    speed: float = 0.05
    motor_angle: float = 0.35
    motor_speed: float = 10.0
    integral: float = 0.005
    voltage: float = 12.0

    def __post_init__(self):
        for name in ("position", "speed", "motor_angle", "motor_speed", "integral", "voltage"):
            check_number(f"lqr.{name}", getattr(self, name), positive=True, minimum=1e-9, maximum=1e6)


@dataclass(frozen=True)
class KalmanNoise:
    """Standard deviations the Kalman filter is designed for, SI: the disturbances it should expect
    (a push on the ball, N; a torque on the motor shaft, N·m, white; the drift per sample of the
    shaft torque it estimates, such as dry friction, N·m) and the sensors' noise (ball position, m;
    motor angle, rad)."""
    push: float = 0.05
    torque: float = 0.02
    torque_drift: float = 0.02
    position: float = 2e-4
    motor_angle: float = 1e-3

    def __post_init__(self):
        for name in ("push", "torque", "torque_drift", "position", "motor_angle"):
            check_number(f"kalman.{name}", getattr(self, name), positive=True, minimum=1e-12, maximum=1e3)


def design_lqr_axis(plant: ct.StateSpace, sample_time: float, weights: LqrWeights = LqrWeights(),
                    noise: KalmanNoise = KalmanNoise()) -> dict:
    """Discrete LQR with integral action and a stationary Kalman filter for one axis.

    ``plant``: states (x, ẋ, θ, θ̇, i), inputs (V, F_push, τ_shaft), outputs (x_meas, ẋ_meas, θ, θ̇)
    (``plants.linearise.axis_model``). Exact zero-order-hold discretisation at ``sample_time``
    (python-control), then:

    - augmented state ξ = [x − x_ss·r; z] with z[k+1] = z[k] + T_s (x_meas[k] − r): the integral
      removes the steady error a constant disturbance (a tilted table) would leave;
    - K = dlqr(A_ξ, B_ξ, Q, R), Q and R from ``weights`` (Bryson); u = u_ss·r − K ξ − k_d d̂, where the
      controller may weight the reference in ξ (``control.lqr``: w·x_ss·r; w = 0 lets it enter through
      the integral alone, so a step does not overshoot);
    - x_ss, u_ss: the equilibrium with the measured ball at r = 1 m, solved from
      [A − I, B; C_x, 0][x_ss; u_ss] = [0; 1] (the ball's weight off-centre needs a holding current);
    - the Kalman filter (dlqe) estimates the five states and a shaft torque d (a random walk: dry
      friction, a stuck motor's holding torque), from the measured ball position and motor angle; the
      push and a white shaft torque are its process noise. It is returned in filter form
      M = P Cᵀ(C P Cᵀ + R)⁻¹, so that x̂[k|k] = x̂[k|k−1] + M (y[k] − C x̂[k|k−1]) uses the sample's
      own measurement. k_d = the voltage whose steady armature torque cancels d (R/K_t, from the
      model's own entries): dry friction then no longer makes a dead zone for the integral to
      hunt through.

    Returns ``ad`` (6×6), ``bd`` (6), ``cm`` (2×6), ``m`` (6×2) for the estimator's six states,
    ``k`` (6: five states and z), ``kd``, ``xss`` (5), ``uss``, ``poles`` (closed loop, z-plane),
    ``observer_poles``, and the design's own ``q``, ``r``, ``riccati`` (the DARE's solution) on the
    augmented model ``a_aug``, ``b_aug`` (the MPC's cost rests on them: ``design.mpc``).
    """
    check_number("sample_time", sample_time, unit="s", minimum=1e-5, maximum=0.05)
    a_c, b_c = np.asarray(plant.A), np.asarray(plant.B)
    n = a_c.shape[0]
    # the estimator's model: the plant plus a constant shaft torque d entering like τ_shaft
    a_e = np.block([[a_c, b_c[:, 2:3]], [np.zeros((1, n + 1))]])
    b_e = np.vstack([b_c, np.zeros((1, 3))])
    c_e = np.hstack([np.asarray(plant.C)[[0, 2], :], np.zeros((2, 1))])   # ball position (sensor), motor angle
    de = ct.c2d(ct.ss(a_e, b_e, c_e, np.zeros((2, 3))), sample_time, method="zoh")
    ad_e, bd_e = np.asarray(de.A), np.asarray(de.B)
    ad, bd, cm = ad_e[:n, :n], bd_e[:n, 0], c_e[:, :n]
    a_aug = np.block([[ad, np.zeros((n, 1))], [sample_time * cm[:1, :], np.ones((1, 1))]])
    b_aug = np.concatenate([bd, [0.0]]).reshape(-1, 1)
    w = weights
    q = np.diag([1 / w.position**2, 1 / w.speed**2, 1 / w.motor_angle**2, 1 / w.motor_speed**2, 0.0,
                 1 / w.integral**2])
    r_w = np.array([[1 / w.voltage**2]])
    k, riccati, poles = ct.dlqr(a_aug, b_aug, q, r_w)
    lhs = np.block([[ad - np.eye(n), bd.reshape(-1, 1)], [cm[:1, :], np.zeros((1, 1))]])
    sol = np.linalg.solve(lhs, np.concatenate([np.zeros(n), [1.0]]))
    g = np.hstack([bd_e[:, 1:3], np.eye(n + 1)[:, n:]])            # push, white torque, drift of d
    qn = np.diag([noise.push**2, noise.torque**2, noise.torque_drift**2])
    rn = np.diag([noise.position**2, noise.motor_angle**2])
    _, p_pred, obs_poles = ct.dlqe(ad_e, g, c_e, qn, rn)
    m = p_pred @ c_e.T @ np.linalg.inv(c_e @ p_pred @ c_e.T + rn)
    # torque per ampere (θ̈ per A over θ̈ per N·m) and amperes per volt at rest (the armature's DC gain)
    newton_m_per_volt = (a_c[3, 4] / b_c[3, 2]) * (b_c[4, 0] / -a_c[4, 4])
    return {"ad": ad_e, "bd": bd_e[:, 0], "cm": c_e, "m": m, "k": np.asarray(k).ravel(), "kd": 1.0 / newton_m_per_volt,
            "xss": sol[:n], "uss": float(sol[n]), "poles": np.asarray(poles), "observer_poles": np.asarray(obs_poles),
            "q": q, "r": r_w, "riccati": np.asarray(riccati), "a_aug": a_aug, "b_aug": b_aug}
