# MI-GPSR reward for the kidney trained on the seen kidney phantom and 18 randomized ones (other geometry and
# texture): a five-seed ensemble that carries over to phantoms it has not seen (`scan --multi-phantom-model`).
# Make it: python scripts/make_checkpoint.py models/recipes/mi_gpsr_kidney_multi.yaml (format: docs/recipes.md).
checkpoint: mi_gpsr_kidney_multi

# Scripted-expert demonstrations in the simulated station with the 3 mm gel coupling.  The seen phantom's 10
# demonstrations end off target at index 9 (a lapse for cleaning to reject), as for the one-phantom model;
# kidney_random_<k> for k = 0, 1, 3-12 (seed 320 + k up to 6, 1200 + k from 7) and six kidneys whose
# standard plane lies at most 0.6 mm inside the renal sinus's edge, k = 51, 52, 54, 55, 57, 58 (seed
# 1400 + k; sonographer sinus-margins --first 50 --last 60 --max-mm 0.6 --count 6): there the sinus
# leaves the image within a millimetre of the plane, the hardest end poses to rank.
# kidney_random_2 is left out: the station's safety stop latches while recording it (the expert's path
# runs over the block's edge).
record:
  mode: station
  rows: 128
  cols: 128
  scenario: scenarios/coupling_3mm.yaml
  fan_deg: [6, 14]            # the expert fans the probe by 6-14 degrees, as for the one-phantom kidney
  sets:
    - {phantom: kidney_seen, count: 10, seed: 2, off_target: [9]}
    - {phantom: kidney_random_0, count: 8, seed: 320}
    - {phantom: kidney_random_1, count: 8, seed: 321}
    - {phantom: kidney_random_3, count: 8, seed: 323}
    - {phantom: kidney_random_4, count: 8, seed: 324}
    - {phantom: kidney_random_5, count: 8, seed: 325}
    - {phantom: kidney_random_6, count: 8, seed: 326}
    - {phantom: kidney_random_7, count: 8, seed: 1207}
    - {phantom: kidney_random_8, count: 8, seed: 1208}
    - {phantom: kidney_random_9, count: 8, seed: 1209}
    - {phantom: kidney_random_10, count: 8, seed: 1210}
    - {phantom: kidney_random_11, count: 8, seed: 1211}
    - {phantom: kidney_random_12, count: 8, seed: 1212}
    - {phantom: kidney_random_51, count: 8, seed: 1451}
    - {phantom: kidney_random_52, count: 8, seed: 1452}
    - {phantom: kidney_random_54, count: 8, seed: 1454}
    - {phantom: kidney_random_55, count: 8, seed: 1455}
    - {phantom: kidney_random_57, count: 8, seed: 1457}
    - {phantom: kidney_random_58, count: 8, seed: 1458}

# Cleaning per phantom, 6 clean demonstrations drawn per phantom (5 to train on, 1 to validate on), the
# one-phantom models' network, 6000 steps for the larger data set, and the display-gain augmentation
# (-24..+6 dB with probability 0.5) so that the unseen phantoms' 48 dB images lie inside the training range.
# Five seeds, one network each.
train:
  method: mi-gpsr
  steps: 6000
  seeds: [0, 1, 2, 3, 4]
  clean: true
  significance: 0.05
  select: 6
  validation: 1
  image_size: [64, 64]
  channels: [8, 16, 32, 32]
  pool_rows: true
  normalization: standardize
  augment_gain: 0.5
  # Soft pair labels at the scale of the experts' own end-pose scatter: a pair of frames whose distances to
  # the end pose differ by less than the experts disagree gets a label near 1/2, not a hard 0 or 1.
  label_scale_scatter: 1

# The five networks' mean reward, each network scoring the image shifted by its own -2..2 rows: a
# test-time average over small depth shifts at the plain ensemble's cost.
ensemble:
  shift_rows: [-2, -1, 0, 1, 2]

# Raw rewards of the ensemble mapped so that the training frames nearest their end poses score 1 and the
# farthest 0 (fitted on every network's training demonstrations).
calibrate:
  fraction: 0.1
