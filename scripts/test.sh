#!/usr/bin/env bash
# Set up (idempotent), then run the test suite. Extra arguments go to pytest.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh

# mujoco sets PYOPENGL_PLATFORM from MUJOCO_GL; a disagreeing value breaks rendering.
if [ -n "${PYOPENGL_PLATFORM:-}" ] && [ "$PYOPENGL_PLATFORM" != egl ]; then
  echo "[test] overriding PYOPENGL_PLATFORM=$PYOPENGL_PLATFORM with egl"
  export PYOPENGL_PLATFORM=egl
fi

rc=0
MUJOCO_GL=egl .venv/bin/python -m pytest -q "$@" || rc=$?
if [ "$rc" -eq 5 ]; then
  echo "[test] ERROR: pytest collected no tests (exit code 5)" >&2
  exit 1
fi
exit "$rc"
