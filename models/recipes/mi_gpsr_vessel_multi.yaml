# MI-GPSR reward for the vessel trained on the seen vessel phantom and 12 randomized ones (other geometry and
# texture): a five-seed ensemble that carries over to phantoms it has not seen (`scan --multi-phantom-model`).
# Make it: python scripts/make_checkpoint.py models/recipes/mi_gpsr_vessel_multi.yaml (format: docs/recipes.md).
checkpoint: mi_gpsr_vessel_multi

# Scripted-expert demonstrations in the simulated station with the 3 mm gel coupling.  The seen phantom's 10
# demonstrations end off target at index 9 (a lapse for cleaning to reject), as for the one-phantom model;
# vessel_random_<k> for k = 0-11, 8 demonstrations each (seed 300 + k up to 5, 1000 + k from 6).
record:
  mode: station
  rows: 128
  cols: 128
  scenario: scenarios/coupling_3mm.yaml
  fan_deg: []
  sets:
    - {phantom: vessel_seen, count: 10, seed: 0, off_target: [9]}
    - {phantom: vessel_random_0, count: 8, seed: 300}
    - {phantom: vessel_random_1, count: 8, seed: 301}
    - {phantom: vessel_random_2, count: 8, seed: 302}
    - {phantom: vessel_random_3, count: 8, seed: 303}
    - {phantom: vessel_random_4, count: 8, seed: 304}
    - {phantom: vessel_random_5, count: 8, seed: 305}
    - {phantom: vessel_random_6, count: 8, seed: 1006}
    - {phantom: vessel_random_7, count: 8, seed: 1007}
    - {phantom: vessel_random_8, count: 8, seed: 1008}
    - {phantom: vessel_random_9, count: 8, seed: 1009}
    - {phantom: vessel_random_10, count: 8, seed: 1010}
    - {phantom: vessel_random_11, count: 8, seed: 1011}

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

# The five networks' mean reward (no row shifts).
ensemble:
  shift_rows: []

# Raw rewards of the ensemble mapped so that the training frames nearest their end poses score 1 and the
# farthest 0 (fitted on every network's training demonstrations).
calibrate:
  fraction: 0.1
