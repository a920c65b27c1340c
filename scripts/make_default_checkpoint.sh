#!/usr/bin/env bash
# Makes the shipped default reward checkpoints models/checkpoints/mi_gpsr_{vessel,heart,kidney}.pt.
#
# 1. Records 10 scripted-expert demonstrations per seen phantom (demonstration 9 ends off target, so that
#    cleaning has something to reject) unless DEMOS already holds them.
# 2. Trains MI-GPSR on 6 clean demonstrations per phantom (5 for training, 1 for validation), as the paper.
# 3. Fits the monotonic reward calibration on the same training demonstrations.
#
# Usage: scripts/make_default_checkpoint.sh [DEMOS_DIR] [MODE] [FAN_DEMOS_DIR]
#        (defaults: runs/demos_station station runs/demos_fan)
# MODE is "station" (the simulated iiwa with the live image synthesizer) or "kinematic" (the B-mode
# simulator along the commanded trajectory; faster).  All three shipped checkpoints were made from station
# recordings (scripts/reward_record_station.sh records the same seen sets, seeds 0, 1, 2; see docs/reward.md).
# The kidney's demonstrations fan the probe (--fan-deg 6 14, since the third session) and live in
# FAN_DEMOS_DIR; the vessel's and the heart's do not.
# Recordings use the 0.3 mm acoustic coupling of the shipped models' training data unless REWARD_SCENARIO
# says otherwise (scripts/reward_scenario.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f .venv/bin/activate ] && ! command -v sonographer >/dev/null; then . .venv/bin/activate; fi
DEMOS=${1:-runs/demos_station}
MODE=${2:-station}
FAN_DEMOS=${3:-runs/demos_fan}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
. scripts/reward_scenario.sh
# The network and training settings of the shipped checkpoints (the same as scripts/reward_experiment.sh).
TRAIN_FLAGS=(--method mi-gpsr --select 6 --validation 1 --steps 4000 --image-size 64 64 --channels 8 16 32 32
             --pool-rows --normalization standardize --seed 0 --overwrite)
mkdir -p runs/checkpoints
seed=0
for anatomy in vessel heart kidney; do
  folder="$DEMOS/${anatomy}_seen"
  fan=()
  if [ "$anatomy" = kidney ]; then folder="$FAN_DEMOS/${anatomy}_seen"; fan=(--fan-deg 6 14); fi
  if ! ls "$folder"/*.igs.mha >/dev/null 2>&1; then
    sonographer demos record --phantom "${anatomy}_seen" --count 10 --seed "$seed" --off-target 9 --rows 128 --cols 128 \
      --"$MODE" "${fan[@]}" "${SCENARIO_FLAGS[@]}" --out "$folder"
  fi
  sonographer train "${TRAIN_FLAGS[@]}" --demos "$folder" --out "runs/checkpoints/mi-gpsr_${anatomy}.pt" \
    --report "models/checkpoints/mi_gpsr_${anatomy}.json"
  sonographer reward calibrate --model "runs/checkpoints/mi-gpsr_${anatomy}.pt" --demos "$folder" \
    --out "models/checkpoints/mi_gpsr_${anatomy}.pt" --report "models/checkpoints/mi_gpsr_${anatomy}.calibration.json"
  seed=$((seed + 1))
done
ls -l models/checkpoints/
