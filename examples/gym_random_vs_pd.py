"""Fly flap_ros/Hover-v0 with a random policy and with the thesis PD; print both returns (JSON).

``python examples/gym_random_vs_pd.py [--strokes 100] [--seed 0] [--scale 0.2]``

Both episodes start from the same seeded reset (the same random angular-velocity kick). The random
policy draws actions uniformly in ``scale`` times the action box; the PD is
:class:`flap_ros.control.gym_env.ThesisPDPolicy` (the controller node's core on the observation).
"""
from __future__ import annotations

import argparse
import json


def episode(env, policy, seed: int) -> dict:
    obs, info = env.reset(seed=seed)
    if policy == "pd":
        from flap_ros.control.gym_env import ThesisPDPolicy
        act = ThesisPDPolicy(env)
    else:
        act = policy
    total, n, term = 0.0, 0, False
    while True:
        obs, r, term, trunc, info = env.step(act(obs))
        total += r
        n += 1
        if term or trunc:
            break
    return {"return": total, "strokes": n, "diverged": bool(term)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strokes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scale", type=float, default=0.2, help="random actions in this fraction of the box")
    args = ap.parse_args(argv)

    import gymnasium
    import numpy as np

    import flap_ros.control.gym_env  # noqa: F401  (registers flap_ros/Hover-v0)

    env = gymnasium.make("flap_ros/Hover-v0", strokes=args.strokes)
    rng = np.random.default_rng(args.seed)
    box = env.action_space
    random_policy = lambda obs: args.scale * rng.uniform(box.low, box.high)      # noqa: E731
    out = {"random": episode(env, random_policy, args.seed), "thesis_pd": episode(env, "pd", args.seed),
           "strokes": args.strokes, "seed": args.seed}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
