"""Accelerations from telemetry: filtered derivatives of ydot and r.

The adaptive law's regressor needs the measured ydd and psidd (docs/model.md section 5). No
MAVLink message carries an angular acceleration, and a vehicle that sends only ATTITUDE and
LOCAL_POSITION_NED has no accelerometer data at all, so the autopilot differentiates what
every vehicle sends: ydd from the east speed over ground, psidd from the yaw rate.

    d_k = (s_k - s_(k-1)) / dt,   a_k = a_(k-1) + dt / (tau + dt) (d_k - a_(k-1))

a backward difference through a first-order low-pass (backward Euler) of time constant tau.
"""

from __future__ import annotations

import math
from typing import Any

from autopilot.controllers.base import GainError, Measurement
from link.arith import FLOATS, Arith


def smoothed(a: Any, d: Any, dt: float, tau: Any, ops: Arith = FLOATS) -> Any:
    """a + dt / (tau + dt) (d - a): the low-pass step; the first derivative (a NaN) as it is.
    Floats, or arrays of vehicles with ops ARRAYS."""
    return ops.unset_or(a, d, a + dt / (tau + dt) * (d - a))


class FilteredDerivative:
    def __init__(self, tau: float) -> None:
        if not math.isfinite(tau) or tau < 0:
            raise GainError(f"derivative filter time constant must be >= 0 s, got {tau}")
        self.tau = tau
        self.reset()

    def reset(self) -> None:
        self._prev: float | None = None
        self.value = math.nan

    def update(self, s: float, dt: float) -> float:
        if self._prev is None or dt <= 0:
            self._prev = s
            return self.value
        d = (s - self._prev) / dt
        self._prev = s
        self.value = smoothed(self.value, d, dt, self.tau)
        return self.value


class AccelerationEstimator:
    """Fills Measurement.ydd and .psidd; the first sample has none (NaN)."""

    def __init__(self, tau: float = 0.0) -> None:
        self.ydd, self.psidd = FilteredDerivative(tau), FilteredDerivative(tau)

    def reset(self) -> None:
        self.ydd.reset()
        self.psidd.reset()

    def __call__(self, meas: Measurement, dt: float) -> Measurement:
        return meas.with_accelerations(self.ydd.update(meas.ydot, dt), self.psidd.update(meas.r, dt))
