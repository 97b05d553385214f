"""All loop nodes in one process on one EventsExecutor (fast tests, ``--single-process``).

The same node classes as the separate executables, with the same params file; only the
transport differs (intra-process DDS instead of between processes), so a lockstep run gives
the same numbers for the same seed.

    python -m segment_lift_ros.tools.single_process --nodes plant,... --ros-args ...
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter

from ..nodes._runtime import init_with_stop_flag, spin_nodes


def build_nodes(names: list[str]):
    from ..nodes.displacement_filter import DisplacementFilterNode
    from ..nodes.lift_manager import LiftManagerNode
    from ..nodes.plant import PlantNode
    from ..nodes.smc_controller import SMCControllerNode
    from ..nodes.synchroniser import SynchroniserNode
    factories = {
        'plant': lambda: PlantNode(parameter_overrides=[Parameter('use_sim_time', value=False)]),
        'displacement_filter': DisplacementFilterNode,
        'lift_manager': LiftManagerNode,
        'smc_left': lambda: SMCControllerNode('smc_left'),
        'smc_right': lambda: SMCControllerNode('smc_right'),
        'synchroniser': SynchroniserNode,
    }
    if 'identifier' in names:
        from ..nodes.identifier import IdentifierNode
        factories['identifier'] = IdentifierNode
    return [factories[name]() for name in names]


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    names = ['plant', 'displacement_filter', 'lift_manager', 'smc_left', 'smc_right',
             'synchroniser']
    if '--nodes' in argv:
        i = argv.index('--nodes')
        names = argv[i + 1].split(',')
        del argv[i:i + 2]
    stop = init_with_stop_flag(argv)
    nodes = []
    try:
        nodes = build_nodes(names)
        spin_nodes(nodes, should_stop=stop.is_set)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
