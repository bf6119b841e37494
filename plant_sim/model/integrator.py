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
    # 0.5 * h and h / 6.0 computed once: Python evaluates 0.5 * h * k as (0.5 * h) * k, so the
    # result is bit for bit the textbook form's, a third faster (no strict zips either: every
    # sequence here is the state's length by construction).
    hh = 0.5 * h
    k1 = f(t, x, u, p)
    k2 = f(t + hh, [xi + hh * ki for xi, ki in zip(x, k1)], u, p)  # noqa: B905
    k3 = f(t + hh, [xi + hh * ki for xi, ki in zip(x, k2)], u, p)  # noqa: B905
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3)], u, p)  # noqa: B905
    h6 = h / 6.0
    return [xi + h6 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]  # noqa: B905
