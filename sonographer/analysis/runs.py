"""The simulated analysis runs on the station: force steps, a force multisine and a lateral pose step.

Each builds a plan (:mod:`sonographer.analysis.profiles`) pressing the phantom at its centre with the
probe's long axis along the phantom's x axis, plays it with :func:`sonographer.diagrams.press.RunPlan`
and measures the logs (:mod:`sonographer.analysis.step_metrics`, :mod:`sonographer.analysis.frequency`).
Figures are given for the true contact force and for the force the controller sensed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sonographer.analysis.frequency import Multisine, bandwidth_hz, design_multisine, frequency_response
from sonographer.analysis.profiles import ContactApproach, force_segments_plan, sampled_force_plan, segment_starts
from sonographer.analysis.step_metrics import all_steps
from sonographer.scenario import Scenario

DEFAULT_STEPS_N = (2.0, 5.0, 10.0, 5.0)
"""The default force-step sequence: contact at 2 N, then steps to 5, 10 and back to 5 N."""


def press_surface_pose(scenario: Scenario, x_mm: float = 0.0, y_mm: float = 0.0) -> np.ndarray:
    """``X_WI`` (4, 4) with the face on the phantom's top surface at (x, y) mm in the phantom frame."""
    from sonographer.diagrams.station import phantom_pose_in_world
    from sonographer.geometry import probe_pose_from_vector

    return phantom_pose_in_world(scenario) @ probe_pose_from_vector(x_mm * 1e-3, y_mm * 1e-3, 0.0)


@dataclass
class StepRun:
    """A force-step run: logs and figures.

    Attributes:
        t: (N,) s; force: (N,) true force along z_I, N; force_sensed: (N,) sensed, N; f_des: (N,) N.
        starts_s: segment start times, s; forces_N: the set points.
        steps: per step the figures of the true force (:func:`~sonographer.analysis.step_metrics.step_figures`).
        steps_sensed: the same for the sensed force.
        max_force_N: largest true |F| of the run, N; safety_stopped: whether the latch tripped.
        wall_s: wall-clock time of the run, s.
    """

    t: np.ndarray
    force: np.ndarray
    force_sensed: np.ndarray
    f_des: np.ndarray
    starts_s: np.ndarray
    forces_N: list[float]
    steps: list[dict]
    steps_sensed: list[dict]
    max_force_N: float
    safety_stopped: bool
    wall_s: float
    extra: dict = field(default_factory=dict)

    def report(self) -> dict:
        """The JSON report (figures only, no arrays)."""
        return {"forces_N": list(self.forces_N), "segment_starts_s": [float(s) for s in self.starts_s],
                "steps": self.steps, "steps_sensed": self.steps_sensed, "max_force_N": self.max_force_N,
                "safety_stopped": self.safety_stopped, "wall_s": self.wall_s}


def run_force_steps(scenario: Scenario, forces_N=DEFAULT_STEPS_N, hold_s: float = 1.5, first_hold_s: float = 2.0,
                    approach: ContactApproach = ContactApproach(), log_period_s: float | None = None) -> StepRun:
    """Contact at ``forces_N[0]`` (held ``first_hold_s``), then each further set point held ``hold_s``."""
    from sonographer.diagrams.press import RunPlan

    forces = [float(f) for f in forces_N]
    segments = [(first_hold_s, forces[0])] + [(hold_s, f) for f in forces[1:]]
    plan = force_segments_plan(press_surface_pose(scenario), segments, approach)
    r = RunPlan(scenario, plan, log_period_s=log_period_s, end_time_s=plan.end_time_s)
    starts = segment_starts(plan)
    t_end = float(plan.end_time_s)
    return StepRun(t=r.t, force=r.force, force_sensed=r.force_sensed, f_des=r.f_des, starts_s=starts, forces_N=forces,
                   steps=all_steps(r.t, r.force, starts, forces, t_end),
                   steps_sensed=all_steps(r.t, r.force_sensed, starts, forces, t_end),
                   max_force_N=float(np.max(r.force_norm)), safety_stopped=bool(np.any(r.stopped > 0.5)),
                   wall_s=float(r.extra["wall_time_s"]), extra={"press_result": r})


@dataclass
class FrequencyRun:
    """A multisine run: the excitation, the logs and the estimated closed-loop responses.

    Attributes:
        signal: the excitation; freqs_hz: (K,) Hz; H: (K,) complex response desired -> true force;
        H_sensed: (K,) desired -> sensed force; bandwidth_hz: -3 dB bandwidth of H (None: above the
        highest excited frequency); rate_limited: True if the force reference hit its rate limit
        (the response is then not linear); t, force, f_des: logs; monitor_periods: how many control
        periods each limiter of the safety monitor acted during the measured periods (all 0: none of
        them shaped the response).
    """

    signal: Multisine
    freqs_hz: np.ndarray
    H: np.ndarray
    H_sensed: np.ndarray
    bandwidth_hz: float | None
    rate_limited: bool
    t: np.ndarray
    force: np.ndarray
    f_des: np.ndarray
    max_force_N: float
    wall_s: float
    monitor_periods: dict = field(default_factory=dict)

    def report(self) -> dict:
        """The JSON report."""
        mag = np.abs(self.H)
        return {"set_point_N": self.signal.set_point_N, "period_s": self.signal.period_s,
                "freqs_hz": self.freqs_hz.tolist(), "amplitudes_N": self.signal.amplitudes_N.tolist(),
                "magnitude": mag.tolist(), "magnitude_db": (20 * np.log10(mag)).tolist(),
                "phase_deg": np.degrees(np.unwrap(np.angle(self.H))).tolist(),
                "magnitude_sensed": np.abs(self.H_sensed).tolist(),
                "phase_sensed_deg": np.degrees(np.unwrap(np.angle(self.H_sensed))).tolist(),
                "bandwidth_hz": self.bandwidth_hz, "dc_gain": float(mag[0]),
                "excitation_max_rate_N_s": self.signal.max_rate_N_s, "rate_limited": self.rate_limited,
                "monitor_periods_measured": self.monitor_periods,
                "max_force_N": self.max_force_N, "wall_s": self.wall_s}


