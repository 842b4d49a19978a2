"""The settings of the centroidal PD block (``controller.centroidal``): the gains of Eq. (6) and
the limits of the wrench distribution (Eq. (7) or the contact-constrained QP).

One dataclass shared by the PD law (`centroidal_pd`), the contact limits (`contact_wrenches`)
and the QP (`wrench_qp`), so that each of them can read it without importing the others.
"""

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from afc_drake.kinematics.contact_state import NUM_SOLES
from afc_drake.kinematics.robot_facts import RobotFacts

DISTRIBUTIONS = ("pseudoinverse", "qp")
QP_SOLVERS = ("osqp", "clarabel")
COP_REGIONS = ("rectangle", "corners")


#: The keys `resolve_centroidal` derives from the robot when they are empty.
DERIVED_KEYS = ("kp_com_n_per_m", "kd_com_ns_per_m", "kp_com_horizontal_n_per_m", "kd_com_horizontal_ns_per_m",
                "kp_orientation_nm_per_rad", "kd_orientation_nms_per_rad", "min_normal_force_n",
                "min_corner_force_n")


@dataclass
class CentroidalPdConfig:
    """Gains of Eq. (6) and the limits of the wrench distribution.

    The gains and minimum forces are given robot-independently (a natural frequency and damping
    ratio, a fraction of the weight) and turned into numbers for the robot by
    `resolve_centroidal` at build time (docs/equations.md, "Gains from the robot description");
    an absolute key, where set, wins over its rule.
    """

    #: Natural frequency of the CoM loop, rad/s: K_PC = m w^2.
    com_frequency_radps: float = 15.0
    #: Damping ratio of the CoM loop: K_DC = 2 zeta m w.
    com_damping_ratio: float = 0.9
    #: Natural frequency and damping ratio of the CoM loop along the world x and y axes
    #: (K_PC = diag(kp_h, kp_h, kp) of Eq. (6), whose gains are 3 x 3 matrices); empty (None):
    #: those of the vertical. A softer horizontal CoM is an admittance of the centroidal task:
    #: under a lateral push the CoM gives way and comes back, so the soles need less lateral
    #: force, and hence less roll moment about the CoM (Eq. (5)), than a stiff CoM demands
    #: (`com_gains`). The vertical gain, the squat's, is unchanged.
    com_horizontal_frequency_radps: Optional[float] = None
    com_horizontal_damping_ratio: Optional[float] = None
    #: Natural frequency and damping ratio of the base orientation: K_PO = I w^2, K_DO = 2 zeta I
    #: w, with I the smaller roll / pitch moment of the robot's centroidal inertia at the
    #: standing pose.
    orientation_frequency_radps: float = 10.0
    orientation_damping_ratio: float = 1.0
    #: CoM stiffness K_PC, N/m; empty (None): derived.
    kp_com_n_per_m: Optional[float] = None
    #: CoM damping K_DC, N s/m; empty (None): derived.
    kd_com_ns_per_m: Optional[float] = None
    #: K_PC along the world x and y axes, N/m; empty (None): derived (``kp_com_n_per_m`` unless
    #: a horizontal frequency is given).
    kp_com_horizontal_n_per_m: Optional[float] = None
    #: K_DC along the world x and y axes, N s/m; empty (None): derived.
    kd_com_horizontal_ns_per_m: Optional[float] = None
    #: Base-orientation stiffness K_PO, N m/rad; empty (None): derived.
    kp_orientation_nm_per_rad: Optional[float] = None
    #: Base-orientation damping K_DO, N m s/rad; empty (None): derived.
    kd_orientation_nms_per_rad: Optional[float] = None
    #: ``pseudoinverse`` (Eq. (7)) or ``qp`` (contact-constrained).
    distribution: str = "pseudoinverse"
    #: QP only: minimum normal force of each sole as a fraction of the robot's weight.
    min_normal_force_fraction_of_weight: float = 0.012
    #: QP only: minimum normal force of each sole, N; empty (None): derived.
    min_normal_force_n: Optional[float] = None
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
    #: QP with ``cop_region: corners`` only: the least normal force of every sole corner as a
    #: fraction of the robot's weight.
    min_corner_force_fraction_of_weight: float = 0.0
    #: The least normal force of every sole corner, N; empty (None): derived.
    min_corner_force_n: Optional[float] = None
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
        """Raises ValueError naming the offending key; the derived keys may be empty."""
        for name in (
            "com_frequency_radps",
            "com_damping_ratio",
            "orientation_frequency_radps",
            "orientation_damping_ratio",
            "friction_coefficient",
            "regularization",
            "qp_tolerance",
        ):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"centroidal_pd.{name} must be > 0, got {getattr(self, name)}")
        for name in ("kp_com_n_per_m", "kd_com_ns_per_m", "kp_orientation_nm_per_rad", "kd_orientation_nms_per_rad",
                     "kp_com_horizontal_n_per_m", "kd_com_horizontal_ns_per_m", "com_horizontal_frequency_radps",
                     "com_horizontal_damping_ratio"):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ValueError(f"centroidal_pd.{name} must be > 0 (or empty), got {value}")
        for name in ("cop_margin_m", "torsion_coefficient_m", "min_normal_force_fraction_of_weight",
                     "min_corner_force_fraction_of_weight"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"centroidal_pd.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("min_normal_force_n", "min_corner_force_n"):
            value = getattr(self, name)
            if value is not None and not value >= 0.0:
                raise ValueError(f"centroidal_pd.{name} must be >= 0 (or empty), got {value}")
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

    def require_resolved(self) -> None:
        """Raises ValueError unless every derived key holds a number (`resolve_centroidal`)."""
        missing = [name for name in DERIVED_KEYS if getattr(self, name) is None]
        if missing:
            raise ValueError(f"centroidal_pd: {missing} are empty; resolve the config for the robot first "
                             "(afc_drake.balance.centroidal_config.resolve_centroidal)")

    def validate_for_soles(self, sole_rectangles_m) -> None:
        """`validate`, `require_resolved`, and the CoP margin against the robot's sole rectangles
        (2 x 4, m)."""
        self.validate()
        self.require_resolved()
        rect = np.asarray(sole_rectangles_m, dtype=float)
        if rect.shape != (NUM_SOLES, 4):
            raise ValueError(f"sole rectangles must be {NUM_SOLES} x 4 (x_min, x_max, y_min, y_max), got {rect.shape}")
        half = 0.5 * min(float(np.min(rect[:, 1] - rect[:, 0])), float(np.min(rect[:, 3] - rect[:, 2])))
        if not self.cop_margin_m < half:
            raise ValueError(
                f"centroidal_pd.cop_margin_m must be < {half} (half the robot's sole), got {self.cop_margin_m}"
            )


def resolve_centroidal(config: CentroidalPdConfig, facts: RobotFacts) -> CentroidalPdConfig:
    """``config`` with every empty derived key set from the robot's ``facts`` (docs/equations.md,
    "Gains from the robot description"); the keys already set are kept.

    CoM (per axis a point mass m under ``m a = -K_P e - K_D v``): ``K_PC = m w^2``, ``K_DC =
    2 zeta m w``. Orientation (``I alpha = -K_P theta - K_D omega`` for small angles of Eq. (6)'s
    quaternion error, I the tipping inertia): ``K_PO = I w^2``, ``K_DO = 2 zeta I w``. QP minimum
    forces: the fractions times the weight ``m g``.
    """
    m, inertia = facts.mass_kg, facts.tipping_inertia_kgm2
    w, zeta = config.com_frequency_radps, config.com_damping_ratio
    w_h = w if config.com_horizontal_frequency_radps is None else config.com_horizontal_frequency_radps
    zeta_h = zeta if config.com_horizontal_damping_ratio is None else config.com_horizontal_damping_ratio
    w_o, zeta_o = config.orientation_frequency_radps, config.orientation_damping_ratio
    derived = {
        "kp_com_n_per_m": m * w**2,
        "kd_com_ns_per_m": 2.0 * zeta * w * m,
        "kp_com_horizontal_n_per_m": m * w_h**2,
        "kd_com_horizontal_ns_per_m": 2.0 * zeta_h * w_h * m,
        "kp_orientation_nm_per_rad": inertia * w_o**2,
        "kd_orientation_nms_per_rad": 2.0 * zeta_o * w_o * inertia,
        "min_normal_force_n": config.min_normal_force_fraction_of_weight * facts.weight_n,
        "min_corner_force_n": config.min_corner_force_fraction_of_weight * facts.weight_n,
    }
    if config.kp_com_n_per_m is not None and config.com_horizontal_frequency_radps is None:
        derived["kp_com_horizontal_n_per_m"] = config.kp_com_n_per_m
    if config.kd_com_ns_per_m is not None and config.com_horizontal_frequency_radps is None \
            and config.com_horizontal_damping_ratio is None:
        derived["kd_com_horizontal_ns_per_m"] = config.kd_com_ns_per_m
    resolved = replace(config, **{k: v for k, v in derived.items() if getattr(config, k) is None})
    resolved.validate()
    return resolved
