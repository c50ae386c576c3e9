#!/usr/bin/env bash
# beaconbot quick start: set-up included.
#   ./bb demo   create/reuse .venv, install, run the main job
#   ./bb test   create/reuse .venv, install with test tools (and ray, for the sweep test
#               on a local Ray instance), run the whole test suite
# Any other arguments after the verb go to the command it runs.
set -euo pipefail
cd "$(dirname "$0")"
VENV=${BEACONBOT_VENV:-.venv}
PY=${PYTHON:-python3}

ensure_venv() {
  local extra=$1
  local stamp="$VENV/.beaconbot-installed$extra"
  if [[ ! -x "$VENV/bin/python" ]]; then
    "$PY" -m venv "$VENV"
  fi
  # Reinstall only when pyproject.toml changed since the last install.
  if [[ ! -f "$stamp" || pyproject.toml -nt "$stamp" ]]; then
    "$VENV/bin/python" -m pip install -q --upgrade pip
    "$VENV/bin/python" -m pip install -q -e ".$extra"
    touch "$stamp"
  fi
  check_egl
}

check_egl() {
  # Offscreen rendering needs EGL (Mesa's software renderer is enough).
  if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then
    if [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
      echo "bb: installing EGL for offscreen rendering (libegl1 libegl-mesa0 libgl1-mesa-dri)" >&2
      (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        libegl1 libegl-mesa0 libgl1-mesa-dri >/dev/null) || \
        echo "bb: could not install EGL; rendering tests will be skipped" >&2
    else
      echo "bb: libEGL.so.1 is missing: install libegl1 libegl-mesa0 libgl1-mesa-dri for rendering" >&2
    fi
  fi
}

verb=${1:-demo}; shift || true
export MUJOCO_GL=${MUJOCO_GL:-egl}
case "$verb" in
  demo) ensure_venv ""; exec "$VENV/bin/beaconbot" demo "$@" ;;
  test) ensure_venv "[dev,ray]"; exec "$VENV/bin/python" -m pytest "$@" ;;
  *) echo "usage: ./bb demo|test [args...]" >&2; exit 2 ;;
esac
