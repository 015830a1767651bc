#!/usr/bin/env python3
"""Learning per CPU-hour: train a setting for a CPU-time budget, evaluate its
checkpoints on held-out falls, and tabulate and plot return and success
against CPU-hours.

Each cell is one settings file (a `robocraft train` config; a `[ppo]`
section makes it a PPO run), one robot, one seed and one budget:

    cpu_hours.py run --config docs/learning_per_cpu_hour/configs/crossq_utd1_4envs.toml \\
        --robot sigmaban --seed 0 --minutes 20 ROOT
    cpu_hours.py run --config docs/learning_per_cpu_hour/configs/crossq_utd1_4envs_paperwidth.toml \\
        --robot bez1 --seed 0 --minutes 15 --init-from assets/policy_distilled ROOT     # finetuning π0
    cpu_hours.py report ROOT [--out DIR]

`run` trains into `ROOT/<config>-<robot>-s<seed>/train` with
`robocraft train --cpu-budget MINUTES` (process CPU time, all threads, all
sessions: fair between settings with different thread counts and on a
shared machine), then evaluates up to `--points` checkpoints spaced evenly
in CPU time (and the last one) with `robocraft eval` on `--falls` held-out
falls (seed `--eval-seed`, 5 s, domain randomisation on; the training runs
draw their falls from other seeds). Every step is resumable: a killed run
resumes its training from its newest checkpoint, and evaluations already
done are kept (`eval_<step>.csv`). A larger `--minutes` on the same cell
carries its training on. `result.json` holds the curve: per evaluated
checkpoint its env step, CPU-hours and wall-hours spent (from the
checkpoint's `spent.json`), mean return and success rate.

`report` writes `ROOT/study.md` (one row per cell: the last point and the
best point) and `ROOT/study.png` (return and success against CPU-hours) when
matplotlib is there.

Only the standard library is needed for `run`; `report` plots with
matplotlib if it can import it.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT_DIR = Path(__file__).resolve().parents[2]


def checkpoints(train_dir: Path) -> list[tuple[int, Path]]:
    ck = train_dir / "checkpoints"
    if not ck.is_dir():
        return []
    out = []
    for d in ck.glob("step_*"):
        if d.is_dir() and not d.is_symlink() and (d / "spent.json").is_file():
            out.append((int(d.name.split("_")[1]), d))
    return sorted(out)


def spent(ckpt: Path) -> dict:
    # The record is sealed JSON; the binary checks the seal when it resumes,
    # here only the two figures are read.
    data = json.loads((ckpt / "spent.json").read_text())
    return {"cpu_seconds": float(data["cpu_seconds"]), "wall_seconds": float(data["wall_seconds"])}


def pick(points: list[tuple[int, Path, float]], n: int) -> list[tuple[int, Path, float]]:
    """Up to n checkpoints spaced evenly in CPU time, the last one always."""
    if len(points) <= n:
        return points
    last = points[-1][2]
    chosen = []
    for k in range(1, n + 1):
        target = last * k / n
        best = min(points, key=lambda p: abs(p[2] - target))
        if best not in chosen:
            chosen.append(best)
    if points[-1] not in chosen:
        chosen.append(points[-1])
    return sorted(chosen, key=lambda p: p[0])


def evaluate(binary: str, ckpt: Path, robot: str, falls: int, seed: int, csv_path: Path) -> dict:
    if not csv_path.is_file():
        tmp = csv_path.with_suffix(".csv.tmp")
        subprocess.run(
            [binary, "eval", "--policy", str(ckpt), "--robot", robot, "--episodes", str(falls),
             "--seed", str(seed), "--episode-seconds", "5", "--envs", "2",
             "--episodes-csv", str(tmp)],
            check=True, stdout=subprocess.DEVNULL,
        )
        os.replace(tmp, csv_path)
    rows = list(csv.DictReader(csv_path.open()))
    rets = [float(r["return"]) for r in rows]
    succ = [r["success"].strip().lower() in ("1", "true") for r in rows]
    return {"return": sum(rets) / len(rets), "success": sum(succ) / len(succ), "episodes": len(rows)}


def cmd_run(a) -> None:
    config = Path(a.config)
    name = f"{config.stem}-{a.robot}-s{a.seed}"
    if a.init_from:
        name += f"-from-{Path(a.init_from).name}"
    cell = Path(a.root) / name
    cell.mkdir(parents=True, exist_ok=True)
    train_dir = cell / "train"
    cmd = [a.robocraft, "train", "--config", str(config), "--robots", a.robot, "--seed", str(a.seed),
           f"--cpu-budget={a.minutes}", "--out", str(train_dir)]
    # The run folder records the policy a finetuning cell started from; a resume must name it again.
    if a.init_from:
        cmd += ["--init-from", a.init_from]
    start = time.time()
    with (cell / "train.log").open("a") as log:
        subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT)
    print(f"{name}: trained for {a.minutes} CPU minutes in {time.time() - start:.0f} s wall", flush=True)
    points = [(s, d, spent(d)["cpu_seconds"]) for s, d in checkpoints(train_dir)]
    curve = []
    for step, ckpt, _ in pick(points, a.points):
        e = evaluate(a.robocraft, ckpt, a.robot, a.falls, a.eval_seed, cell / f"eval_{step:010}.csv")
        sp = spent(ckpt)
        curve.append({"step": step, "cpu_hours": sp["cpu_seconds"] / 3600,
                      "wall_hours": sp["wall_seconds"] / 3600, **e})
        print(f"  step {step}: {sp['cpu_seconds'] / 60:.1f} CPU min, return {e['return']:.1f}, "
              f"success {100 * e['success']:.0f} % of {e['episodes']}", flush=True)
    result = {"config": config.name, "config_text": config.read_text(), "robot": a.robot,
              "seed": a.seed, "minutes": a.minutes, "eval_seed": a.eval_seed, "falls": a.falls,
              "init_from": a.init_from, "curve": curve}
    tmp = cell / "result.json.tmp"
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, cell / "result.json")


def cmd_report(a) -> None:
    root = Path(a.root)
    out = Path(a.out) if a.out else root
    results = [json.loads(p.read_text()) for p in sorted(root.glob("*/result.json"))]
    lines = ["| setting | robot | seed | budget (CPU min) | env steps | return at the end | success at the end | best return (at CPU min) | falls |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        if not r["curve"]:
            continue
        last = r["curve"][-1]
        best = max(r["curve"], key=lambda p: p["return"])
        setting = Path(r["config"]).stem
        if r.get("init_from"):
            setting += f" from {r['init_from']}"
        lines.append(
            f"| {setting} | {r['robot']} | {r['seed']} | {r['minutes']:g} | {last['step']} | "
            f"{last['return']:.1f} | {100 * last['success']:.0f} % | {best['return']:.1f} "
            f"({60 * best['cpu_hours']:.0f}) | {last['episodes']} |")
    (out / "study.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("no matplotlib: no plot", file=sys.stderr)
        return
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for ax in (ax1, ax2):
        ax.set_prop_cycle(color=plt.cm.tab20.colors)  # a colour per cell, for up to 20 cells
    for r in results:
        xs = [p["cpu_hours"] for p in r["curve"]]
        label = f"{Path(r['config']).stem} {r['robot']} s{r['seed']}" + (f" from {r['init_from']}" if r.get("init_from") else "")
        ax1.plot(xs, [p["return"] for p in r["curve"]], marker="o", label=label)
        ax2.plot(xs, [100 * p["success"] for p in r["curve"]], marker="o", label=label)
    ax1.set(xlabel="CPU-hours", ylabel="mean return (held-out falls)")
    ax2.set(xlabel="CPU-hours", ylabel="success (%)", ylim=(-5, 105))
    ax2.legend(fontsize=7, loc="upper right")  # success curves sit low; the legend hides least there
    fig.tight_layout()
    fig.savefig(out / "study.png", dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="train one cell for a CPU budget and evaluate it")
    r.add_argument("--config", required=True)
    r.add_argument("--robot", default="sigmaban")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--minutes", type=float, required=True, help="CPU minutes of training")
    r.add_argument("--points", type=int, default=6, help="checkpoints to evaluate")
    r.add_argument("--falls", type=int, default=30, help="held-out falls per point")
    r.add_argument("--eval-seed", type=int, default=7)
    r.add_argument("--init-from", help="finetune: start from this checkpoint's networks (the cell's name says so; repeat it to resume)")
    r.add_argument("--robocraft", default=str(ROOT_DIR / "target/release/robocraft"))
    r.add_argument("root")
    q = sub.add_parser("report", help="tabulate and plot every cell under ROOT")
    q.add_argument("root")
    q.add_argument("--out")
    a = p.parse_args()
    {"run": cmd_run, "report": cmd_report}[a.cmd](a)


if __name__ == "__main__":
    main()
