"""``metrics.json`` of a run, computed from its log (SI units; ``None`` = signal absent).

Keys (architecture.md): all runs ``scenario``, ``sim_time_s``, ``wall_time_s``, ``realtime_factor``,
``controller_tick_p50_ms``, ``controller_tick_p99_ms``; humanoid ``fell``, ``com_z_rmse_m``,
``com_rmse_m``, ``com_z_max_abs_error_m``, ``com_z_rmse_per_cycle_m`` (each squat cycle),
``com_z_displacement_rmse_m``, ``com_z_displacement_rmse_per_cycle_m`` (with the model adaptation also
split into ``com_z_displacement_from_upper_body_rmse_m`` and ``com_z_displacement_tracking_rmse_m``,
each per cycle too), ``base_tilt_max_rad``, ``min_foot_normal_force_n``,
``foot_slip_max_m``, ``ekf_position_rmse_m``, ``ekf_velocity_rmse_mps``, ``ekf_tilt_rmse_rad``,
``theta_final``, ``torque_total_variation_nm_per_s``; arm ``z_rmse_m``, ``z_rmse_per_period_m``,
``theta_final``. Humanoid positions are relative to the midpoint of the soles (yaw and absolute
position are not observable to a proprioceptive estimator; the task is defined relative to the feet).
"""

import numpy as np
from pydrake.common.eigen_geometry import Quaternion

from afc_drake.analysis.tick_timing import time_controller_ticks
from afc_drake.balance.com_reference import squat_offset
from afc_drake.numerics.constants import GRAVITY_MPS2
from afc_drake.numerics.rotations import tilt_angle_rad
from afc_drake.numerics.small_linalg import quat_to_rotation
from afc_drake.robot import models
from afc_drake.robot.description import describe

#: Samples in the first instants after start (touch-down of the contact points) are not used
#: for the minimum foot force.
SETTLE_TIME_S = 0.1
#: The robot has fallen when the pelvis drops this far below its initial height (m) or tilts
#: more than FALL_TILT_RAD.
FALL_DROP_M = 0.25
FALL_TILT_RAD = 0.5


def rmse(x) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float("nan")


def rmse_per_period(t, err, period_s: float, start_s: float = 0.0) -> list[float]:
    """RMS of ``err`` over each full period of length ``period_s`` after ``start_s``."""
    t = np.asarray(t)
    out = []
    k = 0
    while start_s + (k + 1) * period_s <= t[-1] + 1e-9:
        mask = (t >= start_s + k * period_s) & (t < start_s + (k + 1) * period_s)
        out.append(rmse(np.asarray(err)[mask]))
        k += 1
    return out


def torque_total_variation(t, tau) -> float:
    """Total variation of the commanded torque per second, summed over joints (N m/s)."""
    t = np.asarray(t)
    if len(t) < 2:
        return float("nan")
    return float(np.abs(np.diff(np.asarray(tau), axis=0)).sum() / (t[-1] - t[0]))


def tilt_angle(quat_wxyz) -> float:
    """Angle (rad) between the body z axis and the world z axis."""
    R = Quaternion(np.asarray(quat_wxyz) / np.linalg.norm(quat_wxyz)).rotation()
    return float(np.arccos(np.clip(R[2, 2], -1.0, 1.0)))


def theta_final(log, joint_names):
    key = "controller_theta_hat_si"
    if key not in log or len(log[key]) == 0:
        return None
    theta = np.asarray(log[key])[-1]
    n = len(joint_names)
    return {j: [float(theta[i]), float(theta[n + i])] for i, j in enumerate(joint_names)}


