#!/usr/bin/env bash
# The reward-learning experiment of docs/reward.md: PTR, GPSR and MI-GPSR per anatomy, evaluated on
# unseen demonstrations of the seen phantoms and on the unseen phantoms (other geometry and texture, 48 dB).
#
# Usage: scripts/reward_experiment.sh [DEMOS_DIR] [OUT_DIR]   (defaults: runs/demos_station runs/reward_experiment)
# Needs the demonstration folders <anatomy>_seen (10, one off target), <anatomy>_seen_test (3, other seed)
# and <anatomy>_unseen (3, --gain-db 48) for anatomy in vessel heart kidney; record them all in the station
# with scripts/reward_record_station.sh, which runs (per anatomy):
#   sonographer demos record --phantom vessel_seen --count 10 --seed 0 --off-target 9 --rows 128 --cols 128 --station --out runs/demos_station/vessel_seen
#   sonographer demos record --phantom vessel_seen --count 3 --seed 200 --rows 128 --cols 128 --station --out runs/demos_station/vessel_seen_test
#   sonographer demos record --phantom vessel_unseen --count 3 --seed 100 --gain-db 48 --rows 128 --cols 128 --station --out runs/demos_station/vessel_unseen
#   (heart: seeds 1, 201, 101; kidney: seeds 2, 202, 102)
#   (each with --scenario docs/reports/reward/thirteenth/scenario_coupling_0p3mm.yaml: the 0.3 mm coupling
#   of every shipped model's training data; the default since the thirteenth session is 3 mm)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f .venv/bin/activate ] && ! command -v sonographer >/dev/null; then . .venv/bin/activate; fi
DEMOS=${1:-runs/demos_station}
OUT=${2:-runs/reward_experiment}
METHODS=${METHODS:-"mi-gpsr gpsr ptr"}
ANATOMIES=${ANATOMIES:-"vessel heart kidney"}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
mkdir -p "$OUT"
FLAGS=(--select 6 --validation 1 --steps 4000 --image-size 64 64 --channels 8 16 32 32 --pool-rows
       --normalization standardize --seed 0 --overwrite)
for anatomy in $ANATOMIES; do
  for method in $METHODS; do
    name="${method}_${anatomy}"
    extra=()
    if [ "$method" = gpsr ]; then
      extra=(--pretrain-demos "$DEMOS"/vessel_seen "$DEMOS"/heart_seen "$DEMOS"/kidney_seen)
    fi
    sonographer train --method "$method" --demos "$DEMOS/${anatomy}_seen" --out "$OUT/$name.pt" \
      --report "$OUT/$name.train.json" "${FLAGS[@]}" "${extra[@]}"
    for split in seen_test unseen; do
      sonographer reward evaluate --model "$OUT/$name.pt" --demos "$DEMOS/${anatomy}_${split}" \
        --report "$OUT/$name.$split.json" --plot "$OUT/$name.$split.png"
    done
  done
done
python scripts/reward_table.py "$OUT"
