"""Realistic contact-force sensing between the plant and the controller: wrist F/T or joint-torque estimate.

The models are pure functions in :mod:`sonographer.sensing`; this LeafSystem samples them once per
control period, filters and delays the result, and holds what it needs in discrete state.  The station
(:mod:`sonographer.diagrams.station`) inserts it only when ``scenario.sensing.mode`` is not ``"ideal"``
(the ideal mode wires the true wrench straight to the controller, bit-identical to a station without
this system).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import LeafSystem, ValueProducer

from sonographer.scenario import SensingConfig
from sonographer.sensing import ft_bias, ft_sample, lowpass_coefficient, torque_sample


class ForceSensingSystem(LeafSystem):
    """The contact wrench as the controller senses it.

    .. code-block:: yaml

        name: ForceSensingSystem
        input_ports:
        - wrench_true
        - iiwa_state
        output_ports:
        - wrench_sensed
        - contact_force_sensed

    Ports:
        wrench_true: (6,) [torque N m; force N] the environment exerts on the probe, about Io, in W.
        iiwa_state: (14,) [q; v] of the arm (Jacobian, mass matrix, probe orientation).
        wrench_sensed: (6,) the sensed wrench, same frame and units; the sample of this control step
            (filtered), or, with ``delay_periods = N``, the one of N steps before.
        contact_force_sensed: (1,) sensed force along z_I, N, positive when pressing.

    Discrete state (one group, updated every ``period_s`` at offset 0): [filter output (6), delay line
    (6 N, oldest first), last velocity (7), velocity valid flag (1)].

    Args:
        control_plant: the arm + probe plant (kinematics and mass matrix of the model the robot uses).
        probe_frame_name: the imaging frame I.
        config: the sensing settings (mode "wrist_ft" or "joint_torque").
        period_s: the control period, s.
    """

    def __init__(self, control_plant, probe_frame_name: str, config: SensingConfig, period_s: float):
        super().__init__()
        if config.mode not in ("wrist_ft", "joint_torque"):
            raise ValueError(f"ForceSensingSystem models 'wrist_ft' or 'joint_torque', not {config.mode!r}")
        self._config = config
        self._period = float(period_s)
        self._plant = control_plant
        self._plant_context = control_plant.CreateDefaultContext()
        self._frame_I = control_plant.GetFrameByName(probe_frame_name)
        self._world = control_plant.world_frame()
        self._nq = control_plant.num_positions()
        torque_mode = config.mode == "joint_torque"
        self._delay = int(config.delay_periods) if torque_mode else 0
        cutoff = config.estimate_bandwidth_hz if torque_mode else config.ft_bandwidth_hz
        self._a = lowpass_coefficient(cutoff, self._period)
        self._bias_I = ft_bias(config.seed, config.ft_bias_std_n, config.ft_torque_bias_std_nm)
        self._n_state = 6 + 6 * self._delay + self._nq + 1
        self.DeclareVectorInputPort("wrench_true", 6)
        self.DeclareVectorInputPort("iiwa_state", 2 * self._nq)
        self._state_index = self.DeclareDiscreteState(self._n_state)
        self._sample = self.DeclareCacheEntry(
            description="sensed_sample",
            value_producer=ValueProducer(allocate=AbstractValue.Make((np.zeros(6), np.zeros(3))).Clone,
                                         calc=self._calc_sample),
            prerequisites_of_calc={self.all_sources_ticket()})
        self.DeclareVectorOutputPort("wrench_sensed", 6, self._calc_wrench,
                                     prerequisites_of_calc={self._sample.ticket()})
        self.DeclareVectorOutputPort("contact_force_sensed", 1, self._calc_force,
                                     prerequisites_of_calc={self._sample.ticket()})
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    @property
    def config(self) -> SensingConfig:
        """The sensing settings."""
        return self._config

    def _calc_sample(self, context, value) -> None:
        """(filtered sample of this step (6,), z_I (3,)): the raw sample through the low-pass."""
        c = self._config
        wrench = self.get_input_port(0).Eval(context)
        x = self.get_input_port(1).Eval(context)
        s = context.get_discrete_state(self._state_index).value()
        nq = self._nq
        plant, pc = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(pc, x)
        R_WI = plant.CalcRelativeTransform(pc, self._world, self._frame_I).rotation().matrix()
        step = int(round(context.get_time() / self._period))
        if c.mode == "wrist_ft":
            raw = ft_sample(wrench, R_WI, self._bias_I, c.seed, step, c.ft_force_noise_std_n,
                            c.ft_torque_noise_std_nm)
        else:
            J = plant.CalcJacobianSpatialVelocity(pc, JacobianWrtVariable.kV, self._frame_I, np.zeros(3),
                                                  self._world, self._world)
            v = x[nq:]
            v_prev = s[6 + 6 * self._delay:6 + 6 * self._delay + nq]
            valid = s[-1] > 0.5
            qdd = (v - v_prev) / self._period if valid else np.zeros(nq)
            M = plant.CalcMassMatrix(pc) if c.inertia_error_fraction > 0 else np.zeros((nq, nq))
            raw = torque_sample(J, M, qdd, wrench, c.seed, step, c.torque_noise_std_nm, c.payload_mass_error_kg,
                                c.inertia_error_fraction, c.estimate_damping)
        filtered = self._a * s[:6] + (1.0 - self._a) * raw
        value.set_value((filtered, R_WI[:, 2].copy()))

    def _sensed(self, context) -> tuple[np.ndarray, np.ndarray]:
        filtered, z_I = self._sample.Eval(context)
        if self._delay == 0:
            return filtered, z_I
        return context.get_discrete_state(self._state_index).value()[6:12], z_I

    def _calc_wrench(self, context, output) -> None:
        output.SetFromVector(self._sensed(context)[0])

    def _calc_force(self, context, output) -> None:
        w, z_I = self._sensed(context)
        output.SetAtIndex(0, -float(z_I @ w[3:]))

    def _update(self, context, discrete_state) -> None:
        filtered, _ = self._sample.Eval(context)
        s = context.get_discrete_state(self._state_index).value()
        new = s.copy()
        new[:6] = filtered
        d = 6 * self._delay
        if d:
            new[6:6 + d - 6] = s[12:6 + d]
            new[d:6 + d] = filtered
        x = self.get_input_port(1).Eval(context)
        new[6 + d:6 + d + self._nq] = x[self._nq:]
        new[-1] = 1.0
        discrete_state.get_mutable_vector(self._state_index).SetFromVector(new)