def relative_to_soles(plant, robot, X) -> tuple[np.ndarray, np.ndarray]:
    """Base origin and CoM minus the sole midpoint (world axes, m) at each state row of ``X``,
    for ``plant`` of ``robot`` (a description or its name).

    ``X`` holds ``[q; v]`` rows (true or estimated); the sole midpoint is the mean of the sole
    frames' origins by forward kinematics of the same row. Returns ``(base_rel, com_rel)``, each
    ``len(X) x 3``.
    """
    context = plant.CreateDefaultContext()
    nq = plant.num_positions()
    robot = describe(robot)
    soles = [plant.GetFrameByName(f) for f in robot.sole_frames]
    base = plant.GetBodyByName(robot.base_body)
    X = np.asarray(X)
    base_rel, com_rel = np.zeros((len(X), 3)), np.zeros((len(X), 3))
    for k in range(len(X)):
        q = X[k, :nq].copy()
        q[0:4] /= np.linalg.norm(q[0:4])
        plant.SetPositions(context, q)
        mid = 0.5 * sum(s.CalcPoseInWorld(context).translation() for s in soles)
        base_rel[k] = plant.EvalBodyPoseInWorld(context, base).translation() - mid
        com_rel[k] = plant.CalcCenterOfMassPositionInWorld(context) - mid
    return base_rel, com_rel


def ekf_metrics(plant, robot, X_true, X_est) -> dict:
    """RMS errors of a floating-base estimate against the ground truth, sample by sample.

    ``ekf_position_rmse_m``: base origin relative to the sole midpoint (forward kinematics of
    the estimate and of the truth: absolute x, y and yaw are not observable), 3-D norm;
    ``ekf_velocity_rmse_mps``: base linear velocity (world), 3-D norm; ``ekf_tilt_rmse_rad``:
    angle between the world vertical seen from the estimated and the true base orientation.
    """

    X_true, X_est = np.asarray(X_true), np.asarray(X_est)
    nq = plant.num_positions()
    base_true, _ = relative_to_soles(plant, robot, X_true)
    base_est, _ = relative_to_soles(plant, robot, X_est)
    v_err = X_est[:, nq + 3 : nq + 6] - X_true[:, nq + 3 : nq + 6]
    tilt = [
        tilt_angle_rad(quat_to_rotation(a[:4]), quat_to_rotation(b[:4]))
        for a, b in zip(X_est, X_true)
    ]
    return {
        "ekf_position_rmse_m": rmse(np.linalg.norm(base_est - base_true, axis=1)),
        "ekf_velocity_rmse_mps": rmse(np.linalg.norm(v_err, axis=1)),
        "ekf_tilt_rmse_rad": rmse(tilt),
    }


