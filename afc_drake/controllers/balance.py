"""The humanoid balance controller of Fig. 2 as one Diagram (``controller.kind: balance``).

:func:`build_balance_controller` wires, for ``scenario.controller``::

    state source --state_estimate--> CenterOfMassKinematics --kinematics--+--> CentroidalPd
      (ekf: FloatingBaseEkf on the measurements;                         |     ^     |
       ground_truth: SampleHold on ground_truth_state)                    |     |     | F^d
                                                                         |     |     v
    ComReference --com_reference (sole frame)--> SoleFrameReference -----+--> TsidTorqueSolver
                                                   (world) ----------------^         |
                                                                                     v
    sliding_sigma --> TaskSlidingVariable (Eq. (13)) --> AdaptiveLuGreCompensator --+--> joint_torque
                                                                   tau^c  (Eq. 15) ^ tau^d

The one discrete block of the chain is the state source (the EKF at ``controller.rate_hz``, or the
ground-truth sample-and-hold at the same rate); everything downstream is stateless and computes
once per tick (``ComReference`` is sampled at the same period and holds; the optional
disturbance observer keeps the last tick's sample and command, updated at the same ticks). The plant therefore sees
a new torque one plant step after each tick.

The squat reference is defined relative to the feet: ``com_reference`` is the desired CoM minus
the midpoint of the two sole frames' origins (what ``metrics.humanoid_metrics`` compares with the
true CoM minus the true sole midpoint). Its initial value is the CoM of the controller's model in
the scenario's initial stance, relative to the sole midpoint. `SoleFrameReference` adds the
estimated sole midpoint to it before the centroidal PD, so the controller tracks the CoM relative
to its feet, the quantity a proprioceptive estimator observes (absolute x, y and yaw are not).

The diagram is assembled by small builders, each taking its sub-config and the ports it needs
and returning what it adds: :func:`add_balance_chain` (the state source, :func:`add_state_source`,
and the chain CoM kinematics -> centroidal PD -> TSID with the sliding variable: a
:class:`BalanceChain`), then the reference, :func:`add_squat_reference` or
`afc_drake.controllers.walking.add_walking`, then :func:`add_model_adaptation`, the compensator
(`afc_drake.friction.compensator.add_compensated_torque`), the momentum observers
(:func:`add_momentum_observer`, :func:`add_disturbance_feedback`) and
:func:`export_chain_outputs`. A new block gets a builder of its own and one call here.

Walking (``controller.walking.enabled``, `add_walking`) replaces the squat
reference: `WalkingReference` plans in the estimator's world frame from the model's initial
stance; its load shares go through `ContactScheduler` to the kinematics (stance `J_s_bar`), the
EKF ((E7)) and, inside `TaskKinematics`, to the distribution (load-weighted Eq. (7)); its
swing-foot reference to `SwingFootTask`, whose sole acceleration is a row of the TSID's Eq. (2b)
and a task of the centroidal PD's task wrench, whose impedance joins the torque and whose
sliding variable joins Eq. (13) (docs/equations.md, "Walking"). ``com_reference`` is then in
world, and the walk exports ``walking_*`` (schedule, swing reference, DCM, CoP).

Exported outputs (logged by ``afc_drake.simulation`` as ``controller_<name>``):
    joint_torque (12, N m): the command, tau^d + tau^c + tau^s of Eq. (15).
    compensation_torque_nm (12): tau^c + tau^s of the friction compensator.
    theta_hat (24): [theta_c (12, N m); theta_s (12, N m s/rad)]; u (12): Eq. (16) direction.
    sliding_variable_radps (12): s of Eq. (13), the task error mapped to the joints.
    tsid_torque_nm (12): tau^d of Eq. (2a), before any compensation.
    com_reference (9): desired CoM position, velocity, acceleration relative to the sole
        midpoint (world axes), m, m/s, m/s^2.
    state_estimate (37): ``[q; v]`` the chain uses (Drake ordering, world frame).
    com_position_m (3), com_velocity_mps (3): CoM of the model at the estimate, world.
    desired_wrenches (12): F^d, ``[f (N); n (N m)]`` per sole (left, right), world.
    task_error (6): e^d of Eq. (6), ``[Pdot (N); Ldot (N m)]``.
    sliding_sigma (6): sigma of Eq. (13), m/s and rad/s (the compensator's input in issue 6).
    constraint_status (3): worst contact margins [unilateral N, friction N, CoP N m].
    estimated_pelvis_wrench (6), estimated_contact_wrenches (12): only with
        ``controller.disturbance_observer.enabled`` (afc_drake.estimation.momentum_observer): the estimated
        push ``[f; n]`` at the pelvis origin and the sole wrenches the joint torques imply.
    ekf_covariance_diagonal (27), ekf_rejected_sample_count (1), ekf_sole_outlier_count (1):
        only with the EKF.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain

from afc_drake.adaptation.model_adaptation import ModelCorrectedCommand, ModelParameterEstimator
from afc_drake.balance.centroidal_pd import CentroidalPd
from afc_drake.balance.com_reference import ComReference
from afc_drake.balance.tsid import TsidTorqueSolver
from afc_drake.controllers.gains import resolve_gains
from afc_drake.controllers.walking import add_walking
from afc_drake.estimation.ekf import EkfConfig, FloatingBaseEkf
from afc_drake.estimation.momentum_observer import PelvisWrenchObserver
from afc_drake.friction.compensator import CompensatorConfig
from afc_drake.friction.identification import load_fit
from afc_drake.friction.modes import add_compensated_torque
from afc_drake.friction.task_sliding import TaskSlidingVariable
from afc_drake.kinematics.com_kinematics import (
    CenterOfMassKinematics,
    TaskKinematics,
    com_relative_to_soles,
)
from afc_drake.kinematics.model_plant import make_model_plant
from afc_drake.plant.station import initial_positions, joint_selector
from afc_drake.robot.description import describe
from afc_drake.scenario import robot_description
from afc_drake.systems.sample_hold import SampleHold

#: Size of a CoM reference: position, velocity, acceleration.
REFERENCE_SIZE = 9
#: The station outputs the EKF reads.
MEASUREMENTS = (
    "joint_position", "joint_velocity", "imu_angular_velocity", "imu_linear_acceleration"
)
#: Rate that ``EkfConfig``'s default white-noise densities are written for (its ``rate_hz``).
EKF_DEFAULT_RATE_HZ = EkfConfig().rate_hz


# --------------------------------------------------------------------------------------------
# Pure functions.
# --------------------------------------------------------------------------------------------


def sole_midpoint(sole_positions_m: np.ndarray) -> np.ndarray:
    """Midpoint of the sole frames' origins (world), m."""
    return np.mean(np.asarray(sole_positions_m), axis=0)


