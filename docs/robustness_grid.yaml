# Robustness grid of `sonographer analyze robustness --grid docs/robustness_grid.yaml --out DIR`:
# 3 translational stiffnesses x 3 force integral gains x 3 phantom moduli (soft gel to the stiffest wax the
# scenario loader accepts) x 2 sensing delays x 2 torque-sensor noise levels = 108 cells, each a press with
# a 5 -> 10 N step, sensed through the joint-torque estimate (docs/analysis.md).
base_scenario: default
fixed:
  sensing.mode: joint_torque
axes:
  controller.translational_stiffness: [500, 1000, 2000]
  controller.force_integral_gain: [2, 4, 8]
  phantom.hydroelastic_modulus_pa: [1.0e5, 8.0e5, 2.5e6]
  sensing.delay_periods: [0, 5]
  sensing.torque_noise_std_nm: [0.0, 0.3]
cell: {first_force_n: 5, step_force_n: 10, first_hold_s: 1.2, step_hold_s: 1.0}
