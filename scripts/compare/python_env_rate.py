#!/usr/bin/env python3
"""Env steps per second of one fall-recovery env stepped from Python with
uniform random actions (resets included), for ours (the robocraft package)
or the reference project's env (unified_humanoid_get_up_env, installed in
its own venv beside the project; see docs/python.md). Run the two sides
alternately in the same window and compare the rates:

    python_env_rate.py ours --robot bez1 --seconds 20
    REFERENCE_ENV=/path/to/unified-humanoid-getup python_env_rate.py reference --robot bez1
"""

import argparse
import os
import sys
import time

import numpy as np


def make(side: str, robot: str):
    import gymnasium

    if side == "ours":
        import robocraft  # noqa: F401  (registers the env)

        return gymnasium.make("robocraft/FallRecovery-v0", robot=robot, config={"episode_seconds": 5.0})
    sys.path.insert(0, os.environ.get("REFERENCE_ENV", "."))
    import unified_humanoid_get_up_env  # noqa: F401

    return gymnasium.make("unified-humanoid-get-up-env-standup-v0", robot_name=[robot])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("side", choices=["ours", "reference"])
    p.add_argument("--robot", default="bez1")
    p.add_argument("--seconds", type=float, default=20.0)
    args = p.parse_args()
    env = make(args.side, args.robot)
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    env.reset(seed=0)
    steps, resets, start, in_step = 0, 0, time.perf_counter(), 0.0
    while time.perf_counter() - start < args.seconds:
        action = rng.uniform(low, high).astype(np.float32)
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        in_step += time.perf_counter() - t
        steps += 1
        if term or trunc:
            env.reset()
            resets += 1
    rate = steps / (time.perf_counter() - start)
    # Resets differ in kind: ours settles a new random fall (1000 physics
    # steps) unless it is cached, the reference draws a stored start state.
    print(
        f"{args.side} {args.robot}: {rate:.1f} env steps/s with resets, "
        f"{steps / in_step:.1f} counting step() alone ({steps} steps, {resets} resets)"
    )


if __name__ == "__main__":
    main()
