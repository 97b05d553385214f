"""Shared node plumbing: parameter declaration with descriptors, and the spin loop.

DESIGN §8: MultiThreadedExecutor is unusably slow here and ``EventsExecutor.spin()`` neither
idles nor returns on SIGINT, so every executable drives an EventsExecutor with
``spin_once`` in a ``rclpy.ok()`` loop and exits cleanly on Ctrl-C or external shutdown.
"""
from __future__ import annotations

import signal
import sys
import threading
from typing import Any, Callable, Iterable, Sequence

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def declare(node: Node, name: str, default: Any, description: str,
            low: float | None = None, high: float | None = None,
            read_only: bool = False) -> Any:
    """Declare a parameter with a descriptor (description with unit, numeric range).

    Returns the parameter's value after overrides (params file, ``-p``). Lists are
    declared with their element type (float lists: ``[0.0, 0.0]``).
    """
    descriptor = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if isinstance(default, (list, tuple)):
        sample = default[0] if default else 0.0
        descriptor.type = {bool: ParameterType.PARAMETER_BOOL_ARRAY,
                           int: ParameterType.PARAMETER_INTEGER_ARRAY,
                           float: ParameterType.PARAMETER_DOUBLE_ARRAY,
                           str: ParameterType.PARAMETER_STRING_ARRAY}[type(sample)]
        default = list(default)
    else:
        descriptor.type = _TYPES[type(default)]
        if low is not None and high is not None:
            if isinstance(default, float):
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
            elif isinstance(default, int) and not isinstance(default, bool):
                descriptor.integer_range = [IntegerRange(
                    from_value=int(low), to_value=int(high), step=1)]
    value = node.declare_parameter(name, default, descriptor).value
    if isinstance(default, float) and isinstance(value, int):
        value = float(value)
    return value


def declare_many(node: Node, specs: Iterable[tuple]) -> dict[str, Any]:
    """Declare ``(name, default, description[, low, high])`` tuples; return name -> value."""
    return {spec[0]: declare(node, *spec) for spec in specs}


def make_executor():
    """The executor every node and the single-process suite use (EventsExecutor)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


def spin_nodes(nodes: Sequence[Node], should_stop: Callable[[], bool] = lambda: False,
               period: float = 0.05) -> None:
    """Spin ``nodes`` on one EventsExecutor until shutdown, Ctrl-C or ``should_stop()``."""
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    try:
        while rclpy.ok() and not should_stop():
            executor.spin_once(timeout_sec=period)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown()


def init_with_stop_flag(args: Sequence[str] | None) -> threading.Event:
    """``rclpy.init`` without rclpy's own signal handler; SIGINT/SIGTERM set the returned flag.

    rclpy's handler shuts the context down inside the signal, while a callback may still be
    publishing ("publisher's context is invalid", a crash in spin_once). Here the spin loop
    sees the flag, returns, and the context is shut down after the last callback.
    """
    from rclpy.signals import SignalHandlerOptions
    stop = threading.Event()
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """``main()`` body of an executable: init, build the node, spin, clean up."""
    stop = init_with_stop_flag(args)
    node = None
    try:
        node = factory()
        spin_nodes([node], should_stop=stop.is_set)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
