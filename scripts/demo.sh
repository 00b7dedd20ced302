#!/usr/bin/env bash
# Set up .venv and run the main job on the embedded defaults: render a simulated travel mug,
# choose a grasp for "Pour water from the travel mug.", execute it in MuJoCo, and write the
# decision record, the numbered overlay and the outcome to out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export OPENBLAS_NUM_THREADS=1 MUJOCO_GL=${MUJOCO_GL:-egl}
.venv/bin/tograsp demo --out out/demo "$@"
