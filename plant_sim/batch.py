"""Many vehicles at once: the plant of plant_sim.plant stepped over arrays (one element per vehicle).

For studies of thousands of runs (autopilot.launch.batch). The equations are Plant's: eqs (7)-(11)
with the cross-flow drag of (5)-(6), classical RK4 with the rudders advanced per substep, the
current's exact Gauss-Markov discretisation and the coefficient drift, written over numpy arrays.
Plant stays the reference: tests/test_batch.py checks a batch against scalar runs on the same
draws. Vehicles of one batch share everything but their true coefficients and the current's seed
(`PlantBatch` refuses a batch that does not), so they advance in lockstep: one t for all.

2x2 inverses are written out (Plant's DynamicsParams uses LAPACK): they agree to a few ulps.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from link.coefficients import Coefficients
from plant_sim.params import PlantParams

RIGID = frozenset({"m", "I_z", "x_G"})  # Coefficients.scaled keeps these


class BatchError(ValueError):
    """Vehicles that cannot share a batch."""


def _shared(p: PlantParams) -> PlantParams:
    """What every vehicle of a batch must have alike: all but the coefficients and the seed."""
    return dataclasses.replace(p, coefficients=Coefficients(), current=dataclasses.replace(p.current, seed=0))


class Matrices:
    """A u, B u^2 and M^-1 of eqs (10)-(11) per vehicle, from coefficient arrays (hydrodynamic
    ones times `factor`, as Coefficients.scaled)."""

    def __init__(self, c: dict[str, np.ndarray], factor: float = 1.0) -> None:
        def k(name: str) -> np.ndarray:
            return c[name] if name in RIGID or factor == 1.0 else c[name] * factor

        m, xg = k("m"), k("x_G")
        m11, m12 = m - k("Y_vdot"), m * xg - k("Y_rdot")
        m21, m22 = m * xg - k("N_vdot"), k("I_z") - k("N_rdot")
        det = m11 * m22 - m12 * m21
        self.minv = (m22 / det, -m12 / det, -m21 / det, m11 / det)
        i11, i12, i21, i22 = self.minv
        d11, d12, d21, d22 = k("Y_v"), k("Y_r") - m, k("N_v"), k("N_r") - m * xg
        f11, f12, f21, f22 = k("Y_delta_s"), k("Y_delta_b"), k("N_delta_s"), k("N_delta_b")
        self.a = (i11 * d11 + i12 * d21, i11 * d12 + i12 * d22, i21 * d11 + i22 * d21, i21 * d12 + i22 * d22)
        self.b = (i11 * f11 + i12 * f21, i11 * f12 + i12 * f22, i21 * f11 + i22 * f21, i21 * f12 + i22 * f22)


class PlantBatch:
    """N plants, each `Plant(params[i])`, stepped together with one rudder command per vehicle."""

    def __init__(self, params: Sequence[PlantParams]) -> None:
        if not params:
            raise BatchError("a batch needs at least one vehicle")
        p = params[0]
        if any(_shared(q) != _shared(p) for q in params[1:]):
            raise BatchError("the vehicles of a batch may differ only in coefficients and current seed")
        self.params, self.n = p, len(params)
        names = [f.name for f in dataclasses.fields(Coefficients)]
        self._coeffs = {k: np.array([getattr(q.coefficients, k) for q in params]) for k in names}
        self._mat = Matrices(self._coeffs, p.drift.factor(0.0))
        self._drag = self._drag_plan()
        self.k = 0
        n = self.n
        self.x = [np.full(n, p.x0), np.full(n, p.y0), np.full(n, p.psi0), np.zeros(n), np.zeros(n)]
        self.angles = [np.zeros(n), np.zeros(n)]  # actual (alpha_s, alpha_b), rad
        cur = p.current
        self._phi = math.exp(-cur.mu * p.dt)
        self._q = cur.sigma * math.sqrt((1.0 - self._phi**2) / (2.0 * cur.mu))
        self._rngs = [np.random.default_rng(q.current.seed) for q in params]
        self._noise = np.zeros((0, n))  # standard normals of the steps ahead, per vehicle
        self.deviation = np.zeros(n)
        self.speed = np.full(n, cur.mean)
        self._cb, self._sb = math.cos(cur.beta_c), math.sin(cur.beta_c)

    @property
    def t(self) -> float:
        return self.k * self.params.dt

    def _drag_plan(self) -> tuple[tuple[float, float], ...]:
        drag = self.params.drag
        if drag is None:
            return ()
        xi, wi = np.polynomial.legendre.leggauss(drag.strips)
        half, mid = 0.5 * (drag.nose - drag.tail), 0.5 * (drag.nose + drag.tail)
        return tuple((float(z), float(w)) for z, w in zip(mid + half * xi, half * wi * drag.cd * drag.height,
                                                          strict=True))

    def current_ned(self) -> tuple[np.ndarray, np.ndarray]:
        return self.speed * self._cb, self.speed * self._sb

    def state(self) -> dict[str, np.ndarray]:
        """What the vehicle publishes (Plant.state without accelerations): SI, NED, over ground."""
        x_n, y_e, psi, v, r = self.x
        vc_n, vc_e = self.current_ned()
        c, s = np.cos(psi), np.sin(psi)
        u = self.params.u
        return {"x_n": x_n, "y_e": y_e, "psi": psi, "u_g": u + vc_n * c + vc_e * s,
                "v_g": v - vc_n * s + vc_e * c, "r": r}

    def _f(self, x: list[np.ndarray], alpha_s: np.ndarray, alpha_b: np.ndarray,
           vc_n: np.ndarray, vc_e: np.ndarray) -> list[np.ndarray]:
        """xdot of eqs (7)-(11), dynamics.f over arrays."""
        psi, v, r = x[2], x[3], x[4]
        uu = self.params.u
        u2 = uu * uu
        (a11, a12, a21, a22), (b11, b12, b21, b22) = self._mat.a, self._mat.b
        vdot = a11 * uu * v + a12 * uu * r + b11 * u2 * alpha_s + b12 * u2 * alpha_b
        rdot = a21 * uu * v + a22 * uu * r + b21 * u2 * alpha_s + b22 * u2 * alpha_b
        if self._drag:
            d1 = d2 = 0.0
            for z, w in self._drag:
                vz = v + z * r
                q = w * vz * np.abs(vz)
                d1 = d1 + q
                d2 = d2 + q * z
            i11, i12, i21, i22 = self._mat.minv
            vdot = vdot - (i11 * d1 + i12 * d2)
            rdot = rdot - (i21 * d1 + i22 * d2)
        c, s = np.cos(psi), np.sin(psi)
        return [uu * c - v * s + vc_n, uu * s + v * c + vc_e, r, vdot, rdot]

    def _rk4(self, x: list[np.ndarray], u: tuple[np.ndarray, ...], h: float) -> list[np.ndarray]:
        """integrator.rk4_step over arrays, its operations in its order."""
        hh = 0.5 * h
        k1 = self._f(x, *u)
        k2 = self._f([xi + hh * ki for xi, ki in zip(x, k1, strict=True)], *u)
        k3 = self._f([xi + hh * ki for xi, ki in zip(x, k2, strict=True)], *u)
        k4 = self._f([xi + h * ki for xi, ki in zip(x, k3, strict=True)], *u)
        h6 = h / 6.0
        return [xi + h6 * (a + 2.0 * b + 2.0 * c + d)
                for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)]

    def _advance_rudders(self, command: tuple[np.ndarray, np.ndarray], h: float) -> None:
        """RudderActuators.advance over arrays."""
        cfg = self.params.rudders
        gain = 1.0 if cfg.time_constant is None else 1.0 - math.exp(-h / cfg.time_constant)
        max_step = math.inf if cfg.rate_limit is None else cfg.rate_limit * h
        for i, alpha_c in enumerate(command):
            target = alpha_c if cfg.limit is None else np.minimum(np.maximum(alpha_c, -cfg.limit), cfg.limit)
            step = gain * (target - self.angles[i])
            self.angles[i] = self.angles[i] + np.minimum(np.maximum(step, -max_step), max_step)

    def step(self, command: tuple[np.ndarray, np.ndarray]) -> None:
        """One control period with the commanded rudder angles (rad) of every vehicle."""
        p = self.params
        h = p.dt / p.substeps
        vc_n, vc_e = self.current_ned()
        for _ in range(p.substeps):
            self._advance_rudders(command, h)
            self.x = self._rk4(self.x, (self.angles[0], self.angles[1], vc_n, vc_e), h)
        self.k += 1
        self._advance_current()
        if p.drift.delta != 0.0:
            self._mat = Matrices(self._coeffs, p.drift.factor(self.t))

    def _advance_current(self) -> None:
        cur = self.params.current
        if self._q > 0.0:
            if not len(self._noise):  # a block of draws per vehicle: the same stream as one at a time
                self._noise = np.stack([g.standard_normal(1000) for g in self._rngs], axis=1)
            self.deviation = self._phi * self.deviation + self._q * self._noise[0]
            self._noise = self._noise[1:]
        self.speed = np.minimum(np.maximum(cur.mean + self.deviation, cur.v_min), cur.v_max)

    def true_coefficients(self, i: int, t: float) -> Coefficients:
        """Vehicle i's coefficients at t, after drift (Plant.true_coefficients)."""
        base = Coefficients(**{k: float(v[i]) for k, v in self._coeffs.items()})
        factor = self.params.drift.factor(t)
        return base if factor == 1.0 else base.scaled(factor)
