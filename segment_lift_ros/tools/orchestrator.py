"""Example orchestrator: commands a scenario's script to a running suite over the topics.

It is what an assembly orchestrator does: call ``enable``, publish ``command`` goals (stamped
with the scenario's absolute start time, so a lockstep run is deterministic), watch
``status`` and ``in_position``, and finish when the script's ``end`` time is reached.
With ``use_sim_time`` (lockstep) every time in the script is simulated time.

    segment-lift orchestrate --scenario bench_loaded [--namespace /lift] [--sim-time]
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .. import contract
from ..core import script as script_steps
from ..nodes._runtime import make_executor
from .scenario import Scenario, load_scenario


class Orchestrator(Node):
    """Runs a scenario script; ``done`` turns true at the ``end`` step."""

    def __init__(self, scenario: Scenario, namespace: str = contract.DEFAULT_NAMESPACE,
                 sim_time: bool = True, lead: float = script_steps.LEAD) -> None:
        super().__init__('orchestrator', namespace=namespace,
                         parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
        self.scenario = scenario
        self.lead = lead
        self.pending = list(scenario.script)
        self.done = False
        self.state = ''
        self.in_position = False
        self.refusals: list[str] = []
        self.log: list[str] = []
        self.pub_command = self.create_publisher(JointTrajectory, contract.COMMAND,
                                                 contract.LOOP_QOS)
        self.create_subscription(DiagnosticArray, contract.STATUS, self._on_status,
                                 contract.LATCHED_QOS)
        self.create_subscription(Bool, contract.IN_POSITION, self._on_in_position,
                                 contract.LATCHED_QOS)
        self.services_ = {name: self.create_client(kind, name) for name, kind in
                        ((contract.SRV_ENABLE, SetBool), (contract.SRV_STOP, Trigger),
                         (contract.SRV_ESTOP, Trigger), (contract.SRV_RESET, Trigger),
                         (contract.SRV_COMMISSION, Trigger))}
        self.start_client = (self.create_client(Trigger, contract.SRV_PLANT_START) if sim_time
                             else None)

    def ready(self) -> bool:
        return (self.pub_command.get_subscription_count() > 0
                and all(c.service_is_ready() for c in self.services_.values())
                and (self.start_client is None or self.start_client.service_is_ready()))

    def release(self) -> None:
        """Lockstep: let a plant that starts paused take step 0 (no-op when it runs)."""
        if self.start_client is not None:
            self.start_client.call_async(Trigger.Request())

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def tick(self) -> None:
        """Issue every script step that is due (moves ``lead`` s early, stamped with ``at``)."""
        now = self.now()
        enabled = self.state in ('HOLDING', 'MOVING')
        while self.pending and script_steps.due(self.pending[0], now, enabled, self.lead):
            step = self.pending.pop(0)
            self._do(step)

    def _do(self, step: dict) -> None:
        action = step['action']
        self.log.append(f'{self.now():8.2f} s  {action}')
        if action == 'end':
            self.done = True
        elif action in ('enable', 'disable'):
            self.services_[contract.SRV_ENABLE].call_async(
                SetBool.Request(data=action == 'enable'))
        elif action in ('stop', 'estop', 'reset', 'commission'):
            self.services_[action].call_async(Trigger.Request())
        elif action == 'move':
            self.pub_command.publish(self.goal(step))

    @staticmethod
    def goal(step: dict) -> JointTrajectory:
        """A ``command`` goal: one or more points; stamp = the step's start time ``at``."""
        msg = JointTrajectory()
        msg.header.stamp = contract.ns_to_stamp(script_steps.start_stamp_ns(step))
        msg.joint_names = list(contract.JOINT_NAMES)
        for positions, time_from_start in zip(*script_steps.move_points(step)):
            point = JointTrajectoryPoint()
            point.positions = positions
            point.time_from_start = contract.sec_to_duration(time_from_start)
            msg.points.append(point)
        return msg

    def _on_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name != 'lift_manager':
                continue
            values = {kv.key: kv.value for kv in status.values}
            self.state = values.get('state', status.message)
            refusal = values.get('last_refusal', '')
            if refusal and refusal not in self.refusals:
                self.refusals.append(refusal)

    def _on_in_position(self, msg: Bool) -> None:
        self.in_position = bool(msg.data)


def run_scenario(scenario: Scenario, namespace: str = contract.DEFAULT_NAMESPACE,
                 sim_time: bool = True, ready_timeout: float = 20.0,
                 wall_timeout: float | None = None, stop_check=lambda: False) -> Orchestrator:
    """Run the script to its end on an initialised rclpy context; returns the orchestrator."""
    node = Orchestrator(scenario, namespace, sim_time)
    executor = make_executor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + ready_timeout
        while not node.ready():
            if time.monotonic() > deadline:
                raise TimeoutError('the lift manager did not come up (command subscriber and '
                                   'enable/stop/estop/reset services)')
            executor.spin_once(timeout_sec=0.05)
        node.release()
        limit = wall_timeout or (60.0 + 10.0 * scenario.duration)
        deadline = time.monotonic() + limit
        while rclpy.ok() and not node.done and not stop_check():
            executor.spin_once(timeout_sec=0.02)
            node.tick()
            if time.monotonic() > deadline:
                raise TimeoutError(f'scenario did not reach its end within {limit:.0f} s wall '
                                   f'(sim time {node.now():.2f} s)')
    finally:
        executor.remove_node(node)
    return node


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='segment-lift orchestrate', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='bench_loaded')
    parser.add_argument('--namespace', default=contract.DEFAULT_NAMESPACE)
    parser.add_argument('--wall-time', action='store_true',
                        help='script times are wall time (real-time suite); default sim time')
    args, ros_args = parser.parse_known_args(argv if argv is not None else sys.argv[1:])
    rclpy.init(args=['orchestrator'] + ros_args)
    try:
        node = run_scenario(load_scenario(args.scenario), args.namespace, not args.wall_time)
        for line in node.log:
            print(line)
        if node.refusals:
            print('refused:', *node.refusals, sep='\n  ')
        node.destroy_node()
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