def humanoid_metrics(scenario, log, station) -> dict:
    plant = station.plant
    context = plant.CreateDefaultContext()
    t = np.asarray(log["time_s"])
    X = np.asarray(log["ground_truth_state_si"])
    nq = plant.num_positions()
    robot = station.robot.description
    soles = [plant.GetFrameByName(f) for f in robot.sole_frames]
    com_rel = np.zeros((len(t), 3))
    com_z = np.zeros(len(t))
    sole_xy = np.zeros((len(t), 2, 2))
    tilt = np.zeros(len(t))
    for k in range(len(t)):
        plant.SetPositions(context, X[k, :nq])
        p_soles = [s.CalcPoseInWorld(context).translation() for s in soles]
        sole_xy[k] = [p[:2] for p in p_soles]
        com = plant.CalcCenterOfMassPositionInWorld(context)
        com_z[k] = com[2]
        com_rel[k] = com - 0.5 * (p_soles[0] + p_soles[1])
        tilt[k] = tilt_angle(X[k, :4])
    base_z = X[:, 6]
    fell = bool(
        "error" in log or np.any(base_z < base_z[0] - FALL_DROP_M) or np.any(tilt > FALL_TILT_RAD)
    )
    forces = np.asarray(log["sole_contact_forces_n"])
    settled = t >= SETTLE_TIME_S
    min_fz = float(np.min(forces[settled][:, [2, 5]])) if settled.any() else None
    slip = float(np.max(np.linalg.norm(sole_xy - sole_xy[0], axis=2)))

    m = {
        "fell": fell,
        "com_z_rmse_m": None,
        "com_rmse_m": None,
        "com_z_max_abs_error_m": None,
        "base_tilt_max_rad": float(tilt.max()),
        "min_foot_normal_force_n": min_fz,
        "foot_slip_max_m": slip,
        "ekf_position_rmse_m": None,
        "ekf_velocity_rmse_mps": None,
        "ekf_tilt_rmse_rad": None,
        "theta_final": theta_final(log, station.joint_names),
        "torque_total_variation_nm_per_s": torque_total_variation(t, log["commanded_torque_nm"]),
        # Extra, for plant checks: mean total normal force over the weight.
        "mean_normal_force_over_weight": float(
            np.mean(forces[settled][:, 2] + forces[settled][:, 5])
            / (plant.CalcTotalMass(context) * GRAVITY_MPS2)
        ) if settled.any() else None,
        "min_active_contacts": int(np.min(forces[settled][:, 6])) if settled.any() else None,
    }
    est_key = "controller_state_estimate_si"
    if est_key in log and getattr(scenario.controller, "state_source", None) == "ekf":
        m.update(ekf_metrics(plant, robot, X, log[est_key]))
    ref_key = "controller_com_reference_si"
    walking = getattr(getattr(scenario.controller, "walking", None), "enabled", False)
    if walking:
        # The feet move on purpose: foot_placement_error_max_m instead of foot_slip_max_m. The
        # walking keys need the plan in the log (a robot's own log over LCM does not have it).
        m["foot_slip_max_m"] = None
        if all(key in log for key in WALKING_LOG_KEYS):
            m.update(walking_metrics(plant, t, X, log, fell, sole_xy))
        if est_key in log and getattr(scenario.controller, "state_source", None) == "ekf":
            est = np.asarray(log[est_key])
            m["ekf_base_position_error_max_m"] = float(np.max(np.linalg.norm(est[:, 4:7] - X[:, 4:7], axis=1)))
            m["ekf_tilt_error_max_rad"] = float(max(
                tilt_angle_rad(quat_to_rotation(a[:4]), quat_to_rotation(b[:4])) for a, b in zip(est, X)))
    elif ref_key in log:
        err = com_rel - np.asarray(log[ref_key])[:, :3]
        m["com_z_rmse_m"] = rmse(err[:, 2])
        m["com_rmse_m"] = rmse(np.linalg.norm(err, axis=1))
        m["com_z_max_abs_error_m"] = float(np.max(np.abs(err[:, 2])))
        reference = getattr(scenario.controller, "reference", None)
        if reference is not None:
            moved = squat_displacement_error(t, com_rel, reference, 1.0 / scenario.controller.rate_hz)
            m["com_z_displacement_rmse_m"] = rmse(moved[:, 2])
            split = {}
            if "controller_model_upper_body_parameters_si" in log:
                from afc_drake.kinematics.upper_body import body_mass_and_com  # noqa: PLC0415

                base_mass, base_com = body_mass_and_com(models.base_bodies(plant, robot), context)
                geometry = upper_body_displacement_error(com_z, X, log["controller_model_upper_body_parameters_si"],
                                                         base_mass, base_com, float(plant.CalcTotalMass(context)))
                split = {"com_z_displacement_from_upper_body_rmse_m": geometry,
                         "com_z_displacement_tracking_rmse_m": moved[:, 2] - geometry}
                m.update({key: rmse(e) for key, e in split.items()})
            if reference.cycles > 0:
                per_cycle = {"com_z_rmse_m": err[:, 2], "com_z_displacement_rmse_m": moved[:, 2], **split}
                for key, e in per_cycle.items():
                    m[key.replace("_rmse_m", "_rmse_per_cycle_m")] = rmse_per_period(
                        t, e, reference.period_s, reference.start_delay_s)[: reference.cycles]
    return m


