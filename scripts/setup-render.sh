#!/usr/bin/env bash
# What MuJoCo's offscreen renderer needs (`robocraft render`, `robocraft
# video`, the reports' pictures, the render tests): GLVND's libEGL, Mesa's
# EGL vendor library and Mesa's DRI drivers (llvmpipe: software
# rasterisation, no GPU and no display needed). These three are what a
# render loads (checked with LD_DEBUG=libs; libGL, libOpenGL and libGLES are
# not used). On Debian/Ubuntu, as root, the missing ones are apt-get
# installed; otherwise the command to run is printed. This never fails the
# build: everything but rendering works without them.
set -u
packages="libegl1 libegl-mesa0 libgl1-mesa-dri"
if ! command -v dpkg-query >/dev/null 2>&1; then
  if ! ldconfig -p 2>/dev/null | grep -q 'libEGL\.so\.1'; then
    echo "robocraft: rendering needs EGL and Mesa's EGL and DRI drivers (Debian: $packages); install them with your package manager" >&2
  fi
  exit 0
fi
missing=""
for p in $packages; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "robocraft: installing the renderer's packages:$missing" >&2
  export DEBIAN_FRONTEND=noninteractive
  # shellcheck disable=SC2086
  if ! apt-get install -y -qq --no-install-recommends $missing >/dev/null 2>&1; then
    # shellcheck disable=SC2086
    apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq --no-install-recommends $missing >/dev/null 2>&1 \
      || echo "robocraft: could not install$missing: rendering (render, video, report pictures) fails until they are installed; everything else works" >&2
  fi
else
  echo "robocraft: rendering needs$missing: run \`sudo apt-get install$missing\` (everything else works without them)" >&2
fi
exit 0
