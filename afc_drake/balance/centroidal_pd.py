"""The centroidal PD block of Fig. 2: desired momentum rate and its distribution to the soles.

Centroidal momentum control (Sec. II-C): a PD law on the CoM and the base orientation gives the
desired rate of centroidal momentum `e^d` (Eq. (6), plus the feed-forward `m rddot_C^d`); the
contact wrench map `X` of Eq. (4)/(5) turns the stacked sole wrenches into the wrench about the
CoM, and the sole wrenches are chosen so that `X F = e^d - F_g`, either

- ``pseudoinverse``: the paper's minimum-norm `F = X^# (e^d - F_g)`, Eq. (7), which ignores the
  contact limits, or
- ``qp``: the wrench closest to `e^d - F_g` in a weighted norm that keeps every sole's normal force
  above a minimum, inside a linearised friction pyramid and its centre of pressure (CoP) inside
  the sole rectangle with a margin (docs/equations.md, note under (7)), or (``cop_region: corners``)
  every sole corner loaded in the rigid-sole, four-corner contact model (`corner_forces`).

Stacked wrench order: `com_kinematics.WRENCH_ORDER` (``[force; torque]`` per sole, world frame,
moment about the sole origin; left, right). The block also outputs the scaled sliding variable
`sigma` of Eq. (13) ("Scaling") for the friction compensator.
"""

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)
from pydrake.systems.framework import LeafSystem, ValueProducer

from afc_drake.jit import floats, kernel
from afc_drake.kinematics.com_kinematics import NUM_SOLES, TaskKinematics
from afc_drake.numerics.constants import GRAVITY_W
from afc_drake.systems.ports import declare_field_outputs

#: Gravity, world frame, m/s^2 (Eq. (5)).

DISTRIBUTIONS = ("pseudoinverse", "qp")
QP_SOLVERS = ("osqp", "clarabel")
COP_REGIONS = ("rectangle", "corners")


@dataclass
class CentroidalPdConfig:
    """Gains of Eq. (6) and the limits of the wrench distribution (prototype values)."""

    #: CoM stiffness K_PC, N/m (m w^2 for w = 15 rad/s, m = 86 kg).
    kp_com_n_per_m: float = 19350.0
    #: CoM damping K_DC, N s/m (2 zeta m w, zeta = 0.9).
    kd_com_ns_per_m: float = 2322.0
    #: K_PC along the world x and y axes, N/m (K_PC = diag(kp_h, kp_h, kp) of Eq. (6), whose gains
    #: are 3 x 3 matrices); empty (None): ``kp_com_n_per_m``. A softer horizontal CoM is an
    #: admittance of the centroidal task: under a lateral push the CoM gives way and comes back,
    #: so the soles need less lateral force, and hence less roll moment about the CoM (Eq. (5)),
    #: than a stiff CoM demands (`com_gains`). The vertical gain, the squat's, is unchanged.
    kp_com_horizontal_n_per_m: Optional[float] = None
    #: K_DC along the world x and y axes, N s/m; empty (None): ``kd_com_ns_per_m``.
    kd_com_horizontal_ns_per_m: Optional[float] = None
    #: Base-orientation stiffness K_PO, N m/rad.
    kp_orientation_nm_per_rad: float = 1000.0
    #: Base-orientation damping K_DO, N m s/rad.
    kd_orientation_nms_per_rad: float = 200.0
    #: ``pseudoinverse`` (Eq. (7)) or ``qp`` (contact-constrained).
    distribution: str = "pseudoinverse"
    #: QP only: minimum normal force of each sole, N.
    min_normal_force_n: float = 10.0
    #: QP only: friction coefficient of the linearised pyramid |f_t,i| <= mu f_n (per axis).
    friction_coefficient: float = 0.5
    #: QP only: the CoP stays this far inside each edge of the sole rectangle, m.
    cop_margin_m: float = 0.01
    #: QP only: how the centre of pressure (CoP) is limited. ``rectangle``: inside the sole
    #: rectangle shrunk by ``cop_margin_m``, the classical support-polygon limit. ``corners``:
    #: every corner of the sole carries at least ``min_corner_force_n`` in the contact model the
    #: simulation uses, a rigid sole on four equal corner springs (`corner_forces`); with a zero
    #: minimum that is the CoP inside the rhombus of the rectangle's edge midpoints. Outside it,
    #: although the CoP is still in the sole, one corner's force is negative: it lifts and the
    #: sole starts to roll.
    cop_region: str = "rectangle"
    #: QP with ``cop_region: corners`` only: the least normal force of every sole corner, N.
    min_corner_force_n: float = 0.0
    #: QP only: |n_z| <= this x f_n (torsion about the sole normal), m; 0 disables the bound.
    torsion_coefficient_m: float = 0.0
    #: QP only: weights of the residual rows [Pdot (3); Ldot (3)] of ||X F - (e^d - F_g)||^2.
    wrench_weights: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    #: QP only: weight of the internal wrench ||z||^2 (relative to the residual weights); picks
    #: the least-norm split among those that deliver the same wrench (`ContactWrenchQp`). When a
    #: limit binds it is also the price of the internal wrench against the shortfall: 1e-5 lets
    #: the split sit on the unloaded sole's friction and corner bounds, 0.01 (the push settings)
    #: stops short of them and leaves part of the moment undelivered (docs/equations.md, (7)).
    regularization: float = 1e-5
    #: QP only: ``clarabel`` (interior point: ~1 ms per solve here, steady) or ``osqp``.
    qp_solver: str = "clarabel"
    #: QP only: absolute and relative tolerance of the solver.
    qp_tolerance: float = 1e-9

    def validate(self) -> None:
        for name in (
            "kp_com_n_per_m",
            "kd_com_ns_per_m",
            "kp_orientation_nm_per_rad",
            "kd_orientation_nms_per_rad",
            "friction_coefficient",
            "regularization",
            "qp_tolerance",
        ):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"centroidal_pd.{name} must be > 0, got {getattr(self, name)}")
        for name in ("kp_com_horizontal_n_per_m", "kd_com_horizontal_ns_per_m"):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ValueError(f"centroidal_pd.{name} must be > 0 (or empty), got {value}")
        for name in ("min_normal_force_n", "cop_margin_m", "torsion_coefficient_m", "min_corner_force_n"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"centroidal_pd.{name} must be >= 0, got {getattr(self, name)}")
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(
                f"centroidal_pd.distribution must be one of {DISTRIBUTIONS}, "
                f"got '{self.distribution}'"
            )
        if self.cop_region not in COP_REGIONS:
            raise ValueError(
                f"centroidal_pd.cop_region must be one of {COP_REGIONS}, got '{self.cop_region}'"
            )
        if self.qp_solver not in QP_SOLVERS:
            raise ValueError(
                f"centroidal_pd.qp_solver must be one of {QP_SOLVERS}, got '{self.qp_solver}'"
            )
        if len(self.wrench_weights) != 6 or not all(w > 0.0 for w in self.wrench_weights):
            raise ValueError(
                "centroidal_pd.wrench_weights must be 6 positive numbers, "
                f"got {self.wrench_weights}"
            )

    def validate_for_soles(self, sole_rectangles_m) -> None:
        """`validate`, and the CoP margin against the robot's sole rectangles (2 x 4, m)."""
        self.validate()
        rect = np.asarray(sole_rectangles_m, dtype=float)
        if rect.shape != (NUM_SOLES, 4):
            raise ValueError(f"sole rectangles must be {NUM_SOLES} x 4 (x_min, x_max, y_min, y_max), got {rect.shape}")
        half = 0.5 * min(float(np.min(rect[:, 1] - rect[:, 0])), float(np.min(rect[:, 3] - rect[:, 2])))
        if not self.cop_margin_m < half:
            raise ValueError(
                f"centroidal_pd.cop_margin_m must be < {half} (half the robot's sole), got {self.cop_margin_m}"
            )


