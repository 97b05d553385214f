"""The lift manager's state machine (docs/design.md §3), without ROS.

States::

    IDLE ──enable(true)──▶ HOLDING ──command──▶ MOVING ──trajectory ends / stop done──▶ HOLDING
      ▲                      │  ▲                 │
      └────enable(false)─────┘  └─────────────────┘ (a command while MOVING replans)
                    HOLDING ──commission──▶ COMMISSIONING ──done / stop──▶ HOLDING
    any ──estop──▶ ESTOP (latched)        IDLE/HOLDING/MOVING ──interlock──▶ FAULT (latched)
    FAULT, ESTOP ──reset──▶ IDLE

Every request returns a :class:`Transition` saying whether it was accepted, why not, and the
states before and after. A refused request changes nothing. What the lift does in each state
(reference, interlocks) is the node's business; this class only decides what is allowed.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class LiftState(str, Enum):
    IDLE = 'IDLE'        # no motion authority: disabled reference, valves at zero
    HOLDING = 'HOLDING'  # enabled, holding a position
    MOVING = 'MOVING'    # enabled, following a trajectory (or a controlled stop)
    COMMISSIONING = 'COMMISSIONING'  # enabled, identifying the plant with a bounded stimulus
    FAULT = 'FAULT'      # an interlock tripped: disabled reference, latched until reset
    ESTOP = 'ESTOP'      # emergency stop: disabled reference, latched until reset

    def __str__(self) -> str:
        return self.value


ENABLED_STATES = frozenset({LiftState.HOLDING, LiftState.MOVING, LiftState.COMMISSIONING})
LATCHED_STATES = frozenset({LiftState.FAULT, LiftState.ESTOP})


@dataclass(frozen=True)
class Transition:
    """Outcome of one request: ``accepted`` false means refused (state unchanged)."""

    accepted: bool
    message: str
    previous: LiftState
    state: LiftState

    @property
    def changed(self) -> bool:
        return self.previous is not self.state


class LiftStateMachine:
    """States and allowed transitions of the lift; holds the latched fault reason."""

    def __init__(self):
        self.state = LiftState.IDLE
        self.fault_reason = ''

    @property
    def enabled(self) -> bool:
        """True in HOLDING and MOVING: the lift has motion authority."""
        return self.state in ENABLED_STATES

    def _go(self, state: LiftState, message: str) -> Transition:
        previous, self.state = self.state, state
        return Transition(True, message, previous, state)

    def _stay(self, accepted: bool, message: str) -> Transition:
        return Transition(accepted, message, self.state, self.state)

    def _latched_reason(self) -> str:
        if self.state is LiftState.FAULT:
            return f'in FAULT: reset first ({self.fault_reason})'
        return 'in ESTOP: reset first'

    # --- requests ---------------------------------------------------------------------

    def enable(self, has_measurement: bool) -> Transition:
        """``enable(true)``: IDLE -> HOLDING (needs a measurement to hold at)."""
        if self.state is LiftState.IDLE:
            if not has_measurement:
                return self._stay(False, 'no filtered measurement yet: cannot hold')
            return self._go(LiftState.HOLDING, 'enabled: holding')
        if self.enabled:
            return self._stay(True, f'already enabled ({self.state})')
        return self._stay(False, self._latched_reason())

    def disable(self) -> Transition:
        """``enable(false)``: HOLDING -> IDLE; refused while MOVING."""
        if self.state is LiftState.HOLDING:
            return self._go(LiftState.IDLE, 'disabled')
        if self.state in (LiftState.MOVING, LiftState.COMMISSIONING):
            return self._stay(False, f'{str(self.state).lower()}: call stop first')
        return self._stay(True, f'not enabled ({self.state})')

    def check_command(self) -> str:
        """'' when a command may be accepted now, else the refusal reason."""
        if self.state is LiftState.COMMISSIONING:
            return 'commissioning: wait for it to finish or call stop'
        if self.enabled:
            return ''
        if self.state is LiftState.IDLE:
            return 'not enabled: call enable first'
        return self._latched_reason()

    def start_motion(self) -> Transition:
        """An accepted command: HOLDING/MOVING -> MOVING."""
        reason = self.check_command()
        if reason:
            return self._stay(False, reason)
        return self._go(LiftState.MOVING, 'moving')

    def motion_done(self) -> Transition:
        """The trajectory (or stop profile) ended: MOVING -> HOLDING."""
        if self.state is LiftState.MOVING:
            return self._go(LiftState.HOLDING, 'holding at the goal')
        return self._stay(False, f'not moving ({self.state})')

    def start_commissioning(self) -> Transition:
        """``commission``: HOLDING -> COMMISSIONING (only from a hold)."""
        if self.state is LiftState.HOLDING:
            return self._go(LiftState.COMMISSIONING, 'commissioning')
        if self.state is LiftState.IDLE:
            return self._stay(False, 'not enabled: call enable first (commissioning needs a hold)')
        if self.state in LATCHED_STATES:
            return self._stay(False, self._latched_reason())
        return self._stay(False, f'{self.state}: commissioning starts from a hold only')

    def commissioning_done(self, message: str) -> Transition:
        """The stimulus ended or was aborted: COMMISSIONING -> HOLDING."""
        if self.state is LiftState.COMMISSIONING:
            return self._go(LiftState.HOLDING, message)
        return self._stay(False, f'not commissioning ({self.state})')

    def stop(self) -> Transition:
        """``stop``: accepted in MOVING (the node plans the stop; the state stays MOVING
        until the stop profile ends); elsewhere a no-op that succeeds."""
        if self.state is LiftState.MOVING:
            return self._stay(True, 'stopping')
        return self._stay(True, 'not moving')

    def estop(self) -> Transition:
        """``estop``: any state -> ESTOP at once."""
        if self.state is LiftState.ESTOP:
            return self._stay(True, 'already in ESTOP')
        return self._go(LiftState.ESTOP, 'valves to zero, latched until reset')

    def fault(self, reason: str) -> Transition:
        """An interlock tripped: IDLE/HOLDING/MOVING -> FAULT with ``reason``. In FAULT the
        first reason stays latched; in ESTOP nothing changes (ESTOP is stronger)."""
        if self.state in LATCHED_STATES:
            return self._stay(False, f'already {self.state}')
        self.fault_reason = reason
        return self._go(LiftState.FAULT, reason)

    def reset(self) -> Transition:
        """``reset``: FAULT/ESTOP -> IDLE (clears the fault); elsewhere a no-op."""
        if self.state in LATCHED_STATES:
            self.fault_reason = ''
            return self._go(LiftState.IDLE, f'reset from {self.state}: IDLE')
        return self._stay(True, 'nothing to reset')
