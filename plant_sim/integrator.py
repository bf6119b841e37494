"""Fixed-step classical Runge-Kutta (RK4) for f(t, x, u, params) with u held over the step.

Hand-written rather than scipy's solve_ivp: one 5-state step costs a few microseconds in
plain floats, where a solve_ivp call per control period costs hundreds (its setup alone);
the tests check this integrator against solve_ivp on the same f.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

Dynamics = Callable[[float, Sequence[float], Sequence[float], Any], list[float]]


def rk4_step(f: Dynamics, t: float, x: Sequence[float], u: Sequence[float], p: Any, h: float) -> list[float]:
    k1 = f(t, x, u, p)
    x2 = [xi + 0.5 * h * ki for xi, ki in zip(x, k1, strict=True)]
    k2 = f(t + 0.5 * h, x2, u, p)
    x3 = [xi + 0.5 * h * ki for xi, ki in zip(x, k2, strict=True)]
    k3 = f(t + 0.5 * h, x3, u, p)
    x4 = [xi + h * ki for xi, ki in zip(x, k3, strict=True)]
    k4 = f(t + h, x4, u, p)
    return [
        xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d)
        for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)
    ]