def upper_body_displacement_error(com_z, X, upper_body, base_mass_kg: float, base_com_m, total_mass_kg: float) -> np.ndarray:
    """The true CoM's z displacement from the first sample less the controller model's, for the
    robot's true motion ``X`` (T x (nq + nv), floating base first: its quaternion and position
    are the base body's pose) with the true CoM heights ``com_z`` (T, m), the model being the
    plant (base body ``base_mass_kg`` at ``base_com_m`` in its frame, all bodies
    ``total_mass_kg``) with its base body's mass and CoM those the controller held at each sample
    (``upper_body``, T x 4: ``[m (kg); p_BoBcm (3, m, base frame)]``, the model adaptation's log),
    both displacements from the first sample's pose (T, m).

    The squat moves the upper body and the legs by different amounts (the feet not at all), so a
    model whose upper body is light puts less of the robot's mass where it moves most: tracking
    its own CoM's displacement exactly, the robot's CoM moves further. This is the share of
    ``com_z_displacement_rmse_m`` that the model's upper body leaves; the rest
    (``com_z_displacement_tracking_rmse_m``) is how well the controller tracked its own CoM."""
    X, upper_body, com_z = np.asarray(X), np.asarray(upper_body), np.asarray(com_z, dtype=float)
    m_hat, com_hat = upper_body[:, 0], upper_body[:, 1:4]
    # The height in world of a point of the base body: the base's z plus the last row of R_WB.
    rows = np.array([quat_to_rotation(x[0:4])[2] for x in X])
    true_body_z = X[:, 6] + rows @ np.asarray(base_com_m, dtype=float)

    def model_com_z(com_z, true_body_z, model_body_z):
        """The model's CoM height: the true first moment with the base body's share swapped."""
        return (total_mass_kg * com_z - base_mass_kg * true_body_z + m_hat * model_body_z) / (
            total_mass_kg - base_mass_kg + m_hat)

    z_model = model_com_z(com_z, true_body_z, X[:, 6] + np.sum(rows * com_hat, axis=1))
    # From the first sample's pose, at each sample's upper body (the reference stays where the
    # robot stood: `UpperBodyAnchor`).
    z_model_0 = model_com_z(com_z[0], true_body_z[0], X[0, 6] + com_hat @ rows[0])
    return (com_z - com_z[0]) - (z_model - z_model_0)


def squat_displacement_error(t, com_rel, reference, tick_s: float) -> np.ndarray:
    """The true CoM's displacement from where it stood at the first sample against the squat
    profile's (T x 3, m): the squat is defined relative to where the robot stands, so an error of
    the controller's model that only offsets its idea of the CoM (the upper body's mass split,
    which no proprioceptive measurement of the squat separates from a common torque factor) is
    not in it, and a change of that idea that moves the robot is. The profile is read at the
    controller tick that each sample holds (``tick_s``)."""
    held = np.floor(np.asarray(t) / tick_s + 1e-9) * tick_s
    commanded = np.array([squat_offset(tk, reference)[0:3] for tk in held])
    return com_rel - com_rel[0] - commanded


#: The controller's logged plan that the walking keys are computed from.
WALKING_LOG_KEYS = ("controller_com_reference_si", "controller_walking_dcm_reference_m",
                    "controller_walking_swing_foot_index_unitless", "controller_walking_swing_foot_reference_si",
                    "controller_walking_planned_contact_schedule_unitless")
#: A footstep counts as taken when its sole lands within this of its planned placement (m).
FOOTSTEP_TAKEN_WITHIN_M = 0.02


def true_com_and_velocity(plant, X) -> tuple[np.ndarray, np.ndarray]:
    """The true CoM position and velocity (T x 3 each, world, m and m/s) of the states ``X``."""
    context = plant.CreateDefaultContext()
    com, com_velocity = np.zeros((len(X), 3)), np.zeros((len(X), 3))
    for k, x in enumerate(X):
        plant.SetPositionsAndVelocities(context, x)
        com[k] = plant.CalcCenterOfMassPositionInWorld(context)
        com_velocity[k] = plant.CalcCenterOfMassTranslationalVelocityInWorld(context)
    return com, com_velocity


def plan_omega(log) -> tuple[float, np.ndarray]:
    """``(omega (1/s), the plan's DCM lead xi - c (T x 2, m))``, omega read off the logged plan
    itself (its DCM and CoM satisfy ``xi = c + cdot / omega`` exactly)."""
    ref = np.asarray(log["controller_com_reference_si"])
    lead = np.asarray(log["controller_walking_dcm_reference_m"]) - ref[:, 0:2]
    denominator = np.sum(ref[:, 3:5] * lead)
    return (float(np.sum(ref[:, 3:5] ** 2) / denominator) if denominator > 0 else np.inf), lead


def swing_ends(log) -> np.ndarray:
    """The log samples that end a swing (the last with the swing-foot index >= 0): there the
    logged swing-foot reference is the footstep's planned placement."""
    index = np.asarray(log["controller_walking_swing_foot_index_unitless"])[:, 0]
    return np.flatnonzero((index[:-1] >= 0) & (index[1:] < 0))


