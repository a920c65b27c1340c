"""Signal logs of a run as one ``.npz``: one array per signal plus ``t``, with names and units.

Load with ``log = numpy.load("press.npz")``; ``log["t"]`` is the time (s), ``log["signals"]`` lists
``"name [unit]: meaning"`` for every array.  Poses and wrenches are in W; wrenches are [torque N m (3);
force N (3)] on the probe by the environment, about the imaging-frame origin Io.

Signals (N samples):

=================  ===========  =========================================================
name               shape        meaning
=================  ===========  =========================================================
t                  (N,)         time, s
q, v               (N, 7)       joint angles (rad) and velocities (rad/s)
p_WI, R_WI         (N, 3/3x3)   probe imaging-frame position (m) and rotation in W
p_WI_des, R_WI_des (N, 3/3x3)   commanded probe pose in W
wrench_true        (N, 6)       true contact wrench [N m; N]
wrench_sensed      (N, 6)       the wrench the controller and the safety monitor saw
force_true         (N,)         true contact force along z_I, N (positive pressing)
force_sensed       (N,)         sensed contact force along z_I, N
force_desired      (N,)         desired contact force, N (0 = pose mode)
phase              (N,)         phase index; ``phase_names`` lists the names
reward             (N,)         live reward (scans only; evaluated every 0.1 s, held)
safety_stopped     (N,)         0/1, the latched stop
controller_status  (N, 5)       [contacted, force_ref N, integral N s, trip time s, trip force N]
safety_monitor     (N, 6)       periods each limiter acted so far (names in ``monitor_names``)
=================  ===========  =========================================================
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

UNITS = {"t": "s", "q": "rad", "v": "rad/s", "p_WI": "m", "R_WI": "1", "p_WI_des": "m", "R_WI_des": "1",
         "wrench_true": "N m | N", "wrench_sensed": "N m | N", "force_true": "N", "force_sensed": "N",
         "force_desired": "N", "phase": "index", "reward": "1", "safety_stopped": "0/1",
         "controller_status": "1 | N | N s | s | N", "safety_monitor": "periods"}
MEANINGS = {"t": "time", "q": "joint angles", "v": "joint velocities", "p_WI": "probe position in W",
            "R_WI": "probe rotation in W", "p_WI_des": "commanded probe position in W",
            "R_WI_des": "commanded probe rotation in W", "wrench_true": "true contact wrench about Io in W",
            "wrench_sensed": "sensed contact wrench about Io in W", "force_true": "true force along z_I",
            "force_sensed": "sensed force along z_I", "force_desired": "desired contact force",
            "phase": "phase index into phase_names", "reward": "live reward", "safety_stopped": "latched stop",
            "controller_status": "contacted, force reference, integral, trip time, trip force",
            "safety_monitor": "periods each safety limiter acted"}


def write_signal_log(path: str | Path, signals: dict[str, np.ndarray], phase_names: list[str],
                     monitor_names: list[str] | None = None) -> Path:
    """Writes ``signals`` (name -> array, first axis time; must include ``t``) as one compressed npz with
    ``signals`` (the documented names and units), ``phase_names`` and ``monitor_names``."""
    from sonographer.reporting import atomic_write_bytes

    if "t" not in signals:
        raise ValueError("a signal log needs the time 't'")
    n = len(signals["t"])
    bad = [k for k, v in signals.items() if len(v) != n]
    if bad:
        raise ValueError(f"signals {bad} do not have {n} samples")
    described = [f"{k} [{UNITS.get(k, '?')}]: {MEANINGS.get(k, k)}" for k in signals]
    arrays = {k: np.asarray(v) for k, v in signals.items()}
    arrays["signals"] = np.array(described)
    arrays["phase_names"] = np.array(list(phase_names))
    arrays["monitor_names"] = np.array(list(monitor_names or []))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def press_signals(result) -> dict[str, np.ndarray]:
    """The signals of a :class:`~sonographer.diagrams.press.PressResult`."""
    return {"t": result.t, "q": result.q, "v": result.v, "p_WI": result.p_WI, "R_WI": result.R_WI,
            "p_WI_des": result.p_des, "R_WI_des": result.R_des, "wrench_true": result.wrench,
            "wrench_sensed": result.wrench_sensed, "force_true": result.force, "force_sensed": result.force_sensed,
            "force_desired": result.f_des, "phase": result.phase, "safety_stopped": result.stopped,
            "controller_status": result.status, "safety_monitor": result.monitor}


class SignalRecorder:
    """Samples a scan's signals from a simulator monitor every ``period_s`` (the acquisition diagram has
    no loggers for most of them; the monitor runs every step and reads the ports).

    Args:
        diagram: the acquisition diagram; station: its station subsystem; supervisor: the system whose
            ``X_WI_desired`` and ``contact_force_desired`` outputs command the station.
        period_s: sample period, s.
        reward_period_s: the live reward is computed from a synthesized B-mode image on demand (a few
            ms each): it is evaluated this often and held in between.
    """

    def __init__(self, diagram, station, supervisor, period_s: float = 0.01, reward_period_s: float = 0.1):
        self._diagram, self._station, self._supervisor = diagram, station, supervisor
        self._period = float(period_s)
        self._reward_period = float(reward_period_s)
        self._next = 0.0
        self._next_reward = 0.0
        self._reward = float("nan")
        self._rows: dict[str, list] = {k: [] for k in ("t", "q", "v", "p_WI", "R_WI", "p_WI_des", "R_WI_des",
                                                      "wrench_true", "wrench_sensed", "force_true",
                                                      "force_sensed", "force_desired", "phase", "reward",
                                                      "safety_stopped", "controller_status", "safety_monitor")}

    def __call__(self, root_context) -> None:
        """Records one sample when ``period_s`` has passed since the last."""
        t = root_context.get_time()
        if t + 1e-9 < self._next:
            return
        self._next = t + self._period
        st = self._station
        sc = st.GetMyContextFromRoot(root_context)
        sup_c = self._supervisor.GetMyContextFromRoot(root_context)
        x = st.GetOutputPort("iiwa_state").Eval(sc)
        X = st.GetOutputPort("X_WI").Eval(sc)
        X_des = self._supervisor.GetOutputPort("X_WI_desired").Eval(sup_c)
        row = self._rows
        row["t"].append(t), row["q"].append(x[:7].copy()), row["v"].append(x[7:].copy())
        row["p_WI"].append(X.translation().copy()), row["R_WI"].append(X.rotation().matrix().copy())
        row["p_WI_des"].append(X_des.translation().copy()), row["R_WI_des"].append(X_des.rotation().matrix().copy())
        row["wrench_true"].append(st.GetOutputPort("wrench_measured").Eval(sc).copy())
        row["wrench_sensed"].append(st.GetOutputPort("wrench_sensed").Eval(sc).copy())
        row["force_true"].append(float(st.GetOutputPort("contact_force").Eval(sc)[0]))
        row["force_sensed"].append(float(st.GetOutputPort("contact_force_sensed").Eval(sc)[0]))
        row["force_desired"].append(float(self._supervisor.GetOutputPort("contact_force_desired").Eval(sup_c)[0]))
        row["phase"].append(float(self._diagram.GetOutputPort("phase").Eval(root_context)[0]))
        if t + 1e-9 >= self._next_reward:
            self._next_reward = t + self._reward_period
            self._reward = float(self._diagram.GetOutputPort("reward").Eval(root_context)[0])
        row["reward"].append(self._reward)
        row["safety_stopped"].append(float(st.GetOutputPort("safety_stopped").Eval(sc)[0]))
        row["controller_status"].append(st.GetOutputPort("controller_status").Eval(sc).copy())
        row["safety_monitor"].append(st.GetOutputPort("safety_monitor").Eval(sc).copy())

    def signals(self) -> dict[str, np.ndarray]:
        """The recorded arrays (first axis time)."""
        return {k: np.array(v, float) for k, v in self._rows.items()}
