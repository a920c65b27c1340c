"""Pure models of contact-force sensing: wrist F/T sensor and the joint-torque estimate of the iiwa.

The Drake wrapper is :mod:`sonographer.systems.force_sensing`; the settings are
:class:`sonographer.scenario.SensingConfig`.  Wrenches are [torque N m (3); force N (3)] about the
imaging-frame origin Io, expressed in W, as on the station's ``wrench_measured`` port.

Noise is drawn from a counter-based generator keyed by ``(seed, stream, step)``: the value sensed at a
control step depends only on the seed and the step index, not on how often or in what order the
simulation evaluated the port, and no generator state is carried between calls.
"""

from __future__ import annotations

import math

import numpy as np

GRAVITY_M_S2 = 9.81
BIAS_CLIP_SIGMAS = 2.0
"""A drawn sensor bias is clipped to this many standard deviations (the allowed ranges bound it)."""
STREAM_BIAS, STREAM_FT_NOISE, STREAM_TORQUE_NOISE = 1, 2, 3


def normal_draw(seed: int, stream: int, step: int, size: int) -> np.ndarray:
    """``size`` standard normal numbers for control step ``step`` of noise stream ``stream``.

    Philox is a counter-based generator: keying it by the seed and the counter by (stream, step)
    gives independent, reproducible draws without state carried between steps."""
    bits = np.random.Philox(key=int(seed) & (2**64 - 1), counter=[int(step), int(stream), 0, 0])
    return np.random.Generator(bits).standard_normal(size)


def lowpass_coefficient(cutoff_hz: float, period_s: float) -> float:
    """Weight ``a`` of the previous output in the first-order low-pass ``y_k = a y_{k-1} + (1 - a) x_k``
    (the exact discretisation of ``1 / (1 + s / (2 pi f_c))`` for a sampled input)."""
    return math.exp(-2.0 * math.pi * cutoff_hz * period_s)


def ft_bias(seed: int, force_std_n: float, torque_std_nm: float) -> np.ndarray:
    """The wrist sensor's constant bias (6,) [torque; force] in the probe frame I, clipped to +-2 std."""
    z = np.clip(normal_draw(seed, STREAM_BIAS, 0, 6), -BIAS_CLIP_SIGMAS, BIAS_CLIP_SIGMAS)
    return z * np.array([torque_std_nm] * 3 + [force_std_n] * 3)


def ft_sample(wrench_W: np.ndarray, R_WI: np.ndarray, bias_I: np.ndarray, seed: int, step: int,
              force_noise_std_n: float, torque_noise_std_nm: float) -> np.ndarray:
    """One raw wrist-sensor sample (6,) in W: the true wrench plus the bias and white noise of the sensor,
    both given in the probe frame I (the sensor turns with the probe)."""
    noise_I = normal_draw(seed, STREAM_FT_NOISE, step, 6) * np.array(
        [torque_noise_std_nm] * 3 + [force_noise_std_n] * 3)
    e_I = bias_I + noise_I
    out = np.array(wrench_W, float, copy=True)
    out[:3] += R_WI @ e_I[:3]
    out[3:] += R_WI @ e_I[3:]
    return out


def external_torque(J: np.ndarray, wrench_W: np.ndarray) -> np.ndarray:
    """Joint torques (7,) of an external wrench (6,) at Io: ``J^T W``, J (6, 7) the spatial-velocity
    Jacobian of frame I about Io in W."""
    return J.T @ wrench_W


def model_error_torque(J: np.ndarray, M: np.ndarray, qdd: np.ndarray, payload_mass_error_kg: float,
                       inertia_error_fraction: float) -> np.ndarray:
    """What a wrong robot model leaks into the external-torque estimate (7,), N m.

    A model whose probe is ``payload_mass_error_kg`` heavier than the real one predicts more gravity
    torque than the motors supply: the difference reads as an upward force ``error * g`` at the probe
    (applied at Io: the lever to the probe's centre of mass is neglected).  An inertia error
    ``fraction * M qdd`` appears while the arm accelerates."""
    W = np.zeros(6)
    W[5] = payload_mass_error_kg * GRAVITY_M_S2
    return J.T @ W + inertia_error_fraction * (M @ qdd)


def wrench_from_torques(J: np.ndarray, tau_ext: np.ndarray, damping: float) -> np.ndarray:
    """Least-squares wrench (6,) with ``J^T W = tau_ext``: ``(J J^T + damping^2 I)^-1 J tau_ext``."""
    A = J @ J.T
    if damping > 0:
        A = A + damping * damping * np.eye(6)
    return np.linalg.solve(A, J @ tau_ext)


def torque_sample(J: np.ndarray, M: np.ndarray, qdd: np.ndarray, wrench_W: np.ndarray, seed: int, step: int,
                  torque_noise_std_nm: float, payload_mass_error_kg: float, inertia_error_fraction: float,
                  damping: float) -> np.ndarray:
    """One raw joint-torque estimate of the external wrench (6,) in W: torque-sensor noise and model
    error on ``J^T W``, mapped back through the damped pseudo-inverse of ``J^T``."""
    tau = external_torque(J, wrench_W)
    tau = tau + model_error_torque(J, M, qdd, payload_mass_error_kg, inertia_error_fraction)
    tau = tau + torque_noise_std_nm * normal_draw(seed, STREAM_TORQUE_NOISE, step, J.shape[1])
    return wrench_from_torques(J, tau, damping)
