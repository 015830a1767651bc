#!/usr/bin/env python3
"""Learning parity: our CrossQ / SAC against sbx's (and SB3's) on the same env.

Both sides train on RoboCraft's fall-recovery env with the same settings
(``SETTINGS`` below: the reference project's CrossQ-paper block scaled to a
short budget) and are evaluated by the same Python loop on the same fixed
falls after every ``--eval-every`` env steps:

- ``ours``: ``robocraft train`` (the Rust trainer) with a config written
  from ``SETTINGS``; its checkpoints are evaluated through the Python
  package (``robocraft.Policy``); mean Q and critic loss come from its
  TensorBoard events.
- ``sbx``: ``sbx.CrossQ`` / ``sbx.SAC`` on ``gymnasium.make("robocraft/FallRecovery-v0")``
  (the Python package, one env per process-local Rust env); mean Q is the
  critics' training-mode mean over 256 sampled transitions.
- ``sb3``: ``stable_baselines3.SAC`` (torch), the same way.

Usage (in a venv with the robocraft wheel, sbx, jax[cpu], torch, matplotlib;
see scripts/parity/README.md):

    learning.py run --side ours|sbx|sb3 --algo crossq|sac --robot bez1 --seed 0 ROOT
    learning.py report ROOT [--out DIR]

Each run writes ``ROOT/<algo>-<robot>-<side>-s<seed>/result.json`` and is
skipped when that file exists, so a killed sweep resumes where it stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

# The reference project's CrossQ-paper block (hyperparams/crossq.yml:
# lr 1e-3, batch 256, γ 0.99, ent_coef auto, [512, 512, 256], 16 envs,
# 8 updates per env step, learning_starts 1e5 of 15e6) scaled to a budget
# of 1e5 env steps on 2 cores: 4 envs, 1 update per env step, [256, 256]
# networks, learning after 1000 steps. CrossQ's own settings as both
# libraries have them: batch renormalisation (momentum 0.99, 100k warm-up
# steps), Adam β1 0.5, policy delay 3 (set on sbx, whose default is 1).
SETTINGS = {
    "n_envs": 4,
    "net": [256, 256],
    "lr": 1e-3,
    "batch_size": 256,
    "gamma": 0.99,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "updates_per_env_step": 1,
    "policy_delay": {"crossq": 3, "sac": 1},
    "episode_seconds": 5.0,
    "steps": 100_000,
    "eval_every": 20_000,
    "eval_falls": 30,
    "eval_seed": 7_000,
    "log_every": 1_000,
}


# The largest reward a step can pay (R_up 1 + R_pitch 1 + R_vel 0.1 + R_var
# 0.05 + R_collision 0.1) and the largest entropy of the tanh-squashed
# Gaussian on 5 actions (5 ln 2): with them the soft value of any policy is
# at most (R_MAX + γ α H_MAX) / (1 − γ) for the α of the moment.
R_MAX = 2.25
H_MAX = 5 * math.log(2)


def soft_ceiling(alpha: float) -> float:
    g = SETTINGS["gamma"]
    return (R_MAX + g * alpha * H_MAX) / (1 - g)


def q_against_ceiling(r: dict) -> dict:
    """The run's logged mean Q after learning starts against the soft
    ceiling at the α logged at the same step, and against R_MAX / (1 − γ)
    (the plain return bound, which the entropy bonus may pass)."""
    alpha = {s: a for s, a in r.get("ent_coef", []) if a == a}
    plain = R_MAX / (1 - SETTINGS["gamma"])
    worst, last_above_plain = None, None
    for step, q in r.get("mean_q", []):
        if q != q or step <= SETTINGS["learning_starts"] or step not in alpha:
            continue
        margin = q - soft_ceiling(alpha[step])
        if worst is None or margin > worst[0]:
            worst = (margin, step, q, soft_ceiling(alpha[step]))
        if q > plain:
            last_above_plain = step
    return {"worst": worst, "last_above_plain": last_above_plain}


def env_config() -> dict:
    return {"episode_seconds": SETTINGS["episode_seconds"]}


def evaluate(act, robot: str) -> dict:
    """Mean return and get-up success of the deterministic policy `act`
    (observation → env action) on the fixed evaluation falls."""
    import gymnasium

    import robocraft  # noqa: F401  (registers the env)

    env = gymnasium.make("robocraft/FallRecovery-v0", robot=robot, config=env_config())
    returns, successes = [], []
    for k in range(SETTINGS["eval_falls"]):
        obs, _ = env.reset(seed=SETTINGS["eval_seed"] + k)
        total, done, info = 0.0, False, {}
        while not done:
            obs, r, term, trunc, info = env.step(act(obs))
            total += r
            done = term or trunc
        returns.append(total)
        successes.append(bool(info.get("success", False)))
    env.close()
    return {"return": float(np.mean(returns)), "success": float(np.mean(successes))}


def tb_scalars(path: Path) -> dict[str, list[tuple[int, float]]]:
    """Scalars from TensorBoard event files (a minimal TFRecord/protobuf reader)."""
    import struct

    def varint(b, i):
        r = s = 0
        while True:
            c = b[i]
            i += 1
            r |= (c & 0x7F) << s
            s += 7
            if c < 0x80:
                return r, i

    def fields(b):
        i = 0
        while i < len(b):
            key, i = varint(b, i)
            f, t = key >> 3, key & 7
            if t == 0:
                v, i = varint(b, i)
            elif t == 1:
                v, i = b[i : i + 8], i + 8
            elif t == 5:
                v, i = b[i : i + 4], i + 4
            elif t == 2:
                n, i = varint(b, i)
                v, i = b[i : i + n], i + n
            else:
                raise ValueError(f"wire type {t}")
            yield f, v

    out: dict[str, list[tuple[int, float]]] = {}
    for p in sorted(path.glob("events.out.tfevents.*")):
        data, i = p.read_bytes(), 0
        while i + 12 <= len(data):
            n = struct.unpack("<Q", data[i : i + 8])[0]
            rec, i = data[i + 12 : i + 12 + n], i + 12 + n + 4
            step, values = 0, []
            for f, v in fields(rec):
                if f == 2:
                    step = v
                elif f == 5:
                    for f2, v2 in fields(v):
                        if f2 == 1:
                            tag = val = None
                            for f3, v3 in fields(v2):
                                if f3 == 1:
                                    tag = v3.decode()
                                elif f3 == 2:
                                    val = struct.unpack("<f", v3)[0]
                            if tag is not None and val is not None:
                                values.append((tag, val))
            for tag, val in values:
                out.setdefault(tag, []).append((step, val))
    return out


def run_ours(algo: str, robot: str, seed: int, out: Path, binary: Path, ent_coef_loss: str) -> dict:
    import robocraft

    s = SETTINGS
    train_dir = out / "train"
    config = f"""robots = ["{robot}"]
