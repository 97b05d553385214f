"""The lift manager's messages beyond ``contract``'s readers and builders (a goal's arrays,
the stamp a loop output answers, a raw reading, the reference and state of a step) and its
rclpy wiring as tables: the publishers, the subscriptions and the services with the
supervisor request each one makes."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from . import _runtime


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


@dataclass(frozen=True)
class Publishers:
    """The lift manager's outputs: the loop's ``reference`` and ``state`` (LOOP_QOS), the
    latched ``status`` and ``in_position``."""

    reference: Any
    state: Any
    status: Any
    in_position: Any


def create_publishers(node) -> Publishers:
    """The lift manager's publishers on ``node``, in the order of :class:`Publishers`."""
    return Publishers(*(node.create_publisher(kind, topic, qos) for kind, topic, qos in (
        (JointTrajectory, contract.REFERENCE, contract.LOOP_QOS),
        (JointState, contract.STATE, contract.LOOP_QOS),
        (DiagnosticArray, contract.STATUS, contract.LATCHED_QOS),
        (Bool, contract.IN_POSITION, contract.LATCHED_QOS))))


def subscribe(node, problems, on_measurement: Callable, on_command: Callable,
              on_output: Callable, on_raw: Callable) -> None:
    """The lift manager's subscriptions (LOOP_QOS, size-bounded, refusals in ``problems``):
    the filtered measurement and the goals; the loop outputs 'left', 'right', 'valve',
    watched for liveness and timed from the measurement (``on_output(name, stamp_ns)``);
    raw readings for commissioning (the sensor's own period and noise)."""
    loop_bytes = contract.MAX_LOOP_MESSAGE_BYTES
    output = partial(_output_callback, on_output=on_output, problems=problems)
    for kind, topic, callback, limit in (
            (JointState, contract.FILTERED_DISPLACEMENT, on_measurement, loop_bytes),
            (JointTrajectory, contract.COMMAND, on_command, contract.MAX_COMMAND_BYTES),
            (JointState, contract.effort_topic('left'), output('left'), loop_bytes),
            (JointState, contract.effort_topic('right'), output('right'), loop_bytes),
            (JointState, contract.VALVE_COMMAND, output('valve'), loop_bytes),
            (JointState, contract.PLANT_DISPLACEMENT, on_raw, loop_bytes)):
        _runtime.bounded_subscription(node, kind, topic, callback, contract.LOOP_QOS, limit,
                                      problems)


def _output_callback(name: str, on_output: Callable, problems) -> Callable:
    """The callback of loop output ``name``: only a well-formed one reaches ``on_output``
    (counts as alive), a malformed one is reported as 'output'."""
    def on_message(msg: JointState) -> None:
        try:
            stamp_ns = output_stamp(name, msg)
        except contract.ContractError as err:
            problems.report('output', f'loop output {name} refused: {err}')
            return
        on_output(name, stamp_ns)
    return on_message


def create_services(node, supervisor, after: Callable) -> None:
    """The :func:`services` on ``node``: each call answers with the supervisor's transition,
    then ``after()`` (the node publishes what the request changed); an internal error
    refuses the request, logged, and never takes the node down."""
    def serve(request: Callable, message, response):
        try:
            transition = request(message)
            response.success, response.message = transition.accepted, transition.message
            after()
        except Exception as err:  # noqa: BLE001 - a request never takes the node down
            response.success, response.message = False, f'internal error: {err!r}'
            node.get_logger().error(response.message)
        return response

    for kind, name, request in services(supervisor):
        node.create_service(kind, name, partial(serve, request))