def reference_in_world(
    reference_sole_frame: np.ndarray, sole_positions_m: np.ndarray
) -> np.ndarray:
    """A CoM reference relative to the sole midpoint, expressed about the world origin.

    Position is shifted by the sole midpoint; velocity and acceleration are unchanged (the soles
    are taken to be stationary in double support).
    """
    out = np.array(reference_sole_frame, dtype=float, copy=True)
    out[0:3] += sole_midpoint(sole_positions_m)
    return out


def ekf_config_at_rate(config: EkfConfig, rate_hz: float) -> EkfConfig:
    """``config`` running at ``rate_hz``, its sensor white-noise densities rescaled to match.

    The densities describe a 1 kHz sensor sampled (not averaged) at the filter rate, ``density
    = sigma / sqrt(rate)`` (see `EkfConfig`), so a rate change from ``config.rate_hz`` to
    ``rate_hz`` multiplies them by ``sqrt(config.rate_hz / rate_hz)``. The random walks (bias,
    sole) are physical densities and do not change.
    """
    if not rate_hz > 0.0:
        raise ValueError(f"controller.rate_hz must be > 0, got {rate_hz}")
    scale = (config.rate_hz / rate_hz) ** 0.5
    return dataclasses.replace(
        config,
        rate_hz=rate_hz,
        gyro_noise_density_rad_per_s_sqrt_hz=config.gyro_noise_density_rad_per_s_sqrt_hz * scale,
        accel_noise_density_m_per_s2_sqrt_hz=config.accel_noise_density_m_per_s2_sqrt_hz * scale,
    )


