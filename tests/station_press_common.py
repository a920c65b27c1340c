"""The press runs shared by the station tests (one simulation per module-scoped fixture)."""

from sonographer.diagrams.press import PressOptions

# The regression / press / slide run: 5 N for 3 s, then slide 40 mm at 10 mm/s, then retract.
PRESS_SLIDE = PressOptions(force_N=5.0, duration_s=3.0, slide_mm=40.0, slide_speed_mm_s=10.0)
REGRESSION_TIMES_S = [1.0, 2.5, 3.5, 4.5, 5.5, 7.0, 9.0, 10.0, 11.0]