@kernel
def wrench_map(sole_positions_m, com_position_m):
    """Contact wrench map X (6 x 6k) of Eq. (4)/(5): stacked sole wrenches -> wrench about the CoM.

    Block k is ``[[I, 0], [skew(r_Sk), I]]``, ``r_Sk = p_Sk - r_C``, for ``[f_k; n_k]`` with
    `n_k` the moment about the sole origin `p_Sk` (float arrays: k x 3 and 3).
    """
    k = sole_positions_m.shape[0]
    X = np.zeros((6, 6 * k))
    for i in range(k):
        c = 6 * i
        rx = sole_positions_m[i, 0] - com_position_m[0]
        ry = sole_positions_m[i, 1] - com_position_m[1]
        rz = sole_positions_m[i, 2] - com_position_m[2]
        for j in range(6):
            X[j, c + j] = 1.0
        # skew(r) in rows 3:6, columns c:c+3.
        X[3, c + 1], X[3, c + 2] = -rz, ry
        X[4, c], X[4, c + 2] = rz, -rx
        X[5, c], X[5, c + 1] = -ry, rx
    return X


@kernel
def gravity_wrench(mass_kg):
    """F_g = [m g; 0] of Eq. (5), gravity about the CoM."""
    F_g = np.zeros(6)
    F_g[0:3] = mass_kg * GRAVITY_W
    return F_g


