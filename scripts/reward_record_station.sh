#!/usr/bin/env bash
# Records every demonstration set of the reward experiment in the station (the default --station mode:
# iiwa with hybrid force control and the live image synthesizer), same phantoms, seeds and counts as
# scripts/reward_experiment.sh documents, into a new folder (default runs/demos_station). Sets that
# already exist there are kept (never overwritten). FAN="6 14" makes the expert fan the organ probes
# (--fan-deg; the vessel sets never fan: a tilt about a vessel's long axis keeps the centerline in the
# plane). The shipped checkpoints were trained on sets recorded without it.
# Usage: [ANATOMIES="heart kidney"] [FAN="6 14"] scripts/reward_record_station.sh [OUT_DIR]
# Recordings use the 0.3 mm acoustic coupling of the shipped models' training data unless REWARD_SCENARIO
# says otherwise (scripts/reward_scenario.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f .venv/bin/activate ] && ! command -v sonographer >/dev/null; then . .venv/bin/activate; fi
D=${1:-runs/demos_station}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
. scripts/reward_scenario.sh
F=(--rows 128 --cols 128 --station "${SCENARIO_FLAGS[@]}")
record() {  # name phantom count seed [extra...]
  local name=$1 phantom=$2 count=$3 seed=$4; shift 4
  if [ -f "$D/$name/demos.json" ]; then echo "keep $D/$name"; return; fi
  local t0=$SECONDS
  sonographer demos record --phantom "$phantom" --count "$count" --seed "$seed" "${F[@]}" "$@" --out "$D/$name"
  echo "recorded $D/$name in $((SECONDS - t0)) s (load: $(cut -d' ' -f1-3 /proc/loadavg))"
}
mkdir -p "$D"
declare -A SEED=([vessel]=0 [heart]=1 [kidney]=2)
for anatomy in ${ANATOMIES:-vessel heart kidney}; do
  s=${SEED[$anatomy]}
  fan=(); if [ -n "${FAN:-}" ] && [ "$anatomy" != vessel ]; then fan=(--fan-deg $FAN); fi
  record "${anatomy}_seen" "${anatomy}_seen" 10 "$s" --off-target 9 "${fan[@]}"
  record "${anatomy}_seen_test" "${anatomy}_seen" 3 $((200 + s)) "${fan[@]}"
  record "${anatomy}_unseen" "${anatomy}_unseen" 3 $((100 + s)) --gain-db 48 "${fan[@]}"
done
echo done
