"""The probe's force/torque and pose sensing on the simulation plant.

Reads the plant's ``contact_results`` (hydroelastic patches and point pairs) and ``body_poses`` and
reports the wrench that the environment exerts on the probe, about the imaging-frame origin Io and
expressed in W, the contact force along the probe axis, and the pose ``X_WI``.  Equivalent to an ideal
wrist F/T sensor with the probe's weight subtracted.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem, ValueProducer


def wrench_about_point(forces_W: np.ndarray, points_W: np.ndarray, torques_W: np.ndarray,
                       p_WIo: np.ndarray) -> np.ndarray:
    """Sum of forces (N, 3) applied at points (N, 3) with couples (N, 3), as [torque; force] about p_WIo."""
    out = np.zeros(6)
    if len(forces_W):
        out[3:] = forces_W.sum(axis=0)
        out[:3] = torques_W.sum(axis=0) + np.cross(points_W - p_WIo, forces_W).sum(axis=0)
    return out


class ProbeSensor(LeafSystem):
    """Probe pose, wrench and contact force from the simulation plant.

    .. code-block:: yaml

        name: ProbeSensor
        input_ports:
        - iiwa_state
        - contact_results
        output_ports:
        - X_WI
        - wrench_measured
        - contact_force

    Ports:
        iiwa_state: (14,) arm state [q; v]; the pose comes from forward kinematics of ``control_plant``
            (arm + probe, the same model files and mount as the simulation plant).
        contact_results: the simulation plant's ``contact_results`` output.
        X_WI: abstract RigidTransform, pose of the imaging frame I in W.
        wrench_measured: (6,) [torque N m; force N] on the probe by the environment, about Io, in W.
        contact_force: (1,) force along z_I pushing the probe back, N (positive when pressing).
    """

    def __init__(self, plant, probe_body, control_plant, probe_frame_name: str = "probe_imaging"):
        super().__init__()
        self._probe_geometries = set(plant.GetCollisionGeometriesForBody(probe_body))
        self._probe_body_index = probe_body.index()
        self._kin = control_plant
        self._kin_context = control_plant.CreateDefaultContext()
        self._frame_I = control_plant.GetFrameByName(probe_frame_name)
        self._world = control_plant.world_frame()
        nx = control_plant.num_multibody_states()
        self.DeclareVectorInputPort("iiwa_state", nx)
        self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self._cache = self.DeclareCacheEntry(
            description="pose_and_wrench",
            value_producer=ValueProducer(allocate=AbstractValue.Make((RigidTransform(), np.zeros(6))).Clone,
                                         calc=self._calc_cache),
            prerequisites_of_calc={self.all_input_ports_ticket()})
        self.DeclareAbstractOutputPort("X_WI", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
                                       prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort("wrench_measured", 6, self._calc_wrench,
                                     prerequisites_of_calc={self._cache.ticket()})
        self.DeclareVectorOutputPort("contact_force", 1, self._calc_force,
                                     prerequisites_of_calc={self._cache.ticket()})

    def _calc_cache(self, context, value) -> None:
        x = self.get_input_port(0).Eval(context)
        self._kin.SetPositionsAndVelocities(self._kin_context, x)
        X_WI = self._kin.CalcRelativeTransform(self._kin_context, self._world, self._frame_I)
        results = self.get_input_port(1).Eval(context)
        forces, points, torques = [], [], []
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            # F_Ac_W acts on the body of geometry M
            if surface.id_M() in self._probe_geometries:
                sign = 1.0
            elif surface.id_N() in self._probe_geometries:
                sign = -1.0
            else:
                continue
            F = info.F_Ac_W()
            forces.append(sign * F.translational())
            torques.append(sign * F.rotational())
            points.append(surface.centroid())
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            # contact_force() acts on body B at the contact point
            if info.bodyB_index() == self._probe_body_index:
                sign = 1.0
            elif info.bodyA_index() == self._probe_body_index:
                sign = -1.0
            else:
                continue
            forces.append(sign * info.contact_force())
            torques.append(np.zeros(3))
            points.append(info.contact_point())
        if forces:
            wrench = wrench_about_point(np.array(forces), np.array(points), np.array(torques), X_WI.translation())
        else:
            wrench = np.zeros(6)
        value.set_value((X_WI, wrench))

    def _calc_pose(self, context, output) -> None:
        output.set_value(self._cache.Eval(context)[0])

    def _calc_wrench(self, context, output) -> None:
        output.SetFromVector(self._cache.Eval(context)[1])

    def _calc_force(self, context, output) -> None:
        X_WI, w = self._cache.Eval(context)
        output.SetAtIndex(0, -float(X_WI.rotation().matrix()[:, 2] @ w[3:]))