def initial_com_relative_to_soles(plant, robot, q: np.ndarray, *, in_left_sole_axes: bool = False) -> np.ndarray:
    """CoM minus the sole midpoint (m) of ``plant`` (of ``robot``, a description or its name) at
    positions ``q``, in world axes or, with
    ``in_left_sole_axes``, in the left sole's (the world's when the feet stand flat on level
    ground, whatever the base pose in ``q``).

    Uniform mass errors do not move the CoM, so the nominal model gives the same answer as a
    mass-scaled one.
    """
    frames = [plant.GetFrameByName(f) for f in describe(robot).sole_frames]
    rel, soles = com_relative_to_soles(plant, plant.CreateDefaultContext(), frames, q)
    return soles[0].rotation().matrix().T @ rel if in_left_sole_axes else rel


def start_from_measured_pose(controller, robot, context, joint_positions_rad) -> None:
    """For a balance controller that joins a robot already running (a restarted controller):
    its CoM reference starts from the CoM of the measured joint positions, not from the
    scenario's initial pose, computed on the controller's own model (its model errors, as at a
    fresh start). ``controller``: the diagram of :func:`build_balance_controller` for ``robot``
    (a description or its name); ``context``: the root context of the diagram that holds it,
    initialized. A walk cannot be joined: its plan is laid from where the feet stood at its
    start (ValueError)."""
    reference = controller.GetSubsystemByName("com_reference")
    if not hasattr(reference, "restart_from"):
        raise ValueError("a walking controller (controller.walking.enabled) cannot join a robot that is "
                         "already running: its footstep plan starts from the feet at the start; restart "
                         "the robot standing")
    com0 = controller.GetSubsystemByName("com_kinematics").com_relative_to_soles_at_joints(joint_positions_rad)
    reference.restart_from(reference.GetMyMutableContextFromRoot(context), com0)


# --------------------------------------------------------------------------------------------
# Systems.
# --------------------------------------------------------------------------------------------


class SoleFrameReference(LeafSystem):
    """CoM reference relative to the sole midpoint -> about the world origin (`reference_in_world`).

    Input ports:
        kinematics: abstract `TaskKinematics` (the estimated sole positions).
        com_reference: 9, relative to the sole midpoint, m, m/s, m/s^2.
    Output ports:
        com_reference_world: 9, the same reference about the world origin.
    """

    def __init__(self):
        super().__init__()
        self._kinematics = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        self._reference = self.DeclareVectorInputPort("com_reference", REFERENCE_SIZE)
        self.DeclareVectorOutputPort(
            "com_reference_world",
            REFERENCE_SIZE,
            self._calc,
            prerequisites_of_calc={
                self.input_port_ticket(self._kinematics.get_index()),
                self.input_port_ticket(self._reference.get_index()),
            },
        )

    def _calc(self, context, output: BasicVector) -> None:
        kin: TaskKinematics = self._kinematics.Eval(context)
        reference = self._reference.Eval(context)
        output.SetFromVector(reference_in_world(reference, kin.sole_positions_m))


# --------------------------------------------------------------------------------------------
# The diagram.
# --------------------------------------------------------------------------------------------


