#!/usr/bin/env bash
# The candle backend on a CUDA GPU (issue 48, item 3), ready for the first
# machine with one. NOT YET RUN: it was written on machines without a GPU,
# so no GPU figure exists yet (README and docs/candle_backend.md say which
# paths were measured on which hardware).
#
# It builds robocraft with CUDA (`--features robocraft-agents/cuda`: needs
# the CUDA toolkit's nvcc, and network access or vendored sources for
# cudarc the first time); checks that candle on the GPU makes the same
# updates as candle on the CPU (tests/backends.rs,
# candle_on_cuda_updates_as_candle_on_the_cpu: SAC and CrossQ, 1 and 10
# updates, within 1e-3 of each tensor's scale); then prints
# `robocraft bench learner` with the candle backend on the CPU and on the
# GPU, each beside the fused CPU path measured in the same run.
# Usage: scripts/gpu_check.sh [SECONDS per measurement, default 3]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here/.."
seconds="${1:-3}"
export LD_LIBRARY_PATH="${LD_LIBRARY_PATH:-$PWD/.mujoco/lib}"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader ||
  echo "warning: nvidia-smi failed; the CUDA steps below will say why" >&2
cargo build --release -p robocraft --features robocraft-agents/cuda
cargo test --release -p robocraft-agents --features cuda --test backends \
  candle_on_cuda_updates_as_candle_on_the_cpu -- --nocapture
for device in cpu cuda; do
  echo "== bench learner, candle on $device =="
  target/release/robocraft bench learner --seconds "$seconds" --device "$device"
done
