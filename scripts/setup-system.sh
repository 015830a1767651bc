#!/usr/bin/env bash
# The system packages the build and the commands need, beyond a Rust and a
# C toolchain and Python (README § Set-up); the renderer's EGL and Mesa are
# scripts/setup-render.sh's. Each is checked by what it provides, so the
# check holds on any distribution; the names are Debian's:
#
#   needed to build (the build fails without them: plotters' font-kit build
#   script finds fontconfig through pkg-config):
#     pkg-config          the `pkg-config` command
#     libfontconfig1-dev  fontconfig's pkg-config file and headers
#   needed by some commands (everything else works without them):
#     fonts-dejavu-core   a monospace font: the report's plots draw every text in one
#     ffmpeg              `robocraft video --out x.mp4` (GIFs need nothing)
#
# As root on Debian/Ubuntu the missing ones are apt-get installed; otherwise
# the command to run is printed (ROBOCRAFT_SETUP_NO_INSTALL=1: never install). Exit status 1 when a build package is still
# missing (the build would fail later with a less clear error).
set -u

missing_build=""
missing_run=""
command -v pkg-config >/dev/null 2>&1 || missing_build="$missing_build pkg-config"
if ! pkg-config --exists fontconfig 2>/dev/null; then
  missing_build="$missing_build libfontconfig1-dev"
fi
# `fc-list :spacing=mono` lists monospace fonts (spacing 100); fc-list comes
# with fontconfig, so without it there is no font either.
if [ -z "$(fc-list :spacing=mono file 2>/dev/null | head -n 1)" ]; then
  missing_run="$missing_run fonts-dejavu-core"
fi
command -v ffmpeg >/dev/null 2>&1 || missing_run="$missing_run ffmpeg"

missing="$missing_build$missing_run"
[ -z "$missing" ] && exit 0

if [ -z "${ROBOCRAFT_SETUP_NO_INSTALL:-}" ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "robocraft: installing system packages:$missing" >&2
  export DEBIAN_FRONTEND=noninteractive
  # shellcheck disable=SC2086
  if ! apt-get install -y -qq --no-install-recommends $missing >/dev/null 2>&1; then
    apt-get update -qq >/dev/null 2>&1
    # One at a time: one that cannot be installed does not keep out the others.
    for p in $missing; do
      apt-get install -y -qq --no-install-recommends "$p" >/dev/null 2>&1 \
        || echo "robocraft: could not install $p" >&2
    done
  fi
  # What is still missing is reported below, as for a user who is not root.
  exec env ROBOCRAFT_SETUP_NO_INSTALL=1 "$0"
fi

if [ -n "$missing_build" ]; then
  echo "robocraft: the build needs$missing_build (plotters' font-kit finds fontconfig through pkg-config):" >&2
  echo "  run \`sudo apt-get install$missing\` (Debian/Ubuntu; elsewhere your distribution's pkg-config and fontconfig development packages)" >&2
  exit 1
fi
for p in $missing_run; do
  case "$p" in
    fonts-dejavu-core) echo "robocraft: the report's plots need a monospace font: run \`sudo apt-get install fonts-dejavu-core\` (any monospace font will do)" >&2 ;;
    ffmpeg) echo "robocraft: MP4 videos (\`robocraft video --out x.mp4\`) need ffmpeg: run \`sudo apt-get install ffmpeg\` (GIFs work without it)" >&2 ;;
  esac
done
exit 0
