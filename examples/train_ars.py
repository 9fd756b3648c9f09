"""Train a linear policy to balance test 1 on the nonlinear plant by augmented random search.

Augmented random search: H. Mania, A. Guy, B. Recht, "Simple random search of static linear policies
is competitive for reinforcement learning", NeurIPS 2018, Algorithm 1 (ARS V1-t: the top b of N
directions, the step divided by the standard deviation of their returns), on features scaled by
fixed, physical sizes rather than V2's running statistics (so the policy's zero stays the
reference: no offset is learnt). numpy only; the rollouts run on ``BallPlateVectorEnv`` (2N
platforms at once, compiled).

The policy gives motor-angle references through the inner PID loops of Fig. 19 (``action=
"motor_angle"``), at 100 Hz (``frame_skip=10`` samples of 1 ms), from the tracking error, the
velocity estimates, the plate and motor angles and the motor speeds: θ_ref = W·(φ(o)/σ).

    python examples/train_ars.py                 # ~ a few minutes on two cores
    python examples/train_ars.py --out p.npz --iterations 80 --seed 1

It prints one line per iteration, then the policy's metrics on tests 1-3 beside the cascade PID's
(``ballplate.gym.policy.evaluate_policy``: the metrics of ``ballplate simulate --json``), and saves
the policy (``LinearPolicy.load`` reads it back).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ballplate.gym.policy import FEATURES, CascadePolicy, LinearPolicy, evaluate_policy
from ballplate.gym.vector import BallPlateVectorEnv

#: the size of each feature in a step of test 1 (m, m/s, rad, rad/s): the policy sees φ/σ
SCALE = np.array([0.05, 0.05, 0.2, 0.2, 0.05, 0.05, 0.2, 0.2, 5.0, 5.0])


def rollouts(env: BallPlateVectorEnv, weights: np.ndarray, starts: np.ndarray, limit: float, steps: int) -> np.ndarray:
    """The return of policy ``weights[j]`` on environment j, each from ``starts[j]`` (x, y, m)."""
    obs, _ = env.reset(options={"x": starts[:, 0], "y": starts[:, 1]})
    total = np.zeros(env.num_envs)
    alive = np.ones(env.num_envs, dtype=bool)
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(LinearPolicy.act_batch(obs, weights, SCALE, limit))
        total += np.where(alive, r, 0.0)
        alive &= ~(term | trunc)
        if not alive.any():
            break
    return total


def train(iterations: int, directions: int, top: int, step: float, noise: float, seconds: float,
          frame_skip: int, seed: int, log=print) -> tuple[LinearPolicy, dict]:
    rng = np.random.default_rng(seed)
    env = BallPlateVectorEnv(num_envs=2 * directions, plant="nonlinear", scenario="test1", action="motor_angle",
                             frame_skip=frame_skip, max_episode_seconds=seconds)
    env.reset(seed=seed)
    limit = float(env.single_action_space.high[0])
    steps = int(np.ceil(seconds / env.cfg.step_seconds))
    init = env.cfg.init_range
    w = np.zeros((2, len(FEATURES)))
    t0 = time.perf_counter()
    history = []
    for it in range(iterations):
        delta = rng.standard_normal((directions, 2, len(FEATURES)))
        cand = np.concatenate([w + noise * delta, w - noise * delta])
        start = rng.uniform(-init, init, (directions, 2))           # the same start for W + νδ and W - νδ
        r = rollouts(env, cand, np.concatenate([start, start]), limit, steps)
        r_plus, r_minus = r[:directions], r[directions:]
        best = np.argsort(np.maximum(r_plus, r_minus))[::-1][:top]
        sigma = np.std(np.concatenate([r_plus[best], r_minus[best]])) or 1.0
        w = w + step / (top * sigma) * np.einsum("k,kij->ij", r_plus[best] - r_minus[best], delta[best])
        # the current policy itself, from the centre: how far it has come
        mean = float(np.mean(r))
        history.append(mean)
        log(f"iteration {it + 1:3d}: mean return {mean:7.3f} (of at most {seconds:g}), best "
            f"{float(np.max(r)):7.3f}, {time.perf_counter() - t0:6.1f} s")
    env.close()
    elapsed = time.perf_counter() - t0
    info = {"iterations": iterations, "directions": directions, "top": top, "step": step, "noise": noise,
            "episode_s": seconds, "frame_skip": frame_skip, "seed": seed, "training_s": elapsed,
            "env_steps": iterations * 2 * directions * steps}
    return LinearPolicy(w, SCALE, limit, action="motor_angle", frame_skip=frame_skip, info=info), info


def summary(m: dict) -> dict:
    ax = m["axes"]
    return {"ball_on_plate": m["ball_on_plate"], "stability": m["stability"],
            "settling_x_s": ax["x"]["settling_time_s"], "settling_y_s": ax["y"]["settling_time_s"],
            "final_error_x_mm": ax["x"]["steady_state_error_mm"], "final_error_y_mm": ax["y"]["steady_state_error_mm"],
            "end_error_mm": m["end"]["error_mm"], "return": m["return"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=60)
    ap.add_argument("--directions", type=int, default=16, help="N: random directions per iteration")
    ap.add_argument("--top", type=int, default=8, help="b: the best directions used in the update")
    ap.add_argument("--step", type=float, default=0.05, help="α: step size")
    ap.add_argument("--noise", type=float, default=0.05, help="ν: exploration noise")
    ap.add_argument("--seconds", type=float, default=12.0, help="episode length (test 1, with its first push)")
    ap.add_argument("--frame-skip", type=int, default=10, help="1 ms controller samples per policy step")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="ars_policy.npz")
    args = ap.parse_args()
    policy, info = train(args.iterations, args.directions, args.top, args.step, args.noise, args.seconds,
                         args.frame_skip, args.seed)
    policy.save(args.out)
    print(f"trained in {info['training_s']:.1f} s ({info['env_steps']:,} environment steps); saved {args.out}")
    table = {}
    for sc in ("test1", "test2", "test3"):
        table[sc] = {"ars": summary(evaluate_policy(policy, sc, plant="nonlinear")),
                     "pid": summary(evaluate_policy(CascadePolicy, sc, plant="nonlinear", action="voltage"))}
    print(json.dumps(table, indent=2))
    t1 = table["test1"]["ars"]
    ok = t1["ball_on_plate"] and t1["end_error_mm"] <= 2.0
    print(f"test 1, nonlinear plant: ball on the plate: {t1['ball_on_plate']}, {t1['end_error_mm']:.2f} mm from the "
          f"reference at the end (25 s): {'balances' if ok else 'does NOT balance'}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
