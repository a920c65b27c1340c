#!/usr/bin/env bash
# Calibrates every checkpoint of the reward experiment on its own training demonstrations and evaluates the
# calibrated checkpoints again (the calibration is monotonic: Spearman does not change, last-frame rewards do).
# Usage: scripts/reward_calibrate_all.sh [DEMOS_DIR] [OUT_DIR]   (defaults: runs/demos_station runs/reward_experiment)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f .venv/bin/activate ] && ! command -v sonographer >/dev/null; then . .venv/bin/activate; fi
DEMOS=${1:-runs/demos_station}
OUT=${2:-runs/reward_experiment}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
for ckpt in "$OUT"/*.pt; do
  case "$ckpt" in *.cal.pt) continue ;; esac
  name=$(basename "$ckpt" .pt)
  anatomy=${name##*_}
  [ -f "$OUT/$name.unseen.json" ] || continue   # still training
  sonographer reward calibrate --model "$ckpt" --demos "$DEMOS/${anatomy}_seen" --out "$OUT/$name.cal.pt"
  for split in seen_test unseen; do
    sonographer reward evaluate --model "$OUT/$name.cal.pt" --demos "$DEMOS/${anatomy}_${split}" \
      --report "$OUT/$name.cal.$split.json" --plot "$OUT/$name.cal.$split.png"
  done
done
python scripts/reward_table.py "$OUT"
