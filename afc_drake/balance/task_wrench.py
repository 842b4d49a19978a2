"""The wrench about the CoM that the walking tasks need (`task_space_wrench`).

While walking, `centroidal_pd.CentroidalPd` (with ``base_angular_gains``) asks the soles for the
centroidal wrench that gives the robot its task accelerations at once, instead of Eq. (6)'s
rigid-body moment (docs/equations.md, walking).
"""

import numpy as np

from afc_drake.jit import kernel


@kernel
def task_space_wrench(M, h, J_c, Jcdot_v, J_com, com_bias_acceleration, load_share, sole_task_acceleration,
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
    ns = load_share.size
    A = np.zeros((6 * ns + 6, nv))
    b = np.zeros(6 * ns + 6)
    A[0:6 * ns] = J_c
    b[0:6 * ns] = -Jcdot_v
    for k in range(ns):
        if load_share[k] <= 0.0:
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
        if load_share[k] <= 0.0:
            J_cb[6 * k:6 * k + 6] = 0.0
    F = np.linalg.lstsq(J_cb.T.copy(), base_force)[0]
    return X @ F
