# Held-out check, fifth session: the kidney without the coarse prior on position (the fourth-session default).
fine_search:
  coarse_prior_position_by_kind: {kidney: false}
