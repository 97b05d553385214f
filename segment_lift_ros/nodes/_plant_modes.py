"""The plant node's two timing modes as rclpy wiring (docs/contract.md §6.1, §6.2).

Each mode creates its own topics, services and timers on the plant node, orders the step's
messages and reacts to an accepted command or reference; the timing rules themselves are
``core.lockstep.LockstepPacer`` and ``RealtimePacer``. The plant node composes one of them
(``PlantNode.timing``) and keeps the common wiring: the three step topics, the command and
reference subscriptions and live parameters.
"""
from __future__ import annotations

import time
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from .. import contract, fast_messages, names
from ..core.lockstep import LockstepPacer, RealtimePacer, pace_topics
from ._diagnostics import status_array

# Lockstep start watchdog period (s, steady clock): checks the start condition and re-sends
# the last step's messages when the loop has not answered in time.
WATCHDOG_PERIOD = 0.05
HAND_BACK_SPIN_NS = 300_000   # the last part of a hand-back's wait, busy (a sleep wakes late)


class LockstepMode:
    """Lockstep: the plant owns ``/clock`` and steps on the valve command of each step.

    Wiring: ``/clock`` publisher, the optional pace observers (``pace_topic`` and
    ``extra_pace_topics``, latched) and
    script runner lease (``script_pace_topic``, latched), the ``plant/start`` service and a
    steady-clock watchdog that starts the run once the loop is matched and re-sends a step
    the loop has not answered.

    A step held for the script runner has its ``/clock`` published at once: the runner sees
    t_k, so it knows the loop has finished step k − 1 (the plant integrated past it) and acts
    on it; the step's measurement follows when the lease lets it go."""

    def __init__(self, node, values: dict, wall) -> None:
        self.node = node
        self.pacer = LockstepPacer.from_values(values)
        self.start_subscribers = values['start_subscribers']
        self.pub_clock = node.create_publisher(ClockMsg, contract.CLOCK, contract.CLOCK_QOS)
        self._clock_sent = -1              # stamp (ns) whose /clock went out ahead of its step
        for observer, topic in enumerate(pace_topics(values)):
            node.create_subscription(Header, topic, partial(self._on_progress, observer),
                                     contract.LATCHED_QOS)
        if values['script_pace_topic']:
            node.create_subscription(Header, values['script_pace_topic'], self._on_lease,
                                     contract.LATCHED_QOS)
        node.create_service(Trigger, contract.SRV_PLANT_START, self._on_start)
        node.create_timer(WATCHDOG_PERIOD, self._watchdog, clock=wall)

    @staticmethod
    def command_time() -> None:
        """None: no wall time for a command, in lockstep a command holds for its own step."""

    def publish(self, stamp: int, meas, truth, pressures) -> None:
        """``/clock`` first (unless it went out when the step was held), the measurement
        last: the loop runs on its arrival."""
        node = self.node
        if stamp != self._clock_sent:
            self.pub_clock.publish(fast_messages.clock(stamp))
        node.pub_true.publish(truth)
        node.pub_pressure.publish(pressures)
        node.pub_meas.publish(meas)
        self.pacer.last_send = time.monotonic()

    def on_command(self, stamp_ns: int, current) -> None:
        if self.pacer.command(stamp_ns, current):
            self._step_if_authorised()

    def on_reference(self) -> None:
        self._step_if_authorised()

    def _step_if_authorised(self) -> None:
        """Integrate step k once its command and its motion authority are in."""
        publish, ended = self.pacer.step_lift(self.node.lift)
        if ended:
            self.node.get_logger().info(f'end of simulation at {self.pacer.end_time} s')
        if publish:                   # else published when the pace observer catches up
            self.node.publish_step(self.pacer.stamp_ns)
        elif self.pacer.held and self.pacer.script_held:
            self._publish_held_clock()

    def _publish_held_clock(self) -> None:
        self._clock_sent = self.pacer.stamp_ns
        self.pub_clock.publish(fast_messages.clock(self._clock_sent))
        self.pacer.last_send = time.monotonic()

    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = True, self.pacer.release()
        return response

    def _watchdog(self) -> None:
        node = self.node
        if self.pacer.may_start(self.pacer.matched(
                node.pub_meas.get_subscription_count(), node.pub_true.get_subscription_count(),
                node.sub_cmd.get_publisher_count(), self.start_subscribers)):
            node.publish_step(self.pacer.stamp_ns)
        elif self.pacer.resend_due(time.monotonic()):
            node.publish_cached()
        elif (self.pacer.held and self.pacer.script_held
              and time.monotonic() - self.pacer.last_send > self.pacer.resend_timeout):
            self._publish_held_clock()       # /clock is best effort for a use_sim_time node

    def _on_progress(self, observer: int, msg: Header) -> None:
        if self.pacer.acknowledge(contract.stamp_to_ns(msg.stamp), observer,
                                  ready=msg.frame_id == names.PROGRESS_READY):
            self.node.publish_step(self.pacer.stamp_ns)

    def _on_lease(self, msg: Header) -> None:
        if self.pacer.grant(contract.stamp_to_ns(msg.stamp)):
            self.node.publish_step(self.pacer.stamp_ns)


