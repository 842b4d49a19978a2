"""The swing-foot task of the walking controller: a PD on the swinging sole's pose.

Rules (S1)-(S6), defined in docs/equations.md ("The swing-foot task"):

    (S1)/(S2)  a PD on the swinging sole's pose about the plan: the spatial acceleration
               ``[a^d; alpha^d]`` (world, sole origin) the TSID gives a swinging sole
               (`tsid.swing_sole_rows`); zero for the soles in contact;
    (S3)       the swinging leg's joint impedance ``tau_sw = J_S,j^T [K_f e_p + D_f de_p;
               K_n e_R + D_n de_R]`` (N m), added to the command: a foot is too light for (S1)/(S2)
               alone to move it against its joints' friction;
    (S4)       the swinging sole's sliding variable, actual minus desired like Eq. (13)'s,
               stacked under the CoM and base rows (`task_sliding.TaskSlidingVariable`);
    (S5)       in double support, the (S3) impedance at rest on the lighter sole towards its
               planned pose while its load share is below ``hold_below_share``;
    (S6)       stance hold (``stance_hold``): while both soles carry their full share, each gets
               the (S3) impedance towards the pose it stood at when they came to it; a sole the
               contact schedule releases ((C3)) swings with (S1)-(S4) towards that pose.
"""

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from afc_drake.kinematics.com_kinematics import NUM_BASE_VELOCITIES, TaskKinematics
from afc_drake.kinematics.contact_state import DOUBLE_SUPPORT, NUM_SOLES, read_contact_state
from afc_drake.numerics.planar import yaw_of_rotation, yaw_rotation
from afc_drake.numerics.rotations import so3_log
from afc_drake.systems.ports import declare_field_outputs
from afc_drake.yaml_schema import check_numbers

#: Size of a swing-foot reference: position (3), velocity (3), acceleration (3) of the sole
#: origin (world, m, m/s, m/s^2), yaw, yaw rate, yaw acceleration (rad, rad/s, rad/s^2).
SWING_REFERENCE_SIZE = 12


@dataclass
class SwingFootConfig:
    """``walking.swing_foot``: the gains of (S1)/(S2)."""

    #: Position gain K_p, 1/s^2.
    kp_position_per_s2: float = 900.0
    #: Velocity gain K_d, 1/s.
    kd_velocity_per_s: float = 60.0
    #: Orientation gain K_R, 1/s^2.
    kp_orientation_per_s2: float = 900.0
    #: Angular-velocity gain K_w, 1/s.
    kd_angular_velocity_per_s: float = 60.0
    #: (S3) the impedance's natural frequency (rad/s) and damping ratio on the swinging sole's
    #: apparent mass and rotational inertia (docs/equations.md (G5)): ``K = Lambda w^2``,
    #: ``D = 2 zeta Lambda w``, so that a light foot sampled at the controller's rate gets gains it
    #: can close (``D dt / Lambda = 2 zeta w dt``, the same for every robot).
    impedance_frequency_radps: float = 24.0
    impedance_damping_ratio: float = 0.24
    #: (S3) translational stiffness K_f, N/m, and damping D_f, N s/m; empty (None): derived (G5).
    stiffness_n_per_m: Optional[float] = None
    damping_ns_per_m: Optional[float] = None
    #: (S3) rotational stiffness K_n, N m/rad, and damping D_n, N m s/rad; empty (None): derived (G5).
    rotational_stiffness_nm_per_rad: Optional[float] = None
    rotational_damping_nms_per_rad: Optional[float] = None
    #: (S5) In double support, the lighter sole gets the (S3) impedance towards its planned pose
    #: while its load share is below this (0 = never): a sole the plan calls down while it still
    #: hovers a few millimetres up comes down where it was planned instead of drifting.
    hold_below_share: float = 0.5
    #: (S6) While both soles carry their full share, each gets the (S3) impedance towards the pose
    #: it stood at when they came to it.
    stance_hold: bool = False

    def validate(self, where: str = "walking.swing_foot") -> None:
        check_numbers(self, where, positive=("impedance_frequency_radps",), non_negative=(
            "kp_position_per_s2", "kd_velocity_per_s", "kp_orientation_per_s2", "kd_angular_velocity_per_s",
            "impedance_damping_ratio", "hold_below_share",
            *(key for key in SWING_IMPEDANCE_KEYS if getattr(self, key) is not None)))
        if not self.hold_below_share <= 1.0:
            raise ValueError(f"{where}.hold_below_share must be in [0, 1] (a load share), got {self.hold_below_share}")


    def require_resolved(self) -> None:
        """Raises ValueError unless every (S3) gain holds a number (`resolve_swing_foot`)."""
        missing = [key for key in SWING_IMPEDANCE_KEYS if getattr(self, key) is None]
        if missing:
            raise ValueError(f"walking.swing_foot: {missing} are derived from the robot; resolve the config first "
                             "(afc_drake.locomotion.swing_foot.resolve_swing_foot)")


