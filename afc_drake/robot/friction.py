"""The joint friction a robot description gives its simulated robot: LuGre parameters per joint.

The LuGre model itself (Eq. (8)) is simulated by `afc_drake.plant.lugre`; the parameters live
here, with the description that holds them, so that the description does not depend on the plant.
"""

from dataclasses import dataclass, fields

import numpy as np


@dataclass
class LuGreParams:
    """LuGre parameters of one joint (SI units, joint side)."""

    #: alpha_0: Coulomb torque, N m.
    coulomb_nm: float = 3.0
    #: alpha_0 + alpha_1: stiction (break-away) torque, N m; >= coulomb_nm.
    stiction_nm: float = 4.0
    #: qdot_s: Stribeck velocity, rad/s.
    stribeck_velocity_radps: float = 0.05
    #: sigma_0: bristle stiffness, N m/rad.
    sigma0_nm_per_rad: float = 1.0e4
    #: sigma_1: bristle damping, N m s/rad.
    sigma1_nms_per_rad: float = 5.0
    #: sigma_2: viscous friction, N m s/rad.
    viscous_nms_per_rad: float = 5.0

    def validate(self, where: str) -> None:
        """Raises ValueError naming ``where.field`` for a non-physical parameter."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{where}.{f.name} must be finite and >= 0, got {value}")
        for name in ("stribeck_velocity_radps", "sigma0_nm_per_rad", "coulomb_nm"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{where}.{name} must be > 0, got {getattr(self, name)}")
        if self.stiction_nm < self.coulomb_nm:
            raise ValueError(
                f"{where}.stiction_nm ({self.stiction_nm}) must be >= coulomb_nm ({self.coulomb_nm})"
            )

    def scaled(self, scale: float) -> "LuGreParams":
        """The same joint with every friction *torque* multiplied by ``scale``.

        The torques (Coulomb, stiction, viscous) and the bristle damping scale; the bristle
        stiffness scales too, so the pre-sliding deflection ``alpha_0 / sigma_0`` is unchanged.
        ``scale = 0`` gives a frictionless joint.
        """
        return LuGreParams(
            coulomb_nm=self.coulomb_nm * scale,
            stiction_nm=self.stiction_nm * scale,
            stribeck_velocity_radps=self.stribeck_velocity_radps,
            sigma0_nm_per_rad=self.sigma0_nm_per_rad * scale,
            sigma1_nms_per_rad=self.sigma1_nms_per_rad * scale,
            viscous_nms_per_rad=self.viscous_nms_per_rad * scale,
        )
