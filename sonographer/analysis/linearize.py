"""Linearization of the force loop (controller + station) around a contact equilibrium.

How, and why this way:

- **Plant**: a dedicated *analysis plant*, the station's arm, probe and phantom (same models, contact
  model, SAP solver and time step; the table, which the probe never touches, left out) with
  ``use_sampled_output_ports=False``.  The station's plant samples its output ports (the default), which
  gives it abstract state that Drake's linearization refuses.  Input: joint torques (7); outputs: the
  state (14) and the generalized contact forces (7), from which the contact wrench about Io is
  ``(J J^T)^-1 J tau_c``.  Two linearizations of its discrete step are offered:

  - ``secant`` (the default, :class:`PlantSteps`): central differences of the double plant with finite
    steps (1e-5 rad, 1e-3 rad/s, 0.1 N m).  The SAP step with Coulomb friction (0.1) is not smooth at a
    settled press: within a band a few micrometres wide around the settled state the contact force
    barely changes with the penetration (on the gel 985 N/m inside, 9.2 kN/m outside; without friction
    the force is linear in depth).  A force excitation of 0.1-0.5 N moves the probe 10-50 um, far
    across that band, so the loop sees the secant stiffness, not the local one; the finite steps average
    over the band the same way (an equivalent linearization at the excitation's scale).
  - ``taylor`` (``plant_steps=None``): Drake's ``FirstOrderTaylorApproximation`` (the derivatives
    ``Linearize`` computes, without its equilibrium check, which a pressing arm meets only to ~1e-6).
    Hydroelastic contact with SAP differentiates under AutoDiffXd in Drake 1.51 (the derivatives flow
    through the geometry poses).  These are the exact local derivatives: they predict the response to
    excitations that keep the probe inside the band (a 0.002 N multisine, 0.2 um).

- **Controller: central differences** of its periodic discrete update
  (``EvalUniquePeriodicDiscreteUpdate``), because a Python LeafSystem has no AutoDiffXd conversion.
  The states that feed back are kept: torque (7), force reference and integral (2), the reference pose
  of the last period (12); the held inertia quantities are refreshed at the operating point (their
  variation multiplies velocities and posture torques that vanish at rest).
- **Closed loop**, discrete with the control period: plant state, a one-period delay on the contact
  wrench (the station's sampled contact results reach the controller one step old) and the controller
  states; input the desired force, output the contact force along z_I (the station's ``contact_force``).
  Only the ideal sensing mode is modelled.

The equilibrium comes from a simulated press held until it settles (:func:`equilibrium_from_press`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import FirstOrderTaylorApproximation

from sonographer.scenario import Scenario


@dataclass
class Equilibrium:
    """A settled press: plant state x (14,), controller discrete state (list of group vectors), the
    command (X_WI_desired 4x4, desired force N) and the wrench the controller saw (6,)."""

    x: np.ndarray
    controller_state: list[np.ndarray]
    X_WI_desired: np.ndarray
    force_N: float
    wrench: np.ndarray
    residual_velocity: float


@dataclass(frozen=True)
class PlantSteps:
    """Central-difference steps of the ``secant`` plant linearization (see the module docstring).

    Attributes:
        q_rad: joint-angle step, rad (about 5 um of probe motion for the shoulder joints).
        v_rad_s: joint-velocity step, rad/s.
        tau_nm: joint-torque step, N m.
    The defaults put each perturbation of the probe across the friction band of the settled press and
    below the displacement of a 0.1-0.5 N force excitation; steps 3x smaller or larger move the gel's
    gain at 10 Hz by 10-20 % (docs/analysis.md).
    """

    q_rad: float = 1e-5
    v_rad_s: float = 1e-3
    tau_nm: float = 0.1

    def as_dict(self) -> dict:
        """The steps for a report."""
        return {"q_rad": self.q_rad, "v_rad_s": self.v_rad_s, "tau_nm": self.tau_nm}


@dataclass
class LinearLoop:
    """The closed loop as a discrete python-control state-space system and its parts.

    Attributes:
        sys: ``control.StateSpace`` (dt = control period) from desired force (N) to contact force (N).
        loop: the open force loop ``L`` (negative feedback) along z_I, broken at the controller's
            wrench input, for margins.
        poles_z: closed-loop poles (discrete); plant_residual: ``|x+ - x|`` of the plant at the operating
            point (how close to equilibrium it is).
    """

    sys: object
    loop: object
    poles_z: np.ndarray
    plant_residual: float
    equilibrium: Equilibrium
    extra: dict = field(default_factory=dict)

    def continuous_poles(self) -> np.ndarray:
        """``ln(z) / dt`` of the poles with |z| > 1e-6, 1/s."""
        z = self.poles_z[np.abs(self.poles_z) > 1e-6]
        return np.log(z.astype(complex)) / self.sys.dt


def equilibrium_from_press(scenario: Scenario, force_N: float = 5.0, settle_s: float = 3.0) -> Equilibrium:
    """Presses the phantom's centre at ``force_N`` for ``settle_s`` and returns the final state."""
    from sonographer.analysis.profiles import force_segments_plan
    from sonographer.analysis.runs import press_surface_pose
    from sonographer.diagrams.press import RunPlan

    plan = force_segments_plan(press_surface_pose(scenario), [(settle_s, force_N)])
    r = RunPlan(scenario, plan, end_time_s=plan.end_time_s)
    sim = r.extra["simulator"]
    station = r.extra["station"]
    h = r.extra["handles"]
    context = sim.get_context()
    sc = station.GetMyContextFromRoot(context)
    pc = h.plant.GetMyContextFromRoot(context)
    x = h.plant.GetPositionsAndVelocities(pc, h.plant.GetModelInstanceByName("iiwa7"))
    cc = h.controller.GetMyContextFromRoot(context)
    groups = [cc.get_discrete_state(i).value().copy() for i in range(cc.num_discrete_state_groups())]
    wrench = station.GetOutputPort("wrench_sensed").Eval(sc).copy()
    return Equilibrium(x=x, controller_state=groups, X_WI_desired=plan.X_WI[-1].copy(), force_N=force_N,
                       wrench=wrench, residual_velocity=float(np.max(np.abs(x[7:]))))


