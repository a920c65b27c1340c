"""Learned models: reward networks (PTR, GPSR, MI-GPSR), MINE, training loops and checkpoints."""
