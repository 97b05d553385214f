"""The row type of every node's parameter table (ROS-free, so core modules can ship tables).

``nodes/_runtime.declare_table`` declares a table of :class:`Param` rows with descriptors
(description with unit, numeric range, read-only flag), so ``ros2 param describe`` explains
each parameter.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Param:
    """One row of a node's parameter table.

    ``unit`` is an SI unit ('m', 's', 'A', 'm/s', ...), '-' for a dimensionless number or a
    count, '' for text and switches; ``low``/``high`` bound a number (inclusive).
    ``read_only`` parameters are fixed at start (``ros2 param set`` is refused); every other
    one takes effect on the node's next step when set live.
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    read_only: bool = False

    @property
    def text(self) -> str:
        unit = f' ({self.unit})' if self.unit else ''
        fixed = ' (read-only: fixed at start)' if self.read_only else ''
        return f'{self.description}{unit}{fixed}'
