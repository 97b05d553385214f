"""``plant``: the simulated dual-cylinder lift behind the contract's topics (DESIGN §3, §4).

Publishes ``plant/displacement`` (raw sensor reading, effort = net hydraulic force), the
simulation-only ``plant/true_displacement`` (ground truth position/velocity) and
``plant/pressures``; subscribes ``valve_command``.

Lockstep (``mode: lockstep``): the plant owns time. It publishes ``/clock`` and the measurement
for step k, waits for the ``valve_command`` stamped with step k's time, integrates to k+1 and
repeats. If the command for step k does not come within ``resend_timeout`` (wall clock) the
measurement for step k is sent again (the other nodes answer a repeated stamp with their
cached output), so a message lost while the graph is still discovering itself cannot stall
the loop. With ``start_paused`` the plant waits for a ``plant/start`` (std_srvs/Trigger)
call before step 0, so an orchestrator that needs seconds of discovery still commands the
scenario from t = 0. Real time (``mode: realtime``): a wall timer integrates every ``period`` with the
latest valve command held; a command older than ``command_timeout`` closes the valves.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .. import contract
from ..core.hydraulics import Disturbances, DualCylinderPlant, PlantParams
from ..core.sensor import DisplacementSensor, SensorParams
from ._runtime import declare, run_node

PRESSURE_JOINTS = ('left_cylinder_cap', 'left_cylinder_rod', 'right_cylinder_cap',
                   'right_cylinder_rod')


def _declare_dataclass(node: Node, prefix: str, instance) -> dict:
    """Declare one parameter per dataclass field (``prefix.field``); return the values."""
    values = {}
    for f in dataclasses.fields(instance):
        default = getattr(instance, f.name)
        unit = f.metadata.get('unit', '') if f.metadata else ''
        text = f'{prefix} {f.name.replace("_", " ")}{f" ({unit})" if unit else ""}; ' \
               f'see core/{ "hydraulics" if prefix != "sensor" else "sensor"}.py for the unit'
        if isinstance(default, list):
            value = declare(node, f'{prefix}.{f.name}', [float(v) for v in default],
                            text + ' — [left, right]')
        elif isinstance(default, int) and not isinstance(default, bool):
            value = declare(node, f'{prefix}.{f.name}', default, text)
        else:
            value = declare(node, f'{prefix}.{f.name}', float(default), text)
        values[f.name] = value
    return values


class PlantNode(Node):
    """Thin adapter around ``core.hydraulics.DualCylinderPlant`` and ``core.sensor``."""

    def __init__(self, node_name: str = 'plant', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.mode = declare(self, 'mode', 'lockstep', 'timing: lockstep (owns /clock) or realtime')
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f'mode must be lockstep or realtime, got {self.mode!r}')
        self.period = declare(self, 'period', 0.01, 'control/measurement period (s)', 1e-4, 1.0)
        self.seed = declare(self, 'seed', 0, 'random seed of the sensor model', 0, 2**31 - 1)
        initial = declare(self, 'initial_position', [0.0, 0.0],
                          'initial cylinder positions [left, right] (m)')
        self.resend_timeout = declare(self, 'resend_timeout', 0.3,
                                      'lockstep: resend the measurement if no valve command '
                                      'arrives within this wall time (s)', 0.05, 60.0)
        self.end_time = declare(self, 'end_time', 0.0,
                                'lockstep: stop stepping at this sim time (s); 0 = never',
                                0.0, 1e9)
        self.start_paused = declare(self, 'start_paused', False,
                                    'lockstep: wait for the plant/start service before step 0 '
                                    '(like a paused physics engine), so an orchestrator that '
                                    'joins late still sees the scenario from t = 0')
        self.start_subscribers = declare(self, 'start_subscribers', 1,
                                         'lockstep: matched plant/displacement subscriptions '
                                         'needed before step 0 (2 when a recorder must see '
                                         'the run from t = 0)', 1, 100)
        self.pace_topic = declare(self, 'pace_topic', '',
                                  'lockstep: std_msgs/Header stamps of an observer (the '
                                  'recorder\'s recorder/progress); step k waits until it has '
                                  'acknowledged step k - pace_lag, step 0 its first '
                                  '(latched) message (\'\' = off)')
        self.pace_lag = declare(self, 'pace_lag', 20, 'lockstep: steps an observer may lag',
                                1, 10000)
        self.command_timeout = declare(self, 'command_timeout', 0.1,
                                       'realtime: close the valves when the last command is '
                                       'older than this (s)', 0.001, 10.0)
        plant_values = _declare_dataclass(self, 'hydraulics', PlantParams())
        dist_values = _declare_dataclass(self, 'disturbance', Disturbances())
        sensor_values = _declare_dataclass(self, 'sensor', SensorParams())
        self.plant = DualCylinderPlant(PlantParams.from_dict(plant_values),
                                       Disturbances.from_dict(dist_values))
        self.plant.reset(np.asarray(initial, dtype=float))
        self.sensor = DisplacementSensor(SensorParams.from_dict(sensor_values), seed=self.seed)

        self.pub_meas = self.create_publisher(JointState, contract.PLANT_DISPLACEMENT,
                                              contract.LOOP_QOS)
        self.pub_true = self.create_publisher(JointState, 'plant/true_displacement',
                                              contract.LOOP_QOS)
        self.pub_pressure = self.create_publisher(JointState, contract.PLANT_PRESSURES,
                                                  contract.LOOP_QOS)
        self.sub_cmd = self.create_subscription(JointState, contract.VALVE_COMMAND,
                                                self._on_command, contract.LOOP_QOS)
        self.current = np.zeros(2)
        self.step_index = 0
        self.period_ns = contract.sec_to_ns(self.period)
        self._bad_logged: set[str] = set()
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == 'lockstep':
            self.pub_clock = self.create_publisher(ClockMsg, contract.CLOCK, 10)
            self._started = False
            self._finished = False
            self._last_send = 0.0
            self._released = not self.start_paused
            self._acknowledged = -1
            self._held_step = False
            if self.pace_topic:
                from std_msgs.msg import Header
                self.create_subscription(Header, self.pace_topic, self._on_progress,
                                         contract.LATCHED_QOS)
            self.create_service(Trigger, 'plant/start', self._on_start)
            self.create_timer(0.05, self._lockstep_watchdog, clock=self._wall)
        else:
            self._last_cmd_wall = -1e9
            self.create_timer(self.period, self._realtime_tick, clock=self._wall)
        self.get_logger().info(f'plant ready ({self.mode}, period {self.period} s, '
                               f'segment {self.plant.params.segment_mass:.0f} kg)')

    # -- time ------------------------------------------------------------------------------
    def _stamp_ns(self) -> int:
        if self.mode == 'lockstep':
            return self.step_index * self.period_ns
        return self.get_clock().now().nanoseconds

    # -- publishing ------------------------------------------------------------------------
    def _publish_step(self) -> None:
        stamp = self._stamp_ns()
        state = self.plant.state
        reading = self.sensor.read(stamp * 1e-9, state.position)
        self._reading = (stamp, reading)
        self._publish_cached()

    def _publish_cached(self) -> None:
        stamp, reading = self._reading
        state = self.plant.state
        if self.mode == 'lockstep':
            self.pub_clock.publish(ClockMsg(clock=contract.ns_to_stamp(stamp)))
        self.pub_true.publish(contract.make_joint_state(stamp, state.position, state.velocity,
                                                        state.net_force))
        self.pub_pressure.publish(contract.make_joint_state(
            stamp, [state.p_cap[0], state.p_rod[0], state.p_cap[1], state.p_rod[1]],
            names=PRESSURE_JOINTS))
        self.pub_meas.publish(contract.make_joint_state(stamp, reading, effort=state.net_force))
        self._last_send = time.monotonic()

    # -- lockstep --------------------------------------------------------------------------
    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        response.success = True
        response.message = 'already running' if self._released else 'simulation released'
        self._released = True
        return response

    def _lockstep_watchdog(self) -> None:
        if not self._started:
            observer_ready = not self.pace_topic or self._acknowledged >= 0
            if (self._released and observer_ready
                    and self.pub_meas.get_subscription_count() >= self.start_subscribers
                    and self.pub_true.get_subscription_count() >= self.start_subscribers - 1
                    and self.sub_cmd.get_publisher_count() > 0):
                self._started = True
                self._publish_step()
            return
        if (not self._finished and not self._held_step
                and time.monotonic() - self._last_send > self.resend_timeout):
            self._publish_cached()

    def _on_command(self, msg: JointState) -> None:
        try:
            sample = contract.read_joint_state(msg, require=('effort',))
        except contract.ContractError as err:
            self._log_once('command', f'valve_command refused: {err}')
            return
        current = np.clip(sample.effort, -self.plant.params.rated_current,
                          self.plant.params.rated_current)
        if self.mode == 'realtime':
            self.current = current
            self._last_cmd_wall = time.monotonic()
            return
        if not self._started or sample.stamp_ns != self._reading[0]:
            return  # a stale or early command: lockstep waits for the one of step k
        self.current = current
        if self.end_time > 0 and (self.step_index + 1) * self.period > self.end_time + 1e-9:
            if not self._finished:
                self._finished = True
                self.get_logger().info(f'end of simulation at {self.end_time} s')
            return
        self.plant.step(self.current, self.period)
        self.step_index += 1
        if self._paced_out():
            self._held_step = True     # published when the observer catches up
            return
        self._publish_step()

    def _paced_out(self) -> bool:
        return bool(self.pace_topic) and self._acknowledged < (
            (self.step_index - self.pace_lag) * self.period_ns)

    def _on_progress(self, msg) -> None:
        self._acknowledged = max(self._acknowledged, contract.stamp_to_ns(msg.stamp))
        if self._held_step and not self._paced_out():
            self._held_step = False
            self._publish_step()

    # -- real time -------------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        if time.monotonic() - self._last_cmd_wall > self.command_timeout:
            self.current = np.zeros(2)
        self.plant.step(self.current, self.period)
        self._publish_step()

    def _log_once(self, key: str, text: str) -> None:
        if key not in self._bad_logged:
            self._bad_logged.add(key)
            self.get_logger().warning(text)


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