def analysis_plant(scenario: Scenario):
    """The analysis diagram (plant + scene graph): input ``tau`` (7); outputs ``x`` (14), ``tau_c`` (7)."""
    from sonographer.diagrams.station import _add_arm_and_probe, phantom_pose_in_world
    from sonographer.imaging.phantoms import get_phantom
    from sonographer.sdf.models import phantom_sdf

    phantom = get_phantom(scenario.phantom.name)
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(time_step=scenario.plant.time_step,
                                  discrete_contact_approximation=scenario.plant.discrete_contact_approximation,
                                  contact_model=scenario.plant.contact_model, use_sampled_output_ports=False)
    plant, _ = AddMultibodyPlant(config, builder)
    parser, iiwa, _ = _add_arm_and_probe(plant, scenario)
    model, = parser.AddModelsFromString(
        phantom_sdf(phantom.box_size_m, phantom.material, scenario.phantom.hydroelastic_modulus_pa), "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("phantom_block", model),
                     RigidTransform(phantom_pose_in_world(scenario)))
    plant.Finalize()
    builder.ExportInput(plant.get_actuation_input_port(iiwa), "tau")
    builder.ExportOutput(plant.get_state_output_port(iiwa), "x")
    builder.ExportOutput(plant.get_generalized_contact_forces_output_port(iiwa), "tau_c")
    return builder.Build(), plant


def _linearize_plant(scenario: Scenario, x0: np.ndarray, u0: np.ndarray, steps: PlantSteps | None):
    """The plant's discrete step ``x+ = A x + B u`` and contact torques ``tau_c = C x + D u`` around
    ``(x0 (14,), u0 (7,))``: Drake's Taylor approximation (``steps`` None) or central differences with
    ``steps``.  Returns ``A (14, 14), B (14, 7), C (7, 14), D (7, 7), tau_c0 (7,)`` and the residual
    ``max |x+ - x0|`` at the operating point."""
    diagram, plant = analysis_plant(scenario)
    context = diagram.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(context), x0)
    diagram.get_input_port(0).FixValue(context, u0)
    if steps is not None:
        return _secant_plant(diagram, plant, context, x0, u0, steps)
    out = {}
    for port in (0, 1):
        lin = FirstOrderTaylorApproximation(diagram, context, input_port_index=diagram.get_input_port(0).get_index(),
                                            output_port_index=diagram.get_output_port(port).get_index())
        out[port] = lin
    lin, lin_c = out[0], out[1]
    # the affine forms hold f0 and y0 in the original coordinates: x+ = A x + B u + f0, y = C x + D u + y0
    x_next = lin.A() @ x0 + lin.B() @ u0 + lin.f0()
    residual = float(np.max(np.abs(x_next - x0)))
    tau_c0 = lin_c.C() @ x0 + lin_c.D() @ u0 + lin_c.y0()
    return lin.A(), lin.B(), lin_c.C(), lin_c.D(), tau_c0, residual


