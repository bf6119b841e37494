"""Capture: a reference that begins at the vehicle's own state and joins the path inside the
rudders' authority (issue 22).

The paper's laws track y_d(t), psi_d(t) from a start on them. A vehicle starts elsewhere, and
a law asked to remove a start error at its own gains (lambda = 5/s) demands far more rudder
than +/-0.4 rad: it saturates, and the errors grow. So the law is given a capture instead:
- the sway position is the path's plus a quintic offset, from the measured error and its rate
  (zero second derivative) to zero with both derivatives at t0 + T:
      e(t) = e0 h0((t - t0) / T) + e1 T1 h1((t - t0) / T1),  T1 <= T,
      h0 = 1 - 10 tau^3 + 15 tau^4 - 6 tau^5,  h1 = tau - 6 tau^3 + 8 tau^4 - 3 tau^5;
- the vehicle moves across the path by pointing, not by sliding (sway is what its rudders
  are weakest at): the heading is the path's, turned by the change of the course angle
  asin(ydot / u) that the offset makes, plus a second quintic that takes up the heading error
  and yaw rate the vehicle starts with (its own sway, a current).
The tracking errors therefore start at zero, and the law follows a reference whose demand (the
plant's inverse along it: autopilot.guidance.demand) is kept under `fraction` of both the
rudders' angle limit and their rate limit: the shortest T1 that takes up the start's rates
alone, then the shortest T that takes up the errors with them.

This is the chart of the paper's coordinates (y across the path, psi from its course): it
holds while |psi_c| stays away from pi/2, where the sway inverse is singular; a start outside
it is refused with one line (a planned turn onto the leg is the next step of issue 22).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.guidance.demand import demand
from autopilot.guidance.reference import Reference, ReferenceError, ReferenceSample

__all__ = ["Authority", "CaptureReference", "Quintic", "ReferenceSample", "Start", "plan"]
from link.description.coefficients import Coefficients

PSI_MARGIN = 0.35  # rad: the capture keeps |psi_c| <= pi/2 - this (cos psi >= 0.34)
T_MIN = 1.0  # model s: the shortest capture tried
T_MAX = 512.0  # model s: beyond, the start is out of reach inside the authority
TAIL = 2.0  # model s of the path after the capture that the demand is also judged on
DEMAND_DT = 0.01  # model s between the samples of the demand, at most
DEMAND_SAMPLES = 2000  # samples of the demand, at most (a long capture's features are long too)


def _h0(tau: float) -> tuple[float, float, float, float]:
    """h0 = 1 - 10 tau^3 + 15 tau^4 - 6 tau^5 and its three derivatives in tau (0 past 1)."""
    if tau >= 1.0:
        return 0.0, 0.0, 0.0, 0.0
    t2 = tau * tau
    return (1.0 - t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), -t2 * (30.0 - 60.0 * tau + 30.0 * t2),
            -tau * (60.0 - 180.0 * tau + 120.0 * t2), -(60.0 - 360.0 * tau + 360.0 * t2))


def _h1(tau: float) -> tuple[float, float, float, float]:
    """h1 = tau - 6 tau^3 + 8 tau^4 - 3 tau^5 and its three derivatives in tau (0 past 1)."""
    if tau >= 1.0:
        return 0.0, 0.0, 0.0, 0.0
    t2 = tau * tau
    return (tau - t2 * tau * (6.0 - 8.0 * tau + 3.0 * t2), 1.0 - t2 * (18.0 - 32.0 * tau + 15.0 * t2),
            -tau * (36.0 - 96.0 * tau + 60.0 * t2), -(36.0 - 192.0 * tau + 180.0 * t2))


@dataclass(frozen=True, slots=True)
class Quintic:
    """An offset from (e0, e1, 0) at t0 to (0, 0, 0): e0 h0((t - t0) / T) + e1 T1 h1((t - t0) / T1).
    The rate error has its own time T1 <= T: taken up over T, its excursion e1 T max h1 would
    grow with the capture's length. Value and three derivatives."""

    t0: float
    T: float  # model s: the error's
    e0: float
    e1: float  # per model s
    T1: float  # model s: the rate error's

    def at(self, t: float) -> tuple[float, float, float, float]:
        T, T1 = self.T, self.T1
        a, b = _h0((t - self.t0) / T), _h1((t - self.t0) / T1)
        e0, e1 = self.e0, self.e1 * T1
        return (e0 * a[0] + e1 * b[0], e0 * a[1] / T + e1 * b[1] / T1,
                e0 * a[2] / T**2 + e1 * b[2] / T1**2, e0 * a[3] / T**3 + e1 * b[3] / T1**3)


def _course(ydot: float, ydd: float, yddd: float, u: float) -> tuple[float, float, float]:
    """asin(ydot / u), the heading that moves across at ydot without sway, and its first two
    time derivatives (|ydot| < u: a start off the chart is refused before)."""
    g, g1, g2 = ydot / u, ydd / u, yddd / u
    c2 = max(1.0 - g * g, 1e-12)
    c = math.sqrt(c2)
    return math.asin(max(-1.0, min(1.0, g))), g1 / c, g2 / c + g * g1 * g1 / (c2 * c)


JERK_H = 1e-4  # model s: the step of the path's third derivative by central differences