def compensator_gains(scenario) -> CompensatorConfig:
    """``controller.compensator_gains``, with the identified friction of
    ``controller.friction_fit`` (a ``friction_fit.json`` of afc-identify) where one is named:
    the starting ``theta_c`` of every identified joint, and the fixed Coulomb and viscous values
    of the ``coulomb_viscous`` baseline. Values given per joint in the scenario win."""
    gains = scenario.controller.compensator_gains
    if not scenario.controller.friction_fit:
        return gains
    fit = load_fit(scenario.controller.friction_fit)
    return dataclasses.replace(
        gains,
        theta_c0_nm_by_joint={**{j: f["theta_c0_nm"] for j, f in fit.items()}, **gains.theta_c0_nm_by_joint},
        theta_s0_by_joint={**{j: f["theta_s0"] for j, f in fit.items()}, **gains.theta_s0_by_joint},
        coulomb_nm_by_joint={**{j: f["coulomb_nm"] for j, f in fit.items()}, **gains.coulomb_nm_by_joint},
        viscous_nm_s_per_rad_by_joint={
            **{j: f["viscous_nms_per_rad"] for j, f in fit.items()}, **gains.viscous_nm_s_per_rad_by_joint
        },
    )


def fitted_torque_factors(scenario, joints):
    """The hung robot's identified torque factors (``controller.friction_fit``) for
    ``model_adaptation.torque_factors_from_fit``, NaN for a joint without one or with a standard
    error above ``fit_max_std``; None when not asked for."""
    c = scenario.controller
    if not (c.model_adaptation.torque_factors_from_fit and c.friction_fit):
        return None
    fit = load_fit(c.friction_fit)
    return np.array([fit[j]["torque_factor"] if j in fit and fit[j].get("torque_factor_std", np.inf)
                     <= c.model_adaptation.fit_max_std else np.nan for j in joints])


@dataclasses.dataclass
class BalanceChain:
    """The blocks of Fig. 2's balance chain that the other builders connect to.

    ``state``: the ``state_estimate`` output port (37, ``[q; v]``); ``ekf``: the EKF, or None on
    ground truth; ``kinematics`` (CoM kinematics), ``centroidal`` (centroidal PD), ``tsid``,
    ``sliding`` (the task sliding variable, Eq. (13)).
    """

    state: object
    ekf: object
    kinematics: CenterOfMassKinematics
    centroidal: CentroidalPd
    tsid: TsidTorqueSolver
    sliding: TaskSlidingVariable


def add_state_source(builder, c, plant, robot):
    """The chain's one discrete block: the EKF on the measurements (``state_source: ekf``), or a
    sample-and-hold of ``ground_truth_state`` at the controller's rate. Exports the inputs it
    reads and the EKF's diagnostics. Returns ``(state_estimate port, the EKF or None)``."""
    if c.state_source == "ekf":
        ekf = builder.AddNamedSystem("ekf", FloatingBaseEkf(plant, robot, ekf_config_at_rate(c.ekf, c.rate_hz)))
        for name in MEASUREMENTS:
            builder.ExportInput(ekf.GetInputPort(name), name)
        for name in ("covariance_diagonal", "rejected_sample_count", "sole_outlier_count"):
            builder.ExportOutput(ekf.GetOutputPort(name), f"ekf_{name}")
        return ekf.GetOutputPort("state_estimate"), ekf
    if c.state_source == "ground_truth":
        nx = plant.num_positions() + plant.num_velocities()
        hold = builder.AddNamedSystem("sample_ground_truth_state", SampleHold(nx, 1.0 / c.rate_hz))
        builder.ExportInput(hold.get_input_port(), "ground_truth_state")
        return hold.get_output_port(), None
    raise ValueError(f"controller.state_source must be 'ekf' or 'ground_truth', got {c.state_source!r}")


