#!/usr/bin/env bash
# Fetches MuJoCo 3.17.0 from its PyPI wheel (the one set-up step that needs the
# network) and unpacks the shared library and headers into .mujoco/ at the
# repository root, where .cargo/config.toml points mujoco-rs.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
dest="$root/.mujoco"
version="3.17.0"
if [ -e "$dest/lib/libmujoco.so" ] && [ -e "$dest/lib/libmujoco.so.$version" ]; then
  exit 0
fi
python=${PYTHON:-python3}
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "robocraft: fetching mujoco==$version from PyPI (one-time set-up)" >&2
"$python" -m pip download --quiet --no-deps --only-binary=:all: "mujoco==$version" -d "$tmp"
wheel="$(ls "$tmp"/mujoco-"$version"-*.whl | head -n 1)"
"$python" - "$wheel" "$tmp/x" <<'PY'
import sys, zipfile
wheel, out = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name.startswith("mujoco/include/") or name.startswith("mujoco/libmujoco.so"):
            z.extract(name, out)
PY
mkdir -p "$dest/lib"
rm -rf "$dest/include"
cp "$tmp/x/mujoco/libmujoco.so.$version" "$dest/lib/"
ln -sf "libmujoco.so.$version" "$dest/lib/libmujoco.so"
cp -r "$tmp/x/mujoco/include" "$dest/include"
echo "robocraft: MuJoCo $version is in $dest" >&2