def run_force_frequency(scenario: Scenario, set_point_N: float = 5.0, f_min_hz: float = 0.25,
                        f_max_hz: float = 40.0, n_freqs: int = 16, period_s: float = 4.0, periods: int = 2,
                        amplitude_N: float = 0.5, settle_s: float = 2.0,
                        approach: ContactApproach = ContactApproach()) -> FrequencyRun:
    """Contact at the set point (``settle_s``), one period of the multisine to settle, then ``periods``
    measured periods.  The rate budget is 80 % of ``controller.force_rate_limit_n_per_s``."""
    from sonographer.diagrams.press import RunPlan
    from sonographer.systems.hybrid_controller import MONITOR_NAMES

    dt = scenario.plant.time_step
    budget = 0.8 * scenario.controller.force_rate_limit_n_per_s
    signal = design_multisine(set_point_N, f_min_hz, f_max_hz, n_freqs, period_s, amplitude_N, budget)
    t_sig = np.arange(0.0, (periods + 1) * period_s, dt)
    plan = sampled_force_plan(press_surface_pose(scenario), [(settle_s, set_point_N)], t_sig, signal(t_sig), approach)
    r = RunPlan(scenario, plan, end_time_s=plan.end_time_s)
    start = approach.descent_s + settle_s + period_s
    H = frequency_response(r.t, r.f_des, r.force, signal, start, periods)
    H_sensed = frequency_response(r.t, r.f_des, r.force_sensed, signal, start, periods)
    # the controller's reference (controller_status[1]) lags the command only when its rate limit acts
    window = r.t >= start
    ref_gap = np.max(np.abs(r.status[window, 1] - r.f_des[window])) if window.any() else 0.0
    step = scenario.controller.force_rate_limit_n_per_s * dt
    i0 = int(np.searchsorted(r.t, start - 0.5 * dt))
    acted = r.monitor[-1] - r.monitor[max(i0 - 1, 0)]
    return FrequencyRun(signal=signal, freqs_hz=signal.freqs_hz, H=H, H_sensed=H_sensed,
                        bandwidth_hz=bandwidth_hz(signal.freqs_hz, H), rate_limited=bool(ref_gap > step + 1e-9),
                        t=r.t, force=r.force, f_des=r.f_des, max_force_N=float(np.max(r.force_norm)),
                        wall_s=float(r.extra["wall_time_s"]),
                        monitor_periods={name: int(n) for name, n in zip(MONITOR_NAMES, acted)})


def run_lateral_step(scenario: Scenario, force_N: float = 5.0, step_mm: float = 5.0, settle_s: float = 2.0,
                     after_s: float = 1.5, approach: ContactApproach = ContactApproach()) -> dict:
    """Press at ``force_N``, then step the commanded pose ``step_mm`` along x_I while in contact.

    Returns the report: ``tracking_error_mm`` (largest in-plane error after the step),
    ``final_error_mm`` (in-plane error at the end), ``rise_time_s`` (10 to 90 % of the step, measured
    position along x_I), ``overshoot_pct``, ``force_min_N`` / ``force_max_N`` / ``force_disturbance_N``
    (largest |F - F_des| after the step, true force), ``force_disturbance_sensed_N``, ``max_force_N``,
    ``safety_stopped``, ``wall_s``.  (The reference governor turns the step into a move at
    ``controller.max_speed_mm_s``.)
    """
    from sonographer.analysis.step_metrics import step_figures
    from sonographer.diagrams.press import RunPlan

    X_s = press_surface_pose(scenario)
    d = X_s[:3, 0]
    plan = force_segments_plan(X_s, [(settle_s, force_N), (after_s, force_N)], approach,
                               shifts_W=[np.zeros(3), d * step_mm * 1e-3])
    r = RunPlan(scenario, plan, end_time_s=plan.end_time_s)
    t_step = float(segment_starts(plan)[1])
    after = r.t >= t_step
    x_along = (r.p_WI - X_s[:3, 3]) @ d * 1e3
    fig = step_figures(r.t, x_along, t_step, float(plan.end_time_s), 0.0, step_mm)
    n = r.R_des[:, :, 2]
    err = r.p_des - r.p_WI
    err_plane = (err - n * np.sum(err * n, axis=1, keepdims=True)) * 1e3
    dist = np.abs(r.force[after] - force_N)
    return {"step_mm": step_mm, "force_N": force_N,
            "tracking_error_mm": float(np.max(np.linalg.norm(err_plane[after], axis=1))),
            "final_error_mm": float(np.linalg.norm(err_plane[-1])),
            "rise_time_s": fig["rise_time_s"], "overshoot_pct": fig["overshoot_pct"],
            "settling_time_s": fig["settling_time_s"],
            "force_min_N": float(np.min(r.force[after])), "force_max_N": float(np.max(r.force[after])),
            "force_disturbance_N": float(np.max(dist)),
            "force_disturbance_sensed_N": float(np.max(np.abs(r.force_sensed[after] - force_N))),
            "max_force_N": float(np.max(r.force_norm)), "safety_stopped": bool(np.any(r.stopped > 0.5)),
            "wall_s": float(r.extra["wall_time_s"]), "_t": r.t, "_x_mm": x_along, "_force": r.force,
            "_t_step": t_step}