#: The (S3) gains `resolve_swing_foot` derives from the robot when they are empty.
SWING_IMPEDANCE_KEYS = ("stiffness_n_per_m", "damping_ns_per_m", "rotational_stiffness_nm_per_rad",
                        "rotational_damping_nms_per_rad")


def resolve_swing_foot(config: SwingFootConfig, facts) -> SwingFootConfig:
    """``config`` with its empty (S3) gains derived from the robot's ``facts``
    (`kinematics.robot_facts.RobotFacts`: the swinging sole's apparent mass m and inertia I),
    docs/equations.md (G5): ``K_f = m w^2``, ``D_f = 2 zeta m w``, ``K_n = I w^2``,
    ``D_n = 2 zeta I w``; the gains already set are kept."""
    w, zeta = config.impedance_frequency_radps, config.impedance_damping_ratio
    m, inertia = facts.swing_sole_mass_kg, facts.swing_sole_inertia_kgm2
    derived = {"stiffness_n_per_m": m * w**2, "damping_ns_per_m": 2.0 * zeta * m * w,
               "rotational_stiffness_nm_per_rad": inertia * w**2, "rotational_damping_nms_per_rad": 2.0 * zeta * inertia * w}
    resolved = replace(config, **{k: v for k, v in derived.items() if getattr(config, k) is None})
    resolved.validate()
    return resolved


def sole_errors(reference, p_WS, R_WS, twist_WS) -> tuple[np.ndarray, np.ndarray]:
    """``(pose error [p_ref - p_WS; Log(R_ref R_WS^T)], twist error [v_ref - v; w_ref - w])``
    (6 each, world) of a sole against `SWING_REFERENCE_SIZE` ``reference``."""
    reference = np.asarray(reference, dtype=float)
    pose = np.concatenate([reference[0:3] - p_WS, so3_log(yaw_rotation(reference[9]) @ np.asarray(R_WS).T)])
    twist = np.concatenate([reference[3:6], [0.0, 0.0, reference[10]]]) - np.asarray(twist_WS)
    return pose, twist


def swing_sole_acceleration(reference, p_WS, R_WS, twist_WS, config: SwingFootConfig) -> np.ndarray:
    """``[a^d; alpha^d]`` (6, world, sole origin) of (S1)/(S2) for one swinging sole.

    ``reference``: `SWING_REFERENCE_SIZE` (see there); ``p_WS``, ``R_WS``: the sole's pose;
    ``twist_WS``: its ``[v; w]`` (world).
    """
    reference = np.asarray(reference, dtype=float)
    return _acceleration(reference, *sole_errors(reference, p_WS, R_WS, twist_WS), config)


def swing_sole_sigma(reference, p_WS, R_WS, twist_WS, config: SwingFootConfig) -> np.ndarray:
    """The swinging sole's sliding variable (S4), actual minus desired like Eq. (13)'s:
    ``[(v - v_ref) + K_p/K_d (p - p_ref); (w - w_ref) + K_R/K_w (-Log(R_ref R^T))]`` (m/s, rad/s)."""
    return _sigma(*sole_errors(reference, p_WS, R_WS, twist_WS), config)


def swing_sole_wrench(reference, p_WS, R_WS, twist_WS, config: SwingFootConfig) -> np.ndarray:
    """The impedance wrench ``[f; n]`` (6, world, N and N m about the sole origin) of (S3)."""
    return _wrench(*sole_errors(reference, p_WS, R_WS, twist_WS), config)


def _acceleration(reference, pose, twist, config: SwingFootConfig) -> np.ndarray:
    a = reference[6:9] + config.kp_position_per_s2 * pose[0:3] + config.kd_velocity_per_s * twist[0:3]
    alpha = (np.array([0.0, 0.0, reference[11]]) + config.kp_orientation_per_s2 * pose[3:6]
             + config.kd_angular_velocity_per_s * twist[3:6])
    return np.concatenate([a, alpha])