def walking_metrics(plant, t, X, log, fell: bool, sole_xy) -> dict:
    """The walk's keys, from the true state ``X`` (with its soles' xy ``sole_xy``, T x 2 x 2)
    and the logged plan (the reference is in world).

    ``com_*``: the true CoM against the planned one (world). ``dcm_rmse_m``: the true DCM
    ``xi = c + cdot / omega`` (xy) against the plan's (`plan_omega`). Footsteps are read from the
    logged swing-foot reference (`swing_ends`); ``foot_placement_error_max_m``: the worst
    horizontal distance between a planned placement and where that sole stood 0.1 s after its
    touch-down; ``steps_taken``: the footsteps within `FOOTSTEP_TAKEN_WITHIN_M`;
    ``final_pelvis_error_m``: the pelvis's final xy against the plan (its initial offset from the
    CoM carried to the planned final CoM).
    """
    ref = np.asarray(log["controller_com_reference_si"])
    com, com_velocity = true_com_and_velocity(plant, X)
    err = com - ref[:, 0:3]
    omega, lead = plan_omega(log)
    dcm = com[:, 0:2] + com_velocity[:, 0:2] / omega
    index = np.asarray(log["controller_walking_swing_foot_index_unitless"])[:, 0]
    swing_ref = np.asarray(log["controller_walking_swing_foot_reference_si"])
    ends = swing_ends(log)
    errors = []
    for k in ends:
        after = np.searchsorted(t, t[k] + 0.1)
        if after < len(t):
            errors.append(float(np.linalg.norm(sole_xy[after, int(index[k])] - swing_ref[k, 0:2])))
    pelvis_plan = X[0, 4:6] + ref[-1, 0:2] - ref[0, 0:2]
    feet_error = com_error_relative_to_the_feet(sole_xy, log, com)
    return {
        "com_rmse_feet_m": rmse(np.linalg.norm(feet_error, axis=1)),
        "dcm_rmse_feet_m": rmse(np.linalg.norm(feet_error[:, 0:2] + (com_velocity[:, 0:2] / omega - lead), axis=1)),
        "com_z_rmse_m": rmse(err[:, 2]),
        "com_rmse_m": rmse(np.linalg.norm(err, axis=1)),
        "com_z_max_abs_error_m": float(np.max(np.abs(err[:, 2]))),
        "dcm_rmse_m": rmse(np.linalg.norm(dcm - np.asarray(log["controller_walking_dcm_reference_m"]), axis=1)),
        "footsteps_planned": int(ends.size),
        "steps_taken": int(np.sum(np.asarray(errors) <= FOOTSTEP_TAKEN_WITHIN_M)) if not fell else
        int(np.argmax(np.asarray(errors + [np.inf]) > FOOTSTEP_TAKEN_WITHIN_M)),
        "foot_placement_error_max_m": max(errors) if errors else None,
        "final_pelvis_error_m": float(np.linalg.norm(X[-1, 4:6] - pelvis_plan)),
    }


def com_error_relative_to_the_feet(sole_xy, log, com) -> np.ndarray:
    """The CoM error of a walk relative to the soles that stand (T x 3, m): the true CoM minus
    the true midpoint of the soles in contact (``sole_xy``, T x 2 x 2), against the planned CoM
    minus the planned placements of the same soles (z: against the plan's height). The
    estimator's drift of absolute x, y and yaw (unobservable) cancels; what remains is how well
    the robot tracks its plan over its own feet, the walking counterpart of the squat's error
    relative to the feet."""
    ref = np.asarray(log["controller_com_reference_si"])
    share = np.asarray(log["controller_walking_planned_contact_schedule_unitless"])
    index = np.asarray(log["controller_walking_swing_foot_index_unitless"])[:, 0]
    swing = np.asarray(log["controller_walking_swing_foot_reference_si"])
    planned = np.repeat(sole_xy[0:1], len(sole_xy), axis=0)  # the plan starts from the feet as they stand
    for k in swing_ends(log):  # each touch-down: the new placement
        planned[k + 1:, int(index[k])] = swing[k, 0:2]
    standing = share > 0.0
    weight = standing / np.maximum(standing.sum(axis=1, keepdims=True), 1)
    true_mid = np.einsum("tf,tfx->tx", weight, sole_xy)
    plan_mid = np.einsum("tf,tfx->tx", weight, planned)
    error = np.zeros((len(sole_xy), 3))
    error[:, 0:2] = (com[:, 0:2] - true_mid) - (ref[:, 0:2] - plan_mid)
    error[:, 2] = com[:, 2] - ref[:, 2]
    return error


