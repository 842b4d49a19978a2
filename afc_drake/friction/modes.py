"""The compensator modes (the scenario's ``controller.compensator``): one registration each.

A mode is a `CompensatorMode`: its name, whether it adapts ``theta_hat`` (Eq. (14b), with the
sliding term of Eq. (15)), the inputs its block reads, and the function that makes its block
(a LeafSystem). `REGISTRY` holds them in order; scenario validation (:mod:`afc_drake.scenario`),
the builder `add_compensated_torque` and the apps (``afc-compare --modes``, ``afc-sweep --modes``)
read the names from it. Adding a mode: ``docs/adding_a_compensator.md``.

A mode's block has an input port for each of its ``inputs`` (and ``joint_mobility`` when
``needs_joint_mobility(config)``), named as below, and the output ports
``compensation_torque`` (n, N m: the torque added to the controller's, Eq. (15)),
``theta_hat`` (2n: ``[theta_c (n, N m); theta_s (n, N m s/rad)]``) and ``u`` (n, the direction
of Eq. (16); zero where the mode has none).
"""

from collections.abc import Callable
from dataclasses import dataclass

from pydrake.systems.framework import LeafSystem

from afc_drake.friction.compensator import (
    LUGRE_MODES,
    AdaptiveLuGreCompensator,
    CompensatorConfig,
    TorqueSum,
)
from afc_drake.friction.constant_coulomb import ConstantCoulombCompensator

#: The inputs a mode's block may read, by the name of its input port: ``s`` of Eq. (13)
#: (n, rad/s), the measured joint velocity (n, rad/s), and the plant's true friction torque
#: (n, N m; ``oracle`` only: the comparison, a robot has no such signal).
SLIDING_VARIABLE = "sliding_variable"
JOINT_VELOCITY = "joint_velocity"
TRUE_FRICTION = "true_friction_torque"
#: Each joint's mobility (n, 1/(kg m^2), `task_sliding.joint_mobility`): read by ``hosm`` with
#: ``compensator_gains.implicit_direction``; only the balance controller provides it.
JOINT_MOBILITY = "joint_mobility"


def _never(config: CompensatorConfig) -> bool:
    return False


@dataclass(frozen=True)
class CompensatorMode:
    """One compensator mode: ``make(joint_names, config, period_s)`` returns its block."""

    name: str
    #: Adapts ``theta_hat`` (Eq. (14b)): the plots show its ``theta_c`` curves.
    adapts: bool
    #: Input ports of its block that the builder connects (`SLIDING_VARIABLE`, `JOINT_VELOCITY`,
    #: `TRUE_FRICTION`).
    inputs: tuple[str, ...]
    make: Callable[[tuple, CompensatorConfig, float], LeafSystem]
    #: Whether, with this config, the block reads `JOINT_MOBILITY` too.
    needs_joint_mobility: Callable[[CompensatorConfig], bool] = _never

    def __post_init__(self):
        unknown = sorted(set(self.inputs) - {SLIDING_VARIABLE, JOINT_VELOCITY, TRUE_FRICTION})
        if unknown:
            raise ValueError(f"compensator mode {self.name!r}: unknown input(s) {unknown}; inputs are "
                             f"{[SLIDING_VARIABLE, JOINT_VELOCITY, TRUE_FRICTION]}")


def _lugre(mode: str):
    def make(joint_names, config, period_s):
        return AdaptiveLuGreCompensator(joint_names, mode, config, period_s)

    return make


def _implicit(config: CompensatorConfig) -> bool:
    return config.implicit_direction


def _register(*modes: CompensatorMode) -> dict[str, CompensatorMode]:
    names = [m.name for m in modes]
    if len(set(names)) != len(names):
        raise ValueError(f"a compensator mode is registered twice in {names}")
    return {m.name: m for m in modes}


#: Every compensator mode, by name, in the order the apps list them.
REGISTRY = _register(
    CompensatorMode("none", adapts=False, inputs=(), make=_lugre("none")),
    CompensatorMode("coulomb_viscous", adapts=False, inputs=(JOINT_VELOCITY,), make=_lugre("coulomb_viscous")),
    CompensatorMode("first_order", adapts=True, inputs=(SLIDING_VARIABLE, JOINT_VELOCITY), make=_lugre("first_order")),
    CompensatorMode("hosm", adapts=True, inputs=(SLIDING_VARIABLE, JOINT_VELOCITY), make=_lugre("hosm"),
                    needs_joint_mobility=_implicit),
    CompensatorMode("oracle", adapts=False, inputs=(TRUE_FRICTION,), make=_lugre("oracle")),
    CompensatorMode("constant_coulomb", adapts=False, inputs=(JOINT_VELOCITY,), make=ConstantCoulombCompensator),
)

