"""The actuator path's guard: which valve current the valve driver (or plant) may apply.

The last line before the coils, in the plant node or a real valve driver (docs/contract.md):

* a ``valve_command`` is **refused, never clipped**, unless it names exactly the two
  cylinders, every current is finite and within ±rated, and its stamp answers a measurement
  this driver sent (lockstep: the current step's; real time: one of the last
  ``command_timeout`` seconds, newer than the last accepted command);
* the lift manager's **motion authority** is followed: a ``reference`` with points grants it
  for that stamp, one without points (IDLE, FAULT, ESTOP) revokes it at once; with no
  authority the valves get 0 A whatever arrives on ``valve_command``;
* in real time the held command and the authority both expire after ``command_timeout``
  (a dead synchroniser or a dead lift manager closes the valves within that time).

Every refusal is counted by reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ...names import JOINT_NAMES


@dataclass
class ActuatorGuard:
    """Valve-command validation and motion authority for one dual-cylinder valve driver."""

    rated: float = 0.040                 # A
    command_timeout: float = 0.1         # s, real time: held command / authority lifetime
    require_authority: bool = True       # follow the lift manager's reference
    refused: dict = field(default_factory=dict)
    _sent: dict = field(default_factory=dict)        # stamp -> wall time it went out
    _authority: dict = field(default_factory=dict)   # stamp -> has points
    _granted_at: float = -math.inf       # wall time (s) of the newest granting reference
    _revoked_after: int = -1             # stamp of the newest revoking reference
    _granted_stamp: int = -1
    _last_command_ns: int = -1
    _command: np.ndarray = field(default_factory=lambda: np.zeros(2))
    _command_at: float = -math.inf

    # --- inputs ----------------------------------------------------------------------------

    def sent(self, stamp_ns: int, now: float) -> None:
        """A measurement stamped ``stamp_ns`` went out at wall time ``now`` (s)."""
        self._sent[stamp_ns] = now
        if len(self._sent) > 256:
            del self._sent[min(self._sent)]

    def reference(self, stamp_ns: int, has_points: bool, now: float) -> str:
        """The lift manager's reference for ``stamp_ns``: points = motion authority. Refused
        (the reason returned) unless it answers a measurement this driver sent: a forged
        far-future stamp would otherwise outrank every later grant or revocation."""
        if stamp_ns not in self._sent:
            return self._refuse(f'reference stamp: {stamp_ns} ns answers no measurement sent')
        self._authority[stamp_ns] = has_points
        if len(self._authority) > 256:
            del self._authority[min(self._authority)]
        if has_points:
            if stamp_ns > self._granted_stamp:
                self._granted_stamp, self._granted_at = stamp_ns, now
        elif stamp_ns >= self._revoked_after:
            self._revoked_after = stamp_ns
            self._command = np.zeros(2)           # revoked: the held command is void
        return ''

    def _refuse(self, reason: str) -> str:
        self.refused[reason.split(':')[0]] = self.refused.get(reason.split(':')[0], 0) + 1
        return reason

    def check_command(self, names: Sequence[str], effort: Sequence[float], stamp_ns: int,
                      now: float | None = None) -> tuple[np.ndarray | None, str]:
        """(currents in contract order, '') for a valid command, else (None, reason). With
        ``now`` (real time) the measurement it answers must be at most ``command_timeout``
        old."""
        if len(names) != 2 or len(effort) != 2 or sorted(names) != sorted(JOINT_NAMES):
            return None, self._refuse(f'joints: need exactly {list(JOINT_NAMES)} with one '
                                      f'effort each, got {len(names)} names, '
                                      f'{len(effort)} efforts')
        order = [list(names).index(n) for n in JOINT_NAMES]
        current = np.asarray([float(effort[i]) for i in order])
        if not np.all(np.isfinite(current)):
            return None, self._refuse(f'non-finite: {current.tolist()}')
        if np.any(np.abs(current) > self.rated * (1 + 1e-9)):
            return None, self._refuse(f'range: {current.tolist()} A beyond ±{self.rated} A '
                                      '(refused, not clipped)')
        if stamp_ns not in self._sent:
            return None, self._refuse(f'stamp: {stamp_ns} ns answers no measurement sent')
        if now is not None and now - self._sent[stamp_ns] > self.command_timeout:
            return None, self._refuse(f'late: the measurement {stamp_ns} ns went out '
                                      f'{now - self._sent[stamp_ns]:.3f} s ago')
        if stamp_ns <= self._last_command_ns:
            return None, self._refuse(f'stale: {stamp_ns} ns not newer than the last '
                                      f'command {self._last_command_ns} ns')
        return current, ''

    def accept(self, stamp_ns: int, current: np.ndarray, now: float) -> None:
        """Hold a checked command (real time)."""
        self._last_command_ns = stamp_ns
        self._command, self._command_at = current, now

    # --- outputs ---------------------------------------------------------------------------

    def authorised(self, stamp_ns: int) -> bool | None:
        """Lockstep: whether step ``stamp_ns`` has motion authority; None = not known yet."""
        if not self.require_authority:
            return True
        return self._authority.get(stamp_ns)

    def current(self, now: float) -> np.ndarray:
        """Real time: the current to apply at wall time ``now`` (s)."""
        fresh = now - self._command_at <= self.command_timeout
        if not fresh:
            return np.zeros(2)
        if self.require_authority and not (
                self._granted_stamp > self._revoked_after
                and now - self._granted_at <= self.command_timeout):
            return np.zeros(2)
        return self._command.copy()
