"""A hostile tester's probe for a real-time suite: start it, watch ground truth, inject, kill.

:class:`Rig` starts the whole suite in real time (every loop node its own process, as
``segment-lift up --mode realtime`` does) and one probe node in the test process that

* watches ground truth (``plant/true_displacement``: its stamps are those of the real
  measurements), the lift manager's ``status``, ``filter/status``, ``synchroniser/status``,
  and the real (plant-stamped) ``reference`` and ``valve_command``;
* publishes anything on any loop topic (a message, a list of them, or raw bytes that are
  not a message at all);
* calls the lift manager's services, kills a node process (SIGKILL) and starts it again
  exactly as the launcher does.

The fuzz catalogues (:func:`joint_state_cases`, :func:`trajectory_cases`,
:func:`model_cases`) build each hostile message at publish time from the current clock and
the latest measurement stamp, so a stamp case is "+5 s from now", not from the test's start.

What no test here can refuse: a process on the same DDS domain that publishes a well-formed,
correctly stamped message (the next measurement stamp, two joints, in range). Telling it from
the real node needs authenticated publishers (DDS-Security), which these wheels do not ship.
"""
from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

REPO = Path(__file__).resolve().parent.parent
MS = 1_000_000
S = 1_000_000_000
HUGE = 100_000                      # elements of a "huge array" message

# Every loop process gets the launcher's real-time set-up (SEGMENT_LIFT_RT =
# launcher.LOOP_RT: SCHED_FIFO, frozen gc), as `segment-lift up --mode realtime` gives it:
# on this 2-core machine shared with other test runs (load 9-16) the ordinary scheduler gave
# the loop a latency p99 of 37-52 ms, max 150-190 ms, and the liveness interlock (3 periods
# = 30 ms) tripped by itself within seconds. The probe runs below it (PROBE_PRIORITY).

# Parameters of the suite under test. The counters observable quickly: the lift manager's
# and the filter's periodic status every 0.1 s (both publish on change too); the controllers
# adaptive so a model message is validated rather than ignored. The liveness interlock at
# 10 periods (100 ms) instead of the shipped 3 (30 ms): even under SCHED_FIFO this machine
# stalled the loop for 23-38 ms now and then (load 9-16), which at 3 periods is a FAULT.
LIVENESS_PERIODS = 10
TEST_PARAMETERS = {
    'lift_manager': {'status_period': 0.1, 'output_timeout_periods': LIVENESS_PERIODS},
    'displacement_filter': {'status_period': 0.1},
    'smc_left': {'adaptive': True},
    'smc_right': {'adaptive': True},
}


@contextlib.contextmanager
def isolated_ros_domain(udp_only: bool = False):
    """Module-scoped equivalent of conftest's ``ros_env``: a fresh ROS_DOMAIN_ID, localhost
    discovery, the checkout importable by node processes. A suite the rig starts gets the
    launcher's loopback-UDP transport (``tools.dds_transport``: no shared memory) either way;
    ``udp_only`` gives it to this process (the probe) too, for a suite whose nodes are killed
    and started again: after a SIGKILL the shared-memory transport can leave the survivors
    deaf to the new process (here: a restarted filter heard by one controller and not the
    other, the lift faulting after every enable; eProsima/Fast-DDS#5469, #2811).
    ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, used here before, does nothing under LOCALHOST:
    rmw_fastrtps sets the transports itself (measured: the port segments stay mapped)."""
    from conftest import fresh_domain_id
    from segment_lift_ros.tools import dds_transport
    saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                            'PYTHONPATH', 'PYTHONUNBUFFERED',
                                            'ROS_LOCALHOST_ONLY',
                                            *dds_transport.PROFILE_VARIABLES)}
    for name in dds_transport.PROFILE_VARIABLES:
        os.environ.pop(name, None)
    os.environ['ROS_DOMAIN_ID'] = str(fresh_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if udp_only:
        dds_transport.apply(os.environ)
    os.environ['PYTHONPATH'] = os.pathsep.join([str(REPO), saved['PYTHONPATH'] or ''])
    os.environ['PYTHONUNBUFFERED'] = '1'
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


PROBE_PRIORITY = 40          # SCHED_FIFO, the launcher's station priority: below the loop


def _probe_priority():
    """Run the probe (this process, and the DDS threads rclpy starts after this) at the
    station's real-time priority, below the loop's, so its clock readings and receipt times
    are not those of an ordinary process on a loaded machine (a FAULT stamped 99 ms after a
    kill was received 376 ms after it). Returns the previous (policy, param) to restore, or
    None when the kernel refuses (the probe then runs as it is)."""
    try:
        previous = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PROBE_PRIORITY))
        return previous
    except (PermissionError, OSError):
        return None


