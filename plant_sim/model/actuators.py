"""Rudder actuators: optional position limit, rate limit and first-order lag."""

from __future__ import annotations

import math
from typing import Any

from link.arith import FLOATS, Arith
from plant_sim.model.params import Rudders


def substep_bounds(cfg: Rudders, h: float) -> tuple[float, float]:
    """The lag's gain 1 - e^(-h/T) and the rate limit's largest move over a substep h."""
    gain = 1.0 if cfg.time_constant is None else 1.0 - math.exp(-h / cfg.time_constant)
    max_step = math.inf if cfg.rate_limit is None else cfg.rate_limit * h
    return gain, max_step


def rudder_step(alpha: Any, alpha_c: Any, limit: float | None, gain: float, max_step: float,
                ops: Arith = FLOATS) -> Any:
    """alpha + clip(gain (sat(alpha_c) - alpha), +/- max_step): one rudder (or one per vehicle)."""
    target = alpha_c if limit is None else ops.clip(alpha_c, -limit, limit)
    return alpha + ops.clip(gain * (target - alpha), -max_step, max_step)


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

    def advance(self, command: tuple[float, float], h: float) -> list[float]:
        gain, max_step = substep_bounds(self.cfg, h)
        limit, angles = self.cfg.limit, self.angles
        angles[0] = rudder_step(angles[0], command[0], limit, gain, max_step)
        angles[1] = rudder_step(angles[1], command[1], limit, gain, max_step)
        return angles
