#!/usr/bin/env bash
# Installs robocraft into PREFIX (default ~/.local) so that it runs from any
# folder without the checkout (`make install [PREFIX=...]` builds it first):
#
#   PREFIX/bin/robocraft                      a launcher: checks that MuJoCo is there, then runs
#   PREFIX/lib/robocraft/robocraft            the binary (it finds the library beside itself)
#   PREFIX/lib/robocraft/libmujoco.so.3.17.0  MuJoCo, from .mujoco/lib (scripts/setup-mujoco.sh)
#   PREFIX/lib/robocraft/assets/              robots, the shipped policies, configs
#
# ROBOCRAFT_BIN picks the binary (default target/release/robocraft). The
# launcher honours ROBOCRAFT_MUJOCO_DIR (a folder holding the library) and
# the binary ROBOCRAFT_ASSETS (an assets folder), as a checkout's build does.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
prefix="${1:-${PREFIX:-$HOME/.local}}"
bin="${ROBOCRAFT_BIN:-$root/target/release/robocraft}"
version="$(sed -n 's/^version="\(.*\)"$/\1/p' "$root/scripts/setup-mujoco.sh")"
lib="$root/.mujoco/lib/libmujoco.so.$version"
[ -x "$bin" ] || { echo "install: no binary at $bin: run \`cargo build --release\` (or \`make install\`)" >&2; exit 1; }
[ -e "$lib" ] || { echo "install: no MuJoCo at $lib: run scripts/setup-mujoco.sh (or \`make install\`)" >&2; exit 1; }

dest="$prefix/lib/robocraft"
mkdir -p "$prefix/bin" "$prefix/lib"
# A fresh folder beside the old one, swapped in at the end: an install that
# fails halfway leaves the previous one working.
new="$(mktemp -d "$prefix/lib/.robocraft.XXXXXX")"
trap 'rm -rf "$new"' EXIT
cp "$bin" "$new/robocraft"
cp "$lib" "$new/"
cp -R "$root/assets" "$new/assets"
chmod 755 "$new"
rm -rf "$dest"
mv "$new" "$dest"
trap - EXIT

launcher="$prefix/bin/robocraft"
cat >"$launcher.tmp" <<LAUNCHER
#!/bin/sh
# robocraft's launcher (written by scripts/install.sh): the binary links
# MuJoCo dynamically, and without this check a missing library ends it
# before main with the loader's bare "cannot open shared object file".
self="\$0"
if command -v readlink >/dev/null 2>&1; then self="\$(readlink -f -- "\$0")"; fi
bindir="\${self%/*}"
home="\${bindir%/*}/lib/robocraft"
mujoco="\${ROBOCRAFT_MUJOCO_DIR:-\$home}"
if [ ! -e "\$mujoco/libmujoco.so.$version" ]; then
  echo "robocraft: MuJoCo $version (libmujoco.so.$version) is not in \$mujoco: reinstall with scripts/install.sh from a checkout (it copies the library there), or set ROBOCRAFT_MUJOCO_DIR to a folder holding it (scripts/setup-mujoco.sh fetches it into .mujoco/lib)" >&2
  exit 127
fi
LD_LIBRARY_PATH="\$mujoco\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}" exec "\$home/robocraft" "\$@"
LAUNCHER
chmod 755 "$launcher.tmp"
mv "$launcher.tmp" "$launcher"
echo "installed robocraft into $prefix (run $launcher; add $prefix/bin to PATH)"
