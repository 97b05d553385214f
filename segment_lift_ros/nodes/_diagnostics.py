"""A node's ``status`` message: one ``diagnostic_msgs/DiagnosticArray`` of one status."""
from __future__ import annotations

from typing import Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

# Status levels 0, 1, 2 (``core.stages.supervisor`` OK, WARN, ERROR) as the message's bytes.
LEVELS = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)


def status_array(name: str, hardware_id: str, level: int, message: str,
                 values: Mapping[str, str], stamp: Time) -> DiagnosticArray:
    """The array of one status: ``level`` 0/1/2, key/values in their order, ``stamp``."""
    status = DiagnosticStatus(name=name, hardware_id=hardware_id, level=LEVELS[level],
                              message=message)
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