def _sigma(pose, twist, config: SwingFootConfig) -> np.ndarray:
    return -np.concatenate([
        twist[0:3] + config.kp_position_per_s2 / config.kd_velocity_per_s * pose[0:3],
        twist[3:6] + config.kp_orientation_per_s2 / config.kd_angular_velocity_per_s * pose[3:6]])


def _wrench(pose, twist, config: SwingFootConfig) -> np.ndarray:
    return np.concatenate([
        config.stiffness_n_per_m * pose[0:3] + config.damping_ns_per_m * twist[0:3],
        config.rotational_stiffness_nm_per_rad * pose[3:6] + config.rotational_damping_nms_per_rad * twist[3:6]])


@dataclass(frozen=True)
class SwingFootResult:
    """Everything `SwingFootTask` outputs at one tick."""

    acceleration: np.ndarray  # (12,) (S1)/(S2) per sole, zero in contact
    joint_torque: np.ndarray  # (n,) (S3)
    sigma: np.ndarray  # (12,) (S4) per sole, zero in contact


def stance_reference(pose_xyz_yaw) -> np.ndarray:
    """The (S6) reference of a sole put down at ``(x, y, z, yaw)``: there, flat, at rest."""
    out = np.zeros(SWING_REFERENCE_SIZE)
    out[0:3] = pose_xyz_yaw[0:3]
    out[9] = pose_xyz_yaw[3]
    return out


def pose_xyz_yaw(p_WS, R_WS) -> np.ndarray:
    """``(x, y, z, yaw)`` of a sole at ``p_WS`` with rotation matrix ``R_WS`` (yaw of its x axis)."""
    return np.array([p_WS[0], p_WS[1], p_WS[2], yaw_of_rotation(R_WS)])


def swing_foot_task(kin: TaskKinematics, reference, config: SwingFootConfig, stance_poses=None,
                    released=None) -> SwingFootResult:
    """(S1)-(S4) for every sole that swings in ``kin`` (its pose and twist errors once each),
    (S5) for the lighter sole in double support, and with ``stance_poses`` ((NUM_SOLES, 4), each
    sole's ``(x, y, z, yaw)`` where the soles came to their full shares; NaN: not yet) (S6) while
    both soles carry their full share. ``released`` (NUM_SOLES bools; None: none): soles the
    schedule released, which swing towards their ``stance_poses`` (while the others keep (S6))."""
    reference = np.asarray(reference, dtype=float)
    released = np.zeros(NUM_SOLES, bool) if released is None or stance_poses is None else np.asarray(released) > 0.5
    stood = [stance_poses is not None and bool(np.all(np.isfinite(stance_poses[k]))) for k in range(NUM_SOLES)]
    acceleration, sigma = np.zeros(6 * NUM_SOLES), np.zeros(6 * NUM_SOLES)
    tau = np.zeros(kin.num_joints)

    def impedance(k, target=reference):
        """Sole ``k``'s rows, its pose and twist errors against ``target``, and adds its (S3)
        torque to ``tau``."""
        rows = slice(6 * k, 6 * k + 6)
        pose, twist = sole_errors(target, kin.sole_positions_m[k], kin.sole_rotations[k], kin.sole_twists[rows])
        tau[:] += kin.J_c[rows, NUM_BASE_VELOCITIES:].T @ _wrench(pose, twist, config)
        return rows, pose, twist

    for k in range(NUM_SOLES):
        if kin.load_share[k] <= 0.0:
            target = stance_reference(stance_poses[k]) if released[k] and stood[k] else reference
            rows, pose, twist = impedance(k, target)
            acceleration[rows] = _acceleration(target, pose, twist, config)
            sigma[rows] = _sigma(pose, twist, config)
    lighter = int(np.argmin(kin.load_share))
    if np.all(kin.load_share > 0.0) and kin.load_share[lighter] < config.hold_below_share:  # (S5)
        impedance(lighter)
    if stance_poses is not None and np.all((kin.load_share >= 1.0) | released):  # (S6)
        for k in range(NUM_SOLES):
            if stood[k] and not released[k]:
                impedance(k, stance_reference(stance_poses[k]))
    return SwingFootResult(acceleration, tau, sigma)


