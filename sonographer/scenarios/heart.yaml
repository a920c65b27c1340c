# Built-in heart scenario (`sonographer scan --scenario heart`): the heart_seen wax phantom in front of the robot,
# imaged with the "exvivo" preset, the reward model of the heart anatomy by default.  The acquisition loop
# (sweep, coarse plan, fine search) takes its per-anatomy fine-search settings from the phantom's kind.
# Every field is documented in sonographer/scenario.py; omitted fields keep their defaults.
phantom:
  name: heart_seen
  x_mm: 550
  y_mm: 0
  yaw_deg: 0
imaging:
  enabled: true
  preset: exvivo