total_steps = {s["steps"]}
num_envs = {s["n_envs"]}
checkpoint_every = {s["eval_every"]}
eval_episodes = 0
[agent]
algorithm = "{algo}"
actor_hidden = {s["net"]}
critic_hidden = {s["net"]}
lr = {s["lr"]}
gamma = {s["gamma"]}
batch_size = {s["batch_size"]}
policy_delay = {s["policy_delay"][algo]}
ent_coef_loss = "{ent_coef_loss}"
seed = {seed}
[trainer]
buffer_size = {s["buffer_size"]}
learning_starts = {s["learning_starts"]}
updates_per_step = {float(s["updates_per_env_step"])}
seed = {seed}
log_every = {s["log_every"]}
[env]
episode_seconds = {s["episode_seconds"]}
"""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.toml").write_text(config)
    start = time.time()
    subprocess.run(
        [str(binary), "train", "--config", str(out / "config.toml"), "--out", str(train_dir)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    seconds = time.time() - start
    evals = []
    for ckpt in sorted((train_dir / "checkpoints").glob("step_*")):
        step = int(ckpt.name.split("_")[1])
        policy = robocraft.Policy.load(ckpt)
        evals.append({"step": step, **evaluate(lambda o: policy.act(o, deterministic=True), robot)})
    tb = tb_scalars(train_dir)
    return {
        "evals": evals,
        "mean_q": tb.get("train/mean_q", []),
        "critic_loss": tb.get("train/critic_loss", []),
        "ent_coef": tb.get("train/ent_coef", []),
        "q_bound_high": tb.get("train/q_bound_high", []),
        "train_seconds": seconds,
    }


def run_python(side: str, algo: str, robot: str, seed: int, out: Path) -> dict:
    import gymnasium
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    import robocraft  # noqa: F401

    s = SETTINGS
    n = s["n_envs"]

    def make(i):
        return lambda: gymnasium.make("robocraft/FallRecovery-v0", robot=robot, config=env_config())

    venv = DummyVecEnv([make(i) for i in range(n)])
    common = dict(
        learning_rate=s["lr"],
        buffer_size=s["buffer_size"],
        learning_starts=s["learning_starts"],
        batch_size=s["batch_size"],
        gamma=s["gamma"],
        train_freq=1,
        gradient_steps=n * s["updates_per_env_step"],
        seed=seed,
        verbose=0,
    )
    if side == "sbx":
        import jax
        import jax.numpy as jnp
        import sbx

        cls = {"crossq": sbx.CrossQ, "sac": sbx.SAC}[algo]
        model = cls(
            "MlpPolicy",
            venv,
            policy_delay=s["policy_delay"][algo],
            policy_kwargs={"net_arch": list(s["net"])},
            **common,
        )
    else:
        import torch
        from stable_baselines3 import SAC

        # One thread: on a shared 2-core machine a second torch thread spins
        # against the other work rather than helping (batch-256 matmuls).
        torch.set_num_threads(1)
        if algo != "sac":
            raise SystemExit("sb3 side: only --algo sac")
        model = SAC("MlpPolicy", venv, policy_kwargs={"net_arch": list(s["net"])}, **common)

    def mean_q() -> float:
        if model.replay_buffer.size() < s["batch_size"]:
            return math.nan
        batch = model.replay_buffer.sample(s["batch_size"])
        obs, act = batch.observations.numpy(), batch.actions.numpy()
        if side == "sbx":
            qf = model.policy.qf_state
            variables = {"params": qf.params}
            if hasattr(qf, "batch_stats"):
                variables["batch_stats"] = qf.batch_stats
                q, _ = qf.apply_fn(variables, obs, act, train=True, mutable=["batch_stats"])
            else:
                # sbx's SAC keeps the whole variable dict ({"params": ...}) as its params.
                q = qf.apply_fn(qf.params, obs, act)
            return float(jnp.mean(q))
        import torch

        with torch.no_grad():
            q = model.critic(torch.as_tensor(obs), torch.as_tensor(act))
            return float(torch.stack([x.mean() for x in q]).mean())

    def entropy_coefficient() -> float | None:
        # α itself, read from the optimiser's state at this step (the
        # logger's entry is the last train() call's).
        if side == "sbx":
            params = getattr(getattr(model, "ent_coef_state", None), "params", {})
            if "log_ent_coef" in params:
                return float(jnp.exp(params["log_ent_coef"]))
            return None
        return float(model.log_ent_coef.exp().item()) if model.log_ent_coef is not None else None

    record = {"mean_q": [], "critic_loss": [], "ent_coef": [], "evals": []}

    class Probe(BaseCallback):
        def _on_step(self) -> bool:
            t = self.num_timesteps
            if t % s["log_every"] < n:
                record["mean_q"].append((t, mean_q()))
                loss = model.logger.name_to_value.get("train/critic_loss")
                if loss is not None:
                    record["critic_loss"].append((t, float(loss)))
                alpha = entropy_coefficient()
                if alpha is not None:
                    record["ent_coef"].append((t, alpha))
            if t % s["eval_every"] < n:
                step = t - t % s["eval_every"]
                act = lambda o: model.predict(o, deterministic=True)[0]  # noqa: E731
                record["evals"].append({"step": step, **evaluate(act, robot)})
            return True

    start = time.time()
    model.learn(total_timesteps=s["steps"], callback=Probe())
    record["train_seconds"] = time.time() - start
    return record


def cmd_run(args) -> None:
    for key in ("steps", "eval_every", "eval_falls"):
        if getattr(args, key) is not None:
            SETTINGS[key] = getattr(args, key)
    # Ours with sbx 0.28's / SB3's form of the entropy loss is its own side.
    side = args.side + ("-log" if args.side == "ours" and args.ent_coef_loss == "log" else "")
    name = f"{args.algo}-{args.robot}-{side}-s{args.seed}"
    out = Path(args.root) / name
    if (out / "result.json").exists():
        print(f"{name}: done already")
        return
    if out.exists() and not (args.side == "ours" and (out / "train").is_dir()):
        # A killed sbx/SB3 run starts over (only finished runs are kept);
        # ours resumes its training run exactly from the last checkpoint
        # (its train_seconds then count the resumed part only).
        shutil.rmtree(out)
    if args.side == "ours":
        result = run_ours(args.algo, args.robot, args.seed, out, Path(args.robocraft), args.ent_coef_loss)
    else:
        result = run_python(args.side, args.algo, args.robot, args.seed, out)
    result.update(
        {"side": side, "algo": args.algo, "robot": args.robot, "seed": args.seed, "settings": SETTINGS}
    )
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "result.json.tmp"
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, out / "result.json")
    last = result["evals"][-1] if result["evals"] else {}
    print(f"{name}: {last} in {result['train_seconds']:.0f} s")


def cmd_report(args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = [json.loads(p.read_text()) for p in sorted(Path(args.root).glob("*/result.json"))]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in results:
        groups.setdefault((r["algo"], r["robot"]), []).append(r)
    out = Path(args.out or args.root)
    out.mkdir(parents=True, exist_ok=True)
    lines = []
    for (algo, robot), rs in sorted(groups.items()):
        sides = sorted({r["side"] for r in rs})
        fig, axes = plt.subplots(1, 4, figsize=(18, 4))
        for side, colour in zip(sides, ["tab:blue", "tab:orange", "tab:green"]):
            for r in (r for r in rs if r["side"] == side):
                label = f"{side} s{r['seed']}"
                steps = [e["step"] for e in r["evals"]]
                axes[0].plot(steps, [e["return"] for e in r["evals"]], color=colour, marker="o", label=label)
                axes[1].plot(steps, [100 * e["success"] for e in r["evals"]], color=colour, marker="o")
                for ax, key in ((axes[2], "mean_q"), (axes[3], "critic_loss")):
                    pts = [(a, b) for a, b in r.get(key, []) if b == b]
                    if pts:
                        ax.plot(*zip(*pts), color=colour, alpha=0.7)
        for ax, title in zip(axes, ["eval return", "eval success %", "mean Q", "critic loss"]):
            ax.set_title(f"{algo} {robot}: {title}")
            ax.set_xlabel("env steps")
        axes[3].set_yscale("log")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        png = out / f"parity-{algo}-{robot}.png"
        fig.savefig(png, dpi=90)
        plt.close(fig)
        lines.append(f"\n### {algo}, {robot} ({SETTINGS['eval_falls']} falls per point, seeds per side in brackets)\n")
        steps = sorted({e["step"] for r in rs for e in r["evals"]})
        header = "| env steps | " + " | ".join(f"{s} return | {s} success" for s in sides) + " |"
        lines += [header, "|" + "---|" * (1 + 2 * len(sides))]
        for step in steps:
            cells = []
            for side in sides:
                ev = [e for r in rs if r["side"] == side for e in r["evals"] if e["step"] == step]
                if ev:
                    rets = [e["return"] for e in ev]
                    succ = [100 * e["success"] for e in ev]
                    cells.append(f"{np.mean(rets):.1f} [{min(rets):.1f}, {max(rets):.1f}] ({len(ev)})")
                    cells.append(f"{np.mean(succ):.0f} % [{min(succ):.0f}, {max(succ):.0f}]")
                else:
                    cells += ["-", "-"]
            lines.append(f"| {step} | " + " | ".join(cells) + " |")
        peak = {
            side: max(
                (max((b for _, b in r.get("mean_q", []) if b == b), default=math.nan) for r in rs if r["side"] == side),
                default=math.nan,
            )
            for side in sides
        }
        secs = {side: np.mean([r["train_seconds"] for r in rs if r["side"] == side]) for side in sides}
        lines.append(
            "\nPeak mean Q: "
            + ", ".join(f"{s} {peak[s]:.1f}" for s in sides)
            + "; training wall time: "
            + ", ".join(f"{s} {secs[s]:.0f} s" for s in sides)
            + f". Plot: `{png.name}`."
        )
    lines.append(
        "\n### Mean Q against the ceiling\n\n"
        f"Per run, after learning starts: the largest margin of the logged mean Q over the soft ceiling "
        f"(R_MAX {R_MAX} a step plus γαH_MAX, H_MAX = 5 ln 2, at the α logged at that step; negative: inside), "
        f"and the last logged step at which mean Q was above the plain return bound R_MAX/(1 − γ) = "
        f"{R_MAX / (1 - SETTINGS['gamma']):.0f}, which the entropy bonus may pass while α is large.\n"
    )
    lines += ["| run | worst margin (step: Q, ceiling) | last step above plain bound |", "|---|---|---|"]
    for r in sorted(results, key=lambda r: (r["algo"], r["robot"], r["side"], r["seed"])):
        c = q_against_ceiling(r)
        w = c["worst"]
        cell = "-" if w is None else f"{w[0]:+.1f} ({w[1]}: {w[2]:.1f}, {w[3]:.1f})"
        lines.append(
            f"| {r['algo']} {r['robot']} {r['side']} s{r['seed']} | {cell} | {c['last_above_plain'] or 'never'} |"
        )
    (out / "parity.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--side", choices=["ours", "sbx", "sb3"], required=True)
    r.add_argument("--algo", choices=["crossq", "sac"], required=True)
    r.add_argument("--robot", default="bez1")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--robocraft", default=str(Path(__file__).resolve().parents[2] / "target/release/robocraft"))
    r.add_argument(
        "--ent-coef-loss",
        choices=["alpha", "log"],
        default="alpha",
        help="ours: the entropy coefficient's loss (alpha: our default; log: sbx 0.28's and SB3's); "
        "'log' runs are the side 'ours-log'",
    )
    r.add_argument("--steps", type=int, help="env steps (default: SETTINGS)")
    r.add_argument("--eval-every", type=int, help="env steps between evaluations")
    r.add_argument("--eval-falls", type=int, help="evaluation falls per point")
    r.add_argument("root")
    r.set_defaults(func=cmd_run)
    q = sub.add_parser("report")
    q.add_argument("root")
    q.add_argument("--out")
    q.set_defaults(func=cmd_report)
    args = p.parse_args()
    args.func(args)


if __name__ == "__main__":
    sys.exit(main())
