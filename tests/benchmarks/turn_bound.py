"""The quickest heading change from rest to rest this vehicle's rudders allow (issue 22).

    python tests/benchmarks/turn_bound.py [DEGREES ...]

A lower bound against which the starts' time over Dubins is read (docs/study.md, starts): the
Dubins time turns at the full rudders' steady rate from the first instant, the vehicle has to
spin its yaw up and stop it. Eqs (7), (10)-(11) with the paper's coefficients, stepped exactly
over DT with the rudders held (the matrix exponential), each rudder within +/-0.4 rad and
moving at most 2 rad/s (the realistic preset; its 0.1 s lag left out, so the bound is lower
still): the fewest steps N for which rudders exist that turn the heading by theta with the
yaw rate zero at the end, a linear feasibility problem in the 2 N rudder angles (scipy's
HiGHS), bisected over N.

    python tests/benchmarks/turn_bound.py --starts 200

The same bound for each of the starts' draws (autopilot.study.starts), as a floor under its
time to capture over Dubins: a capture needs the heading within 2 deg of the crab, so no law
captures before the heading has turned by the start's error less 2 deg, from rest, at these
rudders (the end's yaw rate left free, and the cross-track not asked: a floor, not an
estimate). A law's ratio is at least the floor on every draw, so its median and p90 are at
least the floors' median and p90.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from scipy.linalg import expm
from scipy.optimize import linprog

from link.description.coefficients import PAPER
from link.description.rudders import RUDDER_PRESETS

DT = 0.02  # model s: the rudders' hold
LIMIT = RUDDER_PRESETS["realistic"]["limit"]  # rad
RATE = RUDDER_PRESETS["realistic"]["rate_limit"]  # rad per model s
RADIUS = 0.68  # L: the minimum turning radius at +/-0.4 rad (autopilot.guidance.turning)


def _steps() -> tuple[np.ndarray, np.ndarray]:
    m = np.zeros((5, 5))
    m[:2, :2], m[:2, 3:], m[2, 1] = PAPER.A(), PAPER.B(), 1.0
    big = expm(m * DT)
    return big[:3, :3], big[:3, 3:]


def feasible(theta: float, n: int, stop: bool = True) -> bool:
    """Rudders inside the limits that turn [v, r, psi] from rest to psi = theta in n steps: with
    r = 0 at the end (`stop`), else to psi >= theta with r free."""
    phi, gamma = _steps()
    final = np.zeros((3, 2 * n))
    p = np.eye(3)
    for k in range(n - 1, -1, -1):
        final[:, 2 * k:2 * k + 2] = p @ gamma
        p = p @ phi
    moves = np.eye(2 * n) - np.eye(2 * n, k=-2)  # a_k - a_(k-1), from a_(-1) = 0
    a_ub, b_ub = np.vstack([moves, -moves]), np.full(4 * n, RATE * DT)
    if stop:
        res = linprog(np.zeros(2 * n), A_ub=a_ub, b_ub=b_ub, A_eq=final[1:], b_eq=[0.0, theta],
                      bounds=[(-LIMIT, LIMIT)] * (2 * n), method="highs")
    else:
        res = linprog(np.zeros(2 * n), A_ub=np.vstack([a_ub, -final[2:]]), b_ub=[*b_ub, -theta],
                      bounds=[(-LIMIT, LIMIT)] * (2 * n), method="highs")
    return res.status == 0


def quickest(theta: float, stop: bool = True) -> float:
    """Model s: the shortest turn by theta (rad) from rest, to DT (to rest if `stop`)."""
    if theta <= 0.0:
        return 0.0
    lo, hi = 0, 50
    while not feasible(theta, hi, stop):
        lo, hi = hi, 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if feasible(theta, mid, stop) else (mid, hi)
    return hi * DT


def starts_floor(n: int) -> None:
    from autopilot.study import starts

    floors = []
    for d in starts.draws(n):
        error = abs(math.remainder(starts.crab(starts.SURGE_U, d.vc_ne[1]) - d.psi0, 2.0 * math.pi))
        t_dubins = starts.dubins_time(d)
        floor = quickest(error - starts.BAND_PSI, stop=False)
        floors.append(math.inf if t_dubins <= 0.0 < floor else floor / max(t_dubins, 1e-12))
    floors.sort()
    over = sum(f > 1.5 for f in floors)
    print(f"{n} draws: the floor of time to capture over Dubins, median {floors[n // 2]:.2f}, "
          f"p90 {floors[int(0.9 * n)]:.2f}; {over} draws ({100.0 * over / n:.1f} %) above 1.5")


def main(argv: list[str]) -> None:
    if argv[:1] == ["--starts"]:
        starts_floor(int(argv[1]))
        return
    for deg in [float(a) for a in argv] or [30.0, 90.0, 180.0]:
        theta = math.radians(deg)
        print(f"{deg:g} deg: {quickest(theta):.2f} L/U rest to rest; a Dubins arc {theta * RADIUS:.2f} L/U")


if __name__ == "__main__":
    main(sys.argv[1:])
