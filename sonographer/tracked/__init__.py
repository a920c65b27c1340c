"""Tracked ultrasound data: PLUS sequence files, volumes, and 3D compounding (pure numpy)."""
