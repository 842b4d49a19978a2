"""The contact wrenches of the centroidal PD block: the wrench map, the distribution, the limits.

The contact wrench map `X` of Eq. (4)/(5) turns the stacked sole wrenches `F` into the wrench
about the CoM; gravity adds `F_g` (`gravity_wrench`). The sole wrenches are chosen so that
``X F = e^d - F_g``: the paper's minimum-norm `F = X^# (e^d - F_g)`, Eq. (7)
(`distribute_pseudoinverse`), or its load-weighted form for a weight transfer
(`distribute_weighted`), both of which ignore the contact limits; the constrained choice is the QP
of `wrench_qp.ContactWrenchQp`, on the limits built here (`contact_constraint_rows`): each sole's
normal force above a minimum, inside a linearised friction pyramid, and its centre of pressure
(CoP) inside the sole rectangle with a margin (docs/equations.md, note under (7)), or
(``cop_region: corners``) every sole corner loaded in the rigid-sole, four-corner contact model
(`corner_forces`). `constraint_margins` and `centers_of_pressure` report how far a set of
wrenches is from those limits.

Stacked wrench order: `com_kinematics.WRENCH_ORDER` (``[force; torque]`` per sole, world frame,
moment about the sole origin; left, right).
"""

import numpy as np

from afc_drake.balance.centroidal_config import CentroidalPdConfig
from afc_drake.jit import floats, kernel
from afc_drake.kinematics.contact_state import NUM_SOLES
from afc_drake.numerics.constants import GRAVITY_W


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
