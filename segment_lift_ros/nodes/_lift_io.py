"""The lift manager's messages beyond ``contract``'s readers and builders: a goal's arrays,
the stamp a loop output answers, a raw reading, the reference and state of a step, and the
services with the supervisor request each one makes."""
from __future__ import annotations

from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import contract


def command_arguments(msg: JointTrajectory) -> tuple:
    """``LiftSupervisor.command``'s arguments of a ``command`` goal: joint names, per point
    positions (m), velocities (m/s), accelerations (m/s²), time_from_start (s), the stamp
    (ns); the supervisor validates them."""
    points = msg.points
    return (msg.joint_names, [p.positions for p in points], [p.velocities for p in points],
            [p.accelerations for p in points],
            [contract.duration_to_sec(p.time_from_start) for p in points],
            contract.stamp_to_ns(msg.header.stamp))


def output_stamp(name: str, msg: JointState) -> int:
    """The stamp (ns) loop output ``name`` answers: side ``name``'s control effort, or for
    'valve' a valve command of exactly the two joints with efforts; ContractError else."""
    if name != 'valve':
        return contract.read_effort(msg, name)[0]
    if len(msg.name) != 2:
        raise contract.ContractError(f'{len(msg.name)} joints, need 2')
    return contract.read_joint_state(msg, require=('effort',)).stamp_ns


def raw_sample(msg: JointState) -> contract.JointSample | None:
    """A raw ``plant/displacement`` reading (non-finite positions kept), None for a malformed
    one (the filter refuses and counts it)."""
    try:
        return contract.read_joint_state(msg, allow_nonfinite=('position', 'effort'))
    except contract.ContractError:
        return None


def reference_message(stamp_ns: int, reference: tuple | None) -> JointTrajectory:
    """The ``reference`` of a step: ``make_reference(stamp, *reference)``, or no points (no
    motion authority) for None."""
    if reference is None:
        return contract.make_disabled_reference(stamp_ns)
    return contract.make_reference(stamp_ns, *reference)


def state_message(sample: contract.JointSample) -> JointState:
    """The ``state`` of a step: the filtered position (m) and velocity (m/s; 0 if absent)."""
    velocity = sample.velocity if sample.velocity is not None else [0.0, 0.0]
    return contract.make_joint_state(sample.stamp_ns, position=sample.position,
                                     velocity=velocity)


def services(supervisor) -> tuple:
    """(service type, name, request(message) -> Transition) of each lift manager service."""
    return ((SetBool, contract.SRV_ENABLE, lambda req: supervisor.enable(bool(req.data))),
            (Trigger, contract.SRV_COMMISSION, lambda req: supervisor.commission()),
            (Trigger, contract.SRV_STOP, lambda req: supervisor.stop()),
            (Trigger, contract.SRV_ESTOP, lambda req: supervisor.estop()),
            (Trigger, contract.SRV_RESET, lambda req: supervisor.reset()))
