"""The loop of a state-feedback law (``lqr``, and ``mpc`` where no limit binds) broken at the plant
input: its margins, by python-control.

Where no limit binds, the MPC's perturbation is zero and the MPC *is* the LQR of its weights
(``design.mpc``: the closed-loop paradigm's cost identity), so its equivalent linear loop is that
LQR's: the Kalman filter (filter form, with the shaft-torque estimate), the feedback on the estimate
and the integral, around the derived mechanism linearised at the centre (``plants.linearise``),
sampled at the controller's period (zero-order hold). The controller, from the measurement y = (ball
position, motor angle) to the voltage, is the law's own equations (``control.lqr`` / ``control.mpc``):

    x̂c = (I − M C) x̂ + M y,   u = −K_x x̂c − K_z z,   x̂⁺ = A_d x̂c + B_d u,   z⁺ = z + T_s y₀.

The loop at the plant input is L(z) = −C(z)·P(z) (u → y → u); its closed-loop poles must be the
design's own (the state feedback's and the filter's: the separation principle), which
``state_feedback_loop`` checks before it reports a margin.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ..errors import InputError
from ..params import Params

#: the named controllers analysed here (a state-feedback law with a Kalman filter)
CONTROLLERS = ("lqr", "mpc")


def axis_loop(d: dict) -> tuple[ct.StateSpace, ct.StateSpace]:
    """(plant P: V -> (pos, θ), controller C: (pos, θ) -> V) of one axis's design dict
    (``design.design_lqr_axis``, or ``design.mpc.design_mpc_axis``), discrete at its sample time."""
    ts = float(d["ts"])
    ad, bd, cm, m = np.asarray(d["ad"]), np.asarray(d["bd"]), np.asarray(d["cm"]), np.asarray(d["m"])
    k = np.asarray(d["k"])
    ne = ad.shape[0]
    kx = np.concatenate([k[:ne - 1], [d["kd"]]])      # on (x, ẋ, θ, θ̇, i) and on the torque estimate d
    kz = float(k[ne - 1])
    plant = ct.ss(ad[:ne - 1, :ne - 1], bd[:ne - 1].reshape(-1, 1), cm[:, :ne - 1], np.zeros((2, 1)), dt=ts)
    imc = np.eye(ne) - m @ cm
    cc = np.concatenate([-kx @ imc, [-kz]]).reshape(1, -1)
    dc = (-kx @ m).reshape(1, 2)
    ac = np.zeros((ne + 1, ne + 1))
    bc = np.zeros((ne + 1, 2))
    ac[:ne, :ne] = ad @ imc
    ac[:ne] += np.outer(bd, cc[0])
    bc[:ne] = ad @ m + np.outer(bd, dc[0])
    ac[ne, ne] = 1.0
    bc[ne, 0] = ts
    return plant, ct.ss(ac, bc, cc, dc, dt=ts)


def state_feedback_loop(d: dict) -> dict:
    """Margins of L = −C·P for one axis, and its closed-loop poles against the design's."""
    plant, ctrl = axis_loop(d)
    loop = -ctrl * plant
    closed = ct.feedback(plant, ctrl, sign=1)
    got = np.sort_complex(np.asarray(closed.poles()))
    want = np.sort_complex(np.concatenate([np.asarray(d["poles"]), np.asarray(d["observer_poles"])]))
    mismatch = float(np.max(np.abs(got - want))) if len(got) == len(want) else math.inf
    if not mismatch < 1e-6:
        raise RuntimeError(f"analyze: the loop's closed-loop poles are not the design's (off by {mismatch:.2e})")
    _, _, sm, _, _, ws = ct.stability_margins(loop)
    lo, hi = gain_interval(plant, ctrl)
    # None: still stable at the scan's end (x100 or /100, +-40 dB)
    return {"gain_margin_up_db": _db(hi), "gain_margin_down_db": _db(lo),
            "stability_margin": float(sm), "stability_margin_rad_s": float(ws),
            # |1 + L| >= sm everywhere: the loop keeps stable for any phase lag up to 2 asin(sm/2)
            "phase_margin_guaranteed_deg": float(math.degrees(2 * math.asin(min(sm, 2.0) / 2))),
            "open_loop_unstable_poles": int(sum(abs(z) > 1 + 1e-9 for z in loop.poles())),
            "closed_loop_poles_match_design": mismatch,
            "max_pole_magnitude": float(np.max(np.abs(got)))}


def _db(k: float) -> float | None:
    return float(20 * np.log10(k)) if np.isfinite(k) and k > 0 else None


def _stable(plant, ctrl, k: float) -> bool:
    return bool(np.max(np.abs(ct.feedback(plant, k * ctrl, sign=1).poles())) < 1.0)


