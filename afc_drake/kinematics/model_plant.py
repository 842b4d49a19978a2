"""The controller's own model of the robot: a ``MultibodyPlant`` built from the same robot file as
the simulator's, never the simulator's plant itself."""

from pydrake.multibody.plant import MultibodyPlant

from afc_drake.robot import models
from afc_drake.robot.description import RobotDescription


def make_model_plant(robot: "str | RobotDescription", *, mass_scale: float = 1.0, hung: bool = False) -> MultibodyPlant:
    """A continuous-time plant of ``robot`` (a description, or its name) for a controller's own model.

    ``mass_scale`` multiplies every body's mass (and so its inertia) in the plant's default
    parameters: the controller believes the robot is that much heavier (model error).
    ``hung``: the humanoid with its pelvis welded (see ``models.add_robot``).
    """
    plant = MultibodyPlant(0.0)
    models.add_robot(plant, robot, hung=hung)
    plant.Finalize()
    models.check_joint_order(plant, robot)
    if mass_scale != 1.0:
        for index in range(plant.num_bodies()):
            body = plant.get_body(index)
            if body.default_mass() > 0:
                body.SetDefaultMass(body.default_mass() * mass_scale)
    return plant
