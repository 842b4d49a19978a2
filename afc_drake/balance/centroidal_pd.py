"""The centroidal PD block of Fig. 2: desired momentum rate and its distribution to the soles.

Centroidal momentum control (Sec. II-C): a PD law on the CoM and the base orientation gives the
desired rate of centroidal momentum `e^d` (Eq. (6), plus the feed-forward `m rddot_C^d`); the
contact wrench map `X` of Eq. (4)/(5) turns the stacked sole wrenches into the wrench about the
CoM, and the sole wrenches are chosen so that `X F = e^d - F_g`, either

- ``pseudoinverse``: the paper's minimum-norm `F = X^# (e^d - F_g)`, Eq. (7), which ignores the
  contact limits (`contact_wrenches.distribute_weighted`), or
- ``qp``: the wrench closest to `e^d - F_g` in a weighted norm that keeps every sole's normal force
  above a minimum, inside a linearised friction pyramid and its centre of pressure (CoP) inside
  the sole rectangle with a margin (docs/equations.md, note under (7)), or (``cop_region: corners``)
  every sole corner loaded in the rigid-sole, four-corner contact model
  (`contact_wrenches.corner_forces`; the QP: `wrench_qp.ContactWrenchQp`).

This module holds the PD law (`centroidal_pd`, `task_error`, the quaternion error of Eq. (6)) and
the `CentroidalPd` block; its settings are `centroidal_config.CentroidalPdConfig`, the wrench map,
distribution and contact limits are in `contact_wrenches`, walking's task wrench in `task_wrench`.

Stacked wrench order: `com_kinematics.WRENCH_ORDER` (``[force; torque]`` per sole, world frame,
moment about the sole origin; left, right). The block also outputs the scaled sliding variable
`sigma` of Eq. (13) ("Scaling") for the friction compensator.
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from afc_drake.balance.centroidal_config import CentroidalPdConfig
from afc_drake.balance.contact_wrenches import (
    distribute_pseudoinverse,
    distribute_weighted,
    gravity_wrench,
    margin_rows,
    margins_from_local_rows,
    wrench_map,
)
from afc_drake.balance.task_wrench import task_space_wrench
from afc_drake.balance.wrench_qp import ContactWrenchQp
from afc_drake.jit import floats, kernel
from afc_drake.kinematics.com_kinematics import TaskKinematics
from afc_drake.kinematics.contact_state import NUM_SOLES
from afc_drake.systems.ports import declare_field_outputs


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
        load = kin.load_share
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
                                 floats(kin.load_share), floats(tasks), e_d[0:3] / kin.mass_kg, alpha, X)
