"""A Python ask/tell searcher over robocraft's design space: Optuna's TPE
proposes morphologies of a robot, the Rust evaluator scores each under the
shipped pretrained policy (J(π0, ψ): mean return over seeded falls), and
the best one is written as an MJCF file.

This is the morphology-search half of the co-design loop (the Rust
``robocraft codesign`` adds the priority buffer and policy finetuning),
with the searcher in Python.

    python examples/optuna_design.py [--robot bez1] [--trials 8] [--falls 4] [--seed 0]
"""

import argparse
import time

import optuna

import robocraft


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="bez1")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--falls", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    space = robocraft.DesignSpace(a.robot)
    policy = robocraft.Policy.load()  # the shipped multi-design policy

    def score(x):
        return float(robocraft.evaluate(policy, [x], falls=a.falls, robot=a.robot, seed=a.seed)["mean_return"][0])

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=a.seed))
    # The initial design first, as the paper's searchers start from it.
    study.enqueue_trial(dict(zip(space.names, space.initial)))
    t = time.time()
    for k in range(a.trials):
        trial = study.ask()
        x = [trial.suggest_float(n, lo, hi) for n, lo, hi in zip(space.names, space.low, space.high)]
        j = score(x)
        study.tell(trial, j)
        print(f"  trial {k}: J = {j:7.2f}" + ("  (initial design)" if k == 0 else ""))
    best = study.best_trial
    x = [best.params[n] for n in space.names]
    path, digest = space.apply(x)
    initial = study.trials[0].value
    changed = sorted(space.named(x).items(), key=lambda kv: -abs(kv[1] - 1))[:3]
    print(f"{a.trials} trials of {space.dim} parameters on {a.robot} in {time.time() - t:.0f} s, "
          f"{a.falls} falls each (seed {a.seed})")
    print(f"  initial design J = {initial:.2f}; best J = {best.value:.2f} (trial {best.number}), "
          f"{100 * (best.value - initial) / abs(initial):+.1f} %")
    print(f"  best design: {path} (largest changes: "
          + ", ".join(f"{n} {v:.3f}" for n, v in changed) + ")")


if __name__ == "__main__":
    main()
