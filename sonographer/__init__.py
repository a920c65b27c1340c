"""sonographer: an intelligent robotic sonographer in Drake.

Learns a reward for B-mode images from a few sub-optimal expert demonstrations (PTR, GPSR, MI-GPSR;
Jiang, Bi et al., IJRR 2024) and uses it to navigate a simulated KUKA LBR iiwa 7 holding a linear
probe to the standard plane.  SI units inside (m, rad, N, s); mm and degrees only at the edges.
"""

__version__ = "0.1.0"