class SwingFootTask(LeafSystem):
    """Swing-foot task: the TSID's ``sole_task_acceleration`` from (S1)/(S2).

    Input ports:
        kinematics: abstract `TaskKinematics` (its `load_share` says which sole swings).
        swing_foot_reference: `SWING_REFERENCE_SIZE`, the swinging sole's planned trajectory.
        contact_state (optional): abstract `ContactState`; its ``released`` soles (C3) swing
            towards their stance poses. Unconnected: `DOUBLE_SUPPORT` (none released). Used with
            ``stance_hold`` only.
    Output ports:
        sole_task_acceleration: 12, ``[a^d; alpha^d]`` per sole (`WRENCH_ORDER` rows), zero for
            the soles in contact.
        swing_joint_torque: n, (S3)'s ``tau_sw`` (N m); in double support (S5)'s hold of the
            lighter sole (zero once both carry ``hold_below_share`` or more); with
            ``stance_hold`` (S6)'s of the other soles in contact.
        sole_sliding_sigma: 12, each swinging sole's sliding variable (S4), zero for the soles
            in contact (m/s and rad/s): the compensator's error for the swinging leg.

    With ``stance_hold`` the block has discrete state, updated every ``period_s`` (required
    then): each sole's ``(x, y, z, yaw)`` where the soles came to their full shares, and whether
    both had them at the last tick.
    """

    def __init__(self, num_joints: int, config: SwingFootConfig | None = None, period_s: float | None = None):
        super().__init__()
        self._config = config if config is not None else SwingFootConfig()
        self._config.validate()
        self._config.require_resolved()
        self._kinematics = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        self._reference = self.DeclareVectorInputPort("swing_foot_reference", SWING_REFERENCE_SIZE)
        self._contact = self.DeclareAbstractInputPort("contact_state", AbstractValue.Make(DOUBLE_SUPPORT))
        model = AbstractValue.Make(SwingFootResult(np.zeros(6 * NUM_SOLES), np.zeros(num_joints), np.zeros(6 * NUM_SOLES)))
        prerequisites = {self._kinematics.ticket(), self._reference.ticket(), self._contact.ticket()}
        self._stance = None
        if self._config.stance_hold:
            if period_s is None or not period_s > 0.0:
                raise ValueError("SwingFootTask: stance_hold needs the controller's period_s (> 0)")
            # Per sole (x, y, z, yaw) where the soles came to their full shares, then "both at full
            # share at the last tick" (NaN before the first tick).
            self._stance = self.DeclareDiscreteState(np.full(4 * NUM_SOLES + 1, np.nan))
            # From the tick at t = 0 on (the estimator's first estimate is in by then).
            self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._capture_stance)
            prerequisites.add(self.xd_ticket())
        result = self.DeclareCacheEntry(
            "swing-foot task", ValueProducer(allocate=model.Clone, calc=self._calc_result),
            prerequisites_of_calc=prerequisites)
        declare_field_outputs(self, result, (
            ("sole_task_acceleration", 6 * NUM_SOLES, "acceleration"),
            ("swing_joint_torque", num_joints, "joint_torque"),
            ("sole_sliding_sigma", 6 * NUM_SOLES, "sigma"),
        ))

    def stance_poses(self, context) -> np.ndarray | None:
        """(S6): each sole's ``(x, y, z, yaw)`` where the soles came to their full shares
        ((NUM_SOLES, 4); NaN before), or None without ``stance_hold``."""
        if self._stance is None:
            return None
        return context.get_discrete_state(self._stance).get_value()[:4 * NUM_SOLES].reshape(NUM_SOLES, 4)

    def _released_soles(self, context) -> np.ndarray:
        """(C3): which soles the schedule released (bool, NUM_SOLES; none if unconnected)."""
        return read_contact_state(self._contact, context).released

    def _capture_stance(self, context, discrete_state) -> None:
        kin = self._kinematics.Eval(context)
        state = context.get_discrete_state(self._stance).get_value().copy()
        # A released sole (C3) is still standing: its release is no new stance to capture.
        full = bool(np.all((kin.load_share >= 1.0) | self._released_soles(context)))
        if full and not state[4 * NUM_SOLES] > 0.5:  # the first tick, or both have come to full shares
            for k in range(NUM_SOLES):
                state[4 * k:4 * k + 4] = pose_xyz_yaw(kin.sole_positions_m[k], kin.sole_rotations[k])
        state[4 * NUM_SOLES] = float(full)
        discrete_state.set_value(self._stance, state)

    def _calc_result(self, context, value: AbstractValue) -> None:
        value.set_value(swing_foot_task(self._kinematics.Eval(context), self._reference.Eval(context), self._config,
                                        self.stance_poses(context), self._released_soles(context)))
