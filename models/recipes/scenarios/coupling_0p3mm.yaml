# The built-in default scenario with a dry acoustic coupling: a scan line loses contact once its element is
# more than 0.3 mm above the phantom's surface (imaging.contact_tolerance_mm).  The one-phantom reward
# models are trained on recordings made with it.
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
  contact_tolerance_mm: 0.3
visualization:
  publish_period_s: 0.04
  show_contact_forces: true