#: The names of the modes (the scenario's ``controller.compensator`` is one of them).
COMPENSATOR_MODES = tuple(REGISTRY)
#: The paper's five modes (Sec. IV's comparison): what ``afc-compare`` runs by default.
PAPER_MODES = LUGRE_MODES
#: The modes that adapt ``theta_hat`` with Eq. (14b) and use the sliding term of Eq. (15).
ADAPTIVE_MODES = tuple(name for name, mode in REGISTRY.items() if mode.adapts)


def compensator_mode(name: str) -> CompensatorMode:
    """The registration of mode ``name``; ValueError naming the modes if there is none."""
    if name not in REGISTRY:
        raise ValueError(f"compensator mode must be one of {COMPENSATOR_MODES}, got {name!r}")
    return REGISTRY[name]


def add_compensated_torque(builder, *, joint_names, mode: str, config: CompensatorConfig, period_s: float,
                           sliding_variable, joint_velocity, torque, command_stage=None, joint_mobility=None) -> None:
    """Adds the compensator of ``mode`` to a controller diagram and exports its command, Eq. (15).

    ``tau = torque + tau^c + tau^s``: ``torque`` is the controller's own torque (the TSID tau^d
    of Eq. (2), or the arm's Eq. (17) law), ``sliding_variable`` and ``joint_velocity`` the output
    ports the compensator may read (connected as its registration's ``inputs`` say). For a mode
    that reads `TRUE_FRICTION` (``oracle``) the diagram gets an input
    ``ground_truth_friction_torque`` (the comparison only), sampled at ``period_s`` like every
    other signal the controller reads. Exports ``joint_torque`` and, for logging,
    ``compensation_torque_nm``, ``theta_hat``, ``u`` and ``sliding_variable_radps``.
    ``command_stage``: optional ``f(builder, port) -> port`` applied to the sum before it is
    exported (the model adaptation's torque-factor correction and friction feed-forward).
    ``joint_mobility``: the output port of each joint's mobility (`task_sliding.joint_mobility`),
    which a mode whose ``needs_joint_mobility(config)`` is true (``hosm`` with
    ``config.implicit_direction``) reads (ValueError without it).
    """
    from afc_drake.systems.sample_hold import add_sampled_inputs  # noqa: PLC0415

    registration = compensator_mode(mode)
    n = len(joint_names)
    compensator = builder.AddNamedSystem("friction_compensator", registration.make(tuple(joint_names), config, period_s))
    sources = {SLIDING_VARIABLE: sliding_variable, JOINT_VELOCITY: joint_velocity}
    for name in registration.inputs:
        if name in sources:  # the true friction: below, sampled
            builder.Connect(sources[name], compensator.GetInputPort(name))
    if registration.needs_joint_mobility(config):
        if joint_mobility is None:
            raise ValueError("controller.compensator_gains.implicit_direction needs each joint's mobility from the "
                             "controller's model; only controller.kind: balance provides it")
        builder.Connect(joint_mobility, compensator.GetInputPort(JOINT_MOBILITY))
    if TRUE_FRICTION in registration.inputs:
        truth = add_sampled_inputs(builder, ["ground_truth_friction_torque"], [n], period_s)
        builder.Connect(truth["ground_truth_friction_torque"], compensator.GetInputPort(TRUE_FRICTION))
    total = builder.AddNamedSystem("torque_sum", TorqueSum(n))
    builder.Connect(torque, total.GetInputPort("torque"))
    builder.Connect(compensator.GetOutputPort("compensation_torque"), total.GetInputPort("compensation_torque"))
    command = total.get_output_port() if command_stage is None else command_stage(builder, total.get_output_port())
    builder.ExportOutput(command, "joint_torque")
    builder.ExportOutput(compensator.GetOutputPort("compensation_torque"), "compensation_torque_nm")
    builder.ExportOutput(compensator.GetOutputPort("theta_hat"), "theta_hat")
    builder.ExportOutput(compensator.GetOutputPort("u"), "u")
    builder.ExportOutput(sliding_variable, "sliding_variable_radps")
