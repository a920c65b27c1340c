"""Closed-loop frequency response from a multisine excitation (pure numpy + python-control).

The desired force is a set point plus a multisine of harmonics of ``1 / period_s`` with Schroeder
phases (a low crest factor).  Each component's amplitude is capped so that the excitation's rate of change
stays below a budget (the controller's force-rate limit must not act: the response would not be
linear).  After a settling period, whole periods are transformed and the response at each excited bin is
``H = Y / U`` (U: the desired force, Y: the force).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Multisine:
    """A multisine around a set point.

    Attributes:
        freqs_hz: (K,) excited frequencies (harmonics of ``1 / period_s``), Hz.
        amplitudes_N: (K,) amplitude of each component, N.
        phases_rad: (K,) Schroeder phases.
        period_s: the signal's period, s.
        set_point_N: the mean force, N.
    """

    freqs_hz: np.ndarray
    amplitudes_N: np.ndarray
    phases_rad: np.ndarray
    period_s: float
    set_point_N: float

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        """The desired force at ``t_s`` (N,), N."""
        t = np.asarray(t_s, float)[:, None]
        return self.set_point_N + np.sum(self.amplitudes_N * np.sin(2 * np.pi * self.freqs_hz * t + self.phases_rad),
                                         axis=1)

    @property
    def max_rate_N_s(self) -> float:
        """Upper bound of the signal's rate of change, N/s."""
        return float(np.sum(2 * np.pi * self.freqs_hz * self.amplitudes_N))


def design_multisine(set_point_N: float, f_min_hz: float, f_max_hz: float, n_freqs: int, period_s: float,
                     amplitude_N: float, rate_budget_N_s: float) -> Multisine:
    """Log-spaced harmonics of ``1 / period_s`` in [f_min, f_max]; each amplitude is ``amplitude_N`` or
    less, so that the sum of the components' peak rates stays within ``rate_budget_N_s``."""
    df = 1.0 / period_s
    k = np.unique(np.round(np.geomspace(max(f_min_hz, df), f_max_hz, n_freqs) / df).astype(int))
    k = k[k >= 1]
    freqs = k * df
    n = len(freqs)
    amplitudes = np.minimum(amplitude_N, rate_budget_N_s / (2 * np.pi * freqs * n))
    phases = -np.pi * np.arange(1, n + 1) * np.arange(n) / n  # Schroeder
    return Multisine(freqs, amplitudes, phases, float(period_s), float(set_point_N))


def frequency_response(t: np.ndarray, u: np.ndarray, y: np.ndarray, signal: Multisine, start_s: float,
                       periods: int) -> np.ndarray:
    """Complex closed-loop response (K,) at ``signal.freqs_hz`` from ``periods`` whole periods starting at
    ``start_s`` of the sampled input ``u`` and output ``y`` (uniform samples at times ``t``)."""
    dt = float(t[1] - t[0])
    n_per = int(round(signal.period_s / dt))
    i0 = int(np.searchsorted(t, start_s - 0.5 * dt))
    n = n_per * periods
    if i0 + n > len(t):
        raise ValueError("the log is shorter than the requested periods")
    U = np.fft.rfft(u[i0:i0 + n] - np.mean(u[i0:i0 + n]))
    Y = np.fft.rfft(y[i0:i0 + n] - np.mean(y[i0:i0 + n]))
    bins = np.round(signal.freqs_hz * signal.period_s).astype(int) * periods
    return Y[bins] / U[bins]


def bandwidth_hz(freqs_hz: np.ndarray, H: np.ndarray, drop_db: float = -3.0) -> float | None:
    """The lowest frequency where ``|H|`` falls ``drop_db`` below its lowest-frequency value (linear
    interpolation in log frequency and dB), Hz; None if it never does within the data."""
    mag_db = 20 * np.log10(np.abs(H))
    ref = mag_db[0] + drop_db
    below = np.nonzero(mag_db < ref)[0]
    if len(below) == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(freqs_hz[0])
    lf = np.log10(freqs_hz[i - 1:i + 1])
    m = mag_db[i - 1:i + 1]
    return float(10 ** (lf[0] + (ref - m[0]) * (lf[1] - lf[0]) / (m[1] - m[0])))


def as_frd(freqs_hz: np.ndarray, H: np.ndarray, name: str = "simulated"):
    """A python-control ``FrequencyResponseData`` (rad/s) of a measured response."""
    import control

    return control.frd(H, 2 * np.pi * np.asarray(freqs_hz, float), name=name)
