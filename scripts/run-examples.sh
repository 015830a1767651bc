#!/usr/bin/env bash
# Smoke-runs every example of examples/ on short budgets (`make examples`,
# which `make test` runs after building them with `cargo build --release
# --examples`): each must exit 0, and custom_agent must beat the
# zero-action policy on the same seeded falls by the margin below. A
# minute or so each in release on two cores.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
dir="${1:-$root/target/release/examples}"
run() {
  local name=$1
  shift
  echo "== example $name $*"
  local start=$SECONDS
  "$dir/$name" "$@"
  echo "== example $name: ok in $((SECONDS - start)) s"
}
run random_agent bez1 2
# The planner against the zero-action policy on the same falls: at least 30
# more return per episode (of up to 225; measured: about 90 more).
run custom_agent bez1 --falls 3 --plans 4 --expect-gain 30
run train_sac bez1 1200
run finetune_gain bez1 --falls 4 --steps 200
