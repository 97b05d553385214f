"""The operator station's view of the link to the control cabinet: ``link_status``.

Runs on the station beside the recorder. It hears the lift manager's ``state`` (100 Hz from
the cabinet) and publishes ``link_status`` (diagnostic_msgs/DiagnosticArray, latched) at once
on every change and every ``publish_period`` s: ``link`` = ``waiting`` (nothing heard yet),
``up`` or ``down`` (no ``state`` for ``timeout`` s), with the number of gaps, the wall time
and the cabinet stamps of the last one (``last_gap_s``, ``last_before_stamp_ns``,
``first_after_stamp_ns``). The recorder records it with the namespace, so a bag made on the
station shows where its data stopped and resumed and why, beside the gap itself in every
cabinet topic. The cabinet does not depend on it: the loop never waits for the station.
"""
from __future__ import annotations

import sys
import time

from ..names import LINK_STATUS


class LinkState:
    """Up/down bookkeeping of one heartbeat stream (ROS-free; wall seconds, stamps ns)."""

    def __init__(self, timeout: float) -> None:
        self.timeout = float(timeout)
        self.state = 'waiting'
        self.gaps = 0
        self.last_rx: float | None = None
        self.last_stamp_ns: int | None = None
        self.down_since: float | None = None
        self.down_stamp_ns: int | None = None
        self.last_gap_s = 0.0
        self.last_gap = (0, 0)           # (last stamp before, first stamp after), ns

    def heard(self, now: float, stamp_ns: int) -> bool:
        """A message arrived; True when this changes the state (waiting/down -> up)."""
        changed = self.state != 'up'
        if self.state == 'down':
            self.gaps += 1
            self.last_gap_s = now - self.down_since
            self.last_gap = (self.down_stamp_ns or 0, stamp_ns)
        self.state = 'up'
        self.last_rx = now
        self.last_stamp_ns = stamp_ns
        return changed

    def check(self, now: float) -> bool:
        """True when silence has just turned the link down."""
        if self.state != 'up' or now - self.last_rx <= self.timeout:
            return False
        self.state = 'down'
        self.down_since = self.last_rx
        self.down_stamp_ns = self.last_stamp_ns
        return True

    def values(self, now: float) -> dict[str, str]:
        out = {'link': self.state, 'gaps': str(self.gaps), 'last_gap_s': f'{self.last_gap_s:.3f}',
               'last_before_stamp_ns': str(self.last_gap[0]),
               'first_after_stamp_ns': str(self.last_gap[1])}
        if self.state == 'down':
            out['down_for_s'] = f'{now - self.down_since:.3f}'
            out['down_after_stamp_ns'] = str(self.down_stamp_ns)
        return out


def make_node(timeout: float = 0.3, publish_period: float = 1.0, **kwargs):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from .. import contract

    class LinkWatchNode(Node):
        def __init__(self) -> None:
            super().__init__('link_watch', **kwargs)
            self.declare_parameter('timeout', float(timeout))
            self.declare_parameter('publish_period', float(publish_period))
            self.link = LinkState(self.get_parameter('timeout').value)
            self._pub = self.create_publisher(DiagnosticArray, LINK_STATUS,
                                              contract.LATCHED_QOS)
            self.create_subscription(JointState, contract.STATE, self._on_state,
                                     contract.LOOP_QOS)
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(min(0.05, self.link.timeout / 4), self._check, clock=steady)
            self.create_timer(self.get_parameter('publish_period').value, self.publish,
                              clock=steady)
            self.publish()

        def _on_state(self, msg) -> None:
            stamp = msg.header.stamp
            if self.link.heard(time.monotonic(), stamp.sec * 1_000_000_000 + stamp.nanosec):
                if self.link.gaps:
                    self.get_logger().info(
                        f'link to the cabinet up again after {self.link.last_gap_s:.2f} s '
                        f'(gap {self.link.gaps})')
                self.publish()

        def _check(self) -> None:
            if self.link.check(time.monotonic()):
                self.get_logger().warning(f'link to the cabinet down: no {contract.STATE} '
                                          f'for {self.link.timeout:.2f} s')
                self.publish()

        def publish(self) -> None:
            values = self.link.values(time.monotonic())
            level = {'up': DiagnosticStatus.OK, 'waiting': DiagnosticStatus.WARN}.get(
                values['link'], DiagnosticStatus.ERROR)
            status = DiagnosticStatus(name='link_watch', hardware_id='segment_lift',
                                      level=level, message=f'link {values["link"]}')
            status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
            array = DiagnosticArray(status=[status])
            array.header.stamp = self.get_clock().now().to_msg()
            self._pub.publish(array)

    return LinkWatchNode()


def main(argv: list[str] | None = None) -> int:
    from ..nodes._runtime import run_node
    return run_node(make_node, argv if argv is not None else sys.argv)


if __name__ == '__main__':
    sys.exit(main())