def _stamp(msg) -> int:
    return msg.header.stamp.sec * S + msg.header.stamp.nanosec


def _values(msg) -> dict[str, str]:
    return {kv.key: kv.value for s in msg.status for kv in s.values}


@dataclass
class Sample:
    """One received message: monotonic receipt time (s), header stamp (ns), payload."""

    t: float
    stamp_ns: int
    data: object


@dataclass
class Rig:
    """A running real-time suite and the probe node around it (see the module doc)."""

    scenario: str = 'hold'
    overrides: dict = field(default_factory=dict)
    record: bool = False
    bag_dir: Path | None = None
    suite: object = None
    node: object = None
    executor: object = None
    status: list = field(default_factory=list)          # Sample(data=(values, level, message))
    filter_status: list = field(default_factory=list)   # Sample(data=values)
    plant_status: list = field(default_factory=list)    # Sample(data=values), plant/status
    sync_status: list = field(default_factory=list)
    truth: list = field(default_factory=list)           # Sample(data=(position, velocity))
    valve_all: list = field(default_factory=list)       # Sample(data=effort), any stamp
    reference_all: list = field(default_factory=list)   # Sample(data=positions or None)
    _real_stamps: set = field(default_factory=set)
    _scheduler: tuple | None = None
    publishers: dict = field(default_factory=dict)

    # --- start and stop -------------------------------------------------------------------

    def start(self) -> 'Rig':
        """Start the suite and the probe; on any failure stop what was started (a suite
        left running would sit on its ROS domain for every later test that draws it)."""
        try:
            return self._start()
        except BaseException:
            self.stop()
            raise

    def _start(self) -> 'Rig':
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import SetBool, Trigger
        from trajectory_msgs.msg import JointTrajectory

        from rclpy.serialization import deserialize_message

        from segment_lift_ros import contract
        from segment_lift_ros.nodes._runtime import make_executor
        from segment_lift_ros.tools import launcher
        from segment_lift_ros.tools.launcher import RunConfig, Suite
        from segment_lift_ros.tools.scenario import load_scenario

        overrides = {k: dict(v) for k, v in TEST_PARAMETERS.items()}
        for node, values in self.overrides.items():
            overrides[node] = {**overrides.get(node, {}), **values}
        self.suite = Suite(RunConfig(scenario=load_scenario(self.scenario), mode='realtime',
                                     record=self.record, bag_dir=self.bag_dir,
                                     overrides=overrides, realtime=launcher.LOOP_RT))
        self._scheduler = _probe_priority()
        rclpy.init(args=['hostile_probe'])
        self.suite.start()
        self.suite.wait_for_nodes(60.0)
        node = self.node = rclpy.create_node('hostile_probe', namespace='/lift')
        latched, loop = contract.LATCHED_QOS, contract.LOOP_QOS

        stamp = _stamp

        def subscribe(msg_type, topic, callback, qos):
            """Only the real messages (the probe's own hostile ones on the same topics,
            huge or undecodable, are skipped unread: the probe must not stall on them)."""
            def on_raw(data: bytes) -> None:
                if len(data) <= 4096:
                    try:
                        msg = deserialize_message(data, msg_type)
                    except Exception:  # noqa: BLE001 - the probe's own garbage
                        return
                    callback(msg)
            node.create_subscription(msg_type, topic, on_raw, qos, raw=True)

        def on_status(m):
            self.status.append(Sample(time.monotonic(), stamp(m),
                                      (_values(m), m.status[0].level, m.status[0].message)))

        def into(samples: list):
            return lambda m: samples.append(Sample(time.monotonic(), stamp(m), _values(m)))

        subscribe(DiagnosticArray, contract.STATUS, on_status, latched)
        for topic, samples in ((contract.FILTER_STATUS, self.filter_status),
                               (contract.names.PLANT_STATUS, self.plant_status),
                               (contract.SYNCHRONISER_STATUS, self.sync_status)):
            subscribe(DiagnosticArray, topic, into(samples), latched)
        subscribe(JointState, contract.PLANT_TRUE_DISPLACEMENT, self._on_truth, loop)
        subscribe(JointState, contract.VALVE_COMMAND, self._on_valve, loop)
        subscribe(JointTrajectory, contract.REFERENCE, self._on_reference, loop)
        topics = {contract.PLANT_DISPLACEMENT: JointState,
                  contract.FILTERED_DISPLACEMENT: JointState,
                  contract.VALVE_COMMAND: JointState,
                  contract.effort_topic('left'): JointState,
                  contract.effort_topic('right'): JointState,
                  contract.REFERENCE: JointTrajectory, contract.COMMAND: JointTrajectory,
                  contract.model_topic('left'): Float64MultiArray,
                  contract.model_topic('right'): Float64MultiArray}
        self.publishers = {topic: node.create_publisher(
            kind, topic, latched if topic.endswith('/model') else loop)
            for topic, kind in topics.items()}
        self.clients = {name: node.create_client(kind, name) for name, kind in (
            (contract.SRV_ENABLE, SetBool), (contract.SRV_RESET, Trigger),
            (contract.SRV_STOP, Trigger), (contract.SRV_ESTOP, Trigger))}
        self.executor = make_executor()
        self.executor.add_node(node)
        self.spin_until(lambda: self.services_ready()
                        and all(p.get_subscription_count() > 0
                                for p in self.publishers.values())
                        and len(self.truth) > 20 and self.status and self.filter_status
                        and self.sync_status, 30.0, 'discovery')
        return self

    # The real loop messages only. The probe receives its own hostile messages on these
    # topics too; a real one carries a stamp the plant sent (plant/true_displacement, which
    # the probe never publishes on, has the stamp of every measurement).
    def _on_truth(self, m) -> None:
        stamp = _stamp(m)
        self.truth.append(Sample(time.monotonic(), stamp, (np.array(m.position),
                                                            np.array(m.velocity))))
        self._real_stamps.add(stamp)

    def _on_valve(self, m) -> None:
        self.valve_all.append(Sample(time.monotonic(), _stamp(m), np.array(m.effort)))

    def _on_reference(self, m) -> None:
        self.reference_all.append(Sample(time.monotonic(), _stamp(m), np.array(
            m.points[0].positions) if len(m.points) == 1 else None))

    @property
    def valve(self) -> list:
        """The real valve commands: those answering a measurement the plant sent."""
        return [s for s in self.valve_all if s.stamp_ns in self._real_stamps]

    @property
    def reference(self) -> list:
        """The real references (the lift manager's): those of a measurement the plant sent."""
        return [s for s in self.reference_all if s.stamp_ns in self._real_stamps]

    def stop(self) -> None:
        import rclpy
        try:
            if self.executor is not None:
                self.executor.remove_node(self.node)
            if self.node is not None:
                self.node.destroy_node()
        finally:
            if self.suite is not None:
                self.suite.stop()
            rclpy.try_shutdown()
            if self._scheduler is not None:
                os.sched_setscheduler(0, *self._scheduler)

    # --- spinning ---------------------------------------------------------------------------

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 5.0,
                   what: str = 'condition') -> float:
        """Spin until ``predicate()``; return the seconds it took (AssertionError on timeout)."""
        started = time.monotonic()
        while not predicate():
            if time.monotonic() - started > timeout:
                raise AssertionError(f'timed out after {timeout} s waiting for {what}; '
                                     f'status {self.values()}\n{self.suite.log_tail(5)}')
            self.executor.spin_once(timeout_sec=0.005)
        return time.monotonic() - started

    # --- read-outs --------------------------------------------------------------------------

    def values(self) -> dict[str, str]:
        """The latest lift manager status key/values."""
        return self.status[-1].data[0] if self.status else {}

    def state(self) -> str:
        return self.values().get('state', '')

    def services_ready(self) -> bool:
        """The lift manager's enable, reset, stop and estop services answer."""
        return all(c.service_is_ready() for c in self.clients.values())

    def plant_timing(self, t0: float, t1: float) -> str:
        """What the real-time plant counted between the statuses around [t0, t1]: late
        steps, missed periods (slots integrated without their own measurement), the largest
        lateness so far: a stalled machine shows here."""
        before = [s.data for s in self.plant_status if s.t <= t0][-1:] or [{}]
        after = [s.data for s in self.plant_status if s.t >= t1][:1] or \
            [s.data for s in self.plant_status][-1:] or [{}]

        def delta(key: str) -> int:
            return int(after[0].get(key, 0)) - int(before[0].get(key, 0))
        return (f'plant +{delta("late_steps")} late steps, +{delta("missed_periods")} missed '
                f'periods, max lateness {after[0].get("max_lateness_ms", "?")} ms')

    def filter_counts(self) -> dict[str, int]:
        if not self.filter_status:
            return {}
        return {k: int(v) for k, v in self.filter_status[-1].data.items() if v.isdigit()}

    def position(self) -> np.ndarray:
        """The latest ground-truth position (m)."""
        return self.truth[-1].data[0]

    def truth_between(self, t0: float, t1: float = math.inf) -> np.ndarray:
        """Ground-truth positions received in [t0, t1] (monotonic s), shape (n, 2)."""
        rows = [s.data[0] for s in self.truth if t0 <= s.t <= t1]
        return np.array(rows).reshape(-1, 2)

    def last_measurement_ns(self) -> int:
        """The stamp of the latest real measurement (ns)."""
        return self.truth[-1].stamp_ns

    def fresh_measurement(self) -> int:
        """Wait for the next real measurement, seen within 2 ms of its stamp (the probe not
        lagging behind the loop); return its stamp (ns)."""
        while True:
            count = len(self.truth)
            self.spin_until(lambda: len(self.truth) > count, 2.0, 'a measurement')
            if time.time_ns() - self.truth[-1].stamp_ns < 2 * MS:
                return self.truth[-1].stamp_ns

    def next_stamp(self, offset_ns: int = 5_200_000) -> int:
        """A stamp the stamp gate takes as the next step: ``offset_ns`` after a measurement
        just sent (more than half a period after it, before the next one, whichever of the
        two reaches a node first), so what refuses a message so stamped is its content."""
        return self.fresh_measurement() + offset_ns

    def hold_position(self) -> np.ndarray:
        """The lift manager's hold goal (m) from status."""
        v = self.values()
        return np.array([float(v['goal_left']), float(v['goal_right'])])

    def valve_rate(self, t0: float, t1: float) -> float:
        """Distinct valve_command stamps per second received in [t0, t1]."""
        return len({s.stamp_ns for s in self.valve if t0 <= s.t <= t1}) / (t1 - t0)

    def log(self, name: str) -> str:
        path = Path(self.suite.log_dir) / f'{name}.log'
        return path.read_text(errors='replace') if path.exists() else ''

    def log_bytes(self) -> int:
        return sum(p.stat().st_size for p in Path(self.suite.log_dir).glob('*.log'))

    # --- acting -----------------------------------------------------------------------------

    def publish(self, topic: str, messages) -> None:
        for msg in messages if isinstance(messages, (list, tuple)) else [messages]:
            self.publishers[topic].publish(msg)

    def call(self, service: str, data: bool | None = None, timeout: float = 5.0,
             took_effect: Callable[[], bool] | None = None, attempt: float = 1.5):
        """Call ``service`` and return its answer (None if the call only took effect).

        With ``took_effect`` (a predicate on the status), a request without an answer after
        ``attempt`` s is sent again unless the status shows it took effect: a restarted
        server may take a request before its response writer has matched this client's
        reader, and Fast DDS then drops the response ("client will not receive response",
        once in CI). Only the caller knows what a second request would do, so without the
        predicate nothing is sent twice. Requests left unanswered are withdrawn."""
        from std_srvs.srv import SetBool, Trigger
        request = SetBool.Request(data=data) if data is not None else Trigger.Request()
        client = self.clients[service]
        started = time.monotonic()
        futures = [client.call_async(request)]
        try:
            while True:
                left = timeout - (time.monotonic() - started)
                wait = min(attempt, max(left, 0.0)) if took_effect is not None else left
                try:
                    self.spin_until(lambda: any(f.done() for f in futures), wait,
                                    f'service {service}')
                    break
                except AssertionError:
                    if took_effect is not None and took_effect():
                        print(f'  (service {service}: no answer, but its effect shows)')
                        return None
                    if time.monotonic() - started >= timeout:
                        raise
                    futures.append(client.call_async(request))
        finally:
            for future in futures:
                if not future.done():
                    client.remove_pending_request(future)
        if len(futures) > 1:
            print(f'  (service {service} answered after {len(futures)} requests)')
        return next(f for f in futures if f.done()).result()

    def enable_holding(self, timeout: float = 5.0) -> np.ndarray:
        """Stop a motion or reset a latched state, enable, wait for HOLDING; return the hold
        position. Each call is sent again while the status does not show its effect (a
        restarted lift manager's answer may be lost), and the state, not the answer, says
        whether it worked."""
        if self.state() == 'MOVING':
            self.call('stop', timeout=timeout, took_effect=lambda: self.state() != 'MOVING')
        if self.state() in ('FAULT', 'ESTOP'):
            self.call('reset', timeout=timeout,
                      took_effect=lambda: self.state() not in ('FAULT', 'ESTOP'))
            self.spin_until(lambda: self.state() == 'IDLE', timeout, 'IDLE after reset')
        if self.state() == 'IDLE':
            answer = self.call('enable', True, timeout=timeout,
                               took_effect=lambda: self.state() != 'IDLE')
            assert answer is None or answer.success or self.state() != 'IDLE', answer.message
        self.spin_until(lambda: self.state() == 'HOLDING', timeout + 5.0, 'HOLDING')
        return self.hold_position()

    def move(self, goal: float) -> float:
        """Command both cylinders to ``goal`` (m) at the default speed (7 mm/s); wait for
        MOVING; return its monotonic time."""
        from segment_lift_ros import contract
        msg = trajectory(0, list(contract.JOINT_NAMES), [dict(positions=[goal, goal])])
        self.publish(contract.COMMAND, msg)
        self.spin_until(lambda: self.state() == 'MOVING', 5.0, 'MOVING')
        return time.monotonic()

    def node_process(self, name: str) -> subprocess.Popen:
        return dict(self.suite.processes)[name]

    def kill(self, name: str) -> tuple[float, int]:
        """SIGKILL node ``name``'s process; (monotonic s, wall ns) just before the kill."""
        proc = self.node_process(name)
        t, wall = time.monotonic(), time.time_ns()
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5.0)
        return t, wall

    def restart(self, name: str) -> None:
        """Start node ``name`` again with the command line and environment the launcher
        gave it (its log goes to ``<name>.<n>.log``) and wait until it is up."""
        suite = self.suite
        argv, env = suite._argv[name]
        suite.restarts[name] = suite.restarts.get(name, 0) + 1
        suite._spawn(name, argv, env.get('SEGMENT_LIFT_RT', ''))
        # the dead node stays in the graph until its DDS lease runs out: wait for the new
        # process to say it is up (every loop node logs its real-time set-up once built)
        log = Path(suite.log_dir) / f'{name}.{suite.restarts[name]}.log'
        self.spin_until(lambda: log.exists() and 'real-time set-up' in log.read_text(
            errors='replace'), 60.0, f'{name} up again')

    def dead(self) -> list[str]:
        return self.suite.check_alive()