@kernel
def quaternion_multiply(a, b):
    """Hamilton product of quaternions [w, x, y, z] (float arrays)."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    # [aw bw - av . bv; aw bv + bw av + av x bv], written out.
    return np.array(
        [
            aw * bw - (ax * bx + ay * by + az * bz),
            aw * bx + bw * ax + (ay * bz - az * by),
            aw * by + bw * ay + (az * bx - ax * bz),
            aw * bz + bw * az + (ax * by - ay * bx),
        ]
    )


@kernel
def orientation_error(q_wxyz, q_d_wxyz):
    """(eta, eps) of `Q_e = Q * Q_d^{-1}` (actual relative to desired, world frame), Eq. (6).

    The sign of the quaternion is chosen with eta >= 0 (the short way round). Float arrays.
    """
    n = math.sqrt(np.sum(q_wxyz * q_wxyz))
    nd = math.sqrt(np.sum(q_d_wxyz * q_d_wxyz))
    q_d_inverse = np.array([q_d_wxyz[0], -q_d_wxyz[1], -q_d_wxyz[2], -q_d_wxyz[3]]) / nd
    q_e = quaternion_multiply(q_wxyz / n, q_d_inverse)
    if q_e[0] < 0.0:
        q_e = -q_e
    return q_e[0], q_e[1:].copy()


def com_gains(config: CentroidalPdConfig) -> tuple[np.ndarray, np.ndarray]:
    """Diagonals of K_PC (N/m) and K_DC (N s/m) of Eq. (6), world (x, y, z).

    ``kp_com_n_per_m``/``kd_com_ns_per_m`` on every axis, the horizontal ones replaced by
    ``kp_com_horizontal_n_per_m``/``kd_com_horizontal_ns_per_m`` where given.
    """
    kp = np.full(3, config.kp_com_n_per_m)
    kd = np.full(3, config.kd_com_ns_per_m)
    if config.kp_com_horizontal_n_per_m is not None:
        kp[0:2] = config.kp_com_horizontal_n_per_m
    if config.kd_com_horizontal_ns_per_m is not None:
        kd[0:2] = config.kd_com_horizontal_ns_per_m
    return kp, kd


@dataclass(frozen=True)
class TaskError:
    """The task-space error at one tick: `e^d` of Eq. (6) and `sigma` of Eq. (13)."""

    e_d: np.ndarray  # (6,) desired centroidal momentum rate [Pdot; Ldot], N and N m
    sigma: np.ndarray  # (6,) scaled sliding variable, m/s and rad/s, actual minus desired


def centroidal_pd(
    config: CentroidalPdConfig,
    kin: TaskKinematics,
    com_reference: np.ndarray,
    orientation_reference: np.ndarray,
) -> TaskError:
    """Eq. (6) with feed-forward `m rddot_C^d`, and the scaled sliding variable of Eq. (13).

    ``e^d = [m rddot_d - K_PC (r - r_d) - K_DC (rdot - rdot_d);
             -2 (eta I + skew(eps)) K_PO eps - K_DO (w - w_d)]`` with `Q_e = Q Q_d^{-1}`;
    ``sigma = [(rdot - rdot_d) + K_PC/K_DC (r - r_d); (w - w_d) + K_PO/K_DO 2 eta eps]``.
    K_PC and K_DC are diagonal (`com_gains`: optionally softer horizontally), so ``K_DC^{-1}
    K_PC`` of Eq. (13) is their ratio per axis.

    Args:
        com_reference: 9, CoM position, velocity, acceleration (world), m, m/s, m/s^2.
        orientation_reference: 7, base quaternion [w x y z] and angular velocity (world), rad/s.
    """
    kp_com, kd_com = com_gains(config)
    e_d, sigma = task_error(
        kin.com_position_m, kin.com_velocity_mps, kin.base_quaternion_wxyz,
        kin.base_angular_velocity_rps, float(kin.mass_kg), floats(com_reference),
        floats(orientation_reference), kp_com, kd_com, config.kp_orientation_nm_per_rad,
        config.kd_orientation_nms_per_rad,
    )
    return TaskError(e_d=e_d, sigma=sigma)


@kernel
def task_error(com_position_m, com_velocity_mps, base_quaternion_wxyz, base_angular_velocity_rps,
               mass_kg, com_reference, orientation_reference, kp_com, kd_com, kp_orientation,
               kd_orientation):
    """`centroidal_pd` on plain arrays (the gains as `com_gains` gives them): ``(e_d, sigma)``."""
    r_err = com_position_m - com_reference[0:3]
    v_err = com_velocity_mps - com_reference[3:6]
    eta, eps = orientation_error(base_quaternion_wxyz, orientation_reference[0:4].copy())
    w_err = base_angular_velocity_rps - orientation_reference[4:7]
    e_d = np.empty(6)
    e_d[0:3] = mass_kg * com_reference[6:9] - kp_com * r_err - kd_com * v_err
    # -2 (eta I + skew(eps)) K_PO eps = -2 K_PO eta eps: skew(eps) eps = eps x eps = 0.
    e_d[3:6] = (-2.0 * kp_orientation * eta) * eps - kd_orientation * w_err
    sigma = np.empty(6)
    sigma[0:3] = v_err + (kp_com / kd_com) * r_err
    sigma[3:6] = w_err + (kp_orientation / kd_orientation) * 2.0 * eta * eps
    return e_d, sigma


@kernel
def orientation_pd_acceleration(base_quaternion_wxyz, base_angular_velocity_rps, orientation_reference, kp, kd):
    """The base's angular acceleration ``-2 K_p eta eps - K_d (w - w_d)`` (rad/s^2; gains 1/s^2,
    1/s), the orientation rows of Eq. (6) as an acceleration."""
    eta, eps = orientation_error(base_quaternion_wxyz, orientation_reference[0:4].copy())
    return (-2.0 * kp * eta) * eps - kd * (base_angular_velocity_rps - orientation_reference[4:7])


@kernel
def task_space_wrench(M, h, J_c, Jcdot_v, J_com, com_bias_acceleration, in_contact, sole_task_acceleration,
                      com_acceleration, base_angular_acceleration, X):
    """The wrench about the CoM (``[f; n]``, world, paper order) that gives the robot the task
    accelerations, for walking: the centroidal moment that the pelvis and the swinging leg need
    together (Eq. (6)'s rigid-body moment would leave the swinging leg's momentum to the pelvis).

    The generalized acceleration is the one that meets every task at once (square in single and
    in double support: 6 rows per sole, 3 of the CoM, 3 of the base's angular acceleration):

        J_S vdot = -Jdot_S v (in contact) or a_S^d - Jdot_S v (swinging),
        J_com vdot = com_acceleration - Jdot_com v,   vdot_base,angular = base_angular_acceleration,

    and the base rows of (1a), which hold no joint torque, give the soles' total wrench on the
    base, ``J_cb^T F = M_b. vdot + h_b``: ``F`` is its least-squares split over the soles in
    contact, and ``X F`` (``X``: `wrench_map`) the wrench about the CoM, the same for every split.
    """
    nv = M.shape[0]
    ns = in_contact.size
    A = np.zeros((6 * ns + 6, nv))
    b = np.zeros(6 * ns + 6)
    A[0:6 * ns] = J_c
    b[0:6 * ns] = -Jcdot_v
    for k in range(ns):
        if in_contact[k] <= 0.0:
            b[6 * k:6 * k + 6] += sole_task_acceleration[6 * k:6 * k + 6]
    A[6 * ns:6 * ns + 3] = J_com
    b[6 * ns:6 * ns + 3] = com_acceleration - com_bias_acceleration
    for i in range(3):
        A[6 * ns + 3 + i, i] = 1.0  # Drake's base twist starts with w_WB (world)
    b[6 * ns + 3:6 * ns + 6] = base_angular_acceleration
    vdot = np.linalg.lstsq(A, b)[0]
    base_force = M[0:6] @ vdot + h[0:6]
    J_cb = J_c[:, 0:6].copy()
    for k in range(ns):
        if in_contact[k] <= 0.0:
            J_cb[6 * k:6 * k + 6] = 0.0
    F = np.linalg.lstsq(J_cb.T.copy(), base_force)[0]
    return X @ F


@kernel
def distribute_pseudoinverse(X, wrench_about_com):
    """Minimum-norm sole wrenches `F = X^# (e^d - F_g)`, Eq. (7).

    X has full row rank whenever a sole is in contact, so ``X^# = X^T (X X^T)^{-1}``.
    """
    return X.T @ np.linalg.solve(X @ X.T, wrench_about_com)


@kernel
def load_weights(load):
    """The diagonal of ``Lambda`` (6 per sole) of `distribute_weighted`: each sole's load share."""
    weights = np.empty(6 * load.size)
    for k in range(load.size):
        weights[6 * k:6 * k + 6] = load[k]
    return weights


@kernel
def distribute_weighted(X, wrench_about_com, load):
    """Eq. (7) with the soles weighted by their load share ``load`` (NUM_SOLES, in [0, 1]):
    ``F = Lambda X^T (X Lambda X^T)^{-1} (e^d - F_g)``, the F of least ``F^T Lambda^-1 F`` that
    delivers the wrench, ``Lambda = diag(load)`` (6 rows per sole).

    With both shares 1 it is `distribute_pseudoinverse`; a sole at share 0 (swinging) carries
    nothing and the other delivers the whole wrench; in between (a weight transfer) the split
    moves continuously with the shares, so the delivered wrench stays ``X F = e^d - F_g``
    throughout and the unloading sole's wrench reaches zero exactly when its share does.
    """
    XL = X * load_weights(load)
    return XL.T @ np.linalg.solve(XL @ X.T, wrench_about_com)


def contact_constraint_rows(
    config: CentroidalPdConfig, sole_rectangles_m: np.ndarray, sole_rotations: np.ndarray, use_margin: bool = True,
    load=None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear contact limits ``A F <= b`` on the stacked world-frame sole wrenches.

    ``load`` (NUM_SOLES, in [0, 1]; None = 1): each sole's load share (`distribute_weighted`).
    A sole's minimum normal and corner forces scale with its share, so they vanish with it: an
    unloading sole is never asked for a force it is giving up.

    ``sole_rectangles_m``: (2, 4), each sole's (x_min, x_max, y_min, y_max) in its sole frame (the
    description's ``feet``).

    Per sole, in the sole frame (``f_S = R_WS^T f``, ``n_S = R_WS^T n`` about the sole origin,
    CoP ``(-n_y / f_z, n_x / f_z)``):
    unilateral ``f_z >= f_min``; friction ``|f_x|, |f_y| <= mu f_z``; CoP inside the rectangle
    shrunk by the margin (or, ``cop_region: corners``, every corner force of `corner_forces` at
    least ``min_corner_force_n``); torsion ``|n_z| <= c f_z`` if enabled. Returns ``(A, b, group)``, with
    `group` labelling each row 0 = unilateral, 1 = friction, 2 = CoP, 3 = torsion.
    """
    rows, rhs, groups = [], [], []
    for k in range(NUM_SOLES):
        A_local, b_local, g_local = sole_constraint_rows(config, sole_rectangles_m[k], use_margin)
        R_T = sole_rotations[k].T
        A = np.zeros((len(b_local), 6 * NUM_SOLES))
        A[:, 6 * k : 6 * k + 3] = A_local[:, 0:3] @ R_T
        A[:, 6 * k + 3 : 6 * k + 6] = A_local[:, 3:6] @ R_T
        rows.append(A)
        rhs.append(b_local if load is None else b_local * float(load[k]))
        groups.append(g_local)
    return np.vstack(rows), np.concatenate(rhs), np.concatenate(groups)


def sole_constraint_rows(
    config: CentroidalPdConfig, rectangle_m: np.ndarray, use_margin: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The limits of `contact_constraint_rows` for one sole of rectangle ``rectangle_m``
    (x_min, x_max, y_min, y_max) in its own frame, on ``[f_S (3); n_S (3)]``: ``(A_local, b, group)``."""
    mu = config.friction_coefficient
    m = config.cop_margin_m if use_margin else 0.0
    rectangle_m = np.asarray(rectangle_m, dtype=float)
    x_min, x_max, y_min, y_max = rectangle_m + np.array([m, -m, m, -m])
    rows = [
        ([0, 0, -1, 0, 0, 0], -config.min_normal_force_n, 0),
        ([1, 0, -mu, 0, 0, 0], 0.0, 1),
        ([-1, 0, -mu, 0, 0, 0], 0.0, 1),
        ([0, 1, -mu, 0, 0, 0], 0.0, 1),
        ([0, -1, -mu, 0, 0, 0], 0.0, 1),
    ]
    if config.cop_region == "rectangle":
        rows += [
            ([0, 0, -x_max, 0, -1, 0], 0.0, 2),  # -n_y / f_z <= x_max
            ([0, 0, x_min, 0, 1, 0], 0.0, 2),  # -n_y / f_z >= x_min
            ([0, 0, -y_max, 1, 0, 0], 0.0, 2),  # n_x / f_z <= y_max
            ([0, 0, y_min, -1, 0, 0], 0.0, 2),  # n_x / f_z >= y_min
        ]
    else:
        # Corner i of the bare rectangle, (x_c + s_x a, y_c + s_y b), carries (`corner_forces`)
        # f_i = (f_z + s_x (-n_y - x_c f_z) / a + s_y (n_x - y_c f_z) / b) / 4 >= f_c (0 for
        # the margins): -f_i <= -f_c.
        x_lo, x_hi, y_lo, y_hi = rectangle_m
        x_c, a = 0.5 * (x_lo + x_hi), 0.5 * (x_hi - x_lo)
        y_c, b = 0.5 * (y_lo + y_hi), 0.5 * (y_hi - y_lo)
        f_c = config.min_corner_force_n if use_margin else 0.0
        for s_x in (-1.0, 1.0):
            for s_y in (-1.0, 1.0):
                f_z = -0.25 * (1.0 - s_x * x_c / a - s_y * y_c / b)
                rows.append(([0, 0, f_z, -0.25 * s_y / b, 0.25 * s_x / a, 0], -f_c, 2))
    if config.torsion_coefficient_m > 0.0:
        c = config.torsion_coefficient_m
        rows += [([0, 0, -c, 0, 0, 1], 0.0, 3), ([0, 0, -c, 0, 0, -1], 0.0, 3)]
    A, b, g = zip(*rows)
    return np.array(A, dtype=float), np.array(b), np.array(g)


def corner_forces(rectangle_m: np.ndarray, f_z_n: float, n_x_nm: float, n_y_nm: float) -> np.ndarray:
    """Normal forces (4, N) at the corners of a rigid sole on four equal linear springs.

    The simulated sole touches the ground at its four corners, ``(x_c +- a, y_c +- b)`` for the
    rectangle ``(x_min, x_max, y_min, y_max)`` (sole frame), each a point contact of the same
    stiffness. The sole is rigid, so the corner penetrations, and hence the forces, lie on a
    plane: ``f_i = c_0 + c_x dx_i + c_y dy_i``. Matching the sole's normal force ``f_z`` and its
    moments about the sole origin (CoP ``x_p = -n_y / f_z``, ``y_p = n_x / f_z``) gives
    ``f_i = f_z / 4 (1 + (x_p - x_c) dx_i / a^2 + (y_p - y_c) dy_i / b^2)``. All four are >= 0
    exactly when ``|x_p - x_c| / a + |y_p - y_c| / b <= 1``: the ``diamond`` CoP region.
    Corner order: as `RobotDescription.sole_corners` ((x_min, y_min), (x_min, y_max), (x_max, y_min),
    (x_max, y_max)).
    """
    x_min, x_max, y_min, y_max = (float(v) for v in rectangle_m)
    x_c, a = 0.5 * (x_min + x_max), 0.5 * (x_max - x_min)
    y_c, b = 0.5 * (y_min + y_max), 0.5 * (y_max - y_min)
    # f_z (x_p - x_c) = -n_y - x_c f_z; f_z (y_p - y_c) = n_x - y_c f_z.
    mx = (-n_y_nm - x_c * f_z_n) / a
    my = (n_x_nm - y_c * f_z_n) / b
    return np.array(
        [0.25 * (f_z_n + sx * mx + sy * my) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    )


def constraint_margins(
    config: CentroidalPdConfig, sole_rectangles_m: np.ndarray, sole_rotations: np.ndarray, F: np.ndarray
) -> np.ndarray:
    """Worst margins [unilateral (N), friction (N), CoP (N m; with ``cop_region: corners`` the
    weakest corner force of `corner_forces`, N)] of the wrenches ``F``.

    Each is ``min(b - A F)`` over its rows of `contact_constraint_rows`: the unilateral margin is
    against the configured minimum force, the friction margin against the pyramid, and the CoP
    margin against the bare sole rectangle (no margin; it is `f_z` times the CoP's distance to
    the nearest edge). Positive means the limit holds.
    """
    return margins_from_local_rows(*margin_rows(config, sole_rectangles_m), floats(sole_rotations), floats(F))


def margin_rows(config: CentroidalPdConfig, sole_rectangles_m: np.ndarray) -> tuple[np.ndarray, ...]:
    """The bare-rectangle limits of `sole_constraint_rows` of both soles, stacked for
    `margins_from_local_rows`: ``(A_force, A_moment, b, group)``, shapes (2, m, 3), (2, m, 3),
    (2, m), (2, m)."""
    rows = [sole_constraint_rows(config, sole_rectangles_m[k], use_margin=False) for k in range(NUM_SOLES)]
    return (
        np.array([A[:, 0:3] for A, _, _ in rows]),
        np.array([A[:, 3:6] for A, _, _ in rows]),
        np.array([b for _, b, _ in rows]),
        np.array([group for _, _, group in rows]),
    )


def margins_from_local_rows(A_force, A_moment, b, group, sole_rotations, F, load=None):
    """`constraint_margins` with the sole-frame rows precomputed by `margin_rows` (a block
    builds them once): per sole in contact, ``load b - A_f R_WS^T f - A_n R_WS^T n``, worst of
    groups 0-2 (``load``: the soles' shares, None = both 1; a swinging sole has no limits)."""
    return _margins_from_local_rows(A_force, A_moment, b, group, sole_rotations, F,
                                    np.ones(b.shape[0]) if load is None else floats(load))


@kernel
def _margins_from_local_rows(A_force, A_moment, b, group, sole_rotations, F, load):
    worst = np.full(3, np.inf)
    for k in range(b.shape[0]):
        if load[k] <= 0.0:
            continue
        R = sole_rotations[k]
        f_S = F[6 * k:6 * k + 3] @ R
        n_S = F[6 * k + 3:6 * k + 6] @ R
        slack = load[k] * b[k] - A_force[k] @ f_S - A_moment[k] @ n_S
        for i in range(slack.size):
            g = group[k, i]
            if g < 3 and slack[i] < worst[g]:
                worst[g] = slack[i]
    return worst


def centers_of_pressure(sole_rotations: np.ndarray, F: np.ndarray) -> np.ndarray:
    """CoP (x, y) of each sole in its sole frame, m (NaN where the normal force is not positive)."""
    cops = np.full((NUM_SOLES, 2), np.nan)
    for k in range(NUM_SOLES):
        f_S = sole_rotations[k].T @ F[6 * k : 6 * k + 3]
        n_S = sole_rotations[k].T @ F[6 * k + 3 : 6 * k + 6]
        if f_S[2] > 0.0:
            cops[k] = [-n_S[1] / f_S[2], n_S[0] / f_S[2]]
    return cops


class ContactWrenchQp:
    """The constrained distribution: a QP built once, its coefficients updated each solve.

    The sole wrenches are split as ``F = X^# w + N z``: `w` (6) is the wrench delivered about
    the CoM (``X F = w``) and `z` (6) the internal wrench, `N` an orthonormal basis of the null
    space of X (the feet squeezing or twisting against each other). The QP is
    ``min_{w, z} (w - w_d)^T W (w - w_d) + rho ||z||^2  s.t.  contact_constraint_rows(F)``,
    `w_d = e^d - F_g`. When no contact limit binds its solution is exactly Eq. (7)'s (w = w_d,
    z = 0); for a fixed delivered wrench, ``||z||`` is ``||F||`` less a constant, so the
    regularisation still picks the least-norm split. This form keeps the Hessian diagonal and
    constant, which a first-order solver such as OSQP converges on far better than
    ``||X F - w_d||^2 + rho ||F||^2`` (condition number ~1/rho).

    The decision variables are the *shortfall* ``dw = w - w_d`` and `z`, so the cost has no
    linear term and its optimum is 0 whenever the request is feasible. Written in `w`, the
    optimum is ``-w_d^T W w_d`` (~ -3e5 for a standing humanoid), and an interior-point solver's
    relative duality gap (1e-9 of that) let the delivered wrench miss the request by ~0.01 N.
    Only the constraint matrix and bound change each tick. A solver workspace: it holds no
    state between solves.
    """

    def __init__(self, config: CentroidalPdConfig, sole_rectangles_m: np.ndarray):
        self._config = config
        self._rectangles = np.asarray(sole_rectangles_m, dtype=float)
        self._W = np.diag(config.wrench_weights)
        self._prog = MathematicalProgram()
        self._w = self._prog.NewContinuousVariables(6, "dw")  # the shortfall w - w_d
        self._z = self._prog.NewContinuousVariables(6 * NUM_SOLES - 6, "z")
        hessian = 2.0 * np.diag(
            np.concatenate([config.wrench_weights, np.full(6, config.regularization)])
        )
        self._prog.AddQuadraticCost(
            hessian, np.zeros(12), np.concatenate([self._w, self._z]), is_convex=True
        )
        A, b, _ = contact_constraint_rows(config, self._rectangles, np.tile(np.eye(3), (NUM_SOLES, 1, 1)))
        self._constraint = self._prog.AddLinearConstraint(
            A, np.full(len(b), -np.inf), b, np.concatenate([self._w, self._z])
        )
        self._options = SolverOptions()
        if config.qp_solver == "osqp":
            self._solver = OsqpSolver()
            for key, value in (
                ("eps_abs", config.qp_tolerance),
                ("eps_rel", config.qp_tolerance),
                ("polishing", 1),
                ("verbose", 0),
            ):
                self._options.SetOption(self._solver.solver_id(), key, value)
        else:
            self._solver = ClarabelSolver()
            for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                self._options.SetOption(self._solver.solver_id(), key, config.qp_tolerance)

    def solve(
        self, X: np.ndarray, wrench_about_com: np.ndarray, sole_rotations: np.ndarray, load=None,
    ) -> tuple[np.ndarray, bool]:
        """Returns ``(F, success)``; on failure F is the (load-weighted) solution of Eq. (7).

        ``load`` (NUM_SOLES, in [0, 1]; None = both 1): the soles' load shares. The split is then
        ``F = L [(X L)^# w; N_L z]`` with ``L = Lambda^(1/2)`` and ``N_L`` the null space of
        ``X L``: a sole at share 0 carries nothing whatever ``w`` and ``z`` are, and its limits
        (all of them zero rows then) are dropped."""
        load = np.ones(NUM_SOLES) if load is None else floats(load)
        root = np.sqrt(load_weights(load))
        XL = X * root
        _, _, Vt = np.linalg.svd(XL)
        T = root[:, None] * np.hstack([np.linalg.pinv(XL), Vt[6:].T])  # F = T [w; z]
        A, ub, _ = contact_constraint_rows(self._config, self._rectangles, sole_rotations, load=load)
        per_sole = len(ub) // NUM_SOLES
        for k in range(NUM_SOLES):
            if load[k] <= 0.0:
                ub[k * per_sole:(k + 1) * per_sole] = np.inf
        least_norm = T[:, 0:6] @ wrench_about_com  # L (X L)^# w_d
        # A (L (X L)^# (w_d + dw) + L N_L z) <= ub
        self._constraint.evaluator().UpdateCoefficients(A @ T, np.full(len(ub), -np.inf), ub - A @ least_norm)
        result = self._solver.Solve(self._prog, None, self._options)
        if not result.is_success():
            return distribute_weighted(X, wrench_about_com, load), False
        return least_norm + T @ np.concatenate([result.GetSolution(self._w), result.GetSolution(self._z)]), True


def _warm_up_kernels(rows) -> None:
    """Compiles (or loads from the cache) the per-tick kernels, with the types of a tick."""
    rotations, zeros = np.tile(np.eye(3), (NUM_SOLES, 1, 1)), np.zeros(3)
    X = wrench_map(np.array([[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]]), zeros)
    F = distribute_pseudoinverse(X, gravity_wrench(1.0))
    distribute_weighted(X, gravity_wrench(1.0), np.ones(NUM_SOLES))
    margins_from_local_rows(*rows, rotations, F)
    task_error(zeros, zeros, np.array([1.0, 0, 0, 0]), zeros, 1.0, np.zeros(9),
               np.array([1.0, 0, 0, 0, 0, 0, 0]), np.ones(3), np.ones(3), 1.0, 1.0)


@dataclass(frozen=True)
class CentroidalPdResult:
    """Everything `CentroidalPd` outputs at one tick."""

    wrenches: np.ndarray  # (12,)
    e_d: np.ndarray  # (6,)
    sigma: np.ndarray  # (6,)
    margins: np.ndarray  # (3,)


class CentroidalPd(LeafSystem):
    """Centroidal PD block of Fig. 2: Eq. (6), the wrench map (4)/(5), the distribution (7).

    Input ports:
        kinematics: abstract `TaskKinematics`.
        com_reference: 9, CoM position, velocity, acceleration (world), m, m/s, m/s^2.
        orientation_reference (optional): 7, base quaternion [w x y z] and angular velocity
            (world, rad/s). Unconnected: hold the upright, initial-yaw orientation given at
            construction (`hold_orientation_wxyz`, default identity) at zero angular velocity.
        external_wrench (optional): 6, a known external wrench about the CoM besides the soles
            and gravity, ``[f; n]`` world (the disturbance observer's estimate). The soles then
            deliver the rest, ``X F = e^d - F_g - W_ext`` (Eq. (5) with one more term).
            Unconnected: zero.
    Output ports:
        desired_wrenches: 12, sole wrenches on the robot, `WRENCH_ORDER` per sole, N and N m.
        task_error: 6, `e^d` of Eq. (6), N and N m.
        sliding_sigma: 6, scaled sliding variable of Eq. (13), m/s and rad/s.
        constraint_status: 3, worst margins [unilateral N, friction N, CoP N m] of the
            distributed wrenches (`constraint_margins`; positive = limit holds).
    """

    def __init__(
        self,
        config: CentroidalPdConfig | None = None,
        *,
        sole_rectangles_m,
        hold_orientation_wxyz=(1.0, 0.0, 0.0, 0.0),
        base_angular_gains=None,
    ):
        super().__init__()
        #: Walking: (K_p 1/s^2, K_d 1/s) of the base's angular-acceleration task; None = Eq. (6).
        self._base_gains = None if base_angular_gains is None else tuple(float(g) for g in base_angular_gains)
        self._config = config if config is not None else CentroidalPdConfig()
        self._config.validate_for_soles(sole_rectangles_m)
        self._rectangles = np.asarray(sole_rectangles_m, dtype=float)
        self._hold = np.concatenate([np.asarray(hold_orientation_wxyz, dtype=float), np.zeros(3)])
        if self._hold.shape != (7,) or not np.linalg.norm(self._hold[0:4]) > 0.0:
            raise ValueError("hold_orientation_wxyz must be a non-zero quaternion [w, x, y, z]")
        self._qp = ContactWrenchQp(self._config, self._rectangles) if self._config.distribution == "qp" else None
        self._margin_rows = margin_rows(self._config, self._rectangles)
        self._kp_com, self._kd_com = com_gains(self._config)
        _warm_up_kernels(self._margin_rows)

        self._kinematics_port = self.DeclareAbstractInputPort(
            "kinematics", AbstractValue.Make(None)
        )
        self._com_ref_port = self.DeclareVectorInputPort("com_reference", 9)
        self._orientation_ref_port = self.DeclareVectorInputPort("orientation_reference", 7)
        self._external_port = self.DeclareVectorInputPort("external_wrench", 6)
        self._sole_task_port = self.DeclareVectorInputPort("sole_task_acceleration", 6 * NUM_SOLES)
        on_inputs = {
            self.input_port_ticket(p.get_index())
            for p in (
                self._kinematics_port,
                self._com_ref_port,
                self._orientation_ref_port,
                self._external_port,
                self._sole_task_port,
            )
        }
        model = AbstractValue.Make(
            CentroidalPdResult(np.zeros(12), np.zeros(6), np.zeros(6), np.zeros(3))
        )
        self._result_cache = self.DeclareCacheEntry(
            "centroidal PD result",
            ValueProducer(allocate=model.Clone, calc=self._calc_result),
            prerequisites_of_calc=on_inputs,
        )
        declare_field_outputs(self, self._result_cache, (
            ("desired_wrenches", 6 * NUM_SOLES, "wrenches"),
            ("task_error", 6, "e_d"),
            ("sliding_sigma", 6, "sigma"),
            ("constraint_status", 3, "margins"),
        ))

    def _calc_result(self, context, value: AbstractValue) -> None:
        kin: TaskKinematics = self._kinematics_port.Eval(context)
        orientation_ref = (
            self._orientation_ref_port.Eval(context)
            if self._orientation_ref_port.HasValue(context)
            else self._hold
        )
        c = self._config
        e_d, sigma = task_error(
            kin.com_position_m, kin.com_velocity_mps, kin.base_quaternion_wxyz,
            kin.base_angular_velocity_rps, kin.mass_kg, self._com_ref_port.Eval(context),
            orientation_ref, self._kp_com, self._kd_com, c.kp_orientation_nm_per_rad,
            c.kd_orientation_nms_per_rad,
        )
        X = wrench_map(kin.sole_positions_m, kin.com_position_m)
        if self._base_gains is None:
            target = e_d - gravity_wrench(kin.mass_kg)
        else:
            target = self._walking_target(context, kin, orientation_ref, X, e_d)
        if self._external_port.HasValue(context):
            target = target - self._external_port.Eval(context)
        load = kin.in_contact
        if self._qp is None:
            F = distribute_weighted(X, target, floats(load))
        else:
            F, _ = self._qp.solve(X, target, kin.sole_rotations, load)
        margins = margins_from_local_rows(*self._margin_rows, kin.sole_rotations, F, load)
        value.set_value(CentroidalPdResult(F, e_d, sigma, margins))

    def _walking_target(self, context, kin: TaskKinematics, orientation_ref, X, e_d) -> np.ndarray:
        """`task_space_wrench` for the CoM acceleration of Eq. (6) (``e^d_f / m``, gravity
        aside) and a base angular acceleration from the same orientation PD with the walking
        gains (1/s^2, 1/s)."""
        kp, kd = self._base_gains
        alpha = orientation_pd_acceleration(kin.base_quaternion_wxyz, kin.base_angular_velocity_rps,
                                            floats(orientation_ref), kp, kd)
        tasks = (self._sole_task_port.Eval(context) if self._sole_task_port.HasValue(context)
                 else np.zeros(6 * NUM_SOLES))
        return task_space_wrench(kin.M, kin.h, kin.J_c, kin.Jcdot_v, kin.J_com, kin.com_bias_acceleration,
                                 floats(kin.in_contact), floats(tasks), e_d[0:3] / kin.mass_kg, alpha, X)

