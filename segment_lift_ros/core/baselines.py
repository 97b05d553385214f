"""Baseline controller for the comparison: PID per cylinder (paper §5.4, "PID").

u = Kp e + Ki ∫e dt + Kd ė  (e = r − y in m, ė = ṙ − ẏ, u in A), with conditional-integration
anti-windup (the integral stops growing while the output is saturated in the same direction)
and an output limit. No feed-forward: it is the textbook loop the paper compares against.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class PIDController:
    kp: float = 0.5          # A/m
    ki: float = 0.1          # A/(m·s)
    kd: float = 0.0          # A·s/m
    period: float = 0.01     # s
    output_limit: float = 0.040  # A
    integral: float = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def update(self, y: float, dy: float, r: float, dr: float, ddr: float,
               u_applied: float) -> float:
        e, de = r - y, dr - dy
        candidate = self.integral + e * self.period
        u = self.kp * e + self.ki * candidate + self.kd * de
        if abs(u) < self.output_limit or np.sign(u) != np.sign(e):
            self.integral = candidate
        u = self.kp * e + self.ki * self.integral + self.kd * de
        return float(np.clip(u, -self.output_limit, self.output_limit))
