"""Ocean current: a constant plus a seeded first-order Gauss-Markov speed, clipped."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from link.arith import FLOATS, Arith
from plant_sim.model.params import Current


def gauss_markov(cfg: Current, dt: float) -> tuple[float, float]:
    """phi = e^(-mu dt) and the noise gain q of the exact discretisation."""
    phi = math.exp(-cfg.mu * dt)
    return phi, cfg.sigma * math.sqrt((1.0 - phi**2) / (2.0 * cfg.mu))


def clipped_speed(cfg: Current, deviation: Any, ops: Arith = FLOATS) -> Any:
    """The mean plus the Gauss-Markov deviation, inside [v_min, v_max] (m/s)."""
    return ops.clip(cfg.mean + deviation, cfg.v_min, cfg.v_max)


class CurrentProcess:
    """Vc(k+1) = Vc(k) e^(-mu dt) + sigma sqrt((1 - e^(-2 mu dt)) / (2 mu)) n(k), n ~ N(0,1).

    The exact discretisation of Vc' = -mu Vc + w, so the statistics do not depend on dt.
    """

    def __init__(self, cfg: Current, dt: float) -> None:
        self.cfg = cfg
        self._phi, self._q = gauss_markov(cfg, dt)
        self._rng = np.random.default_rng(cfg.seed)
        self._c, self._s = math.cos(cfg.beta_c), math.sin(cfg.beta_c)
        self.deviation = 0.0  # the Gauss-Markov part, m/s
        self.speed = cfg.mean

    def velocity_ned(self) -> tuple[float, float]:
        """(vc_n, vc_e), m/s, of the current speed now."""
        return self.speed * self._c, self.speed * self._s

    def advance(self) -> None:
        if self._q > 0.0:
            self.deviation = self._phi * self.deviation + self._q * float(self._rng.standard_normal())
        self.speed = clipped_speed(self.cfg, self.deviation)
