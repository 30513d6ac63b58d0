#!/usr/bin/env bash
# Set up (idempotent), then train. Arguments go to train/sac.py.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
MUJOCO_GL=egl exec .venv/bin/python train/sac.py "$@"