def add_balance_chain(builder, c, plant, robot) -> BalanceChain:
    """The state source and Fig. 2's chain: CoM kinematics -> centroidal PD (Eq. (4)-(7)) ->
    TSID (Eq. (2)), and the sliding variable of Eq. (13) on the centroidal task error."""
    state, ekf = add_state_source(builder, c, plant, robot)
    kinematics = builder.AddNamedSystem("com_kinematics", CenterOfMassKinematics(
        plant, robot, mass_error=c.mass_error, upper_body_mass_fraction=c.model_error.mass_fraction,
        upper_body_com_offset_m=c.model_error.upper_body_com_offset_m))
    centroidal = builder.AddNamedSystem("centroidal_pd", CentroidalPd(
        c.centroidal, sole_rectangles_m=robot.sole_rectangles_m,
        base_angular_gains=(c.walking.base_kp_per_s2, c.walking.base_kd_per_s) if c.walking.enabled else None))
    tsid = builder.AddNamedSystem("tsid", TsidTorqueSolver(len(robot.joint_names), c.tsid))
    builder.Connect(state, kinematics.GetInputPort("state_estimate"))
    kin = kinematics.GetOutputPort("kinematics")
    for system in (centroidal, tsid):
        builder.Connect(kin, system.GetInputPort("kinematics"))
    builder.Connect(centroidal.GetOutputPort("desired_wrenches"), tsid.GetInputPort("desired_wrenches"))
    sliding = builder.AddNamedSystem("task_sliding_variable", TaskSlidingVariable(len(robot.joint_names)))
    builder.Connect(kin, sliding.GetInputPort("kinematics"))
    builder.Connect(centroidal.GetOutputPort("sliding_sigma"), sliding.GetInputPort("sliding_sigma"))
    return BalanceChain(state=state, ekf=ekf, kinematics=kinematics, centroidal=centroidal, tsid=tsid,
                        sliding=sliding)


def add_squat_reference(builder, c, chain: BalanceChain, q0: np.ndarray):
    """The squat (``controller.reference``, Eq. (19)) relative to the soles, to world about the
    estimated soles (`SoleFrameReference`), into the centroidal PD. It starts from the CoM of the
    controller's own model at ``q0`` (with its model errors), as on a robot: it has no other. With
    the model adaptation applied, from the model's CoM with its current upper body (re-estimating
    the model does not move the robot: UpperBodyAnchor). Returns the reference block."""
    kinematics = chain.kinematics
    adapted = c.model_adaptation.enabled and c.model_adaptation.apply_to_controller
    anchor = kinematics.upper_body_anchor_at(q0) if adapted else None
    reference = builder.AddNamedSystem("com_reference", ComReference(
        c.reference, initial_com_m=kinematics.com_relative_to_soles_at(q0), sample_period_s=1.0 / c.rate_hz,
        anchor=anchor))
    to_world = builder.AddNamedSystem("sole_frame_reference", SoleFrameReference())
    builder.Connect(kinematics.GetOutputPort("kinematics"), to_world.GetInputPort("kinematics"))
    builder.Connect(reference.GetOutputPort("com_reference"), to_world.GetInputPort("com_reference"))
    builder.Connect(to_world.GetOutputPort("com_reference_world"), chain.centroidal.GetInputPort("com_reference"))
    return reference


