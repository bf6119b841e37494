"""Feedback linearization, section III-A, eqs (12)-(24) as corrected in docs/model.md section 4."""

from __future__ import annotations

from typing import Any

from autopilot.controllers.base import GainError, Measurement, check_positive, tracking_errors
from autopilot.guidance.reference import ReferenceSample
from link.arith import FLOATS, Arith
from link.description.coefficients import Coefficients

Quad = tuple[Any, Any, Any, Any]  # a 2x2 matrix row by row: floats, or arrays of vehicles

PAPER_LAMBDA = 5.0  # 1/s, both channels: the paper's gain for this law (section IV-B)
COS_PSI_MIN = 1e-3
"""|cos psi| floor: eq (17) divides by cos psi, singular at psi = +/-90 degrees."""


def outer_loop(l1: Any, l2: Any, e_y: Any, e_ydot: Any, e_psi: Any, e_psidot: Any,
               ref: ReferenceSample) -> tuple[Any, Any]:
    """mu, nu of eqs (21)-(22), second derivatives of the reference corrected; the errors are
    those of eqs (19)-(20) (base.tracking_errors). Floats, or numpy arrays of vehicles
    (controllers.batch): the same operations either way."""
    mu = ref.ydd_d - 2.0 * l1 * e_ydot - l1 * l1 * e_y
    nu = ref.psidd_d - 2.0 * l2 * e_psidot - l2 * l2 * e_psi
    return mu, nu


def invert(mu: Any, nu: Any, u: Any, v: Any, r: Any, psi: Any, a: Quad, b_inv: Quad,
           ops: Arith = FLOATS) -> tuple[Any, Any]:
    """Eqs (17)-(18): the rudder angles that give ydd = mu, psidd = nu, for the nominal A and
    B^-1 (`a`, `b_inv`); floats, or arrays of vehicles with ops ARRAYS."""
    c = ops.away(ops.cos(psi), COS_PSI_MIN)
    s = ops.sin(psi)
    a11, a12, a21, a22 = a
    bi11, bi12, bi21, bi22 = b_inv
    vdot_req = (mu + v * r * s) / c - u * r
    f1 = vdot_req - a11 * u * v - a12 * u * r
    f2 = nu - a21 * u * v - a22 * u * r
    u2 = u * u
    return (bi11 * f1 + bi12 * f2) / u2, (bi21 * f1 + bi22 * f2) / u2


class FeedbackLinearization:
    """Computed-input law: the nominal model inverted, outer loop (s + lambda)^2.

    ydd = u r cos psi + vdot cos psi - v r sin psi (eq 12) and psidd = rdot (eq 13) with
    vdot, rdot from eqs (10)-(11). Setting ydd = mu, psidd = nu and solving with B:
        B u^2 [alpha_s, alpha_b] = [mu sec psi + v r tan psi - u r - a11 u v - a12 u r,
                                    nu - a21 u v - a22 u r]            (17)-(18)
        mu = ydd_d - 2 l1 e_ydot - l1^2 e_y                            (21), corrected
        nu = psidd_d - 2 l2 e_psidot - l2^2 e_psi                      (22), corrected
    so that with the exact model the errors obey eqs (23)-(24).
    """

    name = "feedback_linearization"

    def __init__(self, nominal: Coefficients, lambda1: float = PAPER_LAMBDA, lambda2: float | None = None,
                 u: float = 1.0) -> None:
        self.lambda1 = check_positive("lambda1", lambda1)
        self.lambda2 = check_positive("lambda2", lambda1 if lambda2 is None else lambda2)
        self.u = check_positive("cruise speed u", u)
        self.nominal = nominal
        a, b = nominal.A(), nominal.B()
        # Plain floats: about six times faster than 2x2 numpy arithmetic per step (docs/architecture.md).
        self.a: Quad = tuple(float(x) for x in a.ravel())  # type: ignore[assignment]
        b11, b12, b21, b22 = (float(x) for x in b.ravel())
        det = b11 * b22 - b12 * b21
        if abs(det) < 1e-12:
            raise GainError("nominal rudder matrix B is singular")
        self.b_inv: Quad = (b22 / det, -b12 / det, -b21 / det, b11 / det)
        self.reset()

    def reset(self) -> None:
        self._mu = self._nu = 0.0

    def __repr__(self) -> str:
        return f"FeedbackLinearization(lambda1={self.lambda1}, lambda2={self.lambda2}, u={self.u})"

    def outer_loop(self, e_y: float, e_ydot: float, e_psi: float, e_psidot: float,
                   ref: ReferenceSample) -> tuple[float, float]:
        """mu, nu of eqs (21)-(22) at this law's gains (outer_loop)."""
        return outer_loop(self.lambda1, self.lambda2, e_y, e_ydot, e_psi, e_psidot, ref)

    def invert(self, meas: Measurement, mu: float, nu: float) -> tuple[float, float]:
        """Eqs (17)-(18) at this law's nominal model (invert)."""
        return invert(mu, nu, self.u, meas.v, meas.r, meas.psi, self.a, self.b_inv)

    def update(self, meas: Measurement, ref: ReferenceSample, dt: float) -> tuple[float, float]:
        self._mu, self._nu = self.outer_loop(*tracking_errors(meas, ref), ref)
        return self.invert(meas, self._mu, self._nu)

    def terms(self) -> dict[str, float]:
        return {"mu": self._mu, "nu": self._nu}
