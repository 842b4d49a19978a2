"""The contact-constrained wrench distribution of the centroidal PD block (``distribution: qp``).

The sole wrenches closest to `e^d - F_g` in a weighted norm that meet the contact limits of
`contact_wrenches.contact_constraint_rows` (docs/equations.md, note under (7)); without a binding
limit the answer is Eq. (7)'s.
"""

import numpy as np
from pydrake.solvers import (
    ClarabelSolver,
    MathematicalProgram,
    OsqpSolver,
    SolverOptions,
)

from afc_drake.balance.centroidal_config import CentroidalPdConfig
from afc_drake.balance.contact_wrenches import (
    contact_constraint_rows,
    distribute_weighted,
    load_weights,
)
from afc_drake.jit import floats
from afc_drake.kinematics.contact_state import NUM_SOLES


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
    optimum would be ``-w_d^T W w_d``, large for a humanoid's weight, and an interior-point
    solver's relative duality gap, a fraction of that, would let the delivered wrench miss the
    request.
    Only the constraint matrix and bound change each tick. A solver workspace: it holds no
    state between solves.
    """

    def __init__(self, config: CentroidalPdConfig, sole_rectangles_m: np.ndarray):
        config.require_resolved()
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
