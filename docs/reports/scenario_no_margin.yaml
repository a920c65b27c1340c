fine_search:
  turn_margin_by_kind: {kidney: 0.0, heart: 0.0}
