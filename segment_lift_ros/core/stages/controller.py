"""One cylinder's controller step, with its reset when motion authority is withdrawn.

``step(position, velocity, reference)`` is what the ``smc_controller`` node computes for each
stamp: no reference (no motion authority) resets the controller and answers 0 A; otherwise
the method's law (``core.methods.build_controller``) gives the valve-current demand from the
filtered state, the reference and the demand applied over the previous period. An adaptive
controller takes identified models through :meth:`adopt_model`.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from .. import methods
from ..model_conversion import discrete_to_continuous
from ..smc import NominalModel, SlidingModeController

# Keys whose change needs a new law object; every other method key is a gain changed in place.
STRUCTURAL_KEYS = frozenset({'method', 'period', 'rated_current'})


class ControllerStage:
    """The demand (A) of one side for each stamp; ``configure`` applies new gains live."""

    def __init__(self, params: dict[str, Any], side: str) -> None:
        self.side = side
        self.params = methods.merged(params)
        self.controller = methods.build_controller(self.params, side)
        self.nominal = methods.nominal_model(self.params, side)
        self.demand_factor = methods.demand_gain_factor(self.params, side)
        self.demand = 0.0
        self.model_switches = 0

    def step(self, position: float, velocity: float,
             reference: tuple[float, float, float] | None, open_loop: bool = False) -> float:
        """Demand (A) for the filtered position (m), velocity (m/s) and the reference (r m,
        ṙ m/s, r̈ m/s²) of this side; None = no motion authority (reset, 0 A). ``open_loop``
        (a commissioning stimulus drives the valve): the controller stands aside (reset,
        0 A) and restarts from the measured state afterwards."""
        if reference is None or open_loop:
            self.controller.reset()
            self.demand = 0.0
        else:
            r, dr, ddr = reference
            self.demand = self.controller.update(float(position), float(velocity), float(r),
                                                 float(dr), float(ddr), self.demand)
        return self.demand

    def configure(self, params: dict[str, Any]) -> None:
        """New method parameters from the next step. Gains and the nominal model change in
        place (the observer and integrator states are kept); ``method``, ``period`` and
        ``rated_current`` are fixed at start."""
        merged = methods.merged({**self.params, **params})
        fixed = [k for k in STRUCTURAL_KEYS if merged[k] != self.params[k]]
        if fixed:
            raise ValueError(f'{", ".join(sorted(fixed))} cannot change while running')
        fresh = methods.build_controller(merged, self.side)
        _carry_state(self.controller, fresh)
        self.params, self.controller = merged, fresh
        self.nominal = methods.nominal_model(merged, self.side)
        self.demand_factor = methods.demand_gain_factor(merged, self.side)

    def adopt_model(self, theta: np.ndarray, mode: str, tolerance: float) -> NominalModel:
        """Switch to the identified discrete model ``theta`` = [a1, a2, a3, b1, d] (eq. 7)
        after the plausibility guard (``methods.adopt_identified``); ValueError keeps the
        current model."""
        if not hasattr(self.controller, 'set_model'):
            raise ValueError(f'method {self.params["method"]} has no model to adapt')
        model = discrete_to_continuous(theta, float(self.params['period']))
        identified = NominalModel(float(model.aa0), float(model.aa1), float(model.aa2),
                                  float(model.bb0))
        adopted = methods.adopt_identified(identified, self.nominal, mode, self.demand_factor,
                                           tolerance)
        self.controller.set_model(adopted)
        self.model_switches += 1
        return adopted


def _carry_state(old, new) -> None:
    """Move the running state of ``old`` into the freshly built ``new`` law (same method)."""
    if isinstance(old, SlidingModeController):
        observer = old.observer
        if observer.bandwidth == new.observer.bandwidth:
            new.observer = observer
            new.observer.set_model((new.model.aa0, new.model.aa1, new.model.aa2), new.model.bb0)
        else:
            new.observer.take_state(observer)
        new.started, new.surface, new.jerk = old.started, old.surface, old.jerk
        if old.afc is not None and new.afc is not None:
            new.afc = replace(new.afc, p=old.afc.p, q=old.afc.q, k=old.afc.k)
    elif hasattr(old, 'integral'):
        new.integral = old.integral
