"""Ocean current: a constant plus a seeded first-order Gauss-Markov speed, clipped."""

from __future__ import annotations

import math

import numpy as np

from plant_sim.params import Current


class CurrentProcess:
    """Vc(k+1) = Vc(k) e^(-mu dt) + sigma sqrt((1 - e^(-2 mu dt)) / (2 mu)) n(k), n ~ N(0,1).

    The exact discretisation of Vc' = -mu Vc + w, so the statistics do not depend on dt.
    """

    def __init__(self, cfg: Current, dt: float) -> None:
        self.cfg = cfg
        self._phi = math.exp(-cfg.mu * dt)
        self._q = cfg.sigma * math.sqrt((1.0 - self._phi**2) / (2.0 * cfg.mu))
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
        self.speed = min(max(self.cfg.mean + self.deviation, self.cfg.v_min), self.cfg.v_max)
