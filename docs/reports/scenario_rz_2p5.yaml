# Off-grid check, fifth session: the coarse planner with R_z steps of 2.5 deg instead of the paper's 5.
planner:
  rz_step_deg: 2.5