class RealtimeMode:
    """Real time: a steady timer integrates one period per elapsed slot.

    Wiring: the period timer and ``plant/status`` (latched; late steps, missed periods),
    published at start and then every ``status_period`` s from the first command, so the
    status timer is phased after the end of a step, off the loop."""

    def __init__(self, node, values: dict, wall) -> None:
        self.node, self.wall = node, wall
        self.period = values['period']
        self.pacer = RealtimePacer(contract.sec_to_ns(self.period))
        self.pub_status = node.create_publisher(DiagnosticArray, names.PLANT_STATUS,
                                                contract.LATCHED_QOS)
        self._status_period, self._status_timer = values['status_period'], None
        self.pacer.start()                  # t_0 of the slots: the timer's start
        self._timer = node.create_timer(self.period, self.tick, clock=wall)
        self.publish_status()

    # -- the spin loop's deadline (``_runtime.spin_nodes`` with the real-time ``lead``) -----
    def next_deadline_ns(self) -> int:
        """The next slot (ns, monotonic: the pacer's clock)."""
        return self.pacer.next_slot_ns()

    def take_over(self) -> None:
        """The spin loop runs :meth:`tick` at each slot from now on: the timer stops."""
        self._timer.cancel()

    def run_deadline(self) -> None:
        self.tick()

    def hand_back(self) -> None:
        """The timer runs the slots again (after :meth:`take_over`; nothing otherwise):
        re-armed at the next slot to come, waited for here (at most one period, the last
        ``HAND_BACK_SPIN_NS`` busy, as the lead does) and that slot's step run at once, so
        the slots since the last loop's tick are integrated (counted as missed periods) and
        the timer's ticks fall on the slot grid again, behind it by the re-arm's own delay
        (µs). A timer re-armed between two slots would run every later step late by the
        same offset."""
        if not self._timer.is_canceled():
            return
        due = self.pacer.upcoming_slot_ns()    # the slots missed meanwhile: one tick's steps
        sleep_ns = due - time.monotonic_ns() - HAND_BACK_SPIN_NS
        if sleep_ns > 0:
            time.sleep(sleep_ns * 1e-9)
        while time.monotonic_ns() < due:
            pass
        self._timer.reset()
        self.tick()

    @staticmethod
    def command_time() -> float:
        """The wall time (s, monotonic) a command is held from, for the command timeout."""
        return time.monotonic()

    def publish(self, stamp: int, meas, truth, pressures) -> None:
        """The measurement first: the loop waits for it."""
        node = self.node
        node.pub_meas.publish(meas)
        node.pub_true.publish(truth)
        node.pub_pressure.publish(pressures)

    def on_command(self, stamp_ns: int, current) -> None:
        if self._status_timer is None:
            self._status_timer = self.node.create_timer(self._status_period,
                                                        self.publish_status, clock=self.wall)

    def on_reference(self) -> None:
        """Nothing to do: the timer steps, the guard holds the authority."""

    def tick(self) -> None:
        """One period per slot elapsed, the measurement stamped with its slot time."""
        tick = self.pacer.tick()
        if tick.steps:
            lift = self.node.lift
            lift.integrate(lift.guard.current(time.monotonic()), self.period, tick.steps)
            self.node.publish_step(tick.slot_ns + time.time_ns() - time.monotonic_ns())

    def publish_status(self) -> None:
        node = self.node
        self.pub_status.publish(status_array(node.get_fully_qualified_name(), 'segment_lift',
                                             *self.pacer.status(),
                                             node.get_clock().now().to_msg()))
