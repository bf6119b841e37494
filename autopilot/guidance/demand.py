"""What a reference asks of the rudders: the plant's inverse along it (the scenarios inside authority).

On the reference the errors are zero, so feedback linearization with the exact model commands
exactly the plant's inverse there; it is FL's steady demand, and what any law that tracks must
apply. Along y_d(t), psi_d(t) with a constant current (vc_n, vc_e), eqs (7)-(12) give
    r = psidot_d,  rdot = psidd_d,
    v = (ydot_d - vc_e - u sin psi_d) / cos psi_d           (9), sway relative to the water
    vdot = (ydd_d - u r cos psi_d + v r sin psi_d) / cos psi_d  (12), the current constant
    alpha = B^-1 ([vdot, rdot] - A u [v, r]) / u^2          (10)-(11)
and the rates by differences. The scenarios `authority` and `authority_current`
(link.description.scenarios) are sized by it; tests/test_authority_scenarios.py checks it against FL's
commands on the plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.guidance.reference import Reference
from link.description.coefficients import Coefficients


@dataclass(frozen=True, slots=True)
class Demand:
    """Peak |alpha| (rad) and peak |alpha'| (rad/s) of each rudder (stern, bow) over a window."""

    angle: tuple[float, float]
    rate: tuple[float, float]
    heading: float = 0.0  # peak |psi_d| (rad): the sway inverse is singular at pi/2

    def fraction(self, limit: float, rate_limit: float) -> tuple[float, float]:
        """(angle, rate) of the busier rudder as fractions of the rudders' limits."""
        return max(self.angle) / limit, max(self.rate) / rate_limit


def demand(reference: Reference, plant: Coefficients, duration: float, u: float = 1.0, vc_e: float = 0.0,
           dt: float = 1e-3, start: float = 0.0) -> Demand:
    """The plant's inverse along `reference` over [start, start + duration) (s), with an east
    current vc_e (m/s)."""
    x = np.array([reference(start + k * dt) for k in range(round(duration / dt))])  # ReferenceSample rows
    return demand_of(x, plant, dt, u, vc_e)


def demand_of(x: np.ndarray, plant: Coefficients, dt: float, u: float = 1.0, vc_e: float = 0.0) -> Demand:
    """The plant's inverse along samples `x` of a reference, ReferenceSample fields as columns,
    `dt` (s) apart."""
    b_inv, a = np.linalg.inv(plant.B()), plant.A()
    ydot, ydd, psi, r, rdot = x[:, 1], x[:, 2], x[:, 3], x[:, 4], x[:, 5]
    c, sn = np.cos(psi), np.sin(psi)
    v = (ydot - vc_e - u * sn) / c
    vdot = (ydd - u * r * c + v * r * sn) / c
    alpha = (b_inv @ (np.stack([vdot, rdot]) - u * (a @ np.stack([v, r])))).T / (u * u)
    peak, rate = np.max(np.abs(alpha), axis=0), np.max(np.abs(np.diff(alpha, axis=0)), axis=0) / dt
    return Demand((float(peak[0]), float(peak[1])), (float(rate[0]), float(rate[1])),
                  float(np.max(np.abs(psi))))
