# Built-in vessel scenario (`sonographer scan --scenario vessel`): the vessel_seen gel phantom in front of the robot,
# imaged with the "vascular" preset, the reward model of the vessel anatomy by default.  The acquisition loop
# (sweep, coarse plan, fine search) takes its per-anatomy fine-search settings from the phantom's kind.
# Every field is documented in sonographer/scenario.py; omitted fields keep their defaults.
phantom:
  name: vessel_seen
  x_mm: 550
  y_mm: 0
  yaw_deg: 0
imaging:
  enabled: true
  preset: vascular
