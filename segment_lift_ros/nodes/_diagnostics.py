"""A node's ``status`` message: a ``diagnostic_msgs/DiagnosticArray`` of its statuses."""
from __future__ import annotations

from typing import Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

# Status levels 0, 1, 2 (``core.stages.supervisor`` OK, WARN, ERROR) as the message's bytes.
LEVELS = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


def status(name: str, hardware_id: str, level: int, message: str,
           values: Mapping[str, str]) -> DiagnosticStatus:
    """One status: ``level`` 0/1/2, key/values in their order."""
    out = DiagnosticStatus(name=name, hardware_id=hardware_id, level=LEVELS[level],
                           message=message)
    out.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return out


def array_of(statuses: list[DiagnosticStatus], stamp: Time) -> DiagnosticArray:
    """The array of ``statuses`` stamped ``stamp``."""
    array = DiagnosticArray(status=statuses)
    array.header.stamp = stamp
    return array


def status_array(name: str, hardware_id: str, level: int, message: str,
                 values: Mapping[str, str], stamp: Time) -> DiagnosticArray:
    """The array of one status: ``level`` 0/1/2, key/values in their order, ``stamp``."""
    return array_of([status(name, hardware_id, level, message, values)], stamp)
