"""Per-sole contact wrench and active-contact count from the plant's contact results (ground truth).

Pure function :func:`sole_forces` plus a small system that turns the abstract
``ContactResults`` port into a loggable vector: ``[f_left (3), f_right (3), n_active]``, forces
on the robot in world axes, N.
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from afc_drake.robot.description import describe


def sole_body_indices(plant, robot) -> list:
    """The body index of each sole frame of ``robot`` (a description or its name)."""
    return [plant.GetFrameByName(f).body().index() for f in describe(robot).sole_frames]


def sole_forces(contact_results, sole_bodies) -> tuple[np.ndarray, int]:
    """Total contact force on each sole (2 x 3, N, world) and the number of active contacts.

    ``sole_bodies``: `sole_body_indices` of the plant."""
    forces = np.zeros((2, 3))
    active = 0
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        f_on_b = np.asarray(info.contact_force())  # force on body B, world
        for k, body in enumerate(sole_bodies):
            if info.bodyB_index() == body:
                forces[k] += f_on_b
            elif info.bodyA_index() == body:
                forces[k] -= f_on_b
        active += 1
    return forces, active


class ContactSummary(LeafSystem):
    """Input ``contact_results`` (abstract); output ``sole_contact_forces`` (7: f_L, f_R, n_active)."""

    def __init__(self, plant, robot):
        super().__init__()
        self._sole_bodies = sole_body_indices(plant, robot)
        port = self.DeclareAbstractInputPort("contact_results", plant.get_contact_results_output_port().Allocate())
        self.DeclareVectorOutputPort("sole_contact_forces", 7, self._calc, prerequisites_of_calc={port.ticket()})

    def _calc(self, context, output):
        forces, active = sole_forces(self.get_input_port(0).Eval(context), self._sole_bodies)
        output.SetFromVector(np.concatenate([forces.ravel(), [active]]))
