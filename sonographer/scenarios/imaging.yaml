# The default station with live B-mode synthesis (systems/us_image_synthesizer.py): the station then
# also exports bmode_image and X_WImage, and `sonographer press --html` shows the image plane.
phantom:
  name: vessel_seen
  x_mm: 550
  y_mm: 0
  yaw_deg: 0
imaging:
  enabled: true
  preset: vascular
  rows: 128
  cols: 128
  period_s: 0.02
