#!/usr/bin/env bash
# Set up .venv and run the main job on the embedded defaults.
# Until `tograsp demo` lands (issue 4), this reports what the installation can do.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export OPENBLAS_NUM_THREADS=1 MUJOCO_GL=${MUJOCO_GL:-egl}
.venv/bin/tograsp doctor "$@"
