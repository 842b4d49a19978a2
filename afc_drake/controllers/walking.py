"""The walk's blocks in the balance controller (``controller.walking``): one builder.

:func:`add_walking` adds the footstep plan (`WalkingReference`, or `RecoveryStepReference` when
``controller.recovery_steps.enabled``: stand, and step when pushed), the contact schedule
(`ContactScheduler`, docs/equations.md (C1)-(C3)) and the swing-foot task (`SwingFootTask`,
(S1)-(S6)) to a balance chain (`afc_drake.controllers.balance.BalanceChain`) and wires them:

    plan --contact_schedule, swing_fraction--> ContactScheduler --contact_state--> CoM kinematics,
      |                                                                          EKF (E7), SwingFootTask
      +--swing_foot_reference--> SwingFootTask --sole_task_acceleration--> centroidal PD, TSID (Eq. (2b))
      |                                        --sole_sliding_sigma--> task sliding variable (Eq. (13))
      |                                        --swing_joint_torque--> + TSID torque (S3)
      +--com_reference (world)--> centroidal PD

and exports ``walking_*`` (schedule, swing reference, DCM, CoP, touch-down flags).
"""

from dataclasses import dataclass

from afc_drake.friction.compensator import TorqueSum
from afc_drake.locomotion.contact_schedule import ContactScheduler
from afc_drake.locomotion.recovery_steps import RecoveryStepReference
from afc_drake.locomotion.swing_foot import SwingFootTask
from afc_drake.locomotion.walking_reference import WalkingReference


@dataclass
class Walk:
    """What `add_walking` hands back: ``reference`` (the block with ``com_reference``, world),
    ``torque`` (the TSID torque plus the swinging leg's impedance, (S3): the controller's torque
    before compensation) and ``estimated_contact_wrenches`` (the scheduler's input for the sole
    wrenches a momentum observer estimates, (C1))."""

    reference: object
    torque: object
    estimated_contact_wrenches: object


def add_walking(builder, c, chain, com_and_soles, sole_rectangles_m) -> Walk:
    """Adds the walk of ``c`` (``scenario.controller``) to ``chain``: planned in the estimator's
    world frame from ``com_and_soles`` (the model's CoM and sole poses at the initial pose; the
    EKF's initialization puts the soles where the model has them)."""
    period_s = 1.0 / c.rate_hz
    com0, (left, right) = com_and_soles
    kinematics = chain.kinematics
    if c.recovery_steps.enabled:
        # Stand; step when pushed (afc_drake.locomotion.recovery_steps), from the estimated CoM.
        reference = builder.AddNamedSystem("com_reference", RecoveryStepReference(
            c.walking, c.recovery_steps, left, right, com0, sole_rectangles_m, sample_period_s=period_s))
        for name in ("com_position_m", "com_velocity_mps"):
            builder.Connect(kinematics.GetOutputPort(name), reference.GetInputPort(name))
        builder.ExportOutput(reference.GetOutputPort("recovery_step_count"), "recovery_step_count")
    else:
        reference = builder.AddNamedSystem("com_reference", WalkingReference(
            c.walking, left, right, com0, sample_period_s=period_s, sole_height_m=0.0))
    scheduler = builder.AddNamedSystem("contact_scheduler", ContactScheduler(c.walking.contact_detection, period_s,
                                                                             sole_rectangles_m))
    builder.Connect(reference.GetOutputPort("contact_schedule"), scheduler.GetInputPort("plan_contact_schedule"))
    builder.Connect(reference.GetOutputPort("swing_fraction"), scheduler.GetInputPort("swing_fraction"))
    num_joints = chain.tsid.get_output_port().size()
    swing = builder.AddNamedSystem("swing_foot_task", SwingFootTask(num_joints, c.walking.swing_foot, period_s))
    # The one contact state every block reads (afc_drake.kinematics.contact_state).
    contact = scheduler.GetOutputPort("contact_state")
    consumers = (kinematics, swing) if chain.ekf is None else (kinematics, swing, chain.ekf)
    for block in consumers:
        builder.Connect(contact, block.GetInputPort("contact_state"))
    kin = kinematics.GetOutputPort("kinematics")
    builder.Connect(kin, swing.GetInputPort("kinematics"))
    # The soles' heights and speeds for (C1)'s height gate and (C3) (read in the update only).
    builder.Connect(kin, scheduler.GetInputPort("kinematics"))
    builder.Connect(reference.GetOutputPort("swing_foot_reference"), swing.GetInputPort("swing_foot_reference"))
    for block in (chain.tsid, chain.centroidal):
        builder.Connect(swing.GetOutputPort("sole_task_acceleration"), block.GetInputPort("sole_task_acceleration"))
    builder.Connect(reference.GetOutputPort("com_reference"), chain.centroidal.GetInputPort("com_reference"))
    for name in ("swing_foot_reference", "swing_foot_index", "dcm_reference", "cop_reference"):
        builder.ExportOutput(reference.GetOutputPort(name), f"walking_{name}")
    builder.ExportOutput(reference.GetOutputPort("contact_schedule"), "walking_planned_contact_schedule")
    builder.ExportOutput(scheduler.GetOutputPort("contact_schedule"), "walking_contact_schedule")
    for name in ("early_touchdown", "late_touchdown", "released"):
        builder.ExportOutput(scheduler.GetOutputPort(name), f"walking_{name}")
    builder.Connect(swing.GetOutputPort("sole_sliding_sigma"), chain.sliding.GetInputPort("sole_sliding_sigma"))
    total = builder.AddNamedSystem("walking_torque", TorqueSum(num_joints))
    builder.Connect(chain.tsid.get_output_port(), total.GetInputPort("torque"))
    builder.Connect(swing.GetOutputPort("swing_joint_torque"), total.GetInputPort("compensation_torque"))
    return Walk(reference=reference, torque=total.get_output_port(),
                estimated_contact_wrenches=scheduler.GetInputPort("estimated_contact_wrenches"))
