"""The settings of the centroidal PD block (``controller.centroidal``): the gains of Eq. (6) and
the limits of the wrench distribution (Eq. (7) or the contact-constrained QP).

One dataclass shared by the PD law (`centroidal_pd`), the contact limits (`contact_wrenches`)
and the QP (`wrench_qp`), so that each of them can read it without importing the others.
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from afc_drake.kinematics.contact_state import NUM_SOLES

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
    #: QP only: ``clarabel`` (interior point) or ``osqp``.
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
