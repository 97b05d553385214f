"""The composed suite: loop nodes as separate nodes in one process (``--single-process``,
``--composed``), or any subset of nodes as one process (the launcher hosts the plant and its
``loop_timing`` monitor this way in the separate-process suite).

The same node classes as the separate executables, with the same params file, talking over
the same topics: every topic still goes out over DDS to other processes (recorder,
orchestrator, probes), while between the nodes of this process a message is handed over as
the same object by the intra-process bus (``tools.intra_process``; ``--no-intra-process``
turns it off and every hop goes through DDS, as between processes). A lockstep run gives the
same numbers for the same seed either way. The real-time set-up (``SEGMENT_LIFT_RT``,
``nodes._realtime``) is applied before ``rclpy.init`` and, for the gc, once every node is
built.

    python -m segment_lift_ros.tools.single_process --nodes plant,... [--no-intra-process]
        --ros-args ...

``SEGMENT_LIFT_PROFILE=<path>`` (development): the spin runs under cProfile and its stats
are written to ``<path>.<pid>`` at exit (``python -m pstats``).
"""
from __future__ import annotations

import os
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter

from ..nodes._runtime import BUS_LOOK_PERIOD, init_with_stop_flag, realtime_ready, spin_nodes

LOOP = ('plant', 'displacement_filter', 'lift_manager', 'smc_left', 'smc_right',
        'synchroniser')
OPTIONAL = ('identifier', 'loop_timing', 'link_watch')
# A development aid: the composed process's spin under cProfile, stats written to this path.
PROFILE_ENV = 'SEGMENT_LIFT_PROFILE'


def build_nodes(names: list[str]):
    """The nodes ``names`` (in that order; ``loop_timing`` takes the plant's period)."""
    unknown = [n for n in names if n not in LOOP + OPTIONAL]
    if unknown:
        raise ValueError(f'unknown nodes {unknown}; known: {", ".join(LOOP + OPTIONAL)}')
    nodes = []
    for name in names:
        if name == 'plant':
            from ..nodes.plant import PlantNode
            nodes.append(PlantNode(parameter_overrides=[Parameter('use_sim_time', value=False)]))
        elif name == 'displacement_filter':
            from ..nodes.displacement_filter import DisplacementFilterNode
            nodes.append(DisplacementFilterNode())
        elif name == 'lift_manager':
            from ..nodes.lift_manager import LiftManagerNode
            nodes.append(LiftManagerNode())
        elif name in ('smc_left', 'smc_right'):
            from ..nodes.smc_controller import SMCControllerNode
            nodes.append(SMCControllerNode(name))
        elif name == 'synchroniser':
            from ..nodes.synchroniser import SynchroniserNode
            nodes.append(SynchroniserNode())
        elif name == 'identifier':
            from ..nodes.identifier import IdentifierNode
            nodes.append(IdentifierNode())
        elif name == 'loop_timing':
            from .loop_timing import make_node
            plant = next((n for n in nodes if n.get_name() == 'plant'), None)
            nodes.append(make_node(period=plant.period if plant is not None else None))
        elif name == 'link_watch':
            from .link_watch import make_node as make_link_watch
            nodes.append(make_link_watch())
    return nodes


# s (steady clock): how often the composed process reports new held DDS write failures
WRITE_FAILURE_CHECK_PERIOD = 1.0


class WriteFailureWatch:
    """Logs a warning on ``node`` when held DDS writes of the bus failed since the last look
    (``intra_process.write_failures_since``): every ``period`` s on a steady-clock timer, so
    a lost copy for the recorder or a station shows while the process runs, and once more
    with :meth:`check` at shutdown for what came after the last look."""

    def __init__(self, node, period: float = WRITE_FAILURE_CHECK_PERIOD) -> None:
        from rclpy.clock import Clock, ClockType

        from . import intra_process
        self._node, self._since = node, intra_process.write_failures_since
        self._seen = intra_process.WRITE_FAILURES['count']
        self.timer = node.create_timer(period, self.check,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self, prefix: str = '') -> None:
        self._seen, warning = self._since(self._seen)
        if warning:
            self._node.get_logger().warning(prefix + warning)


def look_period(nodes) -> float | None:
    """How long in-process deliveries run between two looks at the executor: a real-time
    plant's chains end with their valve command, so they run to their end (None); a lockstep
    chain never ends, so ``BUS_LOOK_PERIOD``."""
    plant = next((n for n in nodes if n.get_name() == 'plant'), None)
    return None if getattr(plant, 'mode', None) == 'realtime' else BUS_LOOK_PERIOD


def _spin_profiled(nodes, stop, bus, pacer, profile_path: str) -> None:
    """``spin_nodes``; under cProfile when ``profile_path`` is set (stats dumped there at
    exit, ``<path>.<pid>`` so several processes do not overwrite each other)."""
    look = look_period(nodes)
    if not profile_path:
        spin_nodes(nodes, should_stop=stop.is_set, bus=bus, gc_pacer=pacer, look_period=look)
        return
    import cProfile
    profiler = cProfile.Profile()
    try:
        profiler.runcall(spin_nodes, nodes, should_stop=stop.is_set, bus=bus, gc_pacer=pacer,
                         look_period=look)
    finally:
        profiler.dump_stats(f'{profile_path}.{os.getpid()}')


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    names = list(LOOP)
    if '--nodes' in argv:
        i = argv.index('--nodes')
        names = argv[i + 1].split(',')
        del argv[i:i + 2]
    intra = '--no-intra-process' not in argv
    argv = [a for a in argv if a != '--no-intra-process']
    if intra:
        from . import intra_process
        intra_process.install()          # before the nodes keep bound publish methods
    stop = init_with_stop_flag(argv)
    nodes, bus, watch = [], None, None
    try:
        nodes = build_nodes(names)
        if intra:
            # the whole loop here: its measurement's DDS write waits for the step's chain
            bus = intra_process.IntraProcessBus(
                nodes, hold_chain_start='displacement_filter' in names)
            routed = ', '.join(f'{t} ({n})' for t, n in sorted(bus.routes.items()))
            nodes[0].get_logger().info(f'intra-process delivery: {routed or "none"}')
            watch = WriteFailureWatch(nodes[0])
        pacer = realtime_ready(nodes[0])
        _spin_profiled(nodes, stop, bus, pacer, os.environ.get(PROFILE_ENV, ''))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if bus is not None:
            bus.close()
            if watch is not None:
                watch.check('at shutdown: ')      # what failed after the watch's last look
        for node in nodes:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
