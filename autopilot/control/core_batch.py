"""AutopilotCore over arrays of vehicles: one control step of every vehicle of a batch.

The batched counterpart of autopilot.control.core for studies of many runs (autopilot.study.batched):
the vehicles of a batch are stepped in lockstep, so they share the run time t, the period dt and
the reference sample; each has its own law (a batch of FeedbackLinearization, or of the adaptive
laws), its own acceleration estimate and its own continuous heading.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from autopilot.control.core import AutopilotCore
from autopilot.control.estimation import smoothed
from autopilot.controllers.adaptive import AdaptiveComputedTorque
from autopilot.controllers.batch_laws import (
    AdaptiveBatch,
    FeedbackLinearizationBatch,
    MeasurementArrays,
    saturate,
)
from autopilot.controllers.feedback_linearization import FeedbackLinearization
from autopilot.guidance import capture
from link.arith import ARRAYS


def unwrap_yaw(psi: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """core.unwrap_yaw per vehicle: a heading moved by whole turns to within pi of the previous."""
    if previous is None:
        return psi
    d = psi - previous
    jump = ~((-math.pi <= d) & (d <= math.pi)) & np.isfinite(d)
    if not jump.any():
        return psi
    out = psi.copy()
    # math.remainder (IEEE, exact) on the few samples that wrapped: numpy has no such function
    out[jump] = [p + math.remainder(x, 2 * math.pi) for p, x in zip(previous[jump], d[jump], strict=True)]
    return out


class DerivativeBatch:
    """estimation.FilteredDerivative per vehicle; one dt for all."""

    def __init__(self, tau: np.ndarray) -> None:
        self.tau = tau
        self._prev: np.ndarray | None = None
        self.value = np.full(tau.shape, math.nan)

    def update(self, s: np.ndarray, dt: float) -> np.ndarray:
        if self._prev is None or dt <= 0:
            self._prev = s
            return self.value
        d = (s - self._prev) / dt
        self._prev = s
        self.value = smoothed(self.value, d, dt, self.tau, ARRAYS)
        return self.value


class CoreBatch:
    """AutopilotCore.step for N cores built alike (one reference, one nominal dt, one law kind)."""

    def __init__(self, cores: Sequence[AutopilotCore]) -> None:
        first = cores[0]
        laws = [c.controller for c in cores]
        if all(type(law) is FeedbackLinearization for law in laws):
            self.law: FeedbackLinearizationBatch | AdaptiveBatch = FeedbackLinearizationBatch(laws)
        elif all(isinstance(law, AdaptiveComputedTorque) for law in laws):
            self.law = AdaptiveBatch(laws)
        else:
            raise ValueError("a batch of cores needs one law kind: feedback linearization or adaptive")
        if any(c.reference != first.reference or c.dt_nominal != first.dt_nominal for c in cores):
            raise ValueError("the cores of a batch need one reference and one nominal period")
        self.reference, self.dt_first = first.reference, first.dt_nominal
        if any((c.authority is None) != (first.authority is None) for c in cores):
            raise ValueError("the cores of a batch need a capture all or none")
        self.path = first.path
        self.authorities = None if first.authority is None else [c.authority for c in cores]  # each its model
        self.limit = np.array([math.inf if c.full_scale is None else c.full_scale for c in cores])
        estimators = [c.estimator for c in cores]
        if any((e is None) != (estimators[0] is None) for e in estimators):
            raise ValueError("the cores of a batch need accelerations all or none")
        tau = None if estimators[0] is None else np.array([e.ydd.tau for e in estimators])  # type: ignore[union-attr]
        self._ydd = None if tau is None else DerivativeBatch(tau)
        self._psidd = None if tau is None else DerivativeBatch(tau)
        self._t_prev: float | None = None
        self._psi_prev: np.ndarray | None = None
        self.n = len(cores)
        self._nan = np.full(self.n, math.nan)  # the accelerations of laws that take none

    def step(self, t: float, y: np.ndarray, psi: np.ndarray, v: np.ndarray, r: np.ndarray,
             ydot: np.ndarray) -> tuple[np.ndarray, ...]:
        """One period: (alpha_s, alpha_b, e_y, e_psi) per vehicle, the commands saturated."""
        dt = self.dt_first if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        psi = unwrap_yaw(psi, self._psi_prev)
        if self._psi_prev is None and self.authorities is not None:  # each start captured, as AutopilotCore
            starts = (capture.Start(t, *s) for s in zip(y, ydot, psi, r, strict=True))
            pairs = zip(starts, self.authorities, strict=True)
            self.reference = capture.stacked([capture.plan(self.path, start, a) for start, a in pairs])
        ref = self.reference(t)
        self._psi_prev = psi
        ydd = self._nan if self._ydd is None else self._ydd.update(ydot, dt)
        psidd = self._nan if self._psidd is None else self._psidd.update(r, dt)
        alpha_s, alpha_b = self.law.update(MeasurementArrays(y, psi, v, r, ydot, ydd, psidd), ref, dt)
        alpha_s, alpha_b, _ = saturate(alpha_s, alpha_b, self.limit)
        return alpha_s, alpha_b, y - ref.y_d, psi - ref.psi_d