def _plant_step(diagram, plant, context):
    """``(x, u) -> (x+ (14,), tau_c (7,))``: one discrete step of the analysis plant and its contact torques."""
    plant_context = plant.GetMyMutableContextFromRoot(context)
    tau = diagram.get_input_port(0)
    tau_c = diagram.get_output_port(1)

    def step(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        plant.SetPositionsAndVelocities(plant_context, x)
        tau.FixValue(context, u)
        x_next = diagram.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).value().copy()
        return x_next, tau_c.Eval(context).copy()

    return step


def _secant_plant(diagram, plant, context, x0: np.ndarray, u0: np.ndarray, steps: PlantSteps):
    step = _plant_step(diagram, plant, context)
    x_next0, tau_c0 = step(x0, u0)
    nx, nu = len(x0), len(u0)
    h_x = np.r_[np.full(nx // 2, steps.q_rad), np.full(nx - nx // 2, steps.v_rad_s)]
    A, C = np.zeros((nx, nx)), np.zeros((nu, nx))
    B, D = np.zeros((nx, nu)), np.zeros((nu, nu))
    for i in range(nx):
        d = np.zeros(nx)
        d[i] = h_x[i]
        (xp, cp), (xm, cm) = step(x0 + d, u0), step(x0 - d, u0)
        A[:, i], C[:, i] = (xp - xm) / (2 * h_x[i]), (cp - cm) / (2 * h_x[i])
    for i in range(nu):
        d = np.zeros(nu)
        d[i] = steps.tau_nm
        (xp, cp), (xm, cm) = step(x0, u0 + d), step(x0, u0 - d)
        B[:, i], D[:, i] = (xp - xm) / (2 * steps.tau_nm), (cp - cm) / (2 * steps.tau_nm)
    return A, B, C, D, tau_c0, float(np.max(np.abs(x_next0 - x0)))


def contact_force_along_axis(scenario: Scenario, eq: Equilibrium, offsets_m: np.ndarray) -> np.ndarray:
    """The contact force along z_I (N, positive pressing) of one plant step from the settled press with the
    probe moved ``offsets_m`` (K,) along the desired probe axis (positive: into the tissue), the joint
    velocities and torques held: the plant's force-penetration curve around the equilibrium (K,)."""
    from sonographer.diagrams.station import PROBE_FRAME, MakeControlPlant

    diagram, plant = analysis_plant(scenario)
    context = diagram.CreateDefaultContext()
    step = _plant_step(diagram, plant, context)
    control_plant = MakeControlPlant(scenario)
    frame_I = control_plant.GetFrameByName(PROBE_FRAME)
    q0 = eq.x[:7]
    ctx = control_plant.CreateDefaultContext()
    control_plant.SetPositions(ctx, q0)
    W = control_plant.world_frame()
    J = control_plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame_I, np.zeros(3), W, W)
    n = RigidTransform(eq.X_WI_desired).rotation().matrix()[:, 2]
    dq = np.linalg.pinv(J) @ np.r_[np.zeros(3), n]  # joint motion per metre of probe travel along n
    tau0 = eq.controller_state[0]
    forces = []
    for offset in np.asarray(offsets_m, float):
        x = eq.x.copy()
        x[:7] += offset * dq
        _, tau_c = step(x, tau0)
        forces.append(-float(n @ (_wrench_map(control_plant, frame_I, x[:7]) @ tau_c)[3:]))
    return np.array(forces)


def contact_stiffness(scenario: Scenario, eq: Equilibrium, local_m: float = 2.5e-7,
                      secant_m: float = 2e-5) -> dict:
    """Slopes of :func:`contact_force_along_axis` over +-``local_m`` (inside the friction band) and
    +-``secant_m`` (across it), N/m."""
    f = contact_force_along_axis(scenario, eq, np.array([-local_m, local_m, -secant_m, secant_m]))
    return {"contact_stiffness_local_N_m": float((f[1] - f[0]) / (2 * local_m)),
            "contact_stiffness_secant_N_m": float((f[3] - f[2]) / (2 * secant_m)),
            "local_half_span_m": local_m, "secant_half_span_m": secant_m}


def _wrench_map(control_plant, frame_I, q: np.ndarray) -> np.ndarray:
    """``P(q) = (J J^T)^-1 J`` (6, 7): contact wrench about Io from generalized contact forces."""
    ctx = control_plant.CreateDefaultContext()
    control_plant.SetPositions(ctx, q)
    W = control_plant.world_frame()
    J = control_plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame_I, np.zeros(3), W, W)
    return np.linalg.solve(J @ J.T, J)


