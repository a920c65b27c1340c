"""Step-response figures of a logged force signal (pure numpy; rise, overshoot and settling from
python-control's ``step_info``).
"""

from __future__ import annotations

import numpy as np

STEADY_WINDOW_S = 0.25
"""The steady-state value of a step is the mean over the last this many seconds before the next step."""
SETTLING_FRACTION = 0.02
"""Settling band: this fraction of the step size (python-control's default threshold)."""


def step_figures(t: np.ndarray, y: np.ndarray, t_step: float, t_end: float, before_N: float,
                 target_N: float) -> dict[str, float | None]:
    """Figures of one step of the desired force from ``before_N`` to ``target_N`` at ``t_step``.

    Args:
        t: (N,) sample times, s; y: (N,) the force, N.
        t_step, t_end: the step's start and the start of the next step (or the end of the log), s.
    Returns:
        ``rise_time_s`` (10 to 90 % of the step), ``overshoot_pct`` (of the step size),
        ``settling_time_s`` (into a band of 2 % of the step size, for the rest of the window),
        ``steady_state_error_N`` (mean of the last :data:`STEADY_WINDOW_S` minus the target),
        ``peak_force_N`` (largest force in the window), ``from_N``, ``to_N``, ``step_time_s``; the time
        figures are None when the force never reaches the band.
    """
    import control

    mask = (t >= t_step) & (t < t_end)
    ts, ys = t[mask] - t_step, y[mask]
    delta = target_N - before_N
    out: dict[str, float | None] = {"from_N": float(before_N), "to_N": float(target_N), "step_time_s": float(t_step)}
    if len(ts) < 3 or delta == 0:
        return {**out, "rise_time_s": None, "overshoot_pct": None, "settling_time_s": None,
                "steady_state_error_N": None, "peak_force_N": None}
    steady = ys[ts >= ts[-1] - STEADY_WINDOW_S]
    normalized = (ys - before_N) / delta
    info = control.step_info(normalized, ts, final_output=1.0, SettlingTimeThreshold=SETTLING_FRACTION)
    reached = bool(np.any(normalized >= 0.9))
    band = np.abs(normalized - 1.0) > SETTLING_FRACTION
    settled = not band[-1]
    return {**out,
            "rise_time_s": float(info["RiseTime"]) if reached else None,
            "overshoot_pct": float(max(0.0, info["Overshoot"])),
            "settling_time_s": float(info["SettlingTime"]) if settled and reached else None,
            "steady_state_error_N": float(np.mean(steady) - target_N),
            "peak_force_N": float(np.max(ys))}


def all_steps(t: np.ndarray, y: np.ndarray, starts_s: np.ndarray, forces_N: list[float],
              t_end: float) -> list[dict[str, float | None]]:
    """:func:`step_figures` for every step between consecutive segments (the first segment, the contact,
    is not a step)."""
    out = []
    for k in range(1, len(starts_s)):
        end = starts_s[k + 1] if k + 1 < len(starts_s) else t_end
        out.append(step_figures(t, y, float(starts_s[k]), float(end), forces_N[k - 1], forces_N[k]))
    return out
