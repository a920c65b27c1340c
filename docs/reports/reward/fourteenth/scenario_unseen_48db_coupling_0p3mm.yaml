# docs/reports/scenario_unseen_48db.yaml (the live images at 48 dB) with the dry 0.3 mm acoustic coupling of
# the defaults before the thirteenth session: the fourteenth session's diagnosis of the unseen-phantom loop
# (docs/planning.md, "Fourteenth session").
random_seed: 0
plant:
  time_step: 0.002
  discrete_contact_approximation: sap
  contact_model: hydroelastic_with_fallback
phantom:
  name: vessel_unseen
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
  gain_db: 48
  contact_tolerance_mm: 0.3
visualization:
  publish_period_s: 0.04
  show_contact_forces: true
