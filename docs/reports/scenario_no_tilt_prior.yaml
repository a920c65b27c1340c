# Held-out check, sixth session: the loop without the experts' tilt prior (the fifth-session behaviour).
planner:
  tilt_prior_weight: 0.0