def _controller_jacobians(controller, eq: Equilibrium, eps: dict[str, float]):
    """Central differences of the controller's update of its feedback states z = [tau (7), force_ref,
    integral, reference (12)] w.r.t. z, the plant state x, the wrench w and the desired force."""
    from pydrake.common.value import AbstractValue

    ctx = controller.CreateDefaultContext()
    for i, value in enumerate(eq.controller_state):
        ctx.get_mutable_discrete_state(i).SetFromVector(value)
    inertia = ctx.get_mutable_discrete_state(5).get_mutable_value()
    inertia[0] = 0.0  # refresh the held inertia quantities at the operating point
    ports = {"x": controller.GetInputPort("iiwa_state"), "f": controller.GetInputPort("contact_force_desired"),
             "w": controller.GetInputPort("wrench_measured")}
    controller.GetInputPort("X_WI_desired").FixValue(ctx, AbstractValue.Make(RigidTransform(eq.X_WI_desired)))
    inputs = {"x": eq.x.copy(), "f": np.array([eq.force_N]), "w": eq.wrench.copy()}
    z_slices = [(0, slice(0, 7)), (2, slice(1, 3)), (4, slice(0, 12))]

    def get_z(values) -> np.ndarray:
        return np.concatenate([values[g][s] for g, s in z_slices])

    z0 = get_z(eq.controller_state)

    def step(z: np.ndarray, u: dict[str, np.ndarray]) -> np.ndarray:
        k = 0
        for g, s in z_slices:
            v = eq.controller_state[g].copy()
            n = len(v[s])
            v[s] = z[k:k + n]
            k += n
            if g == 2:
                v[0] = 1.0  # in contact
            ctx.get_mutable_discrete_state(g).SetFromVector(v)
        ctx.get_mutable_discrete_state(5).get_mutable_value()[0] = 0.0
        for name, port in ports.items():
            port.FixValue(ctx, u[name])
        nxt = controller.EvalUniquePeriodicDiscreteUpdate(ctx)
        return get_z([nxt.get_vector(i).value() for i in range(nxt.num_groups())])

    def jac(fun, x0: np.ndarray, h: float) -> np.ndarray:
        cols = []
        for i in range(len(x0)):
            d = np.zeros(len(x0))
            d[i] = h
            cols.append((fun(x0 + d) - fun(x0 - d)) / (2 * h))
        return np.array(cols).T

    Az = jac(lambda z: step(z, inputs), z0, eps["z"])
    Bx = jac(lambda x: step(z0, {**inputs, "x": x}), inputs["x"], eps["x"])
    Bw = jac(lambda w: step(z0, {**inputs, "w": w}), inputs["w"], eps["w"])
    Bf = jac(lambda f: step(z0, {**inputs, "f": f}), inputs["f"], eps["w"])
    z_next = step(z0, inputs)
    return Az, Bx, Bw, Bf, float(np.max(np.abs(z_next - z0)))


