base_scenario: default
fixed: {sensing.mode: joint_torque}
axes:
  controller.force_integral_gain: [2, 4, 8]
  phantom.hydroelastic_modulus_pa: [1.0e+5, 2.5e+6]
  sensing.delay_periods: [0, 5]
cell: {first_force_n: 5, step_force_n: 10, first_hold_s: 1.2, step_hold_s: 1.0}
