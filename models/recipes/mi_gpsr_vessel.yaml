# MI-GPSR reward for the vessel, trained on the seen vessel phantom alone: the acquisition loop's default
# vessel model.
# Make it: python scripts/make_checkpoint.py models/recipes/mi_gpsr_vessel.yaml (format: docs/recipes.md).
checkpoint: mi_gpsr_vessel

# Scripted-expert demonstrations in the simulated station (iiwa, hybrid force control, live B-mode images)
# with the dry 0.3 mm acoustic coupling.  Demonstration 9 ends off target: a lapse for cleaning to reject.
record:
  mode: station
  rows: 128
  cols: 128
  scenario: scenarios/coupling_0p3mm.yaml
  fan_deg: []                 # no fan: the expert only sweeps, revisits and rotates
  sets:
    - {phantom: vessel_seen, count: 10, seed: 0, off_target: [9]}

# The paper's protocol: cleaning by the final-pose test, then 6 clean demonstrations drawn (5 to train on,
# 1 to validate on).  A small encoder (8-32 channels at 64 x 64) that pools over rows, so that its code does
# not depend on the depth of a structure, on standardized images; one network (seed 0).
train:
  method: mi-gpsr
  steps: 4000
  seeds: [0]
  clean: true
  significance: 0.05
  select: 6
  validation: 1
  image_size: [64, 64]
  channels: [8, 16, 32, 32]
  pool_rows: true
  normalization: standardize

# Raw rewards mapped so that the training frames nearest their end poses score 1 and the farthest 0.
calibrate:
  fraction: 0.1