def linearize_loop(scenario: Scenario, eq: Equilibrium | None = None, force_N: float = 5.0,
                   plant_steps: PlantSteps | None = PlantSteps()) -> LinearLoop:
    """The closed loop linearized at ``eq`` (default: a 5 N press settled for 3 s); the plant by central
    differences with ``plant_steps`` (``secant``) or, with None, by Drake's Taylor approximation
    (``taylor``, the exact local derivatives)."""
    import control

    from sonographer.diagrams.station import PROBE_FRAME, MakeControlPlant, MakeAcquisitionStation

    if eq is None:
        eq = equilibrium_from_press(scenario, force_N)
    dt = scenario.plant.time_step
    tau0 = eq.controller_state[0].copy()
    A_p, B_p, C_c, D_c, tau_c0, residual = _linearize_plant(scenario, eq.x, tau0, plant_steps)
    control_plant = MakeControlPlant(scenario)
    frame_I = control_plant.GetFrameByName(PROBE_FRAME)
    q0 = eq.x[:7]
    P0 = _wrench_map(control_plant, frame_I, q0)
    # dW/dq through P(q) at the operating contact force
    h = 1e-6
    dPq = np.array([(_wrench_map(control_plant, frame_I, q0 + h * e) - _wrench_map(control_plant, frame_I, q0 - h * e))
                    @ tau_c0 / (2 * h) for e in np.eye(7)]).T
    Cw_x = P0 @ C_c
    Cw_x[:, :7] += dPq
    Dw_u = P0 @ D_c
    _, handles = MakeAcquisitionStation(scenario, return_handles=True)
    Az, Bx, Bw, Bf, z_residual = _controller_jacobians(handles.controller, eq, {"z": 1e-7, "x": 1e-7, "w": 1e-5})
    nx, nw, nz = 14, 6, Az.shape[0]
    S = np.zeros((7, nz))
    S[:, :7] = np.eye(7)  # the torque the plant receives is the controller's held torque state
    A = np.zeros((nx + nw + nz,) * 2)
    A[:nx, :nx] = A_p
    A[:nx, nx + nw:] = B_p @ S
    A[nx:nx + nw, :nx] = Cw_x
    A[nx:nx + nw, nx + nw:] = Dw_u @ S
    A[nx + nw:, :nx] = Bx
    A[nx + nw:, nx:nx + nw] = Bw
    A[nx + nw:, nx + nw:] = Az
    B = np.zeros((nx + nw + nz, 1))
    B[nx + nw:, :] = Bf
    X_WI = RigidTransform(eq.X_WI_desired)
    n = X_WI.rotation().matrix()[:, 2]
    C = np.zeros((1, nx + nw + nz))
    C[0, nx + 3:nx + 6] = -n
    sys = control.ss(A, B, C, np.zeros((1, 1)), dt, name="linear model", inputs="f_des", outputs="F")
    # the open loop, broken at the controller's wrench input: v (N along z_I) -> controller -> plant -> F
    A_ol = A.copy()
    A_ol[nx + nw:, nx:nx + nw] = 0.0
    B_ol = np.zeros((nx + nw + nz, 1))
    B_ol[nx + nw:, 0] = Bw[:, 3:] @ (-n)
    loop = control.ss(A_ol, -B_ol, C, np.zeros((1, 1)), dt, name="loop")
    poles = np.linalg.eigvals(A)
    return LinearLoop(sys=sys, loop=loop, poles_z=poles, plant_residual=residual, equilibrium=eq,
                      extra={"plant_linearization": "taylor" if plant_steps is None else "secant",
                             "plant_steps": None if plant_steps is None else plant_steps.as_dict(),
                             "controller_residual": z_residual, "wrench_residual": float(np.max(np.abs(
                                 P0 @ tau_c0 - eq.wrench)))})


def linear_report(lin: LinearLoop, freqs_hz: np.ndarray) -> dict:
    """Poles, DC gain, -3 dB bandwidth, margins and the response at ``freqs_hz`` of the linear model."""
    import control

    H = np.array([complex(lin.sys(np.exp(2j * np.pi * f * lin.sys.dt))) for f in freqs_hz])
    dc = float(np.real(complex(lin.sys(1.0))))
    s = lin.continuous_poles()
    slow = s[np.argsort(-np.real(s))][:8]
    try:
        bw = float(control.bandwidth(lin.sys)) / (2 * np.pi)
    except Exception:  # python-control raises for a system without a finite bandwidth
        bw = None
    gm, pm, _, wpc, wgc, _ = control.stability_margins(lin.loop)
    return {"dc_gain": dc, "bandwidth_hz": bw,
            "max_pole_magnitude": float(np.max(np.abs(lin.poles_z))),
            "stable": bool(np.max(np.abs(lin.poles_z)) < 1.0),
            "slowest_poles_per_s": [[float(p.real), float(p.imag)] for p in slow],
            "poles_below_50hz_per_s": [[float(p.real), float(p.imag)] for p in sorted(
                s[np.abs(s) < 2 * np.pi * 50.0], key=abs) if p.imag >= 0.0],
            "gain_margin": None if not np.isfinite(gm) else float(gm),
            "phase_margin_deg": None if not np.isfinite(pm) else float(pm),
            "phase_crossover_hz": None if not np.isfinite(wpc) else float(wpc / (2 * np.pi)),
            "gain_crossover_hz": None if not np.isfinite(wgc) else float(wgc / (2 * np.pi)),
            "freqs_hz": list(map(float, freqs_hz)), "magnitude": np.abs(H).tolist(),
            "phase_deg": np.degrees(np.unwrap(np.angle(H))).tolist(),
            "plant_residual": lin.plant_residual, **lin.extra,
            "equilibrium_force_N": lin.equilibrium.force_N,
            "equilibrium_residual_velocity_rad_s": lin.equilibrium.residual_velocity}
