"""One cylinder's controller step, with its reset when motion authority is withdrawn.

``step(position, velocity, reference)`` is what the ``smc_controller`` node computes for each
stamp: no reference (no motion authority) resets the controller and answers 0 A; otherwise
the method's law (``core.methods.build_controller``) gives the valve-current demand from the
filtered state, the reference and the demand applied over the previous period. An adaptive
controller takes identified models through :meth:`adopt_model`.

With ``sync_mode: reference`` (``core.synchronisation.ReferenceCoupling``) the deviation
coupling lives here instead of in the synchroniser: given both cylinders' filtered positions
and reference positions (``pair``, which the smc_controller node and the batch loop hold
anyway), the side tracks r + Δr, ṙ + Δṙ. Without ``pair`` it tracks its own reference (and
the synchroniser, in that mode, adds no coupling current).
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
        self.coupling = methods.build_reference_coupling(self.params, side)
        self.index = 0 if side == 'left' else 1
        self.demand = 0.0
        self.model_switches = 0

    def step(self, position: float, velocity: float,
             reference: tuple[float, float, float] | None, open_loop: bool = False,
             pair: tuple[np.ndarray, np.ndarray] | None = None) -> float:
        """Demand (A) for the filtered position (m), velocity (m/s) and the reference (r m,
        ṙ m/s, r̈ m/s²) of this side; None = no motion authority (reset, 0 A). ``open_loop``
        (a commissioning stimulus drives the valve): the controller stands aside (reset,
        0 A) and restarts from the measured state afterwards. ``pair`` = (filtered positions,
        reference positions) of both cylinders [left, right] (m), for the reference coupling
        (``sync_mode: reference``; ignored otherwise)."""
        if reference is None or open_loop:
            self.controller.reset()
            if self.coupling is not None:
                self.coupling.reset()
            self.demand = 0.0
            return self.demand
        r, dr, ddr = reference
        r, dr, ddr = float(r), float(dr), float(ddr)
        if self.coupling is None or pair is None:
            self.demand = self.controller.update(float(position), float(velocity), r, dr, ddr,
                                                 self.demand)
            return self.demand
        # Errors against the common reference (the mean of the two): the lift manager latches
        # each side's measured position when it starts a hold, and those two readings differ
        # by the sensor noise (up to ≈ 0.1 mm), which e_i − e_j would reproduce as a tilt.
        positions = np.asarray(pair[0], dtype=float)
        error = float(np.mean(pair[1])) - positions
        offset, rate = self.coupling.update(float(error[self.index]),
                                            float(error[1 - self.index]),
                                            moving=dr != 0.0 or ddr != 0.0)
        self.demand = self.controller.update(float(position), float(velocity), r + offset,
                                             dr + rate, ddr, self.demand)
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
        coupling = methods.build_reference_coupling(merged, self.side)
        if coupling is not None and self.coupling is not None:
            coupling.offset = self.coupling.offset     # the neuron's weights restart
        self.params, self.controller, self.coupling = merged, fresh, coupling
        self.nominal = methods.nominal_model(merged, self.side)
        self.demand_factor = methods.demand_gain_factor(merged, self.side)

    def adopt_model(self, theta: np.ndarray, mode: str, tolerance: float,
                    max_step: float | None = None,
                    bounds: tuple[float, float] | None = None) -> NominalModel:
        """Switch to the identified discrete model ``theta`` = [a1, a2, a3, b1, d] (eq. 7)
        after the guards of ``methods.adopt_identified`` (plausibility, ``bounds`` on the
        velocity gain in m/(s·A), rate limit ``max_step`` against the present model);
        ValueError keeps the current model."""
        if not hasattr(self.controller, 'set_model'):
            raise ValueError(f'method {self.params["method"]} has no model to adapt')
        model = discrete_to_continuous(theta, float(self.params['period']))
        identified = NominalModel(float(model.aa0), float(model.aa1), float(model.aa2),
                                  float(model.bb0))
        present = self.controller.model
        current = replace(present, bb0=present.bb0 / self.demand_factor)
        adopted = methods.adopt_identified(identified, self.nominal, mode, self.demand_factor,
                                           tolerance, current, max_step, bounds)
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
