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

from ballplate.gym.ars import train
from ballplate.gym.policy import CascadePolicy, evaluate_policy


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
