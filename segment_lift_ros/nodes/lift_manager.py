"""``lift_manager``: the orchestrator-facing side of the lift (docs/contract.md).

Adapter of :class:`core.stages.supervisor.LiftSupervisor`, which holds the state machine,
command validation and planning, interlocks and in-position logic:

* every ``filtered/displacement`` message produces exactly one ``reference`` with the same
  stamp (no points = no motion authority in IDLE, FAULT, ESTOP) and one ``state``;
* ``command`` goals are validated and planned; a refusal is logged, reported on ``status``
  (WARN) and changes nothing;
* services ``enable``, ``stop``, ``estop``, ``reset``, ``commission``; ``estop`` and a
  timer-found FAULT publish a no-authority reference at once (latest measurement stamp);
* the loop outputs (both control efforts, the valve command) are watched: FAULT when one
  stays behind, and the measurement → valve-command latency goes on ``status``;
* a node-clock timer trips the stale-measurement FAULT; a wall-clock watchdog only flags a
  stalled loop (a lockstep loop may legitimately pause);
* ``status`` (latched) on every change and every ``status_period``; ``in_position`` (latched).
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from ..core.stages.supervisor import PARAMETERS, LiftSupervisor, SupervisorConfig
from ..core.stages.timing import LoopTiming
from . import _adoption, _runtime

NODE_NAME = 'lift_manager'
HARDWARE_ID = 'segment_lift'
LEVELS = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


class LiftManagerNode(Node):
    """Topics and services around the lift supervisor."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._p = _runtime.declare_table(self, PARAMETERS)
        self.supervisor = LiftSupervisor(SupervisorConfig.from_flat(self._p))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._rx_node_ns: int | None = None   # node clock at the latest measurement
        self._rx_wall: float | None = None    # monotonic wall time of the same
        self._wall_stalled = False
        # Messages refused before the supervisor sees them count on status too.
        self._problems = _runtime.ProblemLog(self, on_report=self._refused_message)

        self._reference_pub = self.create_publisher(JointTrajectory, contract.REFERENCE,
                                                    contract.LOOP_QOS)
        self._state_pub = self.create_publisher(JointState, contract.STATE, contract.LOOP_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, contract.STATUS,
                                                 contract.LATCHED_QOS)
        self._in_position_pub = self.create_publisher(Bool, contract.IN_POSITION,
                                                      contract.LATCHED_QOS)
        self._in_position = False
        self._commissioning_report = ''
        _runtime.bounded_subscription(self, JointState, contract.FILTERED_DISPLACEMENT,
                                      self._on_measurement, contract.LOOP_QOS,
                                      contract.MAX_LOOP_MESSAGE_BYTES, self._problems)
        _runtime.bounded_subscription(self, JointTrajectory, contract.COMMAND, self._on_command,
                                      contract.LOOP_QOS, contract.MAX_COMMAND_BYTES,
                                      self._problems)
        # The loop outputs, watched for liveness and timed from the measurement.
        self._timing = LoopTiming()
        for name, topic in (('left', contract.effort_topic('left')),
                            ('right', contract.effort_topic('right')),
                            ('valve', contract.VALVE_COMMAND)):
            _runtime.bounded_subscription(self, JointState, topic,
                                          lambda msg, n=name: self._on_output(n, msg),
                                          contract.LOOP_QOS, contract.MAX_LOOP_MESSAGE_BYTES,
                                          self._problems)
        self.create_service(SetBool, contract.SRV_ENABLE, self._on_enable)
        # Raw readings, for commissioning (the sensor's own period and noise).
        self._raw: dict[int, list[float]] = {}
        _runtime.bounded_subscription(self, JointState, contract.PLANT_DISPLACEMENT,
                                      self._on_raw, contract.LOOP_QOS,
                                      contract.MAX_LOOP_MESSAGE_BYTES, self._problems)
        for name, request in ((contract.SRV_COMMISSION, self.supervisor.commission),
                              (contract.SRV_STOP, self.supervisor.stop),
                              (contract.SRV_ESTOP, self.supervisor.estop),
                              (contract.SRV_RESET, self.supervisor.reset)):
            self.create_service(Trigger, name, lambda req, res, r=request: self._serve(res, r))
        check_period = min(0.1, self._p['measurement_timeout'] / 5.0)
        self.create_timer(self._p['status_period'], self._publish_status)
        self.create_timer(check_period, self._check_measurement_age)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(check_period, self._check_wall_watchdog, clock=self._steady)
        self._in_position_pub.publish(Bool(data=False))
        self._publish_status()
        self.get_logger().info('lift_manager ready: IDLE')

    @property
    def state(self):
        return self.supervisor.state

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    @property
    def config(self):
        return self.supervisor.config.validation

    # --- the loop --------------------------------------------------------------------------

    def _on_measurement(self, msg: JointState) -> None:
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        try:
            sample = contract.read_joint_state(msg)
        except contract.ContractError as err:
            if not self.supervisor.gate.judge(stamp_ns, self._now_ns()).refused:
                self._reference_pub.publish(contract.make_disabled_reference(stamp_ns))
                self.supervisor.bad_measurement(str(err))
            else:
                self._problems.report('stamp', f'refused a malformed measurement with a '
                                      f'stamp outside the window ({stamp_ns} ns): {err}')
            self._flush()
            return
        try:
            reference = self.supervisor.step(stamp_ns, sample.position, self._now_ns(),
                                             self._raw.get(stamp_ns))
        except Exception as err:  # noqa: BLE001 - never die in the loop; fail safe
            reference = None
            self.supervisor.fault(f'internal error: {err!r}')
        if self.supervisor.last_verdict.refused:
            self._flush()               # a refused stamp is not a step: nothing published
            return
        self._timing.measured(stamp_ns)
        if reference is None:
            self._reference_pub.publish(contract.make_disabled_reference(stamp_ns))
        else:
            self._reference_pub.publish(contract.make_reference(stamp_ns, *reference))
        velocity = sample.velocity if sample.velocity is not None else [0.0, 0.0]
        self._state_pub.publish(contract.make_joint_state(stamp_ns, position=sample.position,
                                                          velocity=velocity))
        self._rx_node_ns = self.get_clock().now().nanoseconds
        self._rx_wall = time.monotonic()
        if self._wall_stalled:
            self._wall_stalled = False
            self.get_logger().info('filtered measurements flow again (wall clock)')
            self.supervisor.status_changed = True
        self._flush()

    def _flush(self) -> None:
        """Log the supervisor's events, publish in_position and a changed status."""
        for event in self.supervisor.drain_events():
            if event.kind == 'commissioning':
                self._commissioning_report = f'aborted: {event.reason}'
            if event.kind in ('refusal', 'stamp'):
                self._problems.report(event.kind, event.text)
            else:
                _runtime.log_at(self.get_logger(), event.level, event.text)
        if self.supervisor.commissioned is not None:
            self._adopt()
        if self.supervisor.in_position != self._in_position:
            self._in_position = self.supervisor.in_position
            self._in_position_pub.publish(Bool(data=self._in_position))
        if self.supervisor.status_changed:
            self._publish_status()

    def _disable_now(self) -> None:
        """A latched state found outside the loop: no motion authority at once."""
        stamp = self.supervisor.latest_stamp_ns
        if not self.supervisor.machine.enabled and stamp is not None:
            self._reference_pub.publish(contract.make_disabled_reference(stamp))

    def _on_raw(self, msg: JointState) -> None:
        try:
            sample = contract.read_joint_state(msg, allow_nonfinite=('position', 'effort'))
        except contract.ContractError:
            return                      # the filter refuses and counts it
        self._raw[sample.stamp_ns] = sample.position
        if len(self._raw) > 32:
            del self._raw[min(self._raw)]

    def _adopt(self) -> None:
        """A finished commissioning run: write its overlay and set it on the loop nodes."""
        outcome, self.supervisor.commissioned = self.supervisor.commissioned, None
        try:
            path = _adoption.write_overlay(outcome.overlay, self._p['commission_output']
                                           or _adoption.default_path())
        except OSError as err:
            path = f'(not written: {err})'
        self._commissioning_report = (f'done in {outcome.duration:.1f} s; overlay {path}\n'
                                      f'{outcome.result.describe()}')
        nodes = _adoption.set_on_nodes(self, outcome.overlay)
        self.get_logger().info(f'commissioning overlay written to {path}, set on {nodes}')

    def _refused_message(self, kind: str) -> None:
        if kind != 'refusal':                       # the supervisor counts its own refusals
            self.supervisor.status_changed = True

    def _on_output(self, name: str, msg: JointState) -> None:
        """A loop output answering a stamp: only a well-formed one counts as alive."""
        try:
            if name == 'valve':
                if len(msg.name) != 2:
                    raise contract.ContractError(f'{len(msg.name)} joints, need 2')
                stamp_ns = contract.read_joint_state(msg, require=('effort',)).stamp_ns
            else:
                stamp_ns = contract.read_effort(msg, name)[0]
        except contract.ContractError as err:
            self._problems.report('output', f'loop output {name} refused: {err}')
            return
        self.supervisor.output(name, stamp_ns)
        if name == 'valve':
            self._timing.answered(stamp_ns)

    # --- timers ----------------------------------------------------------------------------

    def _check_measurement_age(self) -> None:
        if self._rx_node_ns is None:
            return
        was_enabled = self.supervisor.machine.enabled
        self.supervisor.check_measurement_age(
            (self.get_clock().now().nanoseconds - self._rx_node_ns) * 1e-9)
        if was_enabled:
            self._disable_now()
        self._flush()

    def _check_wall_watchdog(self) -> None:
        if not self.supervisor.machine.enabled or self._rx_wall is None or self._wall_stalled:
            return
        age = time.monotonic() - self._rx_wall
        if age > self._p['measurement_timeout']:
            self._wall_stalled = True
            self.get_logger().warn(f'no filtered measurement for {age:.2f} s of wall time '
                                   '(flag only; the node-clock interlock decides)')
            self._publish_status()

    # --- requests --------------------------------------------------------------------------

    def _on_command(self, msg: JointTrajectory) -> None:
        try:
            self.supervisor.command(
                msg.joint_names, [p.positions for p in msg.points],
                [p.velocities for p in msg.points], [p.accelerations for p in msg.points],
                [contract.duration_to_sec(p.time_from_start) for p in msg.points],
                contract.stamp_to_ns(msg.header.stamp))
        finally:
            self._flush()

    def _answer(self, response, transition):
        response.success = transition.accepted
        response.message = transition.message
        self._disable_now()
        self._flush()
        return response

    def _serve(self, response, request):
        """A service call: the supervisor's answer; an internal error refuses, never kills."""
        try:
            return self._answer(response, request())
        except Exception as err:  # noqa: BLE001 - a request never takes the node down
            response.success, response.message = False, f'internal error: {err!r}'
            self.get_logger().error(response.message)
            return response

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        return self._serve(response, lambda: self.supervisor.enable(bool(request.data)))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        changed = {p.name: p.value for p in parameters}
        try:
            config = self.supervisor.with_values(changed)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._p.update(changed)
        self.supervisor.configure(config)
        return SetParametersResult(successful=True)

    # --- status ----------------------------------------------------------------------------

    def _publish_status(self) -> None:
        refused = sum(n for kind, n in self._problems.counts.items() if kind != 'refusal')
        level, message, values = self.supervisor.status(
            {'measurement_stalled_wall': str(self._wall_stalled).lower(),
             'refused_messages': str(refused),
             'commissioning': self._commissioning_report, **self._timing.summary()})
        status = DiagnosticStatus(name=NODE_NAME, hardware_id=HARDWARE_ID, level=LEVELS[level],
                                  message=message)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        stamp = self.supervisor.latest_stamp_ns
        array.header.stamp = (contract.ns_to_stamp(stamp) if stamp is not None
                              else self.get_clock().now().to_msg())
        self._status_pub.publish(array)


def main(args=None) -> int:
    return _runtime.run_node(LiftManagerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
