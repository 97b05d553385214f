"""One step object per loop node, without ROS (docs/design.md §2).

Each ``*_node`` executable is an adapter around one of these: it converts its input
messages to arrays (``contract``), calls ``step`` and publishes the result. The batch loop
(``core.closed_loop``) composes the same objects in the lockstep order, so a batch run, a
lockstep run and a real-time run compute, fault, refuse and hold alike.

* :class:`~.filter.FilterStage` — displacement_filter
* :class:`~.controller.ControllerStage` — smc_controller (one side)
* :class:`~.valve.ValveStage` — synchroniser
* :class:`~.supervisor.LiftSupervisor` — lift_manager
* :class:`~.identifier.IdentifierStage` — identifier
"""
from .controller import ControllerStage
from .filter import FilterStage
from .identifier import IdentifierStage
from .supervisor import LiftSupervisor, SupervisorConfig
from .valve import ValveStage

__all__ = ['ControllerStage', 'FilterStage', 'IdentifierStage', 'LiftSupervisor',
           'SupervisorConfig', 'ValveStage']
