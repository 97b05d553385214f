"""``segment-lift up`` degrades instead of dying: a killed recorder is restarted into a new bag
while the loop runs on; a killed loop node is reported and nothing else is torn down."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from segment_lift_ros.tools.two_hosts import wait_for_line

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _pids(up_line: str) -> dict[str, int]:
    """Process name -> pid from the launcher's 'suite up ... (..., host all: name pid, ...)'."""
    listed = re.search(r'host \w+: ([^)]*)\)', up_line).group(1)
    return {name: int(pid) for name, pid in (part.split() for part in listed.split(', '))}


def _text(path: Path) -> str:
    return path.read_text(errors='replace') if path.exists() else ''


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'


class LoopWatch:
    """Receive times of valve commands, in this test's own rclpy context."""

    def __init__(self) -> None:
        import rclpy
        from sensor_msgs.msg import JointState

        from segment_lift_ros import contract
        from segment_lift_ros.nodes._runtime import make_executor
        rclpy.init(args=['degrade_watch'])
        self.node = rclpy.create_node('degrade_watch', namespace='/lift')
        self.valve: list[float] = []
        self.node.create_subscription(JointState, contract.VALVE_COMMAND,
                                      lambda _m: self.valve.append(time.monotonic()),
                                      contract.LOOP_QOS)
        self.executor = make_executor()
        self.executor.add_node(self.node)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def rate(self, t0: float, t1: float) -> float:
        return sum(t0 <= t <= t1 for t in self.valve) / (t1 - t0)

    def worst_gap(self, t0: float, t1: float) -> float:
        times = [t for t in self.valve if t0 <= t <= t1]
        return max((b - a for a, b in zip(times, times[1:])), default=float('inf'))

    def close(self) -> None:
        import rclpy
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()


def test_killed_recorder_is_restarted_into_a_new_bag_and_a_killed_loop_node_is_reported(
        ros_env, tmp_path):
    from segment_lift_ros.bagio import read_topic_messages

    bag = tmp_path / 'bag'
    log = tmp_path / 'launcher.log'
    launcher = subprocess.Popen(
        [sys.executable, '-m', 'segment_lift_ros.tools.cli', 'up', '--mode', 'realtime',
         '--bag', str(bag), '--restarts', '2'],
        stdout=open(log, 'w'), stderr=subprocess.STDOUT, env=ros_env, start_new_session=True)
    watch = None
    try:
        up_line = wait_for_line(log, 'suite up', 60.0, launcher)
        children = _pids(up_line)
        logs = Path(re.search(r'logs in (\S+?);', up_line).group(1))
        assert {'recorder', 'plant', 'smc_left', 'synchroniser'} <= set(children), children
        watch = LoopWatch()
        watch.spin(2.0)

        # 1. the recorder dies: restarted into <bag>-2, the loop never pauses
        killed_at, killed_wall_ns = time.monotonic(), time.time_ns()
        os.kill(children['recorder'], signal.SIGKILL)
        line = wait_for_line(log, 'recorder exited', 10.0, launcher)
        assert 'restarted (1/2)' in line and f'{bag}-2' in line, line
        # the new recorder's own log (the graph may still list the killed one for a while)
        deadline = time.monotonic() + 30.0
        while 'recording /lift/plant/displacement' not in _text(logs / 'recorder.1.log'):
            assert time.monotonic() < deadline, 'the restarted recorder never subscribed'
            watch.spin(0.2)
        watch.spin(3.0)
        assert launcher.poll() is None
        # the loop keeps running (100 Hz); this watcher is an ordinary process on a busy
        # machine and under-counts, so only half the rate is asserted (timing: the bench)
        assert watch.rate(killed_at, time.monotonic()) > 50.0
        # no pause for the restart (this watcher is an ordinary process on a busy machine:
        # its own gaps, not the loop's, set the bound)
        assert watch.worst_gap(killed_at, time.monotonic()) < 0.5
        restarted = int(re.search(r'as pid (\d+)', line).group(1))
        assert restarted != children['recorder'] and _alive(restarted)

        # 2. a loop node dies: reported clearly, nothing else is stopped
        os.kill(children['smc_left'], signal.SIGKILL)
        line = wait_for_line(log, 'loop node smc_left exited', 10.0, launcher)
        assert 'keeps running' in line
        watch.spin(1.0)
        assert launcher.poll() is None
        for name in ('plant', 'smc_right', 'synchroniser', 'lift_manager'):
            assert _alive(children[name]), name
        assert _alive(restarted)
    finally:
        if watch is not None:
            watch.close()
        if launcher.poll() is None:
            os.killpg(launcher.pid, signal.SIGINT)
        code = launcher.wait(30.0)
    assert code == 0, log.read_text()[-3000:]
    # the restarted recorder's bag is closed cleanly and holds the loop after the kill
    second = read_topic_messages(Path(f'{bag}-2'), ['plant/displacement', 'valve_command'])
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for _, m in second.records['plant/displacement']]
    assert len(stamps) > 50 and min(stamps) > killed_wall_ns      # recorded after the kill
    assert len(second.records['valve_command']) > 50


class _Exited:
    """A station process that has exited (what ``supervise_once`` polls)."""

    pid, returncode = 424242, 1

    def poll(self) -> int:
        return 1


def test_a_given_up_pace_observer_releases_the_lockstep_plant_and_a_restart_does_not():
    from segment_lift_ros.tools.launcher import RunConfig, Suite
    from segment_lift_ros.tools.scenario import load_scenario

    scenario = load_scenario('adaptive_loaded')              # runs the identifier
    lockstep = Suite(RunConfig(scenario=scenario, restarts=0))
    assert lockstep._paces_on('recorder') and lockstep._paces_on('identifier')
    assert not lockstep._paces_on('link_watch')
    assert not Suite(RunConfig(scenario=scenario, mode='realtime'))._paces_on('identifier')
    assert not Suite(RunConfig(scenario=load_scenario('bench_loaded'), restarts=0)
                     )._paces_on('identifier')
    released: list = []
    lockstep._release_pace = lambda: released.append(1) or 'plant no longer waits'
    lockstep.processes = [('identifier', _Exited())]
    said = lockstep.supervise_once(report=lambda text: None)
    assert released == [1] and 'not restarted' in said[0] and 'no longer waits' in said[0]
    # a restart (restarts left) does not release: the new observer's ready rejoins
    again = Suite(RunConfig(scenario=scenario, restarts=1))
    again._release_pace = lambda: released.append(2) or 'released'
    again._spawn = lambda *args, **kwargs: None
    again._argv['identifier'] = ([sys.executable, '-c', 'pass'], {})
    again.processes = [('identifier', _Exited())]
    again.pid = lambda name: 0
    said = again.supervise_once(report=lambda text: None)
    assert released == [1] and 'restarted (1/1)' in said[0]
