#!/usr/bin/env bash
# Fresh-machine set-up for saccl. Idempotent; a no-op run takes a few seconds.
#   (a) Debian GL packages for MuJoCo EGL rendering on the CPU (Mesa llvmpipe)
#   (b) .venv with python3.11
#   (c) torch==2.13.0 (the local CPU wheel) first, then `pip install -e ".[dev]"`
#   (d) rebuild TorchRL's C++ extension against the installed torch (scripts/build_torchrl_ext.py)
# Set SACCL_FORCE_PIP=1 to re-run pip even when the stamp file is fresh.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
PY="$VENV/bin/python"
STAMP="$VENV/.saccl-installed"

say() { echo "[setup] $*"; }
# pip warns once per package about this machine's unused extra indexes; drop just those lines.
pip_q() { "$PY" -m pip install -q "$@" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2 || true); }

# Serialise concurrent runs (several people/CI jobs in one tree) by locking this script itself.
if command -v flock >/dev/null 2>&1; then
  exec 9<"${BASH_SOURCE[0]}"
  flock 9
fi

# (a) System packages: libEGL.so.1 (libegl1 -> libegl-mesa0), libOpenGL.so.0, swrast_dri.so.
APT_PKGS=(libegl1 libopengl0 libgl1-mesa-dri)
if command -v dpkg >/dev/null 2>&1; then
  missing=()
  for p in "${APT_PKGS[@]}"; do
    dpkg -s "$p" 2>/dev/null | grep -q '^Status: install ok installed' || missing+=("$p")
  done
  if ((${#missing[@]})); then
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then
      command -v sudo >/dev/null 2>&1 || { echo "[setup] ERROR: need root or sudo to apt-get install ${missing[*]}" >&2; exit 1; }
      SUDO="sudo"
    fi
    say "apt-get install ${APT_PKGS[*]} (missing: ${missing[*]})"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${APT_PKGS[@]}" >/dev/null
  else
    say "GL packages present (${APT_PKGS[*]})"
  fi
else
  say "WARNING: no dpkg (not Debian?); make sure libEGL.so.1 and Mesa's swrast_dri.so are installed"
fi

# (b) Virtual environment.
if [ ! -x "$PY" ]; then
  command -v python3.11 >/dev/null 2>&1 || { echo "[setup] ERROR: python3.11 not found" >&2; exit 1; }
  say "creating $VENV with $(command -v python3.11)"
  python3.11 -m venv "$VENV"
  rm -f "$STAMP"
fi

# (c) Python packages. torch first and pinned: a looser torch requirement downloads a multi-GB CUDA build.
if [ -f "$STAMP" ] && [ "$STAMP" -nt pyproject.toml ] && [ "${SACCL_FORCE_PIP:-0}" != 1 ]; then
  say "python packages up to date ($STAMP newer than pyproject.toml)"
else
  say "pip install torch==2.13.0 setuptools"
  pip_q torch==2.13.0 setuptools
  say "pip install -e \".[dev]\""
  pip_q -e ".[dev]"
  touch "$STAMP"
fi

# (d) TorchRL's C++ extension (segment trees for prioritized replay). Fast no-op when it works.
MAX_JOBS="${MAX_JOBS:-2}" "$PY" "$ROOT/scripts/build_torchrl_ext.py"

say "done"
