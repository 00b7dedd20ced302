#!/usr/bin/env bash
# Reproduce the committed results of docs/benchmarks.md and docs/fuzz.md, one JSON file per result,
# with the same commands the docs name, plus PROVENANCE.json (commit, packages, machine, commands).
#
#   bash benchmarks/run.sh                     # into benchmarks/results/ (gitignored)
#   bash benchmarks/run.sh docs/results        # refresh the committed files (then update the docs)
#   ONLY="protocol_test_split object_set_own_test" bash benchmarks/run.sh   # a subset, by file name
#
# Run on an otherwise idle machine: some results report wall-clock times. The whole set takes
# about two hours and twenty minutes on one core (the object sets ~5 min each, the protocol ~7, the hold
# benchmark ~7 a run, s2 ~25, the s2 threshold sweep ~10, clutter ~3 a split).
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1 MUJOCO_GL=${MUJOCO_GL:-egl}
out=${1:-benchmarks/results}
mkdir -p "$out"
tograsp=.venv/bin/tograsp
commands=()

run() {  # run NAME ARGS...: tograsp ARGS... > $out/NAME.json, unless ONLY leaves NAME out
  local name=$1
  shift
  if [ -n "${ONLY:-}" ] && [[ " $ONLY " != *" $name "* ]]; then
    return 0
  fi
  echo "benchmarks/run.sh: $name: tograsp $*" >&2
  "$tograsp" "$@" > "$out/$name.json"
  commands+=("$name: tograsp $*")
}

run object_set_own_test bench objects --set own --split test --trials 20 --json --per-trial
run object_set_own_tune bench objects --set own --split tune --trials 20 --json --per-trial
run object_set_robosuite bench objects --set robosuite --trials 20 --json --per-trial
run protocol_test_split bench protocol --split test --trials 20 --json --per-trial
run protocol_test_split_panda bench protocol --split test --trials 20 --arm panda --json
# the hold model's verdict on every ranked candidate, each executed alone (tune: where its settings were chosen)
run holds_tune bench holds --split tune --trials 60 --candidates 10 --json
run holds_tune_no_tilt bench holds --split tune --trials 60 --candidates 10 --no-contact-tilt --json
run holds_tune_no_yaw bench holds --split tune --trials 60 --candidates 10 --no-contact-yaw --json
run holds_test bench holds --split test --trials 60 --candidates 10 --json
run holds_test_no_tilt bench holds --split test --trials 60 --candidates 10 --no-contact-tilt --json
run holds_test_no_yaw bench holds --split test --trials 60 --candidates 10 --no-contact-yaw --json
# a second camera decides when the first view offers no grasp (select_grasp_views; the headline is one camera)
run object_set_own_test_views2 bench objects --set own --split test --trials 20 --views 2 --json --per-trial
run protocol_test_split_views2 bench protocol --split test --trials 20 --views 2 --json --per-trial
run task_regions bench task-regions --scenes-per-task 10 --json
run s2_test bench s2 --split test --trials 20 --json --per-trial
run s2_sweep bench s2-sweep --trials 10 --json
run clutter_test bench clutter --split test --taught-views 1 --taught-embedder efficientnet-lite0 --json --per-trial
run clutter_tune bench clutter --split tune --taught-views 1 --taught-embedder efficientnet-lite0 --json --per-trial
run image_retrieval bench image-retrieval --gallery-views 10 --query-views 10 --json
run memory_scale bench memory-scale --sizes 1000,10000,100000 --json
# Contact-GraspNet's port needs the cgn extra and cgn-pytorch (see pyproject.toml); without them it is skipped
if .venv/bin/python -c "import cgn_pytorch" 2> /dev/null; then
  run proposers_widened_generator bench proposers --scenes 40 --json --per-trial \
    --proposers 'antipodal,contact_graspnet,contact_graspnet[width_source="network";local_regions=false],contact_graspnet[local_regions=false]'
else
  echo "benchmarks/run.sh: proposers_widened_generator skipped: cgn_pytorch is not installed" >&2
fi
# the offline default alone (runs without the cgn extra)
run proposers_antipodal_only bench proposers --scenes 40 --json --proposers antipodal
run fuzz_1000 bench fuzz --cases 1000 --json
# on the docs page without a committed file
run segmentation bench segmentation --scenes 22 --json --per-trial
run memory bench memory --test-seeds 5 --train-seeds 100,101 --execute --json --per-trial
run sentences bench sentences --split all --json

listed=$(mktemp)
printf '%s\n' "${commands[@]}" > "$listed"
.venv/bin/python - "$out/PROVENANCE.json" "$listed" <<'PY'
"""Write what the results above were measured with: commit, packages, machine, commands."""
import datetime
import json
import platform
import subprocess
import sys
from importlib import metadata


def git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


packages = {}
for name in ("tograsp", "numpy", "scipy", "mujoco", "torch", "efficientnet-lite-pytorch", "rosbags", "psycopg"):
    try:
        packages[name] = metadata.version(name)
    except metadata.PackageNotFoundError:
        packages[name] = None
provenance = {
    "commit": git("rev-parse", "HEAD"),
    "dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
    "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    "machine": {"python": platform.python_version(), "platform": platform.platform(),
                "processor": platform.processor() or platform.machine()},
    "packages": packages,
    "environment": {"OPENBLAS_NUM_THREADS": "1"},
    "commands": [line for line in open(sys.argv[2], encoding="utf-8").read().splitlines() if line],
}
with open(sys.argv[1], "w", encoding="utf-8") as handle:
    json.dump(provenance, handle, indent=2)
    handle.write("\n")
PY
rm -f "$listed"
echo "wrote $out/*.json and $out/PROVENANCE.json" >&2
