"""Pure dynamics of the horizontal-plane AUV: f(t, x, u, params) -> xdot.

State x = [x_n, y_e, psi, v, r]: north and east position (m), heading (rad, clockwise
from north, the MAVLink NED yaw), sway speed relative to the water (m/s), yaw rate (rad/s).
Input u = [alpha_s, alpha_b, vc_n, vc_e]: stern and bow rudder angles (rad) and the ocean
current's north and east velocity (m/s), held over a control period.

    [vdot, rdot] = A u [v, r] + B u^2 [alpha_s, alpha_b] - M^-1 [d1, d2]    (10)-(11)
    psidot = r                                                             (7)
    xdot = u cos psi - v sin psi + vc_n                                    (8)
    ydot = u sin psi + v cos psi + vc_e                                    (9)

u and v are relative to the water; the current adds to the kinematics only. Every function
here takes floats or numpy arrays (one element per vehicle) alike: DynamicsParams says which
(its `ops`, link.arith), so the batched plant runs these same lines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from link.arith import FLOATS, Arith
from link.description.coefficients import Coefficients
from plant_sim.model.params import CrossFlowDrag

N_STATE = 5
X_N, Y_E, PSI, V, R = range(N_STATE)


@dataclass(frozen=True, slots=True)
class DynamicsParams:
    """Coefficients reduced to plain floats for the hot path (A, B, M^-1 at speed u); or,
    for a batch of vehicles, to arrays with `ops` ARRAYS."""

    a11: float
    a12: float
    a21: float
    a22: float
    b11: float
    b12: float
    b21: float
    b22: float
    minv11: float
    minv12: float
    minv21: float
    minv22: float
    u: float
    drag_nodes: tuple[float, ...] = ()  # strip positions z, / L
    drag_weights: tuple[float, ...] = ()  # quadrature weight * Cd * h(z)
    ops: Arith = FLOATS

    @classmethod
    def build(cls, coeffs: Coefficients, u: float, drag: CrossFlowDrag | None = None) -> DynamicsParams:
        a, b = coeffs.A(), coeffs.B()
        minv = np.linalg.inv(coeffs.mass_matrix())
        nodes, weights = drag_quadrature(drag)
        return cls(*(float(c) for c in a.ravel()), *(float(c) for c in b.ravel()),
                   *(float(c) for c in minv.ravel()), u=float(u),
                   drag_nodes=nodes, drag_weights=weights)


def drag_quadrature(drag: CrossFlowDrag | None) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Gauss-Legendre nodes z along the hull and weights w * Cd * h(z) for eqs (5)-(6)."""
    if drag is None:
        return (), ()
    xi, wi = np.polynomial.legendre.leggauss(drag.strips)
    half = 0.5 * (drag.nose - drag.tail)
    mid = 0.5 * (drag.nose + drag.tail)
    return (tuple(float(z) for z in mid + half * xi),
            tuple(float(w) for w in half * wi * drag.cd * drag.height))


def cross_flow_drag(v: float, r: float, p: DynamicsParams) -> tuple[float, float]:
    """d1, d2 of eqs (5)-(6): int Cd h (v + z r)|v + z r| [1, z] dz (prime units)."""
    d1 = d2 = 0.0
    for z, w in zip(p.drag_nodes, p.drag_weights, strict=True):
        vz = v + z * r
        q = w * vz * abs(vz)
        d1 += q
        d2 += q * z
    return d1, d2


def f(t: float, x, u, p: DynamicsParams) -> list[float]:
    """xdot of eqs (7)-(11); t is unused (time-invariant within a control period)."""
    psi, v, r = x[PSI], x[V], x[R]
    alpha_s, alpha_b, vc_n, vc_e = u[0], u[1], u[2], u[3]
    uu = p.u
    u2 = uu * uu
    vdot = p.a11 * uu * v + p.a12 * uu * r + p.b11 * u2 * alpha_s + p.b12 * u2 * alpha_b
    rdot = p.a21 * uu * v + p.a22 * uu * r + p.b21 * u2 * alpha_s + p.b22 * u2 * alpha_b
    if p.drag_nodes:
        d1, d2 = cross_flow_drag(v, r, p)
        vdot -= p.minv11 * d1 + p.minv12 * d2
        rdot -= p.minv21 * d1 + p.minv22 * d2
    ops = p.ops
    c, s = ops.cos(psi), ops.sin(psi)
    return [uu * c - v * s + vc_n, uu * s + v * c + vc_e, r, vdot, rdot]