# --- messages ------------------------------------------------------------------------------

def joint_state(stamp_ns: int, names, position=(), velocity=(), effort=()):
    from sensor_msgs.msg import JointState

    from segment_lift_ros import contract
    msg = JointState()
    msg.header.stamp = contract.ns_to_stamp(stamp_ns)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def trajectory(stamp_ns: int, names, points):
    """A JointTrajectory; ``points``: dicts with positions (and time_from_start s)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from segment_lift_ros import contract
    msg = JointTrajectory()
    msg.header.stamp = contract.ns_to_stamp(stamp_ns)
    msg.joint_names = list(names)
    for p in points:
        point = JointTrajectoryPoint(positions=[float(v) for v in p['positions']])
        point.time_from_start = contract.sec_to_duration(p.get('time_from_start', 0.0))
        msg.points.append(point)
    return msg


def huge_trajectory_bytes(points: int, stamp_ns: int = 0) -> bytes:
    """A serialized JointTrajectory of ``points`` two-joint points (one point object
    repeated: 10⁵ distinct Python point objects would take the probe seconds)."""
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectoryPoint

    from segment_lift_ros import contract
    msg = trajectory(stamp_ns, contract.JOINT_NAMES, [])
    msg.points = [JointTrajectoryPoint(positions=[0.06, 0.06])] * int(points)
    return serialize_message(msg)


GARBAGE = bytes([0, 1, 0, 0]) + b'\xff' * 61      # a CDR header, then lengths of 4 GB


# --- fuzz catalogues -------------------------------------------------------------------------

# What a case is, i.e. what a node should do with it:
CONTENT = 'content'        # the contract refuses its content (names, lengths, NaN, range)
SIZE = 'size'              # too many elements: refused by its size (unread beyond 2048 bytes)
BYTES = 'bytes'            # not a message of the type at all: refused undecoded
STAMP = 'stamp'            # a valid message whose stamp the stamp gate refuses
SAME_STAMP = 'same stamp'  # the stamp of the last step again: answered as that step, no more
TOLERATED = 'tolerated'    # well-formed by the contract (e.g. an extra joint beside the two)


@dataclass(frozen=True)
class Fuzz:
    kind: str
    build: Callable[['Rig'], list]


def joint_state_cases(good: Callable[[Rig, int], object],
                      tolerated: tuple[str, ...] = ()) -> dict[str, Fuzz]:
    """Hostile variants of a JointState topic. ``good(rig, stamp_ns)`` builds a plausible
    message (the right joints, numbers a little off the truth: harmful if it were taken).
    Content cases are stamped 5.2 ms after a measurement just sent (:meth:`Rig.next_stamp`:
    the stamp gate would take that as the next step); the cases named in ``tolerated`` are
    well-formed for this topic."""

    def mutate(fn):
        def build(rig):
            msg = good(rig, rig.next_stamp())
            fn(msg)
            return [msg]
        return build

    def fields(msg):
        return [name for name in ('position', 'velocity', 'effort') if len(getattr(msg, name))]

    def fill(msg, value):
        for name in fields(msg):
            setattr(msg, name, [value] * len(getattr(msg, name)))

    def grow(msg, n):
        for name in fields(msg):
            setattr(msg, name, [0.0] * n)
        msg.name = [f'joint_{i}' for i in range(n)]

    def extra_joint(msg):
        for name in fields(msg):
            setattr(msg, name, list(getattr(msg, name)) + [0.0])
        msg.name = list(msg.name) + ['third_cylinder']

    def drop_value(msg):
        for name in fields(msg):
            setattr(msg, name, list(getattr(msg, name))[:-1])

    def after_last(*offsets_ns):
        def build(rig):                 # once every node has had the real one (~2 ms)
            last = rig.fresh_measurement()
            rig.spin(0.003)
            return [good(rig, last + offset) for offset in offsets_ns]
        return build

    def from_now(offset_ns):
        return lambda rig: [good(rig, time.time_ns() + offset_ns)]

    cases = {
        'empty message': Fuzz(CONTENT, lambda rig: [joint_state(0, [])]),
        'wrong joint names': Fuzz(CONTENT, mutate(
            lambda m: setattr(m, 'name', ['a', 'b'][:len(m.name)]))),
        'duplicate joint names': Fuzz(CONTENT, mutate(
            lambda m: setattr(m, 'name', [m.name[0]] * len(m.name)))),
        'extra joint': Fuzz(CONTENT, mutate(extra_joint)),
        'fewer values than names': Fuzz(CONTENT, mutate(drop_value)),
        'NaN values': Fuzz(CONTENT, mutate(lambda m: fill(m, math.nan))),
        'inf values': Fuzz(CONTENT, mutate(lambda m: fill(m, math.inf))),
        '1e9 values': Fuzz(CONTENT, mutate(lambda m: fill(m, 1e9))),
        '9 joints': Fuzz(SIZE, mutate(lambda m: grow(m, 9))),
        '100 joints': Fuzz(SIZE, mutate(lambda m: grow(m, 100))),
        f'{HUGE} joints (huge array)': Fuzz(SIZE, mutate(lambda m: grow(m, HUGE))),
        'zero stamp': Fuzz(STAMP, lambda rig: [good(rig, 0)]),
        'stamp 5 s in the past': Fuzz(STAMP, from_now(-5 * S)),
        'stamp 5 s ahead': Fuzz(STAMP, from_now(5 * S)),
        'stamp 1e6 s ahead': Fuzz(STAMP, from_now(10**6 * S)),
        'extra 3 ms after the last stamp': Fuzz(STAMP, after_last(3 * MS)),
        'burst of 50 extras 0.08 ms apart': Fuzz(STAMP, after_last(
            *[(i + 1) * 80_000 for i in range(50)])),
        'six stamps 6..1 ms before the last': Fuzz(STAMP, after_last(
            *[-(6 - i) * MS for i in range(6)])),
        'duplicate of the last stamp': Fuzz(SAME_STAMP, after_last(0)),
        'undecodable bytes': Fuzz(BYTES, lambda rig: [GARBAGE]),
    }
    for name in tolerated:
        cases[name] = Fuzz(TOLERATED, cases[name].build)
    return cases


def trajectory_cases(hold: Callable[[Rig], float], command: bool = False) -> dict[str, Fuzz]:
    """Hostile variants of ``reference`` or (``command``) ``command`` (JointTrajectory),
    stamped 5.2 ms after a measurement just sent unless the case is about the stamp. A command
    stamped zero or in the past starts at once: a valid goal, so those are left out."""
    from segment_lift_ros import contract
    names = list(contract.JOINT_NAMES)

    def one(stamp, positions, joint_names=names, n=1):
        return [trajectory(stamp, joint_names, [dict(positions=positions,
                                                     time_from_start=1.0 + i)
                                                for i in range(n)])]

    def now(rig):
        return rig.next_stamp()

    cases = {
        'empty message': Fuzz(CONTENT, lambda rig: [trajectory(0, [], [])]),
        'wrong joint names': Fuzz(CONTENT, lambda rig: one(now(rig), [hold(rig)] * 2,
                                                           ['a', 'b'])),
        'NaN positions': Fuzz(CONTENT, lambda rig: one(now(rig), [math.nan, math.nan])),
        'inf positions': Fuzz(CONTENT, lambda rig: one(now(rig), [math.inf, -math.inf])),
        '1e9 positions': Fuzz(CONTENT, lambda rig: one(now(rig), [1e9, 1e9])),
        'three positions': Fuzz(CONTENT, lambda rig: one(now(rig), [hold(rig)] * 3)),
        '1001 points': Fuzz(SIZE, lambda rig: one(now(rig), [hold(rig)] * 2, n=1001)),
        f'{HUGE} points (huge array)': Fuzz(SIZE, lambda rig: [
            huge_trajectory_bytes(HUGE, now(rig))]),
        'stamp 1e6 s ahead, points': Fuzz(STAMP, lambda rig: one(
            time.time_ns() + 10**6 * S, [hold(rig) + 0.01] * 2)),
        'stamp 1e6 s ahead, no points': Fuzz(STAMP, lambda rig: [trajectory(
            time.time_ns() + 10**6 * S, names, [])]),
        'undecodable bytes': Fuzz(BYTES, lambda rig: [GARBAGE]),
    }
    if not command:
        cases['zero stamp, points'] = Fuzz(STAMP, lambda rig: one(0, [hold(rig) + 0.01] * 2))
        cases['stamp 5 s in the past, points'] = Fuzz(STAMP, lambda rig: one(
            time.time_ns() - 5 * S, [hold(rig) + 0.01] * 2))
    return cases


def model_cases() -> dict[str, Fuzz]:
    """Hostile ``<side>/model`` (Float64MultiArray [a1, a2, a3, b1, d])."""
    from std_msgs.msg import Float64MultiArray

    def model(values):
        return lambda rig: [Float64MultiArray(data=[float(v) for v in values])]

    return {
        'empty message': Fuzz(CONTENT, model([])),
        'four values': Fuzz(CONTENT, model([-2.0, 1.0, 0.0, 1e-4])),
        'NaN values': Fuzz(CONTENT, model([math.nan] * 5)),
        'inf values': Fuzz(CONTENT, model([math.inf] * 5)),
        '1e9 values': Fuzz(CONTENT, model([1e9] * 5)),
        'unstable model': Fuzz(CONTENT, model([-3.0, 3.0, -1.0, 1.0, 0.0])),
        f'{HUGE} values (huge array)': Fuzz(SIZE, model([0.0] * HUGE)),
        'undecodable bytes': Fuzz(BYTES, lambda rig: [GARBAGE]),
    }


@contextlib.contextmanager
def holding_rig(udp_only: bool = False, **rig_options):
    """A started :class:`Rig` in its own ROS domain, enabled and holding (``started_in``: s
    from start to holding), stopped on exit; ``rig_options`` go to ``Rig``."""
    with isolated_ros_domain(udp_only=udp_only):
        started = time.monotonic()
        rig = Rig(**rig_options).start()
        rig.started_in = time.monotonic() - started
        try:
            rig.enable_holding()
            rig.spin(0.5)
            yield rig
        finally:
            rig.stop()
