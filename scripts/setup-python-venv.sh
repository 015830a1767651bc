#!/usr/bin/env bash
# The venv of the Python package's tests (`make python`, `make test`):
# $VENV (default .venv-py) made by $PYTHON (default python3) from the pinned
# PyPI packages of python/requirements-test.txt. Debian's python3 needs its
# python3-venv package for `-m venv`; as root it is apt-get installed when
# missing, otherwise the command to run is printed.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
python=${PYTHON:-python3}
venv=${VENV:-$root/.venv-py}
if ! "$python" -m venv "$venv" 2>/dev/null; then
  rm -rf "$venv"
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "robocraft: installing python3-venv (for the Python package's venv)" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends python3-venv >/dev/null
    "$python" -m venv "$venv"
  else
    echo "robocraft: '$python -m venv' failed; install your distribution's venv package (Debian: apt-get install python3-venv)" >&2
    exit 1
  fi
fi
"$venv/bin/pip" install --quiet --disable-pip-version-check -r "$root/python/requirements-test.txt"
