"""Python-side throughput of robocraft's vector env against the Rust
VectorEnv it wraps, in one process, on the same work.

Both step the same Rust VectorEnv (the Python env's own, from Rust with
no Python between steps, `rust_steps_per_second`, and through the Python
`step`) from the same reset with the same (seeded, uniform random)
actions, so they pass through the same states: the difference is what the Python side adds (NumPy in and
out, the info dicts, the GIL hand-over). The config is `robocraft bench
env`'s (a pool of 32 falls, settled in a warm-up before timing). Rounds of
the two alternate; the median of each is printed with the ratio.

    python examples/bench_vector.py [--robot sigmaban] [--envs 8] [--threads 1 2] [--steps 300] [--rounds 7]
"""

import argparse
import os
import statistics
import tempfile
import time

import numpy as np

import robocraft

CONFIG = {"falls": {"pool_size": 32}}


def python_rate(venv, actions, seed):
    venv.reset(seed=seed)
    t = time.perf_counter()
    for a in actions:
        venv.step(a)
    return actions.shape[0] * actions.shape[1] / (time.perf_counter() - t)


def single_rate(robot, steps, seed):
    """One Python env (``gymnasium.Env`` over one Rust env): control steps per second."""
    env = robocraft.FallRecoveryEnv(robot, config=CONFIG)
    rng = np.random.default_rng(seed)
    acts = rng.uniform(-2 * np.pi, 2 * np.pi, size=(steps, 5)).astype(np.float32)
    env.reset(seed=seed)
    for a in acts[:50]:  # warm-up
        env.step(a)
    rates = []
    for _ in range(5):
        env.reset(seed=seed)
        t = time.perf_counter()
        n = 0
        for a in acts:
            *_, term, trunc, _ = env.step(a)
            n += 1
            if term or trunc:
                env.reset()
        rates.append(n / (time.perf_counter() - t))
    return statistics.median(rates)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="sigmaban")
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=300, help="vector steps per round")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--seed", type=int, default=7)
    a = ap.parse_args()
    os.environ.setdefault("ROBOCRAFT_MORPHOLOGY_DIR", tempfile.mkdtemp(prefix="robocraft-bench-"))
    rng = np.random.default_rng(3)
    actions = rng.uniform(-2 * np.pi, 2 * np.pi, size=(a.steps, a.envs, 5)).astype(np.float32)
    print(f"robot {a.robot}, {a.envs} envs, {a.steps} vector steps per round, {a.rounds} rounds each, "
          f"{os.cpu_count()} cores")
    worst = None
    for threads in a.threads:
        venv = robocraft.FallRecoveryVectorEnv(a.envs, a.robot, config=CONFIG, threads=threads)
        # Warm-up: settles the pool's falls (they are cached per process).
        python_rate(venv, actions, a.seed)
        venv._core.rust_steps_per_second(actions, a.seed)
        py, rs = [], []
        for r in range(a.rounds):
            order = ("py", "rs") if r % 2 == 0 else ("rs", "py")
            for who in order:
                if who == "py":
                    py.append(python_rate(venv, actions, a.seed))
                else:
                    rs.append(venv._core.rust_steps_per_second(actions, a.seed))
        p, q = statistics.median(py), statistics.median(rs)
        ratio = p / q
        worst = ratio if worst is None else min(worst, ratio)
        print(f"  {threads} thread(s): Python vector env {p:8.0f} steps/s, Rust VectorEnv {q:8.0f} steps/s, "
              f"Python / Rust {ratio:.3f}  (rounds: Python {min(py):.0f}-{max(py):.0f}, Rust {min(rs):.0f}-{max(rs):.0f})")
    print(f"  single Python env: {single_rate(a.robot, 400, a.seed):8.0f} steps/s")
    target = 0.9
    print(f"target: Python vector env within 10 % of the Rust VectorEnv: worst ratio {worst:.3f} "
          f"{'PASS' if worst >= target else 'FAIL'}")


if __name__ == "__main__":
    main()
