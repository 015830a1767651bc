#!/usr/bin/env bash
# The learning-parity sweep: our CrossQ (with its default entropy loss and
# with sbx 0.28's) against sbx's on the given robots and seeds, alternating
# sides so that a sweep cut short stays balanced; then
# SAC against SB3's on the first robot. Finished runs are skipped, so the
# same command resumes a killed sweep. Usage:
#   scripts/parity/sweep.sh ROOT [ROBOTS] [SEEDS]     (defaults: "bez1 sigmaban", "0 1 2")
# with the venv of scripts/parity/README.md active (python = that venv's).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$1"
robots="${2:-bez1 sigmaban}"
seeds="${3:-0 1 2}"
bin="${ROBOCRAFT_BIN:-$here/../../target/release/robocraft}"
export LD_LIBRARY_PATH="${LD_LIBRARY_PATH:-$here/../../.mujoco/lib}"
for robot in $robots; do
  for seed in $seeds; do
    for side in ours sbx; do
      python "$here/learning.py" run --side "$side" --algo crossq --robot "$robot" --seed "$seed" --robocraft "$bin" "$root"
    done
    # Ours with sbx 0.28's form of the entropy coefficient's loss (side ours-log).
    python "$here/learning.py" run --side ours --ent-coef-loss log --algo crossq --robot "$robot" --seed "$seed" --robocraft "$bin" "$root"
  done
done
first="${robots%% *}"
for seed in $seeds; do
  for side in ours sb3; do
    python "$here/learning.py" run --side "$side" --algo sac --robot "$first" --seed "$seed" --robocraft "$bin" "$root"
  done
done
python "$here/learning.py" report "$root"