def add_model_adaptation(builder, c, plant, robot, chain: BalanceChain, reference, fitted_factors):
    """The model adaptation (``controller.model_adaptation``, afc_drake.adaptation): the upper
    body, the torque factors and the friction estimated from the base rows of (1a); with
    ``apply_to_controller`` the model (kinematics, reference) uses the body. Exports its
    ``model_*`` outputs. Returns ``command_stage`` for `add_compensated_torque`: it corrects the
    command (factors, friction feed-forward) or only observes it."""
    joints = robot.joint_names
    period_s = 1.0 / c.rate_hz
    mass_kg, com_m = chain.kinematics.upper_body()
    estimator = builder.AddNamedSystem("model_adaptation", ModelParameterEstimator(
        plant.num_positions(), plant.num_velocities(), mass_kg, com_m, c.model_adaptation, period_s,
        mirror_pairs=[(joints.index(robot.leg_joint("left", role)), joints.index(robot.leg_joint("right", role)))
                      for role in robot.legs.roles],
        fitted_factors=fitted_factors))
    builder.Connect(chain.kinematics.GetOutputPort("kinematics"), estimator.GetInputPort("kinematics"))
    builder.Connect(chain.state, estimator.GetInputPort("state_estimate"))
    if c.model_adaptation.apply_to_controller:
        for system in (chain.kinematics, reference):
            builder.Connect(estimator.GetOutputPort("upper_body_parameters"), system.GetInputPort("upper_body_parameters"))
    for name, unit in (("upper_body_parameters", ""), ("torque_factors", ""), ("friction_parameters", ""),
                       ("parameter_std", ""), ("friction_feedforward", "_nm")):
        builder.ExportOutput(estimator.GetOutputPort(name), f"model_{name}{unit}")

    def corrected(builder, torque_port):
        stage = builder.AddNamedSystem("model_corrected_command", ModelCorrectedCommand(len(joints)))
        builder.Connect(torque_port, stage.GetInputPort("torque"))
        builder.Connect(estimator.GetOutputPort("friction_feedforward"), stage.GetInputPort("friction_feedforward"))
        builder.Connect(estimator.GetOutputPort("torque_factors"), stage.GetInputPort("torque_factors"))
        builder.Connect(stage.get_output_port(), estimator.GetInputPort("joint_torque"))
        return stage.get_output_port()

    def observed(builder, torque_port):
        builder.Connect(torque_port, estimator.GetInputPort("joint_torque"))
        return torque_port

    return corrected if c.model_adaptation.apply_to_controller else observed


def add_momentum_observer(builder, name: str, c, plant, chain: BalanceChain, torque):
    """A momentum observer (afc_drake.estimation.momentum_observer) of the pelvis and sole wrenches
    from the state and ``torque``, the command the controller wants at the joints before the
    compensation (the joints get it less their friction, and the compensation is the controller's
    estimate of that friction, so the residual holds the compensation's error instead of all the
    friction). Returns the block."""
    observer = builder.AddNamedSystem(name, PelvisWrenchObserver(
        plant.num_positions(), plant.num_velocities(), chain.sliding.GetOutputPort("sliding_variable").size(),
        1.0 / c.rate_hz,
        c.disturbance_observer))
    builder.Connect(chain.kinematics.GetOutputPort("kinematics"), observer.GetInputPort("kinematics"))
    builder.Connect(chain.state, observer.GetInputPort("state_estimate"))
    builder.Connect(torque, observer.GetInputPort("joint_torque"))
    return observer


def add_disturbance_feedback(builder, c, plant, chain: BalanceChain, torque) -> None:
    """``controller.disturbance_observer``: the estimated pelvis wrench into the distribution
    (``X F = e^d - F_g - W_ext``) and the TSID (``h - tau_ext``); exports the estimates."""
    observer = add_momentum_observer(builder, "disturbance_observer", c, plant, chain, torque)
    if c.disturbance_observer.to_distribution:
        builder.Connect(observer.GetOutputPort("com_wrench"), chain.centroidal.GetInputPort("external_wrench"))
    if c.disturbance_observer.to_tsid:
        builder.Connect(observer.GetOutputPort("generalized_force"), chain.tsid.GetInputPort("external_generalized_force"))
    builder.ExportOutput(observer.GetOutputPort("base_wrench"), "estimated_pelvis_wrench")
    builder.ExportOutput(observer.GetOutputPort("contact_wrenches"), "estimated_contact_wrenches")


