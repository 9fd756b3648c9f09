"""Augmented random search of a linear motor-angle policy (H. Mania, A. Guy, B. Recht, "Simple random
search of static linear policies is competitive for reinforcement learning", NeurIPS 2018,
Algorithm 1, ARS V1-t: the top b of N directions, the step divided by the standard deviation of
their returns), on features scaled by fixed, physical sizes (so the policy's zero stays the
reference). numpy only; the rollouts run on :class:`~ballplate.gym.vector.BallPlateVectorEnv`
(2N platforms at once, compiled). ``examples/train_ars.py`` is its command line; ``reproduce``
tables the policy beside the named controllers.
"""

from __future__ import annotations

import time

import numpy as np

from .policy import FEATURES, LinearPolicy
from .vector import BallPlateVectorEnv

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
                             frame_skip=frame_skip, max_episode_seconds=seconds, action_units=True)
    env.reset(seed=seed)
    limit = float(env.single_action_space.high[0])   # type: ignore[attr-defined]  # a Box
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
