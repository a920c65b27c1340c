"""The force loop analysed as a dynamical system: step and frequency responses of the simulated station,
its linearization around a contact equilibrium, robustness maps over gains and tissue, and signal logs.

Pure code (profiles, metrics, frequency estimates, grids, logs) lives in modules without Drake; the
Drake runs are :mod:`sonographer.analysis.runs` and :mod:`sonographer.analysis.linearize`.  The
commands are ``sonographer analyze ...`` (docs/analysis.md).
"""
