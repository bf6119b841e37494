"""Feedback linearization with the exact model follows eqs (23)-(24) (docs/model.md section 4)."""

import math

import numpy as np
import pytest

from autopilot.controllers.base import GainError, Measurement
from autopilot.controllers.feedback_linearization import FeedbackLinearization
from autopilot.guidance.reference import PAPER_REFERENCE
from link.description.coefficients import PAPER
from plant_sim.model.params import PlantParams
from tests.inprocess import run_exact


def critically_damped(e0: float, edot0: float, lam: float, t: np.ndarray) -> np.ndarray:
    """Solution of e'' + 2 lam e' + lam^2 e = 0, eqs (23)-(24)."""
    return (e0 + (edot0 + lam * e0) * t) * np.exp(-lam * t)


def max_deviation(lam1: float, lam2: float, dt: float) -> tuple[float, float]:
    ctrl = FeedbackLinearization(PAPER, lambda1=lam1, lambda2=lam2)
    core, _ = run_exact(PlantParams(dt=dt), ctrl, PAPER_REFERENCE, steps=round(2.0 / dt))
    tr = core.trace()
    # Initial errors: y0 = 0, ydot0 = u sin(30 deg) = 0.5 against ydot_d(0) = 4;
    # psi0 = 30 deg, r0 = 0 against psidot_d(0) = 2.
    e_y = critically_damped(0.0, 0.5 - 4.0, lam1, tr["t"])
    e_psi = critically_damped(math.radians(30.0), -2.0, lam2, tr["t"])
    return float(np.max(np.abs(tr["e_y"] - e_y))), float(np.max(np.abs(tr["e_psi"] - e_psi)))


@pytest.mark.parametrize("lam1, lam2", [(5.0, 5.0), (10.0, 15.0)])
def test_closed_loop_follows_designed_error_dynamics(lam1, lam2):
    """2 s from the paper's initial errors (|e| up to 0.52), against the analytic solution.

    The rudders are held over each control period (zero-order hold), so the sampled loop
    departs from the continuous error dynamics by O(dt): at dt = 1e-4 by at most 1.2e-4
    (m and rad), and halving dt halves the departure (first-order convergence, ratio 2 +/- 3 %).
    """
    coarse = max_deviation(lam1, lam2, 2e-4)
    fine = max_deviation(lam1, lam2, 1e-4)
    assert max(fine) < 1.2e-4
    for c, f in zip(coarse, fine, strict=True):
        assert c / f == pytest.approx(2.0, rel=0.03)


def test_first_command_matches_hand_computation():
    """t = 0 of the paper's task at lambda = 5: mu = 35, nu = 20 - 25 pi/6 (eqs 21-22)."""
    ctrl = FeedbackLinearization(PAPER, lambda1=5.0)
    psi0 = math.radians(30.0)
    meas = Measurement(t=0.0, y=0.0, psi=psi0, v=0.0, r=0.0, ydot=math.sin(psi0))
    alpha_s, alpha_b = ctrl.update(meas, PAPER_REFERENCE(0.0), 1e-3)
    mu, nu = 35.0, 20.0 - 25.0 * psi0
    f1 = mu / math.cos(psi0)  # v = r = 0: eq (17)'s bracket
    b_inv = np.linalg.inv(PAPER.B())
    np.testing.assert_allclose([alpha_s, alpha_b], b_inv @ [f1, nu], rtol=1e-12)
    assert alpha_s == pytest.approx(86.61, abs=0.01) and alpha_b == pytest.approx(142.71, abs=0.01)


@pytest.mark.parametrize("kwargs", [{"lambda1": 0.0}, {"lambda1": -5.0},
                                    {"lambda1": 5.0, "lambda2": math.nan}])
def test_bad_gains_refused(kwargs):
    with pytest.raises(GainError, match="lambda"):
        FeedbackLinearization(PAPER, **kwargs)
