"""The scenario's gains as numbers for its robot (docs/equations.md, "Gains from the robot
description").

:func:`resolve_gains` is the one step every controller builder takes first: it computes the
robot's `RobotFacts` from the description and the controller's model plant, and fills every
empty derived key of ``controller.centroidal`` (`resolve_centroidal`) and
``controller.compensator_gains`` (`resolve_compensator`), the swing foot's impedance
(`resolve_swing_foot`) and the touch-down threshold (`resolve_contact_detection`); keys the
scenario sets are kept.
:func:`derived_gains` lists the numbers used, for ``metrics.json`` and ``scenario.json``.
"""

import dataclasses

from afc_drake.balance.centroidal_config import DERIVED_KEYS as CENTROIDAL_KEYS
from afc_drake.balance.centroidal_config import resolve_centroidal
from afc_drake.friction.compensator import DERIVED_KEYS as COMPENSATOR_KEYS
from afc_drake.friction.compensator import resolve_compensator
from afc_drake.kinematics.robot_facts import RobotFacts, robot_facts
from afc_drake.locomotion.contact_schedule import CONTACT_DETECTION_KEYS, resolve_contact_detection
from afc_drake.locomotion.swing_foot import SWING_IMPEDANCE_KEYS, resolve_swing_foot
from afc_drake.scenario import Scenario, robot_description


def scenario_facts(scenario: Scenario) -> RobotFacts:
    """The `RobotFacts` of the scenario's robot (``plant.robot``)."""
    return robot_facts(robot_description(scenario))


def resolve_gains(scenario: Scenario, facts: "RobotFacts | None" = None) -> Scenario:
    """``scenario`` with its controller's derived gains turned into numbers for its robot
    (``facts``; empty: computed from the description). The balance controller's centroidal
    gains only for a floating-base robot."""
    facts = scenario_facts(scenario) if facts is None else facts
    c = scenario.controller
    changes = {"compensator_gains": resolve_compensator(c.compensator_gains, facts, 1.0 / c.rate_hz)}
    if robot_description(scenario).floating:
        changes["centroidal"] = resolve_centroidal(c.centroidal, facts)
        changes["walking"] = dataclasses.replace(
            c.walking, swing_foot=resolve_swing_foot(c.walking.swing_foot, facts),
            contact_detection=resolve_contact_detection(c.walking.contact_detection, facts.weight_n))
    return dataclasses.replace(scenario, controller=dataclasses.replace(c, **changes))


def derived_gains(scenario: Scenario, facts: "RobotFacts | None" = None) -> dict:
    """The numbers the controller of ``scenario`` uses for every derived key, and the robot
    facts they came from: ``{"robot": facts, "centroidal": {...}, "compensator_gains": {...},
    "given": [keys the scenario set itself]}``."""
    facts = scenario_facts(scenario) if facts is None else facts
    resolved = resolve_gains(scenario, facts).controller
    given = scenario.controller
    out = {"robot": facts.as_dict(), "given": []}
    blocks = [("compensator_gains", COMPENSATOR_KEYS)]
    if robot_description(scenario).floating:
        blocks.insert(0, ("centroidal", CENTROIDAL_KEYS))
        blocks += [("walking.swing_foot", SWING_IMPEDANCE_KEYS), ("walking.contact_detection", CONTACT_DETECTION_KEYS)]

    def block_of(controller, block):
        for part in block.split("."):
            controller = getattr(controller, part)
        return controller

    for block, keys in blocks:
        out[block] = {key: getattr(block_of(resolved, block), key) for key in keys}
        out["given"] += [f"controller.{block}.{key}" for key in keys
                         if getattr(block_of(given, block), key) not in (None, {})]
    return out
