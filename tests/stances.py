"""Random bent-knee stances of the controller's humanoid model, for the balance blocks' tests."""

import numpy as np

from afc_drake.robot.models import standing_positions


def bent_knee_stance(plant, rng, *, joint_sigma_rad, velocity_sigma, base_sigma=None):
    """The squat's starting stance (hip pitch -0.3 rad, knee 0.6 rad) with random offsets.

    Joint positions get ``N(0, joint_sigma_rad)`` offsets and the velocities are
    ``N(0, velocity_sigma)`` (rad/s, m/s); ``base_sigma = (quaternion, position_m)`` also
    perturbs the base pose (the quaternion renormalised). Draws from ``rng`` in the order base,
    joints, velocities. Returns ``(q, v, context)``, the context a fresh one of ``plant``.
    """
    context = plant.CreateDefaultContext()
    q = standing_positions(plant, context, "reemc_c", hip_pitch_rad=-0.3, knee_rad=0.6)
    if base_sigma is not None:
        quaternion_sigma, position_sigma_m = base_sigma
        q[0:4] = q[0:4] + quaternion_sigma * rng.standard_normal(4)
        q[0:4] /= np.linalg.norm(q[0:4])
        q[4:7] += position_sigma_m * rng.standard_normal(3)
    q[7:] += joint_sigma_rad * rng.standard_normal(len(q) - 7)
    v = velocity_sigma * rng.standard_normal(plant.num_velocities())
    return q, v, context
