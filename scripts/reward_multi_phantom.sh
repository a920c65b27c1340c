#!/usr/bin/env bash
# Multi-phantom (domain-randomized) reward training, seventh session (docs/reward.md, "Seventh session").
#
# Per anatomy: the seen phantom's 10 demonstrations (as for the shipped single-phantom checkpoints) plus
# 8 station demonstrations on each of six randomized phantoms <anatomy>_random_<k>
# (sonographer.imaging.random_phantoms); cleaning per phantom, 6 clean demonstrations drawn per phantom
# (5 train + 1 validation), 6000 steps, otherwise the shipped flags.  MI-GPSR with seeds 0 to 4 and
# their mean-reward ensemble (calibrated on the training demonstrations) is the result (seeds 0-2 in the
# seventh session, 3 and 4 added in the eighth: docs/reward.md); GPSR and PTR
# (seed 0) are trained on the same data for the comparison table.  Every model is evaluated on the seen
# phantom's test demonstrations and on the unseen phantom's (48 dB).
# Ninth session: the same five seeds with the display-gain augmentation (--augment-gain 0.5), ensembled
# and calibrated as g50ens5; it and ens5 are evaluated on validation sets that no model trains on (3
# demonstrations on the seen phantom, 3 on each of two new randomized phantoms at 48 dB, in $VAL), and
# the one with the higher mean of (Spearman + calibrated last frame) over them is shipped as
# models/checkpoints/mi_gpsr_<anatomy>_multi.pt: g50ens5 for all three anatomies (docs/reward.md).
#
# Tenth session: six more randomized phantoms per anatomy (r12: twelve in all; seeds 1000/1100/1200 + k), the
# same recipe with seeds 0-4, ensembled and calibrated, chosen over g50ens5 on five validation sets (the
# three above plus <anatomy>_random_42_48db, _43_48db); then the same ensemble with its networks scoring
# the image shifted by -2..2 rows, chosen over the unshifted one on three more validation sets ($VAL2:
# <anatomy>_seen_val2, _random_44_48db, _random_45_48db).  The decisions are
# scripts/reward_validation_decision.py's; for the heart and the kidney both went to the new model, shipped as
# models/checkpoints/mi_gpsr_<anatomy>_multi.pt (docs/reward.md, "Tenth session").
#
# Eleventh session, the vessel only: the same recipe plus the partial-contact-loss augmentation
# (--augment-contact-loss 0.25), seeds 0-4 (ca25), ensembled and calibrated, against the shipped r12 on all
# eleven vessel validation sets ($VAL, $VAL2 and three new ones in $VAL3: vessel_seen_val3,
# vessel_random_46_48db, _47_48db; docs/reports/reward/eleventh/protocol.md).  r12 scored higher and
# stayed (docs/reward.md, "Eleventh session").
#
# Thirteenth session (the tail of this script): the vessel's recipe on recordings at the 3 mm gel default
# (gel12) and the kidney's (gel12k), shipped as models/checkpoints/mi_gpsr_{vessel,kidney}_multi.pt.
# Fourteenth session (the very end): the heart's the same way (gel12h, shipped as mi_gpsr_heart_multi.pt), and
# PTR and GPSR (seed 0) on each anatomy's gel-coupled folders for the comparison in docs/reward.md.
# Fifteenth session: the kidney with soft pair labels (soft12k, shipped as mi_gpsr_kidney_multi.pt).
#
# kidney_random_2 is not used: the station's safety stop latched in its first demonstration (the
# expert's path ran over the block's edge), so the kidney uses random phantoms 0, 1, 3, 4, 5, 6.
#
# Usage: scripts/reward_multi_phantom.sh [SEEN_DEMOS] [FAN_DEMOS] [RANDOM_DEMOS] [OUT] [VAL] [VAL2] [VAL3]
#        (defaults runs/demos_station runs/demos_fan runs/demos_rand runs/rand runs/demos_val runs/demos_val2
#        runs/demos_val3); SEEN_DEMOS must hold
#        the <anatomy>_seen, _seen_test and _unseen sets of scripts/reward_record_station.sh, FAN_DEMOS the
#        fanned kidney_seen set of scripts/make_default_checkpoint.sh.  Sets already recorded are kept.
# Cost on the 2-core machine: recording about 2 minutes per set, MI-GPSR about 8-15 minutes per model with
# two trainings side by side.
# Recordings use the 0.3 mm acoustic coupling of the shipped models' training data unless REWARD_SCENARIO
# says otherwise (scripts/reward_scenario.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f .venv/bin/activate ] && ! command -v sonographer >/dev/null; then . .venv/bin/activate; fi
SEEN=${1:-runs/demos_station}
FAN=${2:-runs/demos_fan}
RAND=${3:-runs/demos_rand}
OUT=${4:-runs/rand}
VAL=${5:-runs/demos_val}
VAL2=${6:-runs/demos_val2}
VAL3=${7:-runs/demos_val3}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
. scripts/reward_scenario.sh
FLAGS=(--select 6 --validation 1 --steps 6000 --image-size 64 64 --channels 8 16 32 32 --pool-rows
       --normalization standardize)
