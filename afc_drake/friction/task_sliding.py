"""The compensator's sliding variable from the task-space error, Eq. (13), double support.

``s = J_s_bar^# sigma + (I - J_s_bar^# J_s_bar) qdot_d``, with ``J_s_bar`` the joint-space task
Jacobian of the stacked CoM and base-orientation tasks with both soles fixed (docs/equations.md (13),
computed by `CenterOfMassKinematics`) and ``sigma`` the scaled task error of `CentroidalPd`
(velocity units, actual minus desired, no feed-forward). ``s`` is in rad/s, per joint, and has the
sign of "actual minus desired": the compensator's ``u ~ -sign(s)`` pushes against the error.
The null-space velocity ``qdot_d`` is zero here (no posture task).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from afc_drake.kinematics.com_kinematics import TaskKinematics
from afc_drake.numerics import small_linalg
from afc_drake.numerics.small_linalg import constrained_inverse_inertia, min_norm_solution_kernel


def joint_sliding_variable(J_s_bar: np.ndarray, sigma: np.ndarray, qdot_d: np.ndarray | None = None) -> np.ndarray:
    """Eq. (13): the task error ``sigma`` (6) mapped to the joints (n), plus a null-space term.

    ``J_s_bar`` (6 x 12) has full row rank away from kinematic singularities, so ``J_s_bar^#``
    is ``J^T (J J^T)^-1`` (a 6 x 6 solve; the SVD pseudoinverse only where it is rank deficient).
    """
    return small_linalg.min_norm_solution(J_s_bar, sigma, qdot_d)


def stacked_sliding_variable(J_s_bar, sigma, J_swing_bar, sole_sigma, load_share) -> np.ndarray:
    """Eq. (13) for a walk: the CoM and base rows stacked with each swinging sole's (S4)
    (`swing_foot`), ``s = [J_s_bar; J_S_bar]^# [sigma; sigma_S]``; in double support Eq. (13)."""
    rows = [J_s_bar]
    errors = [sigma]
    for k in range(len(load_share)):
        if load_share[k] <= 0.0:
            rows.append(J_swing_bar[6 * k:6 * k + 6])
            errors.append(sole_sigma[6 * k:6 * k + 6])
    if len(rows) == 1:
        return min_norm_solution_kernel(J_s_bar, sigma, np.zeros(J_s_bar.shape[1]))
    return min_norm_solution_kernel(np.vstack(rows), np.concatenate(errors), np.zeros(J_s_bar.shape[1]))


def joint_mobility(M: np.ndarray, J_c: np.ndarray, load_share: np.ndarray, n_base: int = 6) -> np.ndarray:
    """Each joint's velocity change per unit torque impulse at that joint alone, 1/(kg m^2)
    (rad/s per N m s), with the soles in contact (``load_share > 0``) held still:

    ``b_i = [M^-1 - M^-1 J^T (J M^-1 J^T)^-1 J M^-1]_ii`` over the joint rows (n), ``J`` the rows
    of `J_c` (12 x nv) of the soles in contact (none in contact: ``M^-1``). It is the inverse of
    the inertia the joint feels: large on a swinging foot's ankle (the foot alone), small on a
    stance leg (the whole body). `AdaptiveLuGreCompensator`'s implicit direction reads it.
    """
    M_inv = np.linalg.inv(M)
    rows = [r for k in range(len(load_share)) if load_share[k] > 0.0 for r in range(6 * k, 6 * k + 6)]
    mobility = constrained_inverse_inertia(M_inv, J_c[rows]) if rows else M_inv
    return np.diag(mobility)[n_base:].copy()


class TaskSlidingVariable(LeafSystem):
    """Inputs ``kinematics`` (TaskKinematics), ``sliding_sigma`` (6) and, walking,
    ``sole_sliding_sigma`` (12, optional: each swinging sole's (S4), `swing_foot.SwingFootTask`);
    outputs ``sliding_variable`` (n, rad/s) and ``joint_mobility`` (n, 1/(kg m^2): `joint_mobility`
    at the schedule's contacts, for the compensator's implicit direction)."""

    def __init__(self, num_joints: int):
        super().__init__()
        kin = self.DeclareAbstractInputPort("kinematics", AbstractValue.Make(None))
        sigma = self.DeclareVectorInputPort("sliding_sigma", 6)
        self._sole_sigma = self.DeclareVectorInputPort("sole_sliding_sigma", 12)
        self.DeclareVectorOutputPort(
            "sliding_variable", num_joints, self._calc,
            prerequisites_of_calc={kin.ticket(), sigma.ticket(), self._sole_sigma.ticket()}
        )
        self.DeclareVectorOutputPort("joint_mobility", num_joints, self._calc_mobility,
                                     prerequisites_of_calc={kin.ticket()})
        self._zeros = np.zeros(num_joints)  # no null-space term
        min_norm_solution_kernel(np.eye(6, num_joints), np.zeros(6), self._zeros)  # compile now

    def _calc(self, context, output):
        kin: TaskKinematics = self.get_input_port(0).Eval(context)
        sigma = self.get_input_port(1).Eval(context)
        if self._sole_sigma.HasValue(context) and kin.J_swing_bar is not None:
            output.SetFromVector(stacked_sliding_variable(kin.J_s_bar, sigma, kin.J_swing_bar,
                                                          self._sole_sigma.Eval(context), kin.load_share))
            return
        output.SetFromVector(min_norm_solution_kernel(kin.J_s_bar, sigma, self._zeros))

    def _calc_mobility(self, context, output):
        kin: TaskKinematics = self.get_input_port(0).Eval(context)
        output.SetFromVector(joint_mobility(kin.M, kin.J_c, kin.load_share))