def true_end_effector_positions(plant, robot, log) -> np.ndarray:
    """End-effector positions (T x 3, m, world) of the simulated arm ``plant`` of ``robot`` (a
    description or its name), from its true state."""
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(describe(robot).end_effector_frame)
    X = np.asarray(log["ground_truth_state_si"])
    out = np.zeros((len(X), 3))
    for k, x in enumerate(X):
        plant.SetPositions(context, x[: plant.num_positions()])
        out[k] = frame.CalcPoseInWorld(context).translation()
    return out


def arm_metrics(scenario, log, station) -> dict:
    """Arm keys. The z error is the TRUE end-effector z (forward kinematics of the simulated
    arm's state) minus the desired z, not the controller's encoder-based estimate of it."""
    m = {"z_rmse_m": None, "z_rmse_per_period_m": None, "theta_final": theta_final(log, station.joint_names),
         "torque_total_variation_nm_per_s": torque_total_variation(log["time_s"], log["commanded_torque_nm"])}
    robot = station.robot.description
    if "controller_ee_position_desired_m" in log and robot.end_effector_frame:
        t = np.asarray(log["time_s"])
        err_z = true_end_effector_positions(station.plant, robot, log)[:, 2] - np.asarray(log["controller_ee_position_desired_m"])[:, 2]
        m["z_rmse_m"] = rmse(err_z)
        arm = getattr(scenario.controller, "arm", None)
        if arm is not None:
            m["z_rmse_per_period_m"] = rmse_per_period(t, err_z, arm.period_s, getattr(arm, "start_s", 0.0))
    return m


#: A joint's torque factor is scored where it carries at least this mean |torque| (N m): where it
#: carries little, its factor hardly changes any torque and the motion cannot reveal it.
LOADED_JOINT_TORQUE_NM = 10.0


def model_truth(scenario, station, at_time_s: float) -> dict:
    """What the model adaptation should find at ``at_time_s`` (simulation truth): the plant's upper
    body (mass kg, CoM m in the base frame), true-over-nominal torque factors, and the plant's
    friction: stiction ``alpha_0 + alpha_1`` and Coulomb ``alpha_0`` (N m), viscous ``sigma_2``
    (N m s/rad), with ``plant.friction_change`` applied after its time."""
    from afc_drake.kinematics.upper_body import body_mass_and_com  # noqa: PLC0415
    from afc_drake.plant.config import joint_friction  # noqa: PLC0415

    plant = station.plant
    robot = station.robot.description
    mass, com = body_mass_and_com(models.base_bodies(plant, robot), plant.CreateDefaultContext())
    change = scenario.plant.friction_change
    scale = change.scale if change is not None and at_time_s >= change.time_s else 1.0
    friction = [f.scaled(scale) for f in joint_friction(scenario.plant, station.joint_names)]
    return {
        "mass_kg": mass, "com_m": com, "total_mass_kg": float(plant.CalcTotalMass(plant.CreateDefaultContext())),
        "torque_factors": 1.0 + scenario.plant.actuator.factor_errors(station.joint_names),
        "stiction_nm": np.array([f.stiction_nm for f in friction]),
        "coulomb_nm": np.array([f.coulomb_nm for f in friction]),
        "viscous_nms_per_rad": np.array([f.viscous_nms_per_rad for f in friction]),
    }