mkdir -p "$OUT"

record() {  # anatomy k seed [extra flags]
  local a=$1 k=$2 seed=$3; shift 3
  if ! ls "$RAND/${a}_random_$k"/*.igs.mha >/dev/null 2>&1; then
    sonographer demos record --phantom "${a}_random_$k" --count 8 --seed "$seed" --rows 128 --cols 128 \
      --station "${SCENARIO_FLAGS[@]}" "$@" --out "$RAND/${a}_random_$k"
  fi
}

record_set() {  # out phantom seed [flags]: 3 validation demonstrations, unless already recorded
  local out=$1 phantom=$2 seed=$3; shift 3
  [ -d "$out" ] || sonographer demos record --phantom "$phantom" --count 3 --seed "$seed" --rows 128 --cols 128 \
    --station "${SCENARIO_FLAGS[@]}" --out "$out" "$@"
}
record_validation() {  # anatomy index: the ninth session's validation sets (never trained on)
  local a=$1 i=$2 K
  record_set "$VAL/${a}_seen_val" "${a}_seen" $((600 + i))
  for K in 40 41; do record_set "$VAL/${a}_random_${K}_48db" "${a}_random_$K" $((600 + 10 * i + K)) --gain-db 48; done
}
validate() {  # checkpoint stem [sets...]: evaluate on the validation sets that were recorded completely
  local stem=$1 v; shift
  local sets=${*:-seen_val random_40_48db random_41_48db}
  for v in $sets; do
    if [ -f "$VAL/${a}_$v/demos.json" ]; then
      sonographer reward evaluate --model "$stem.cal.pt" --demos "$VAL/${a}_$v" --report "$stem.val.$v.json"
    else
      echo "validation set ${a}_$v was not recorded completely: skipped"
    fi
  done
}
validation_dir() {  # set name -> the folder of ${a}_<set> in $VAL, $VAL2 or $VAL3 that was recorded completely
  local d
  for d in "$VAL" "$VAL2" "$VAL3"; do [ -f "$d/${a}_$1/demos.json" ] && { echo "$d/${a}_$1"; return; }; done
  return 0
}
decide() {  # candidate-pattern baseline-pattern report sets...: the pre-registered rule on the complete sets
  local candidate=$1 baseline=$2 report=$3 v complete=(); shift 3
  for v in "$@"; do  # a set whose recording stopped early has no demos.json and is skipped, as the protocol says
    if [ -n "$(validation_dir "$v")" ]; then complete+=("$v"); fi
  done
  python scripts/reward_validation_decision.py --sets "${complete[@]}" --candidate "$candidate" \
    --baseline "$baseline" --report "$report"
}

record_tenth() {  # anatomy index: the tenth session's validation sets (K = 42, 43 in $VAL; val2 sets in $VAL2)
  local a=$1 i=$2 K
  for K in 42 43; do  # a recording stopped by the safety stop leaves no demos.json; decide() skips that set
    record_set "$VAL/${a}_random_${K}_48db" "${a}_random_$K" $((600 + 10 * i + K)) --gain-db 48 || true
  done
  record_set "$VAL2/${a}_seen_val2" "${a}_seen" $((800 + i))
  for K in 44 45; do record_set "$VAL2/${a}_random_${K}_48db" "${a}_random_$K" $((800 + 10 * i + K)) --gain-db 48; done
}

train() {  # tag method seed [extra train flags] (uses the loop's $a and dirs)
  local name="$OUT/$1_$2_$a" method=$2 seed=$3; shift 3
  sonographer train --method "$method" --demos "${dirs[@]}" --out "$name.pt" "${FLAGS[@]}" --seed "$seed" \
    --report "$name.train.json" "$@"
  evaluate_calibrated "$name"
}
evaluate_calibrated() {  # checkpoint stem: calibrate on the training demonstrations, evaluate both splits
  sonographer reward calibrate --model "$1.pt" --demos "${dirs[@]}" --out "$1.cal.pt" --report "$1.cal.json"
  for split in seen_test unseen; do
    sonographer reward evaluate --model "$1.cal.pt" --demos "$SEEN/${a}_$split" \
      --report "$1.$split.json" --plot "$1.$split.png"
  done
}

for a in vessel heart kidney; do
  case $a in
    vessel) ks="0 1 2 3 4 5"; base=300; seen="$SEEN/vessel_seen"; extra=(); i=0 ;;
    heart)  ks="0 1 2 3 4 5"; base=310; seen="$SEEN/heart_seen"; extra=(); i=1 ;;
    kidney) ks="0 1 3 4 5 6"; base=320; seen="$FAN/kidney_seen"; extra=(--fan-deg 6 14); i=2 ;;
  esac
  dirs=("$seen")
  for k in $ks; do
    record "$a" "$k" $((base + k)) "${extra[@]}"
    dirs+=("$RAND/${a}_random_$k")
  done
  train r7 mi-gpsr 0
  train r7s1 mi-gpsr 1
  train r7s2 mi-gpsr 2
  sonographer reward ensemble --models "$OUT/r7_mi-gpsr_$a.pt" "$OUT/r7s1_mi-gpsr_$a.pt" "$OUT/r7s2_mi-gpsr_$a.pt" \
    --out "$OUT/ens_mi-gpsr_$a.pt"
  evaluate_calibrated "$OUT/ens_mi-gpsr_$a"
  train r7s3 mi-gpsr 3
  train r7s4 mi-gpsr 4
  sonographer reward ensemble --models "$OUT/ens_mi-gpsr_$a.pt" "$OUT/r7s3_mi-gpsr_$a.pt" "$OUT/r7s4_mi-gpsr_$a.pt" \
    --out "$OUT/ens5_mi-gpsr_$a.pt"
  evaluate_calibrated "$OUT/ens5_mi-gpsr_$a"   # shipped in the eighth session
  record_validation "$a" "$i"
  validate "$OUT/ens5_mi-gpsr_$a"
  for s in 0 1 2 3 4; do train "g50s$s" mi-gpsr "$s" --augment-gain 0.5; done
  sonographer reward ensemble --models "$OUT"/g50s{0,1,2,3,4}_mi-gpsr_"$a".pt --out "$OUT/g50ens5_mi-gpsr_$a.pt"
  evaluate_calibrated "$OUT/g50ens5_mi-gpsr_$a"   # the shipped models/checkpoints/mi_gpsr_<anatomy>_multi.pt
  validate "$OUT/g50ens5_mi-gpsr_$a"
  train r7 gpsr 0
  train r7 ptr 0
  # Tenth session.
  case $a in vessel) ks2="6 7 8 9 10 11"; base2=1000 ;; heart) ks2="6 7 8 9 10 11"; base2=1100 ;;
             kidney) ks2="7 8 9 10 11 12"; base2=1200 ;; esac
  for k in $ks2; do
    record "$a" "$k" $((base2 + k)) "${extra[@]}"
    [ -f "$RAND/${a}_random_$k/demos.json" ] && dirs+=("$RAND/${a}_random_$k")
  done
  record_tenth "$a" "$i"
  for s in 0 1 2 3 4; do train "r12s$s" mi-gpsr "$s" --augment-gain 0.5; done
  sonographer reward ensemble --models "$OUT"/r12s{0,1,2,3,4}_mi-gpsr_"$a".pt --out "$OUT/r12ens5_mi-gpsr_$a.pt"
  evaluate_calibrated "$OUT/r12ens5_mi-gpsr_$a"
  sets5="seen_val random_40_48db random_41_48db random_42_48db random_43_48db"
  validate "$OUT/r12ens5_mi-gpsr_$a" $sets5
  validate "$OUT/g50ens5_mi-gpsr_$a" random_42_48db random_43_48db
  decide "r12=$OUT/r12ens5_mi-gpsr_$a.val.{set}.json" "g50=$OUT/g50ens5_mi-gpsr_$a.val.{set}.json" \
    "$OUT/decision_r12_$a.json" $sets5
  sonographer reward ensemble --models "$OUT/r12ens5_mi-gpsr_$a.pt" --shift-rows -2 -1 0 1 2 --out "$OUT/r12sh_mi-gpsr_$a.pt"
  evaluate_calibrated "$OUT/r12sh_mi-gpsr_$a"
  for v in seen_val2 random_44_48db random_45_48db; do
    for m in r12ens5 r12sh; do
      sonographer reward evaluate --model "$OUT/${m}_mi-gpsr_$a.cal.pt" --demos "$VAL2/${a}_$v" \
        --report "$OUT/${m}_mi-gpsr_$a.val2.$v.json"
    done
  done
  decide "r12sh=$OUT/r12sh_mi-gpsr_$a.val2.{set}.json" "r12=$OUT/r12ens5_mi-gpsr_$a.val2.{set}.json" \
    "$OUT/decision_shift_$a.json" seen_val2 random_44_48db random_45_48db
done

# Eleventh session: the vessel's contact-loss augmentation (docs/reports/reward/eleventh/protocol.md).
a=vessel
dirs=("$SEEN/vessel_seen"); for k in 0 1 2 3 4 5 6 7 8 9 10 11; do dirs+=("$RAND/vessel_random_$k"); done
record_set "$VAL3/vessel_seen_val3" vessel_seen 900
for K in 46 47; do record_set "$VAL3/vessel_random_${K}_48db" "vessel_random_$K" $((900 + K)) --gain-db 48 || true; done
for s in 0 1 2 3 4; do train "ca25s$s" mi-gpsr "$s" --augment-gain 0.5 --augment-contact-loss 0.25; done
sonographer reward ensemble --models "$OUT"/ca25s{0,1,2,3,4}_mi-gpsr_vessel.pt --out "$OUT/ca25ens5_mi-gpsr_vessel.pt"
evaluate_calibrated "$OUT/ca25ens5_mi-gpsr_vessel"
sets11="seen_val random_40_48db random_41_48db random_42_48db random_43_48db seen_val2 random_44_48db random_45_48db
        seen_val3 random_46_48db random_47_48db"
for v in $sets11; do
  d=$(validation_dir "$v"); [ -n "$d" ] || continue
  for m in r12ens5 ca25ens5; do
    sonographer reward evaluate --model "$OUT/${m}_mi-gpsr_vessel.cal.pt" --demos "$d" --report "$OUT/${m}_mi-gpsr_vessel.val11.$v.json"
  done
done
decide "ca25=$OUT/ca25ens5_mi-gpsr_vessel.val11.{set}.json" "r12=$OUT/r12ens5_mi-gpsr_vessel.val11.{set}.json" \
  "$OUT/decision_contact_loss_vessel.json" $sets11

# Thirteenth session, the vessel only: the shipped recipe on the same demonstrations recorded at the 3 mm gel
# default (gel12; docs/reports/reward/thirteenth/protocol_gel_training.md), decided against r12 on the eleven
# validation sets recorded at 3 mm as well; gel12 won (1.8946 against 1.8939) and is shipped as
# models/checkpoints/mi_gpsr_vessel_multi.pt.  GEL (default runs/s13) holds gel_train/ and gel_val/.
GEL=${GEL:-runs/s13}
SCENARIO_FLAGS=()   # the current default scenario: 3 mm coupling
RAND=$GEL/gel_train
VAL=$GEL/gel_val; VAL2=$VAL; VAL3=$VAL
gel_seeds() {  # tag [train flags]: MI-GPSR seeds 0-4 on ${dirs[@]} (the shipped flags, --augment-gain 0.5, and
  # the extra flags) and their ensemble
  local tag=$1 s; shift
  for s in 0 1 2 3 4; do
    sonographer train --method mi-gpsr --demos "${dirs[@]}" --out "$OUT/${tag}s${s}_mi-gpsr_$a.pt" "${FLAGS[@]}" \
      --augment-gain 0.5 "$@" --seed "$s" --report "$OUT/${tag}s${s}_mi-gpsr_$a.train.json"
  done
  sonographer reward ensemble --models "$OUT/${tag}"s{0,1,2,3,4}_mi-gpsr_$a.pt --out "$OUT/${tag}ens5_mi-gpsr_$a.pt"
}
gel_calibrate() {  # stem: calibrate on the training folders
  sonographer reward calibrate --model "$OUT/$1_mi-gpsr_$a.pt" --demos "${dirs[@]}" \
    --out "$OUT/$1_mi-gpsr_$a.cal.pt" --report "$OUT/$1_mi-gpsr_$a.cal.json"
}
gel_decide() {  # candidate-stem baseline-stem candidate-name baseline-name report sets...: both on the 3 mm sets
  local c=$1 b=$2 cn=$3 bn=$4 report=$5 v m; shift 5
  for v in "$@"; do
    [ -f "$VAL/${a}_$v/demos.json" ] || continue   # a set stopped by the safety stop: decide() skips it too
    for m in "$c" "$b"; do
      sonographer reward evaluate --model "$OUT/${m}_mi-gpsr_$a.cal.pt" --demos "$VAL/${a}_$v" \
        --report "$OUT/${m}_mi-gpsr_$a.gelval.$v.json"
    done
  done
  decide "$cn=$OUT/${c}_mi-gpsr_$a.gelval.{set}.json" "$bn=$OUT/${b}_mi-gpsr_$a.gelval.{set}.json" "$report" "$@"
}
gel_training_set() {  # anatomy seen-seed "ks1" base1 "ks2" base2 [record flags]: the seen phantom's 10
  # demonstrations (9 off target) and 8 on each randomized phantom k (seed base + k), then dirs=(...) of them
  local an=$1 seen_seed=$2 ks1=$3 base1=$4 ks2=$5 base2=$6 k; shift 6
  [ -f "$RAND/${an}_seen/demos.json" ] || sonographer demos record --phantom "${an}_seen" --count 10 \
    --seed "$seen_seed" --off-target 9 "$@" --rows 128 --cols 128 --station --out "$RAND/${an}_seen"
  for k in $ks1; do record "$an" "$k" $((base1 + k)) "$@"; done
  for k in $ks2; do record "$an" "$k" $((base2 + k)) "$@"; done
  dirs=("$RAND/${an}_seen"); for k in $ks1 $ks2; do dirs+=("$RAND/${an}_random_$k"); done
}
a=vessel
gel_training_set vessel 0 "0 1 2 3 4 5" 300 "6 7 8 9 10 11" 1000
record_set "$VAL/vessel_seen_val" vessel_seen 600
record_set "$VAL/vessel_seen_val2" vessel_seen 800
record_set "$VAL/vessel_seen_val3" vessel_seen 900
for K in 40 41 42 43; do record_set "$VAL/vessel_random_${K}_48db" "vessel_random_$K" $((600 + K)) --gain-db 48; done
for K in 44 45; do record_set "$VAL/vessel_random_${K}_48db" "vessel_random_$K" $((800 + K)) --gain-db 48; done
for K in 46 47; do record_set "$VAL/vessel_random_${K}_48db" "vessel_random_$K" $((900 + K)) --gain-db 48; done
gel_seeds gel12
gel_calibrate gel12ens5
gel_decide gel12ens5 r12ens5 gel12 r12 "$OUT/decision_gel12_vessel.json" $sets11
# The kidney the same way (gel12k; the protocol's addendum), shift-jittered as r12sh; gel12k won (1.8675 against
# 1.8319) and is shipped as models/checkpoints/mi_gpsr_kidney_multi.pt.
a=kidney
gel_training_set kidney 2 "0 1 3 4 5 6" 320 "7 8 9 10 11 12" 1200 --fan-deg 6 14
gel_validation8() {  # anatomy index: the kidney's and heart's eight validation sets, recorded at 3 mm (a set
  # stopped by the safety stop has no demos.json, and the decision skips it)
  local an=$1 i=$2 K
  record_set "$VAL/${an}_seen_val" "${an}_seen" $((600 + i))
  record_set "$VAL/${an}_seen_val2" "${an}_seen" $((800 + i))
  for K in 40 41 42 43; do
    record_set "$VAL/${an}_random_${K}_48db" "${an}_random_$K" $((600 + 10 * i + K)) --gain-db 48 || true
  done
  for K in 44 45; do record_set "$VAL/${an}_random_${K}_48db" "${an}_random_$K" $((800 + 10 * i + K)) --gain-db 48; done
}
gel_shifted() {  # tag: seeds 0-4, their ensemble shift-jittered -2..2 rows, calibrated, decided against r12sh
  local tag=$1
  gel_seeds "$tag"
  sonographer reward ensemble --models "$OUT/${tag}ens5_mi-gpsr_$a.pt" --shift-rows -2 -1 0 1 2 \
    --out "$OUT/${tag}sh_mi-gpsr_$a.pt"
  gel_calibrate "${tag}sh"
  gel_decide "${tag}sh" r12sh "$tag" r12sh "$OUT/decision_${tag}_$a.json" \
    seen_val random_40_48db random_41_48db random_42_48db random_43_48db seen_val2 random_44_48db random_45_48db
}
gel_validation8 kidney 2
gel_shifted gel12k
# Fourteenth session: the heart the same way (gel12h; docs/reports/reward/fourteenth/protocol.md, addendum 1),
# shift-jittered as its r12sh, decided on its validation sets recorded at 3 mm (heart_random_42's stops on the
# safety stop at its third demonstration, as in the tenth session, and is skipped); gel12h won (1.9293 against
# 1.9065) and is shipped as models/checkpoints/mi_gpsr_heart_multi.pt.
a=heart
gel_training_set heart 1 "0 1 2 3 4 5" 310 "6 7 8 9 10 11" 1100
gel_validation8 heart 1
gel_shifted gel12h
# Fifteenth session: the kidney's recipe with soft pair labels at the experts' end-pose scatter (soft12k;
# docs/reports/reward/fifteenth/protocol.md), shift-jittered, decided against gel12k on the same eight 3 mm
# validation sets; soft12k won (1.8817 against 1.8675) and is shipped as models/checkpoints/mi_gpsr_kidney_multi.pt.
a=kidney
gel_training_set kidney 2 "0 1 3 4 5 6" 320 "7 8 9 10 11 12" 1200 --fan-deg 6 14
soft_kidney() {  # tag baseline: soft pair labels (--label-scale-scatter 1), seeds 0-4 on ${dirs[@]}, their
  # ensemble shift-jittered -2..2 rows, calibrated, decided against the baseline on the eight 3 mm sets
  local tag=$1 base=$2
  gel_seeds "$tag" --label-scale-scatter 1
  sonographer reward ensemble --models "$OUT/${tag}ens5_mi-gpsr_$a.pt" --shift-rows -2 -1 0 1 2 \
    --out "$OUT/${tag}sh_mi-gpsr_$a.pt"
  gel_calibrate "${tag}sh"
  gel_decide "${tag}sh" "${base}sh" "$tag" "$base" "$OUT/decision_${tag}_$a.json" \
    seen_val random_40_48db random_41_48db random_42_48db random_43_48db seen_val2 random_44_48db random_45_48db
}
soft_kidney soft12k gel12k
# Sixteenth session: soft12k's recipe plus six small-sinus-margin kidneys of the same randomized family (margin18k;
# docs/reports/reward/sixteenth/protocol.md; the seeds are the first six K >= 50 with a sinus margin <= 0.6 mm,
# python scripts/kidney_sinus_margins.py --first 50 --last 60), decided against soft12k on the same eight
# validation sets; margin18k won (1.8933 against 1.8817) and is shipped as models/checkpoints/mi_gpsr_kidney_multi.pt.
a=kidney
gel_training_set kidney 2 "0 1 3 4 5 6" 320 "7 8 9 10 11 12" 1200 --fan-deg 6 14
for k in 51 52 54 55 57 58; do record kidney "$k" $((1400 + k)) --fan-deg 6 14; dirs+=("$RAND/kidney_random_$k"); done
soft_kidney margin18k soft12k
# ... and, for the comparison of docs/reward.md ("Fourteenth session"), PTR and GPSR with seed 0 and the shipped
# flags on each anatomy's gel-coupled training folders (calibrated; train() also evaluates them on $SEEN's sets).
for a in vessel kidney heart; do
  case $a in vessel) ks="0 1 2 3 4 5 6 7 8 9 10 11" ;; kidney) ks="0 1 3 4 5 6 7 8 9 10 11 12" ;;
             heart) ks="0 1 2 3 4 5 6 7 8 9 10 11" ;; esac
  dirs=("$RAND/${a}_seen"); for k in $ks; do dirs+=("$RAND/${a}_random_$k"); done
  train gel ptr 0 --augment-gain 0.5
  train gel gpsr 0 --augment-gain 0.5
done
python scripts/reward_multi_table.py "$OUT"
