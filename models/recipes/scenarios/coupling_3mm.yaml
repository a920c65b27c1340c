# The built-in default scenario with its gel coupling stated, so that the recordings of the multi-phantom
# reward models stay the same if the default changes: a scan line stays coupled while its element is at most
# 3 mm above the phantom's surface (couplant bridging the gap under a tilted face).
# Every field is documented in sonographer/scenario.py; omitted fields keep their defaults.
random_seed: 0
plant:
  time_step: 0.002
  discrete_contact_approximation: sap
  contact_model: hydroelastic_with_fallback
phantom:
  name: vessel_seen
  x_mm: 550
  y_mm: 0
  yaw_deg: 0
probe_mount:
  yaw_deg: 135
controller:
  translational_stiffness: 1000
  rotational_stiffness: 20
  safety_force_limit_n: 25
imaging:
  enabled: false
  preset: vascular
  contact_tolerance_mm: 3.0
visualization:
  publish_period_s: 0.04
  show_contact_forces: true