def gain_interval(plant, ctrl, span: float = 100.0) -> tuple[float, float]:
    """The gains k (on the controller) within [1/span, span] around 1 for which the closed loop stays
    stable, by bisection from k = 1 outwards: (k_low, k_high), 0 or inf where none is found. The open
    loop is unstable (the ball on a tilted plate), so the classical margins read off the crossings are
    ambiguous; the interval is what they are meant to say."""
    if not _stable(plant, ctrl, 1.0):
        return math.nan, math.nan
    out = []
    for edge in (1.0 / span, span):
        if _stable(plant, ctrl, edge):
            out.append(0.0 if edge < 1 else math.inf)
            continue
        a, b = 1.0, edge          # stable at a, unstable at b
        for _ in range(40):
            mid = math.sqrt(a * b)
            a, b = (mid, b) if _stable(plant, ctrl, mid) else (a, mid)
        out.append(a)
    return out[0], out[1]


def analyze_state_feedback(p: Params, controller: str = "mpc", sample_time: float = 1e-3) -> dict:
    """Both axes' margins of the named state-feedback controller's loop (the MPC: unconstrained)."""
    from ..control import ControllerOptions
    from ..sim.controllers import design_controller
    if controller not in CONTROLLERS:
        raise InputError(f"controller: must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
    des = design_controller(controller, p, ControllerOptions(sample_time=sample_time))
    assert des.lqr is not None       # a state-feedback law's design holds its two axes
    out = {"controller": controller, "sample_time_s": sample_time,
           "loop": "broken at the plant input: L = -C P, C the law's Kalman filter and feedback, P the mechanism "
                   "linearised at the centre (zero-order hold)",
           "axes": {ax: state_feedback_loop(d) for ax, d in zip("xy", des.lqr)}}
    if des.keeps_limits:
        out["equivalent"] = ("where no limit binds the MPC's perturbation is zero: this is the LQR of [mpc]'s "
                             "weights (design.mpc); the limits act only beyond this small-signal loop")
    return out


def summary_text(res: dict) -> str:
    """The margins as a few lines."""
    lines = [f"{res['controller']}: {res['loop']}"]
    if "equivalent" in res:
        lines.append(f"  ({res['equivalent']})")
    for ax, a in res["axes"].items():
        up = "beyond +40 dB" if a["gain_margin_up_db"] is None else f"+{a['gain_margin_up_db']:.1f} dB"
        down = "below -40 dB" if a["gain_margin_down_db"] is None else f"{a['gain_margin_down_db']:.1f} dB"
        lines.append(f"  {ax}: stable for controller gains from {down} to {up}; stability margin min|1+L| = "
                     f"{a['stability_margin']:.3f} at {a['stability_margin_rad_s']:.0f} rad/s (phase margin >= "
                     f"{a['phase_margin_guaranteed_deg']:.1f} deg); {a['open_loop_unstable_poles']} unstable open-loop "
                     f"pole(s); closed-loop poles = the design's (within {a['closed_loop_poles_match_design']:.1e})")
    return "\n".join(lines)


def nyquist_figure(p: Params, controller: str, path, sample_time: float = 1e-3):
    """The Nyquist plot of each axis's L(e^{jωT}) for 0 < ω < π/T, with the critical point, the disk of
    the stability margin around it, and where the loop passes closest."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..control import ControllerOptions
    from ..sim.controllers import design_controller
    des = design_controller(controller, p, ControllerOptions(sample_time=sample_time))
    assert des.lqr is not None
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    w = np.logspace(-1, math.log10(math.pi / sample_time * 0.999), 4000)
    for ax, d, name in zip(axes, des.lqr, "xy"):
        plant, ctrl = axis_loop(d)
        resp = (-ctrl * plant)(np.exp(1j * w * sample_time))
        h = np.asarray(resp).ravel()
        sm = float(np.min(np.abs(1 + h)))
        k = int(np.argmin(np.abs(1 + h)))
        ax.plot(h.real, h.imag, color="tab:blue", lw=1.2, label="L(e^{jωT}), ω > 0")
        ax.plot(h.real, -h.imag, color="tab:blue", lw=0.8, ls=":", label="ω < 0")
        ax.add_patch(plt.Circle((-1, 0), sm, fill=False, color="tab:red", ls="--",
                                label=f"min |1 + L| = {sm:.3f} at {w[k]:.0f} rad/s"))
        ax.plot([-1], [0], "r+", ms=12)
        ax.plot([h[k].real], [h[k].imag], "o", color="tab:red", ms=4)
        ax.set_xlim(-4, 2)
        ax.set_ylim(-3, 3)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_xlabel("Re L")
        ax.set_ylabel("Im L")
        ax.set_title(f"{name} axis")
        ax.legend(loc="lower left", fontsize=8)
    what = "the MPC where no limit binds (the LQR of its weights)" if des.keeps_limits else "the LQR"
    fig.suptitle(f"Loop at the plant input, {what}:\nits Kalman filter and feedback around the linearised mechanism")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
