"""Reading the lift manager's inputs beyond ``contract``'s readers: a goal's arrays and the
stamp a loop output answers."""
from __future__ import annotations

from sensor_msgs.msg import JointState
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
