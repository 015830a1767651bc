"""Stable-Baselines3's SAC on robocraft's fall-recovery env, for a small
seeded budget, against a random policy on the same seeded falls.

Needs stable-baselines3 (and torch), which the CI venv leaves out; see
docs/python.md for the venv. Prints the trained, random and zero-action
mean returns over the same evaluation falls, and the margin over random;
exits with status 1 when the trained policy does not beat random by the
stated margin.

    python examples/train_sac.py [--robot bez1] [--steps 8000] [--seed 0]
"""

import argparse
import time

import numpy as np
import torch

import robocraft

# 5 s episodes (the reference env's), the env's defaults otherwise
# (domain randomisation on).
CONFIG = {"episode_seconds": 5.0}
EVAL_FALLS = 10
# The trained policy's mean return must exceed the random policy's by this
# factor on the same falls.
MARGIN = 1.5


def evaluate(env, act, falls=EVAL_FALLS, seed=1000):
    """Mean return of ``act(obs) -> action`` over seeded falls: episode i is
    reset with seed ``seed + i`` from fall i of a pool no training episode
    drew from (``(seed, i)``)."""
    returns = []
    for i in range(falls):
        obs, _ = env.reset(seed=seed + i, options={"fall": (seed, i)})
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(act(obs))
            ret += r
            done = term or trunc
        returns.append(ret)
    return float(np.mean(returns)), float(np.std(returns))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="bez1")
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    env = robocraft.FallRecoveryEnv(a.robot, config=CONFIG)
    model = SAC(
        "MlpPolicy",
        env,
        learning_starts=500,
        batch_size=256,
        # For a budget of minutes: a fixed, small entropy coefficient (SB3's
        # automatic one starts at 1.0 and keeps the policy near uniform,
        # random-like, for the whole run) and a short horizon (γ = 0.95),
        # which credits the per-step terms first.
        ent_coef=0.01,
        gamma=0.95,
        policy_kwargs={"net_arch": [256, 256]},
        seed=a.seed,
        verbose=0,
    )
    t = time.time()
    model.learn(total_timesteps=a.steps)
    train_s = time.time() - t

    eval_env = robocraft.FallRecoveryEnv(a.robot, config=CONFIG)
    trained = evaluate(eval_env, lambda o: model.predict(o, deterministic=True)[0])
    rng = np.random.default_rng(a.seed)
    space = eval_env.action_space
    random = evaluate(eval_env, lambda o: rng.uniform(space.low, space.high).astype(np.float32))
    zero = evaluate(eval_env, lambda o: np.zeros(5, dtype=np.float32))
    print(f"SAC on {a.robot}, {a.steps} env steps (seed {a.seed}, {train_s:.0f} s), "
          f"{EVAL_FALLS} evaluation falls of {CONFIG['episode_seconds']} s")
    print(f"  trained (deterministic) {trained[0]:7.2f} ± {trained[1]:.2f}")
    print(f"  random                  {random[0]:7.2f} ± {random[1]:.2f}")
    print(f"  zero action             {zero[0]:7.2f} ± {zero[1]:.2f}")
    ratio = trained[0] / max(random[0], 1e-9)
    ok = ratio >= MARGIN
    print(f"margin: trained / random = {ratio:.2f} (+{trained[0] - random[0]:.2f}); "
          f"target >= {MARGIN}: {'PASS' if ok else 'FAIL'}")
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
