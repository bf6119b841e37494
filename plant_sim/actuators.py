"""Rudder actuators: optional position limit, rate limit and first-order lag."""

from __future__ import annotations

import math

from plant_sim.params import Rudders


class RudderActuators:
    """Two rudders (stern, bow). Each substep h: lag towards the limited command, then rate
    clip: alpha += clip((1 - e^(-h/T)) (sat(alpha_c) - alpha), +/- rate h).

    The lag uses its exact discretisation, so it is stable for any h.
    """

    def __init__(self, cfg: Rudders) -> None:
        self.cfg = cfg
        self.angles = [0.0, 0.0]  # actual (alpha_s, alpha_b), rad

    def reset(self) -> None:
        self.angles = [0.0, 0.0]

    def saturate(self, alpha: float) -> float:
        lim = self.cfg.limit
        return alpha if lim is None else min(max(alpha, -lim), lim)

    def advance(self, command: tuple[float, float], h: float) -> list[float]:
        cfg = self.cfg
        gain = 1.0 if cfg.time_constant is None else 1.0 - math.exp(-h / cfg.time_constant)
        max_step = math.inf if cfg.rate_limit is None else cfg.rate_limit * h
        for i, alpha_c in enumerate(command):
            step = gain * (self.saturate(alpha_c) - self.angles[i])
            self.angles[i] += min(max(step, -max_step), max_step)
        return self.angles