def export_chain_outputs(builder, chain: BalanceChain, reference) -> None:
    """The chain's signals every balance controller exports (the module docstring lists them)."""
    builder.ExportOutput(chain.tsid.GetOutputPort("joint_torque"), "tsid_torque_nm")
    builder.ExportOutput(reference.GetOutputPort("com_reference"), "com_reference")
    builder.ExportOutput(chain.state, "state_estimate")
    for name in ("com_position_m", "com_velocity_mps"):
        builder.ExportOutput(chain.kinematics.GetOutputPort(name), name)
    for name in ("desired_wrenches", "task_error", "sliding_sigma", "constraint_status"):
        builder.ExportOutput(chain.centroidal.GetOutputPort(name), name)


def build_balance_controller(scenario):
    """``balance``: the humanoid controller of Fig. 2 as one Diagram (see the module docstring).

    Inputs: ``joint_position``, ``joint_velocity``, ``imu_angular_velocity``,
    ``imu_linear_acceleration`` (``state_source: ekf``) or ``ground_truth_state``
    (``state_source: ground_truth``); ``ground_truth_friction_torque`` only for the ``oracle``
    compensator. Raises ValueError for a robot that is not a humanoid.
    """
    robot = robot_description(scenario)
    if not robot.floating:
        raise ValueError(f"controller.kind: balance needs a humanoid, got {robot.name} ({robot.kind})")
    # The derived gains as numbers for this robot (afc_drake.controllers.gains).
    scenario = resolve_gains(scenario)
    c = scenario.controller
    period_s = 1.0 / c.rate_hz
    joints = robot.joint_names
    plant = make_model_plant(robot)
    q0 = initial_positions(plant, scenario.plant, joints)

    builder = DiagramBuilder()
    chain = add_balance_chain(builder, c, plant, robot)
    torque = chain.tsid.GetOutputPort("joint_torque")
    walk = None
    if c.walking.enabled:
        walk = add_walking(builder, c, chain, chain.kinematics.com_and_soles_at(q0), robot.sole_rectangles_m)
        reference, torque = walk.reference, walk.torque
    else:
        reference = add_squat_reference(builder, c, chain, q0)

    # The friction compensator of Sec. III-B on the task-space error: sigma (Eq. (13), scaled)
    # mapped to the joints through the double-support task Jacobian, Eq. (12)-(16); then
    # tau = tau^d + tau^c + tau^s (Eq. (15); tau^s = -K_P s is inside the compensator's output).
    qdot = builder.AddNamedSystem("estimated_joint_velocity", MatrixGain(joint_selector(plant, joints, velocities=True)))
    builder.Connect(chain.state, qdot.get_input_port())
    stage = None
    if c.model_adaptation.enabled:
        stage = add_model_adaptation(builder, c, plant, robot, chain, reference, fitted_torque_factors(scenario, joints))
    add_compensated_torque(
        builder, joint_names=joints, mode=c.compensator, config=compensator_gains(scenario), period_s=period_s,
        sliding_variable=chain.sliding.GetOutputPort("sliding_variable"), joint_velocity=qdot.get_output_port(),
        torque=torque, command_stage=stage, joint_mobility=chain.sliding.GetOutputPort("joint_mobility"),
    )

    if walk is not None and c.walking.contact_detection.enabled and not c.disturbance_observer.enabled:
        # The sole wrenches the joint torques imply (the momentum observer's F_hat, estimation
        # only) decide early touch-downs (afc_drake.locomotion.contact_schedule).
        observer = add_momentum_observer(builder, "contact_observer", c, plant, chain, torque)
        builder.Connect(observer.GetOutputPort("contact_wrenches"), walk.estimated_contact_wrenches)
        builder.ExportOutput(observer.GetOutputPort("contact_wrenches"), "estimated_contact_wrenches")
    if c.disturbance_observer.enabled:
        add_disturbance_feedback(builder, c, plant, chain, torque)

    export_chain_outputs(builder, chain, reference)
    diagram = builder.Build()
    diagram.set_name(f"controller_{c.kind}")
    return diagram
