"""Example orchestrator: commands a scenario's script to a running suite over the topics.

It is what an assembly orchestrator does: call ``enable``, publish ``command`` goals (stamped
with the scenario's absolute start time, so a lockstep run is deterministic), watch
``status`` and ``in_position``, and finish when the script's ``end`` time is reached.
With ``use_sim_time`` (lockstep) every time in the script is simulated time, and the
orchestrator paces the plant (``orchestrator/progress``, docs/contract.md §6.1): it grants a
lease up to its next action, so however fast the loop runs, the plant holds after the step
that action is due after until the orchestrator has acted (and a service has answered). A
step is due, as in the batch loop, at the newest step the loop has finished: ``/clock``
minus one ``period`` (the plant's period; ``--period``, default the scenario's).

    segment-lift orchestrate --scenario bench_loaded [--namespace /lift] [--wall-time]
                             [--period S]
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, Header
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .. import contract, names
from ..core import script as script_steps
from ..nodes._runtime import make_executor
from .scenario import Scenario, load_scenario, node_params, run_params

# The lease of an orchestrator with nothing left to do: the plant runs free.
FREE_LEASE_NS = (2**31 - 1) * 10**9


class Orchestrator(Node):
    """Runs a scenario script; ``done`` turns true at the ``end`` step."""

    def __init__(self, scenario: Scenario, namespace: str = contract.DEFAULT_NAMESPACE,
                 sim_time: bool = True, lead: float = script_steps.LEAD,
                 period: float | None = None) -> None:
        super().__init__('orchestrator', namespace=namespace,
                         parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
        self.scenario = scenario
        self.lead = lead
        self.period_ns = contract.sec_to_ns(period if period is not None
                                            else scenario_period(scenario))
        self._calls: list = []             # service futures the lease waits for
        self.granted = -1                  # the newest lease published (ns)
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
        self.pub_lease = (self.create_publisher(Header, names.ORCHESTRATOR_PROGRESS,
                                                contract.LATCHED_QOS) if sim_time else None)

    def ready(self) -> bool:
        return (self.pub_command.get_subscription_count() > 0
                and all(c.service_is_ready() for c in self.services_.values())
                and (self.start_client is None or self.start_client.service_is_ready()))

    def release(self) -> None:
        """Lockstep: let a plant that starts paused take step 0 (no-op when it runs)."""
        if self.start_client is not None:
            self.start_client.call_async(Trigger.Request())

    def clock_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def now(self) -> float:
        """The script's time (s): in lockstep the newest step the loop has finished
        (``/clock`` − period, as the batch loop issues after a step), else the wall clock."""
        if self.pub_lease is None:
            return self.clock_ns() * 1e-9
        return (self.clock_ns() - self.period_ns) * 1e-9

    def tick(self) -> None:
        """Issue every script step that is due (moves ``lead`` s early, stamped with ``at``);
        in lockstep, once every service called has answered, grant the plant its next lease."""
        if self._calls:
            self._calls = [f for f in self._calls if not f.done()]
            if self._calls:
                return
        enabled = self.state in ('HOLDING', 'MOVING')
        while self.pending and not self._calls:
            # 'end' acts on nothing: due on /clock itself, as a plant whose end_time is the
            # script's end publishes that step but no later one
            now = self.clock_ns() * 1e-9 if self.pending[0]['action'] == 'end' else self.now()
            if not script_steps.due(self.pending[0], now, enabled, self.lead):
                break
            self._do(self.pending.pop(0), now)
        if not self._calls:
            self.grant()

    def grant(self) -> None:
        """Publish the plant's lease (``script_steps.lease_ns``) when it has moved on."""
        if self.pub_lease is None:
            return
        lease = script_steps.lease_ns(self.pending, self.clock_ns(), self.lead)
        lease = FREE_LEASE_NS if lease is None or self.done else lease
        if lease > self.granted:
            self.granted = lease
            self.pub_lease.publish(Header(stamp=contract.ns_to_stamp(lease),
                                          frame_id='done' if lease == FREE_LEASE_NS else ''))

    def _do(self, step: dict, now: float) -> None:
        action = step['action']
        self.log.append(f'{now:8.2f} s  {action}')
        if action == 'end':
            self.done = True
        elif action in ('enable', 'disable'):
            self._await(self.services_[contract.SRV_ENABLE].call_async(
                SetBool.Request(data=action == 'enable')))
        elif action in ('stop', 'estop', 'reset', 'commission'):
            self._await(self.services_[action].call_async(Trigger.Request()))
        elif action == 'move':
            self.pub_command.publish(self.goal(step))

    def _await(self, future) -> None:
        """Lockstep: hold the lease (and later steps) until the service has answered, so the
        call takes effect before the plant's next step; on the wall clock go on at once."""
        if self.pub_lease is not None:
            self._calls.append(future)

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


def scenario_period(scenario: Scenario) -> float:
    """The plant's period (s) in ``scenario``'s run parameters."""
    return float(node_params(run_params(scenario), 'plant').get('period', 0.01))


def run_scenario(scenario: Scenario, namespace: str = contract.DEFAULT_NAMESPACE,
                 sim_time: bool = True, ready_timeout: float = 20.0,
                 wall_timeout: float | None = None, stop_check=lambda: False,
                 period: float | None = None) -> Orchestrator:
    """Run the script to its end on an initialised rclpy context; returns the orchestrator.
    In lockstep the lease is given up at the end, also when the run fails."""
    node = Orchestrator(scenario, namespace, sim_time, period=period)
    executor = make_executor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + ready_timeout
        while not node.ready():
            if time.monotonic() > deadline:
                raise TimeoutError('the lift manager did not come up (command subscriber and '
                                   'enable/stop/estop/reset services)')
            executor.spin_once(timeout_sec=0.05)
        node.grant()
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
        node.done = True
        if node.context.ok():
            node.grant()
        executor.remove_node(node)
    return node


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='segment-lift orchestrate', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='bench_loaded')
    parser.add_argument('--namespace', default=contract.DEFAULT_NAMESPACE)
    parser.add_argument('--wall-time', action='store_true',
                        help='script times are wall time (real-time suite); default sim time')
    parser.add_argument('--period', type=float, default=None,
                        help="lockstep: the plant's period (s); default the scenario's")
    args, ros_args = parser.parse_known_args(argv if argv is not None else sys.argv[1:])
    rclpy.init(args=['orchestrator'] + ros_args)
    try:
        node = run_scenario(load_scenario(args.scenario), args.namespace, not args.wall_time,
                            period=args.period)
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