@dataclass(frozen=True, slots=True)
class CaptureReference:
    """`path`, with the sway offset `y` and the heading offset `psi` (see the module's doc)."""

    path: Reference
    y: Quintic
    psi: Quintic
    u: float = 1.0  # model units: the speed the course angle is taken at

    @property
    def end(self) -> float:
        """Run time from which this is the path itself."""
        return max(self.y.t0 + self.y.T, self.psi.t0 + self.psi.T)

    def __call__(self, t: float) -> ReferenceSample:
        s = self.path(t)
        if t >= self.end:
            return s
        oy, oy1, oy2, oy3 = self.y.at(t)
        op, op1, op2, _ = self.psi.at(t)
        path = self.path  # the path's jerk, which no ReferenceSample carries
        yddd = (path(t + JERK_H).ydd_d - path(t - JERK_H).ydd_d) / (2.0 * JERK_H)
        a, a1, a2 = _course(s.ydot_d + oy1, s.ydd_d + oy2, yddd + oy3, self.u)
        b, b1, b2 = _course(s.ydot_d, s.ydd_d, yddd, self.u)
        return ReferenceSample(s.y_d + oy, s.ydot_d + oy1, s.ydd_d + oy2, s.psi_d + a - b + op,
                               s.psidot_d + a1 - b1 + op1, s.psidd_d + a2 - b2 + op2)


@dataclass(frozen=True, slots=True)
class Authority:
    """What the capture may ask: `fraction` of the angle limit (rad) and of the rate limit
    (rad per model s), on the law's model of the plant, at speed u (model units)."""

    plant: Coefficients
    limit: float
    rate_limit: float | None = None
    fraction: float = 0.6
    u: float = 1.0

    def admits(self, reference: Reference, start: float, duration: float) -> bool:
        dt = max(DEMAND_DT, duration / DEMAND_SAMPLES)
        d = demand(reference, self.plant, duration, u=self.u, dt=dt, start=start)
        angle, rate = d.fraction(self.limit, self.rate_limit or math.inf)
        return angle <= self.fraction and rate <= self.fraction


@dataclass(frozen=True, slots=True)
class Start:
    """The vehicle's state the capture begins at (model units): run time, sway position and
    rate over ground, heading (continuous) and yaw rate."""

    t: float
    y: float
    ydot: float
    psi: float
    r: float


def offsets(path: Reference, start: Start, u: float = 1.0) -> tuple[Quintic, Quintic]:
    """The capture's offsets at T = 1 from `start`: the sway error and its rate; the heading
    error and yaw-rate error left once the sway offset's course change is counted."""
    y0 = Quintic(start.t, 1.0, 0.0, 0.0, 1.0)
    s = CaptureReference(path, y0, y0, u)(start.t)  # the path's own sample (and its course)
    qy = Quintic(start.t, 1.0, start.y - s.y_d, start.ydot - s.ydot_d, 1.0)
    turned = CaptureReference(path, qy, y0, u)(start.t)
    return qy, Quintic(start.t, 1.0, start.psi - turned.psi_d, start.r - turned.psidot_d, 1.0)


def _with_times(path: Reference, qy: Quintic, qp: Quintic, T: float, T1: float, Tq: float,
                u: float) -> CaptureReference:
    return CaptureReference(path, Quintic(qy.t0, T, qy.e0, qy.e1, T1),
                            Quintic(qp.t0, Tq, qp.e0, qp.e1, Tq), u)


def _in_chart(ref: CaptureReference, step: float = 0.05) -> bool:
    bound = math.pi / 2 - PSI_MARGIN
    end = ref.end
    n = max(1, math.ceil((end - ref.y.t0) / step))
    return all(abs(ref(ref.y.t0 + k * step).psi_d) <= bound for k in range(n + 1))


RATE_SHARES = (1.0, 0.5, 0.25)  # T1 / T tried for the sway rate, in this order, at each T


def _doubling(admit, what: str) -> tuple[float, CaptureReference]:
    """The first T of T_MIN, 2 T_MIN, ... that `admit` takes; ReferenceError past T_MAX."""
    T = T_MIN
    while (ref := admit(T)) is None:
        T *= 2.0
        if T > T_MAX:
            raise ReferenceError(f"{what} within {T_MAX:g} model s")
    return T, ref


def plan(path: Reference, start: Start, authority: Authority) -> CaptureReference:
    """The shortest capture of `start` inside `authority`. First the heading's offset alone
    (the start's sway and yaw rate: cheap to remove, and costly to keep), over the shortest
    Tq; then the sway error with it, over the shortest T (each share of T tried for its rate),
    halved towards the last refused twice. ReferenceError when none within T_MAX is, or the
    start is off the chart (a heading too far from the path's)."""
    qy, qp = offsets(path, start, authority.u)
    s = path(start.t)
    what = (f"no capture of the start (cross-track error {start.y - s.y_d:.3g}, heading error "
            f"{math.degrees(start.psi - s.psi_d):.3g} deg) inside {authority.fraction:.0%} of the "
            "rudders' limits")
    u, still = authority.u, Quintic(start.t, 1.0, 0.0, 0.0, 1.0)

    def admitted(ref: CaptureReference) -> CaptureReference | None:
        return ref if _in_chart(ref) and authority.admits(ref, start.t, ref.end - start.t + TAIL) else None

    Tq, _ = _doubling(lambda T: admitted(_with_times(path, still, qp, 1.0, 1.0, T, u)), what)

    def sway(T: float, shares: tuple[float, ...] = RATE_SHARES) -> CaptureReference | None:
        return next((r for k in shares if (r := admitted(_with_times(path, qy, qp, T, k * T, Tq, u)))), None)

    T, ref = _doubling(sway, what)
    share = ref.y.T1 / T
    low = T / 2.0
    for _ in range(2 if T > T_MIN else 0):  # within a quarter of the doubling's step
        mid = 0.5 * (low + T)
        shorter = sway(mid, (share,))
        if shorter is not None:
            ref, T = shorter, mid
        else:
            low = mid
    return ref