def model_adaptation_metrics(scenario, log, station, at_time_s: float | None = None) -> dict:
    """The model adaptation's estimates at ``at_time_s`` (default: the end) against `model_truth`.

    ``model_upper_body_mass_error_fraction`` (estimate over truth, less 1),
    ``model_upper_body_com_error_m`` ([x, y, z], base frame), ``model_torque_factor_error_max``
    (relative, over the joints whose mean |command| is at least `LOADED_JOINT_TORQUE_NM`),
    ``model_mass_over_factor_error_fraction`` (the combination the squat identifies: the robot's
    mass, the upper body's estimated, over the loaded joints' mean factor), ``model_friction_final`` per joint
    ``[theta_c, theta_s]`` and ``model_theta_c_over_stiction`` / ``model_theta_s_over_viscous``.
    Empty without ``controller.model_adaptation``."""
    key = "controller_model_upper_body_parameters_si"
    if key not in log:
        return {}
    t = np.asarray(log["time_s"])
    k = len(t) - 1 if at_time_s is None else int(np.searchsorted(t, at_time_s - 1e-9))
    k = min(k, len(t) - 1)
    truth = model_truth(scenario, station, float(t[k]))
    body = np.asarray(log[key])[k]
    kappa = np.asarray(log["controller_model_torque_factors_unitless"])[k]
    friction = np.asarray(log["controller_model_friction_parameters_si"])[k]
    n = len(station.joint_names)
    loaded = np.mean(np.abs(np.asarray(log["commanded_torque_nm"])[: k + 1]), axis=0) >= LOADED_JOINT_TORQUE_NM
    factor_error = np.abs(kappa / truth["torque_factors"] - 1.0)
    # The combination the squat identifies: the weight the soles carry over the torque factor (in
    # statics the joint torques scale with both alike; the legs' mass is known to the model).
    legs_kg = truth["total_mass_kg"] - truth["mass_kg"]
    mass_over_factor = (body[0] + legs_kg) / np.mean(kappa[loaded]) if loaded.any() else float("nan")
    true_mass_over_factor = truth["total_mass_kg"] / np.mean(truth["torque_factors"][loaded]) if loaded.any() else float("nan")
    joints = station.joint_names
    return {
        "model_at_time_s": float(t[k]),
        "model_upper_body_mass_kg": float(body[0]),
        "model_upper_body_mass_true_kg": truth["mass_kg"],
        "model_upper_body_mass_error_fraction": float(body[0] / truth["mass_kg"] - 1.0),
        "model_upper_body_com_error_m": (body[1:4] - truth["com_m"]).tolist(),
        "model_torque_factor_final": {j: float(kappa[i]) for i, j in enumerate(joints)},
        "model_torque_factor_loaded_joints": [j for i, j in enumerate(joints) if loaded[i]],
        "model_torque_factor_error_max": float(np.max(factor_error[loaded])) if loaded.any() else None,
        "model_mass_over_factor_error_fraction": float(mass_over_factor / true_mass_over_factor - 1.0),
        "model_friction_final": {j: [float(friction[i]), float(friction[n + i])] for i, j in enumerate(joints)},
        "model_theta_c_over_stiction": {j: float(friction[i] / truth["stiction_nm"][i]) for i, j in enumerate(joints)},
        "model_theta_s_over_viscous": {
            j: float(friction[n + i] / truth["viscous_nms_per_rad"][i]) for i, j in enumerate(joints)},
    }


def finite_or_none(value):
    """``value`` with every non-finite float (an RMSE of no samples, say) replaced by ``None``,
    through lists and dicts: metrics.json says ``null`` for a figure it has not got, never NaN
    (which is not JSON)."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    return value


def compute(scenario, log, wall_time_s: float, station) -> dict:
    sim_time = float(log["sim_end_time_s"])
    ticks = np.asarray(time_controller_ticks(scenario, log)) * 1e3
    metrics = {
        "scenario": scenario.name,
        # False when the run was stopped by Ctrl-C: the figures cover sim_time_s, not duration_s.
        "complete": bool(log.get("complete", True)),
        "duration_s": float(scenario.duration),
        "sim_time_s": sim_time,
        "wall_time_s": float(wall_time_s),
        "realtime_factor": sim_time / wall_time_s if wall_time_s > 0 else None,
        "controller_tick_p50_ms": float(np.percentile(ticks, 50)) if ticks.size else None,
        "controller_tick_p99_ms": float(np.percentile(ticks, 99)) if ticks.size else None,
        "error": log.get("error"),
    }
    if station.robot.floating:
        metrics.update(humanoid_metrics(scenario, log, station))
        metrics.update(model_adaptation_metrics(scenario, log, station))
    else:
        metrics.update(arm_metrics(scenario, log, station))
    return finite_or_none(metrics)
