"""The ``constant_coulomb`` compensator mode: a fixed Coulomb compensation, no adaptation.

Per joint ``i``::

    tau^c_i = theta_c0,i sign(qdot_i)

with the Coulomb level ``theta_c0,i`` (N m) of ``compensator_gains.coulomb_nm`` and its per-joint
overrides ``coulomb_nm_by_joint``. It is Eq. (12) with the direction ``u = sign(qdot)``, a fixed
``theta_c`` and ``theta_s = 0``. Friction opposes motion, so the compensation is positive along
the motion: it adds the friction the joint loses. The sign is the hard one: zero at rest
(``qdot_i = 0``), no smoothing band (``coulomb_viscous`` has one).
"""

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import LeafSystem

from afc_drake.friction.compensator import CompensatorConfig, per_joint_values


def constant_coulomb_torque(qdot: np.ndarray, coulomb_nm: np.ndarray) -> np.ndarray:
    """``coulomb_nm * sign(qdot)`` (N m), per joint."""
    return np.asarray(coulomb_nm, dtype=float) * np.sign(np.asarray(qdot, dtype=float))


class ConstantCoulombCompensator(LeafSystem):
    """The ``constant_coulomb`` mode's block.

    Input port ``joint_velocity`` (n, rad/s): the measured ``qdot``.

    Output ports:
      - ``compensation_torque`` (n, N m): ``theta_c0 sign(qdot)``; direct feedthrough of
        ``joint_velocity`` only.
      - ``theta_hat`` (2n): ``[theta_c0 (n, N m); zeros (n)]``, constant.
      - ``u`` (n): zero (the mode has no direction of Eq. (16)).

    No state. ``period_s`` is accepted like every mode's (`friction.modes`) and not used.
    """

    def __init__(self, joint_names: Sequence[str], config: CompensatorConfig | None = None,
                 period_s: float = 0.005):
        super().__init__()
        config = CompensatorConfig() if config is None else config
        joint_names = tuple(joint_names)
        if not joint_names or len(set(joint_names)) != len(joint_names):
            raise ValueError(f"joint_names must be non-empty and unique, got {joint_names}")
        config.validate(joint_names)
        n = len(joint_names)
        self._coulomb_nm = per_joint_values(config.coulomb_nm, config.coulomb_nm_by_joint, joint_names)
        theta_hat = np.concatenate([self._coulomb_nm, np.zeros(n)])
        qdot = self.DeclareVectorInputPort("joint_velocity", n)
        self.DeclareVectorOutputPort(
            "compensation_torque", n,
            lambda context, out: out.SetFromVector(constant_coulomb_torque(qdot.Eval(context), self._coulomb_nm)),
            prerequisites_of_calc={qdot.ticket()},
        )
        self.DeclareVectorOutputPort("theta_hat", 2 * n, lambda context, out: out.SetFromVector(theta_hat),
                                     prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort("u", n, lambda context, out: out.SetFromVector(np.zeros(n)),
                                     prerequisites_of_calc={self.nothing_ticket()})

    @property
    def coulomb_nm(self) -> np.ndarray:
        """The per-joint Coulomb level ``theta_c0`` (N m)."""
        return self._coulomb_nm.copy()
