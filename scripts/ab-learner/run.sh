#!/usr/bin/env bash
# In-process A/B of the learner: CrossQ updates of the agents crate at BASE
# (a commit) and of the work tree, linked into one binary, timed in
# alternating 3-update cycles (ABBA order) for SECONDS. On a shared host
# both builds then meet the same moments of load; separate processes do not.
#
# usage: scripts/ab-learner/run.sh BASE [SECONDS]
# Builds in a temporary workspace outside the repository, with the project's
# target folder and lock file, so only the two agents crates compile.
set -euo pipefail
base=${1:?usage: scripts/ab-learner/run.sh BASE [SECONDS]}
secs=${2:-60}
root=$(git rev-parse --show-toplevel)
git -C "$root" rev-parse --verify --quiet "$base^{commit}" >/dev/null \
  || { echo "error: $base is not a commit of this repository" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
git -C "$root" archive "$base" agents | tar -x -C "$tmp"
mv "$tmp/agents" "$tmp/agents-base"
rm -rf "$tmp/agents-base/tests" "$tmp/agents-base/benches" "$tmp/agents-base/examples"
# The base crate under another name, without its bench targets.
sed -i -e 's/^name = "robocraft-agents"/name = "agents-base"/' -e '/^\[\[bench\]\]/,$d' "$tmp/agents-base/Cargo.toml"
mkdir -p "$tmp/ab/src"
cp "$root/scripts/ab-learner/main.rs" "$tmp/ab/src/main.rs"
cat > "$tmp/ab/Cargo.toml" <<TOML
[package]
name = "ab-learner"
version = "0.1.0"
edition = "2024"
publish = false

[dependencies]
robocraft-agents = { path = "$root/agents" }
agents-base = { path = "../agents-base" }
rand.workspace = true
rand_chacha.workspace = true
TOML
# The project's workspace settings (dependency versions, lints, profiles),
# with these two crates as its members.
# Only the [workspace...] and [profile...] sections; the root package stays out.
awk '/^\[/ { keep = ($0 ~ /^\[(workspace|profile)/) } keep' "$root/Cargo.toml" \
  | sed -e 's/^members = .*/members = ["ab", "agents-base"]/' \
        -e "s|path = \"\\([a-z]*\\)\"|path = \"$root/\\1\"|" > "$tmp/Cargo.toml"
cp "$root/Cargo.lock" "$tmp/Cargo.lock"
CARGO_TARGET_DIR="$root/target" cargo build --release --manifest-path "$tmp/Cargo.toml" -p ab-learner
"$root/target/release/ab-learner" "$secs"
