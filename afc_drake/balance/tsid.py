"""The TSID block of Fig. 2: joint torques that realise desired contact wrenches, Eq. (2).

Complete force control (Sec. II-B): eliminating the base acceleration from the base rows of the
floating-base dynamics (1a) and imposing the fixed-contact constraint (1b) gives the joint torque
`tau^d` that makes the contact wrenches equal `F^d` (Eq. (2a)) together with the joint
accelerations this implies (Eq. (2b)). The stacked wrench order is `com_kinematics.WRENCH_ORDER`
(``[force; torque]`` per sole, world frame, moment about the sole origin).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from afc_drake.jit import floats, kernel
from afc_drake.kinematics.com_kinematics import NUM_BASE_VELOCITIES, TaskKinematics
from afc_drake.kinematics.contact_state import NUM_SOLES
from afc_drake.numerics.small_linalg import min_norm_solution_kernel


@dataclass
class TsidConfig:
    """Tunables of `TsidTorqueSolver`."""

    #: Diagonal joint damping D of Eq. (2a) (one value for all joints), N m s/rad.
    damping_nms_per_rad: float = 1.0
    #: Null-space joint acceleration qddot_j0 of Eq. (2b), rad/s^2; empty = zero. It only acts
    #: where `J_c S_bar` is rank deficient (not in the biped's double support).
    qddot_j0_rps2: list[float] = field(default_factory=list)

    def validate(self, num_joints: int) -> None:
        if not self.damping_nms_per_rad >= 0.0:
            raise ValueError(
                f"tsid.damping_nms_per_rad must be >= 0, got {self.damping_nms_per_rad}"
            )
        if len(self.qddot_j0_rps2) not in (0, num_joints):
            raise ValueError(
                f"tsid.qddot_j0_rps2 must be empty or have {num_joints} elements, "
                f"got {len(self.qddot_j0_rps2)}"
            )


@dataclass(frozen=True)
class TsidSolution:
    """Joint torque of Eq. (2a) and the accelerations of Eq. (2b) and the base rows of (1a)."""

    tau: np.ndarray  # (n,) tau^d, N m
    qddot_j: np.ndarray  # (n,) qddot_j^d, rad/s^2
    vdot_base: np.ndarray  # (6,) base acceleration [wdot; vdot] implied, world


def solve_tsid(
    M: np.ndarray,
    h: np.ndarray,
    Jc: np.ndarray,
    Jcdot_v: np.ndarray,
    F_d: np.ndarray,
    qdot_j: np.ndarray,
    D,
    n_base: int = NUM_BASE_VELOCITIES,
    qddot_j0: np.ndarray | None = None,
    tau_ext: np.ndarray | None = None,
) -> TsidSolution:
    """Eq. (2a)/(2b) with the implied base acceleration.

    Args:
        M: mass matrix (nv x nv); h: `C v - tau_g` (nv); Jc: stacked contact Jacobians (k x nv);
        Jcdot_v: `Jdot_c v` (k); F_d: desired contact wrenches on the robot (k), rows matching Jc;
        qdot_j: joint velocities (n); D: joint damping, scalar or (n,) diagonal, N m s/rad;
        n_base: number of base velocities (leading entries of v); qddot_j0: null-space joint
        acceleration of Eq. (2b) (n), zero if None; tau_ext: a known generalized force (nv) on
        the robot besides the contact wrenches (an estimated push, `momentum_observer`), zero if
        None. It extends (1a) to ``M vdot + h - J_c^T F - tau_ext = S^T tau``, so everywhere in
        Eq. (2) `h` becomes ``h - tau_ext``: the torque then still makes the contact wrenches
        `F^d` while the push acts.

    Every `M_b^-1` product comes from one solve with the stacked right-hand sides
    ``[M_bj, h_b, J_cb^T F_d]``; `(J_c S_bar)^#` from `small_linalg.min_norm_solution` (no SVD when `J_c S_bar`
    has full rank).
    """
    n = M.shape[0] - n_base
    tau, qddot_j, vdot_base = solve_tsid_kernel(
        floats(M), floats(h), floats(Jc), floats(Jcdot_v), floats(F_d), floats(qdot_j),
        np.broadcast_to(floats(D), (n,)).copy(), n_base,
        np.zeros(n) if qddot_j0 is None else floats(qddot_j0),
        np.zeros(M.shape[0]) if tau_ext is None else floats(tau_ext),
    )
    return TsidSolution(tau=tau, qddot_j=qddot_j, vdot_base=vdot_base)


@kernel
def solve_tsid_kernel(M, h, Jc, Jcdot_v, F_d, qdot_j, D, n_base, qddot_j0, tau_ext):
    """`solve_tsid` on arrays (``D`` per joint, ``qddot_j0`` and ``tau_ext`` zeros for none):
    ``(tau, qddot_j, vdot_base)``."""
    M_b, M_bj, M_j = M[:n_base, :n_base], M[:n_base, n_base:], M[n_base:, n_base:]
    h = h - tau_ext
    h_b, h_j = h[:n_base], h[n_base:]
    J_cb, J_cj = Jc[:, :n_base].copy(), Jc[:, n_base:].copy()
    n = M.shape[0] - n_base
    rhs = np.empty((n_base, n + 2))
    rhs[:, :n] = M_bj
    rhs[:, n] = h_b
    rhs[:, n + 1] = J_cb.T @ F_d
    sol = np.linalg.solve(M_b, rhs)
    Mb_inv_Mbj, Mb_inv_hb, Mb_inv_JF = sol[:, :n].copy(), sol[:, n].copy(), sol[:, n + 1].copy()
    M_bj_T = M_bj.T.copy()
    JcS = J_cj - J_cb @ Mb_inv_Mbj  # J_c S_bar
    N_inv = M_j - M_bj_T @ Mb_inv_Mbj  # N_j^{-1}, Schur complement
    Sbar_h = h_j - M_bj_T @ Mb_inv_hb  # S_bar^T h
    # Eq. (2b): qddot_j = (J_c S_bar)^# (J_cb M_b^-1 (h_b - J_cb^T F) - Jdot_c v) + null space.
    qddot_j = min_norm_solution_kernel(JcS, J_cb @ (Mb_inv_hb - Mb_inv_JF) - Jcdot_v, qddot_j0)
    # Eq. (2a)
    tau = -JcS.T @ F_d + N_inv @ qddot_j + Sbar_h - D * qdot_j
    # Base rows of (1a): vdot_b = M_b^{-1} (J_cb^T F - h_b - M_bj qddot_j).
    vdot_base = Mb_inv_JF - Mb_inv_hb - Mb_inv_Mbj @ qddot_j
    return tau, qddot_j, vdot_base


def tsid_torque(M, h, Jc, Jcdot_v, F_d, qdot_j, D, n_base=NUM_BASE_VELOCITIES, qddot_j0=None,
                tau_ext=None):
    """Joint torque `tau^d` of Eq. (2a) (with (2b)); see `solve_tsid` for the arguments."""
    return solve_tsid(M, h, Jc, Jcdot_v, F_d, qdot_j, D, n_base, qddot_j0, tau_ext).tau


def swing_sole_rows(F_d, Jcdot_v, sole_task_acceleration, load_share):
    """``(F^d, Jdot_c v - a^d)`` for `solve_tsid` with the swinging soles (``load_share`` 0) as
    acceleration tasks: their wrench rows zero and their constraint rows ``J vdot = a^d - Jdot v``;
    the soles in contact keep their rows (``J vdot = -Jdot v``, the requested wrench)."""
    F_d = np.array(F_d, dtype=float)
    Jcdot_v = np.array(Jcdot_v, dtype=float)
    for k in range(NUM_SOLES):
        if load_share[k] <= 0.0:
            rows = slice(6 * k, 6 * k + 6)
            F_d[rows] = 0.0
            Jcdot_v[rows] -= sole_task_acceleration[rows]
    return F_d, Jcdot_v


class TsidTorqueSolver(LeafSystem):
    """TSID block of Fig. 2, Eq. (2a)/(2b).

    Input ports:
        kinematics: abstract `TaskKinematics` (from `CenterOfMassKinematics`).
        desired_wrenches: 12, `F^d` in `WRENCH_ORDER` per sole (left, right), world frame.
        external_generalized_force (optional): 6 + n, a known generalized force on the robot
            besides the soles (`solve_tsid`'s ``tau_ext``; the disturbance observer's estimate).
            Unconnected: zero, the paper's Eq. (2).
        sole_task_acceleration (optional): 12, the desired spatial acceleration of each sole
            that swings (``kinematics.load_share`` 0), ``[a; alpha]`` per sole, world, m/s^2 and
            rad/s^2 (a swing-foot task, `swing_foot`). A swinging sole is one more row block of
            the constraint of Eq. (2b), ``J_c vdot + Jdot_c v = a^d``, with ``F^d = 0``: the
            torque then moves it as asked while the stance sole stays fixed. Rows of soles in
            contact are ignored (their acceleration is zero). Unconnected: zero.
    Output ports:
        joint_torque: n, `tau^d` in the order of the model's joints, N m.
    """

    def __init__(self, num_joints: int, config: TsidConfig | None = None):
        super().__init__()
        self._config = config if config is not None else TsidConfig()
        self._config.validate(num_joints)
        self._qddot_j0 = (
            np.asarray(self._config.qddot_j0_rps2, dtype=float)
            if self._config.qddot_j0_rps2
            else None
        )
        self._kinematics_port = self.DeclareAbstractInputPort(
            "kinematics", AbstractValue.Make(None)
        )
        self._wrench_port = self.DeclareVectorInputPort("desired_wrenches", 6 * NUM_SOLES)
        self._external_port = self.DeclareVectorInputPort(
            "external_generalized_force", NUM_BASE_VELOCITIES + num_joints
        )
        self._sole_task_port = self.DeclareVectorInputPort("sole_task_acceleration", 6 * NUM_SOLES)
        self.DeclareVectorOutputPort(
            "joint_torque",
            num_joints,
            self._calc_torque,
            prerequisites_of_calc={
                self.input_port_ticket(p.get_index())
                for p in (self._kinematics_port, self._wrench_port, self._external_port, self._sole_task_port)
            },
        )
        self._num_joints = num_joints
        # The kernel's arguments that do not change (`solve_tsid` converts them per call).
        nv = NUM_BASE_VELOCITIES + num_joints
        self._damping = np.full(num_joints, float(self._config.damping_nms_per_rad))
        self._null_space_qddot = np.zeros(num_joints) if self._qddot_j0 is None else self._qddot_j0
        self._no_external = np.zeros(nv)
        # Compile (or load from the cache) the kernel now, not in the first tick.
        Jc = np.hstack([np.eye(6 * NUM_SOLES, NUM_BASE_VELOCITIES), np.eye(6 * NUM_SOLES, num_joints)])
        solve_tsid_kernel(np.eye(nv), np.zeros(nv), Jc, np.zeros(6 * NUM_SOLES),
                          np.zeros(6 * NUM_SOLES), np.zeros(num_joints), self._damping,
                          NUM_BASE_VELOCITIES, self._null_space_qddot, self._no_external)

    def _calc_torque(self, context, output: BasicVector) -> None:
        kin: TaskKinematics = self._kinematics_port.Eval(context)
        if kin.num_joints != self._num_joints:
            raise ValueError(
                f"TsidTorqueSolver: kinematics has {kin.num_joints} joints, expected "
                f"{self._num_joints}"
            )
        tau_ext = (
            self._external_port.Eval(context)
            if self._external_port.HasValue(context)
            else self._no_external
        )
        F_d, Jcdot_v = self._wrench_port.Eval(context), kin.Jcdot_v
        if self._sole_task_port.HasValue(context):
            F_d, Jcdot_v = swing_sole_rows(F_d, Jcdot_v, self._sole_task_port.Eval(context), kin.load_share)
        tau, _, _ = solve_tsid_kernel(
            kin.M, kin.h, kin.J_c, Jcdot_v, F_d, kin.qdot_j,
            self._damping, NUM_BASE_VELOCITIES, self._null_space_qddot, tau_ext,
        )
        output.SetFromVector(tau)
