"""``segment-lift commission``: commission a running suite that holds the segment.

Calls the lift manager's ``commission`` service (std_srvs/Trigger), then follows ``status``
until the run ends (COMMISSIONING -> HOLDING), and prints what was identified and where the
params overlay was written (the lift manager sets it live on the loop nodes as well; load it
with ``--params-file`` on the next start). Exit code 0 when it finished, 1 when it was
refused or aborted, 2 on a timeout.

    segment-lift commission [--namespace /lift] [--timeout 120] [--sim-time]
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from .. import contract
from ..nodes._runtime import make_executor


def _status_values(msg: DiagnosticArray) -> dict[str, str]:
    for status in msg.status:
        if status.name == 'lift_manager':
            return {kv.key: kv.value for kv in status.values}
    return {}


def commission(namespace: str, timeout: float, sim_time: bool) -> tuple[int, str]:
    """Run one commissioning on an initialised rclpy context: (exit code, report text)."""
    node = rclpy.create_node('commission_client', namespace=namespace,
                             parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
    executor = make_executor()
    executor.add_node(node)
    latest: dict[str, str] = {}
    node.create_subscription(DiagnosticArray, contract.STATUS,
                             lambda msg: latest.update(_status_values(msg)),
                             contract.LATCHED_QOS)
    client = node.create_client(Trigger, contract.SRV_COMMISSION)
    deadline = time.monotonic() + timeout
    try:
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                return 2, f'no {contract.SRV_COMMISSION} service in {namespace}'
            executor.spin_once(timeout_sec=0.05)
        future = client.call_async(Trigger.Request())
        while not future.done():
            executor.spin_once(timeout_sec=0.05)
        response = future.result()
        if not response.success:
            return 1, f'refused: {response.message}'
        seen_running = False
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            state = latest.get('state', '')
            seen_running |= state == 'COMMISSIONING'
            report = latest.get('commissioning', '')
            if seen_running and state != 'COMMISSIONING' and report:
                code = 0 if report.startswith('done') else 1
                return code, f'{state}: commissioning {report}'
        return 2, f'commissioning did not end within {timeout:.0f} s'
    finally:
        executor.remove_node(node)
        node.destroy_node()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='segment-lift commission', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--namespace', default=contract.DEFAULT_NAMESPACE)
    parser.add_argument('--timeout', type=float, default=120.0, help='wall seconds')
    parser.add_argument('--sim-time', action='store_true',
                        help='the suite runs in lockstep (use_sim_time)')
    args, ros_args = parser.parse_known_args(argv if argv is not None else sys.argv[1:])
    rclpy.init(args=['commission'] + ros_args)
    try:
        code, text = commission(args.namespace, args.timeout, args.sim_time)
    finally:
        rclpy.try_shutdown()
    print(text)
    return code


if __name__ == '__main__':
    sys.exit(main())
