"""Manoeuvres: turns and approaches planned as the vehicle's own motion (issue 22).

A capture (autopilot.guidance.capture) joins a path from a start on its chart, heading within
70 degrees of the path's course. A start beyond it, or a turn between two legs, is planned here
by flying the law's own model of the vehicle ahead of time, under a planning pilot whose
rudders stay inside a fraction of the limits:
- the rudders move along the corner e of their box that turns most (alpha = a e, |a| <= amp,
  |a'| <= the rate limit's share), so a turn uses the sway the hull gives it (the tightest
  steady turn: autopilot.guidance.turning.steady_turn);
- the pilot asks a yaw rate that brakes onto the target heading,
      r_des = sign(e) min(omega, sqrt(2 beta |e|), k |e|),  e = psi_target - psi,
  and sets a from the steady turn's gain plus a rate loop;
- the model is eqs (7), (10)-(11), stepped exactly over each grid step with the rudders held
  (the matrix exponential), and the position is eqs (8)-(9) with the current estimate held,
  integrated by the trapezoid with its end correction.
So the plan is a motion the model makes with rudders inside the authority: the law's feed-
forward along it is exactly those rudders, and the law's feedback only corrects the model's
errors. An approach to a line is "turn to an intercept heading, straight, turn onto the line's
course plus the crab"; where the line is nearer than the turn's diameter the straight is
dropped and the first heading chosen so that the turns alone land (the Dubins-type turn).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import expm

from autopilot.guidance.reference import ReferenceError
from autopilot.guidance.turning import steady_turn
from link.arith import ARRAYS, FLOATS, Arith
from link.description.coefficients import Coefficients

TAU = 2.0 * math.pi
GRID = 0.01  # model s: the plan's step
BRAKE = 0.5  # the yaw deceleration the pilot plans with, in omega per model s
NEAR = 2.0  # per model s: the yaw rate asked per rad of heading error near the target
RATE_LOOP = 8.0  # the rate loop's gain, in steady-turn units
SETTLED = (math.radians(0.5), 0.01)  # heading error (rad) and yaw rate (rad per model s) that end a turn
SETTLED_V = 0.002  # model speed: the sway a manoeuvre ends with, at most (holding sway costs rudder)
TURN_MAX = 60.0  # model s: a turn longer than this is refused (the pilot cannot settle)
LANDED = 1e-3  # model lengths: a plan whose turns alone end this near the line needs no straight
STRAIGHT_MAX = 400.0
REFINE = 3  # flights that correct the table's landing
TRIED = 12  # the quickest candidates flown, at most, for one that does not overshoot
OVERSHOOT = 0.1  # model lengths past the line a turn between legs may swing
LAND = 0.05  # model lengths: a plan ending farther from its line is a poor one
TURN_BACK_LOWEST = 0.2  # of the highest level: a turn back any wider is not tried
TURN_BACK_TRIES = 8  # halvings of the level's interval (2^-8 of it)
LEVELS = 73  # first headings tried, over a full turn each way (5 degrees apart)


@dataclass(frozen=True, slots=True)
class Pilot:
    """The planning pilot on the law's model `plant` at speed u (model units): rudders along
    the corner `e`, |a| <= amp (rad), |a'| <= rate (rad per model s); an approach's first turn,
    where a straight follows it, at `first` times both (the straight takes out what the law's
    lag behind a quicker turn leaves, where the turn onto the line has nothing after it)."""

    plant: Coefficients
    u: float
    amp: float
    rate: float
    e: tuple[float, float]
    gain: float  # rad per model s of steady yaw rate per rad of a
    first: float = 1.0

    @classmethod
    def inside(cls, plant: Coefficients, limit: float, rate_limit: float | None, fraction: float,
               u: float = 1.0, first_fraction: float | None = None) -> Pilot:
        turn = steady_turn(plant, limit, u)  # the corner of the rudders' box that turns most
        rate = math.inf if rate_limit is None else fraction * rate_limit
        e = (turn.alpha[0] / limit, turn.alpha[1] / limit)
        first = 1.0 if first_fraction is None else first_fraction / fraction
        return cls(plant, u, fraction * limit, rate, e, turn.r / limit, first)

    @property
    def quick(self) -> Pilot:
        """The pilot of an approach's first turn."""
        return dataclasses.replace(self, amp=self.amp * self.first, rate=self.rate * self.first, first=1.0)

    @property
    def plain(self) -> Pilot:
        """This pilot with no quicker first turn (a turn between legs)."""
        return dataclasses.replace(self, first=1.0)

    @property
    def omega(self) -> float:
        """The steadiest turn's rate at amp (rad per model s)."""
        return self.gain * self.amp

    def step_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        return _zoh(self.plant, self.u, self.e)


@functools.lru_cache(maxsize=16)
def _zoh(plant: Coefficients, u: float, e: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Phi, Gamma of [v, r, psi] over GRID with a held: eqs (7), (10)-(11) exactly."""
    m = np.zeros((4, 4))
    m[:2, :2] = plant.A() * u
    m[:2, 3] = plant.B() @ np.array(e) * u * u
    m[2, 1] = 1.0
    big = expm(m * GRID)
    return big[:3, :3], big[:3, 3]


def _command(pilot: Pilot, err: Any, r: Any, a_prev: Any, ops: Arith = FLOATS) -> Any:
    """The pilot's rudder level: a braking yaw-rate demand, the steady gain, a rate loop
    (floats, or arrays with ops ARRAYS)."""
    w = pilot.omega
    mag = ops.clip(ops.sqrt(2.0 * BRAKE * w * abs(err)), 0.0, w)
    r_des = ops.clip(NEAR * err, -mag, mag)
    a = (r_des + RATE_LOOP * (r_des - r)) / pilot.gain
    step = pilot.rate * GRID
    return ops.clip(ops.clip(a, a_prev - step, a_prev + step), -pilot.amp, pilot.amp)


class Flight:
    """The model flown step by step over GRID: [v, r, psi] exactly (zero-order hold), the
    position by eqs (8)-(9) (the trapezoid with its end correction). Floats, or arrays of
    flights at once (the turn table)."""

    def __init__(self, pilot: Pilot, current: tuple[float, float], ops: Arith = FLOATS) -> None:
        self.pilot, self.current, self.ops = pilot, current, ops
        phi, gamma = pilot.step_matrices()
        # Python floats: numpy scalars would make every product of a step a numpy scalar, at
        # several times a float's cost (the same IEEE doubles either way)
        self.phi: tuple[tuple[float, ...], ...] = tuple(tuple(row) for row in phi.tolist())
        self.gamma: tuple[float, ...] = tuple(gamma.tolist())
        (self.a11, self.a12), (self.a21, self.a22) = (pilot.plant.A() * pilot.u).tolist()
        self.b1, self.b2 = (pilot.plant.B() @ np.array(pilot.e) * pilot.u * pilot.u).tolist()

    def accelerations(self, v: Any, r: Any, a: Any) -> tuple[Any, Any]:
        """vdot, rdot of eqs (10)-(11) with the level a held."""
        return self.a11 * v + self.a12 * r + self.b1 * a, self.a21 * v + self.a22 * r + self.b2 * a

    def rates(self, v: Any, r: Any, psi: Any, a: Any) -> tuple[Any, Any, Any, Any]:
        """xdot, ydot, xdd, ydd (eqs 8-9 and their time derivatives) with the level a held."""
        u, (vcn, vce) = self.pilot.u, self.current
        vd = self.a11 * v + self.a12 * r + self.b1 * a
        c, sn = self.ops.cos(psi), self.ops.sin(psi)
        fwd, side = u * c - v * sn, u * sn + v * c
        return fwd + vcn, side + vce, -side * r - vd * sn, fwd * r + vd * c

    def step(self, s, x, y, a):
        """([v, r, psi], x, y) one GRID later with the level a held."""
        (p00, p01, p02), (p10, p11, p12), (p20, p21, p22) = self.phi
        g0, g1, g2 = self.gamma
        v, r, psi = s
        nxt = (p00 * v + p01 * r + p02 * psi + g0 * a,
               p10 * v + p11 * r + p12 * psi + g1 * a,
               p20 * v + p21 * r + p22 * psi + g2 * a)
        xd0, yd0, xa0, ya0 = self.rates(v, r, psi, a)
        xd1, yd1, xa1, ya1 = self.rates(*nxt, a)
        h = GRID
        # new arrays, not in place: the turn table keeps a settled turn's position as it was
        return (nxt, x + h / 2 * (xd0 + xd1) + h * h / 12 * (xa0 - xa1),
                y + h / 2 * (yd0 + yd1) + h * h / 12 * (ya0 - ya1))


@dataclass(frozen=True, slots=True)
class Track:
    """A planned motion on the grid ts (model s): the law's reference, in the earth frame."""

    ts: np.ndarray
    x: np.ndarray  # north (model lengths)
    y: np.ndarray  # east
    psi: np.ndarray  # rad, continuous
    v: np.ndarray  # sway through the water
    r: np.ndarray
    a: np.ndarray  # the rudder level each step holds, alpha = a e
    flight: Flight  # the model it was flown on, with the current held
    _rows: tuple[list[float], ...] = field(init=False, repr=False, compare=False)  # the same, as lists

    def __post_init__(self) -> None:
        # sampled once a control step: list items cost a tenth of numpy scalars
        object.__setattr__(self, "_rows", tuple(c.tolist() for c in (self.ts, self.x, self.y, self.psi,
                                                                      self.v, self.r, self.a)))

    @property
    def end(self) -> float:
        return float(self.ts[-1])

    @property
    def current(self) -> tuple[float, float]:
        return self.flight.current

    def sample(self, t: float) -> tuple[float, ...]:
        """x, y, xdot, ydot, xdd, ydd, psi, r, rdot, v at run time `t` (clamped to the track): v, r,
        psi and the position by cubic Hermite between the grid's values and their exact rates
        (the level held over the step), the rates of eqs (8)-(11) from those."""
        ts, xs, ys, ps, vs, rs, levels = self._rows
        if len(ts) < 2:  # a turn between legs on one line: nothing to fly, its one state held
            v, r, psi = vs[0], rs[0], ps[0]
            return (xs[0], ys[0], *self.flight.rates(v, r, psi, 0.0), psi, r,
                    self.flight.accelerations(v, r, 0.0)[1], v)
        k = min(max(int((t - ts[0]) / GRID), 0), len(ts) - 2)
        h = ts[k + 1] - ts[k]
        tau = min(max((t - ts[k]) / h, 0.0), 1.0)
        a, flight = levels[k], self.flight
        ends = ((vs[k], rs[k], ps[k]), (vs[k + 1], rs[k + 1], ps[k + 1]))
        dots = [flight.accelerations(v, r, a) for v, r, _ in ends]
        h00, h10 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau
        h01, h11 = -2 * tau**3 + 3 * tau**2, tau**3 - tau**2

        def hermite(p0: float, p1: float, d0: float, d1: float) -> float:
            return h00 * p0 + h10 * h * d0 + h01 * p1 + h11 * h * d1

        v = hermite(ends[0][0], ends[1][0], dots[0][0], dots[1][0])
        r = hermite(ends[0][1], ends[1][1], dots[0][1], dots[1][1])
        psi = hermite(ends[0][2], ends[1][2], ends[0][1], ends[1][1])
        g0, g1 = (flight.rates(*e, a) for e in ends)
        x = hermite(xs[k], xs[k + 1], g0[0], g1[0])
        y = hermite(ys[k], ys[k + 1], g0[1], g1[1])
        xdot, ydot, xdd, ydd = flight.rates(v, r, psi, a)
        return x, y, xdot, ydot, xdd, ydd, psi, r, flight.accelerations(v, r, a)[1], v


Target = Callable[[tuple[float, float, float], float, float, float], float | None]
"""(state [v, r, psi], x, y, t) -> the heading to steer to, None to end the flight."""


def fly(pilot: Pilot, t0: float, x0: float, y0: float, state0: tuple[float, float, float],
        target: Target, current: tuple[float, float], steps: int) -> Track:
    """Fly the model from (x0, y0) and [v, r, psi] at t0 for at most `steps` grid steps, the
    pilot steering to target(state, x, y, t): its quick pilot while the target says `quick`
    (an approach's first turn, _Phases)."""
    flight = Flight(pilot, current)
    quick = pilot.quick
    s, x, y, t, a = tuple(float(c) for c in state0), x0, y0, t0, 0.0
    rows, levels = [(t, x, y, *s)], []
    for _ in range(steps):
        goal = target(s, x, y, t)
        if goal is None:
            break
        a = _command(quick if getattr(target, "quick", False) else pilot, goal - s[2], s[1], a)
        s, x, y = flight.step(s, x, y, a)
        t += GRID
        rows.append((t, x, y, *s))
        levels.append(a)
    ts, xs, ys, vs, rs, ps = (np.array(c) for c in zip(*rows, strict=True))
    return Track(ts, xs, ys, ps, vs, rs, np.array([*levels, 0.0]), flight)


def settled(err: float, r: float) -> bool:
    return abs(err) < SETTLED[0] and abs(r) < SETTLED[1]


@dataclass(frozen=True, slots=True)
class TurnTable:
    """Turns from rest by dpsi (rad, grid over a full turn each way), straight ahead at heading
    0 from the origin, in still water: where each settles (x, y) and when (model s)."""

    dpsi: np.ndarray
    x: np.ndarray
    y: np.ndarray
    time: np.ndarray

    def at(self, dpsi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (np.interp(dpsi, self.dpsi, self.x), np.interp(dpsi, self.dpsi, self.y),
                np.interp(dpsi, self.dpsi, self.time))


@functools.lru_cache(maxsize=16)
def turn_table(pilot: Pilot, n: int = 2 * LEVELS - 1) -> TurnTable:
    """Every turn of the grid flown at once (arrays), each frozen where it settles."""
    dpsi = np.linspace(-TAU, TAU, n)
    flight = Flight(pilot, (0.0, 0.0), ARRAYS)
    s = (np.zeros(n), np.zeros(n), np.zeros(n))
    x, y, a = np.zeros(n), np.zeros(n), np.zeros(n)
    time, done = np.zeros(n), np.abs(dpsi) < SETTLED[0]
    for k in range(int(TURN_MAX / GRID)):
        if done.all():
            break
        a = _command(pilot, dpsi - s[2], s[1], a, ARRAYS)
        nxt, nx, ny = flight.step(s, x, y, a)
        live = ~done
        s = tuple(np.where(live, new, old) for new, old in zip(nxt, s, strict=True))
        x, y = np.where(live, nx, x), np.where(live, ny, y)
        now = live & (np.abs(dpsi - s[2]) < SETTLED[0]) & (np.abs(s[1]) < SETTLED[1])
        time[now], done = (k + 1) * GRID, done | now
    if not done.all():
        raise ReferenceError(f"the planning pilot does not settle a turn within {TURN_MAX:g} model s")
    return TurnTable(dpsi, x, y, time)


@dataclass(frozen=True, slots=True)
class Line:
    """A directed line through (x, y) with course `course` (rad): a leg, extended."""

    x: float
    y: float
    course: float

    def across(self, x: Any, y: Any) -> Any:
        return -(x - self.x) * np.sin(self.course) + (y - self.y) * np.cos(self.course)

    def along(self, x: Any, y: Any) -> Any:
        return (x - self.x) * np.cos(self.course) + (y - self.y) * np.sin(self.course)


def current_across(current: tuple[float, float], heading: float) -> float:
    """The (north, east) current's component across `heading` (rad), to its right: the sway it
    adds over ground to a body on that heading, or the drift across a line on that course."""
    return -current[0] * math.sin(heading) + current[1] * math.cos(heading)


def crab(course: float, current: tuple[float, float], u: float) -> float:
    """The heading (rad, from `course`) that holds a line with no sway through the water:
    u sin psi + vc_across = 0 (eq 9 with v = 0)."""
    return -math.asin(max(-0.9, min(0.9, current_across(current, course) / u)))


@dataclass(frozen=True, slots=True)
class Plan:
    """What a manoeuvre was flown from, relative to its start's heading (rad): the first
    heading, the cross-track of the line at which the second turn begins (NaN: once the first
    has settled), the final heading, the pilot's rudder level (rad), and whether it is a single
    turn back (mv.turn_back)."""

    first: float
    switch: float
    final: float
    amp: float
    single: bool = False


@dataclass(frozen=True, slots=True)
class Manoeuvre:
    """A flight onto `line`, ending settled on `heading` (its course plus the crab)."""

    track: Track
    line: Line
    heading: float
    plan: Plan | None = None


@dataclass(frozen=True, slots=True)
class Start:
    """Where a plan begins: run time, north, east (model lengths), and [v, r, psi]."""

    t: float
    x: float
    y: float
    v: float
    r: float
    psi: float


def _rotate(x: np.ndarray, y: np.ndarray, heading: Any, course: float) -> tuple[np.ndarray, np.ndarray]:
    """A turn table's displacement (x ahead, y to starboard of a start at `heading`) in the
    frame of a line of `course`: (along, across)."""
    d = heading - course
    return x * np.cos(d) - y * np.sin(d), x * np.sin(d) + y * np.cos(d)


def _candidates(start: Start, line: Line, pilot: Pilot, final: float,
                current: tuple[float, float]) -> list[tuple[float, float, float, float]]:
    """(time, first heading, switch across, final heading) of the turn-straight-turn and turn-turn
    plans that land on `line` by the turn table's arithmetic; `switch` is the cross-track at which
    the second turn starts (NaN: as soon as the first has settled). A turn-straight-turn's first
    turn is its quick pilot's (Pilot.first)."""
    tab = turn_table(pilot)
    quick = turn_table(pilot.quick)  # the same table, cached, where there is no quicker first turn
    c0 = float(line.across(start.x, start.y))
    vc_c = current_across(current, line.course)
    found = []
    for direction in (1.0, -1.0):
        dpsi1 = direction * TAU * np.arange(0, LEVELS) / (LEVELS - 1)
        dpsi1 = dpsi1 + direction * ((direction * (final - start.psi)) % (TAU / (LEVELS - 1)))
        mid = start.psi + dpsi1
        dpsi2 = np.remainder(final - mid + math.pi, TAU) - math.pi
        x2, y2, t2 = tab.at(dpsi2)
        _, c2 = _rotate(x2, y2, mid, line.course)
        turn2 = c2 + vc_c * t2  # what the second turn moves across, current and all
        rate = pilot.u * np.sin(mid - line.course) + vc_c  # across, along the straight
        crossing = np.abs(rate) > 0.1 * pilot.u
        xq, yq, tq = quick.at(dpsi1)
        c_quick = c0 + _rotate(xq, yq, start.psi, line.course)[1] + vc_c * tq  # where the straight begins
        straight = np.where(crossing, -(c_quick + turn2) / np.where(crossing, rate, 1.0), -1.0)
        ok = (straight >= 0.0) & (straight <= STRAIGHT_MAX)
        for k in np.flatnonzero(ok):
            found.append((float(tq[k] + straight[k] + t2[k]), float(mid[k]), float(-turn2[k]),
                          float(mid[k] + dpsi2[k])))
        x1, y1, t1 = tab.at(dpsi1)
        c_mid = c0 + _rotate(x1, y1, start.psi, line.course)[1] + vc_c * t1
        land = c_mid + turn2  # with no straight: the Dubins-type turn where it changes sign
        for k in np.flatnonzero(np.abs(land) < LANDED):
            found.append((float(t1[k] + t2[k]), float(mid[k]), math.nan, float(mid[k] + dpsi2[k])))
        for k in np.flatnonzero(land[:-1] * land[1:] < 0.0):
            w = land[k] / (land[k] - land[k + 1])
            f = float(mid[k] + w * (mid[k + 1] - mid[k]))
            found.append((float(t1[k] + t2[k] + w * (t1[k + 1] + t2[k + 1] - t1[k] - t2[k])), f, math.nan,
                          f + math.remainder(final - f, TAU)))
    return found


class _Phases:
    """Steer to `first` until settled there and (with a switch) the cross-track has reached
    `switch`; then to `final` until settled. `quick` while the first is flown with a straight
    after it (Pilot.first)."""

    def __init__(self, line: Line, first: float, final: float, switch: float) -> None:
        self.line, self.first, self.final, self.switch = line, first, final, switch
        self.second, self._from = False, None
        self.quick = not math.isnan(switch)

    def __call__(self, s: tuple[float, float, float], x: float, y: float, t: float) -> float | None:
        v, r, psi = s
        if not self.second:
            c = float(self.line.across(x, y))
            if self._from is None:
                self._from = c - self.switch if not math.isnan(self.switch) else 0.0
            reached = math.isnan(self.switch) or (c - self.switch) * self._from <= 0.0
            if (reached and settled(self.first - psi, r)) or (reached and not math.isnan(self.switch)):
                self.second, self.quick = True, False
            else:
                return self.first
        return None if settled(self.final - psi, r) and abs(v) < SETTLED_V else self.final


def plan_onto(start: Start, line: Line, pilot: Pilot, current: tuple[float, float] = (0.0, 0.0),
              overshoot: float = math.inf, score: Callable[[Track], float] | None = None) -> Manoeuvre:
    """The quickest turn-straight-turn (or turn-turn) from `start` onto `line`, ending on its
    course plus the crab, flown on the model from the start's own state: of the TRIED quickest
    by the turn table, the first that lands within LAND of the line and swings no more than
    `overshoot` (model lengths) past it; failing that, the best landed, the least swing. With a
    `score`, all TRIED are flown and the lowest score of those that land is taken instead. A turn
    between legs (a finite `overshoot`) has no quicker first turn."""
    if math.isfinite(overshoot):
        pilot = pilot.plain
    final = line.course + crab(line.course, current, pilot.u)
    final = start.psi + math.remainder(final - start.psi, TAU)  # the continuous heading nearest
    options = _candidates(start, line, pilot, final, current)
    if not options:
        raise ReferenceError(f"no turn onto the line from heading {math.degrees(start.psi):.1f} deg")
    side = math.copysign(1.0, float(line.across(start.x, start.y)) or 1.0)
    flights = []
    for budget, first, switch, final in sorted(options)[:TRIED]:
        steps = int((budget + 2 * TURN_MAX) / GRID)
        tr, c_end, first, switch = _refined(start, line, pilot, current, first, switch, final, steps)
        beyond = float(np.max(-side * line.across(tr.x, tr.y)))
        poor = (abs(c_end) > LAND, beyond > overshoot)
        rank = beyond if poor[1] else (tr.end if score is None else score(tr))
        flights.append((poor, rank, tr, Plan(first - start.psi, switch, final - start.psi, pilot.amp)))
        if not any(poor) and score is None:
            break
    _, _, tr, plan = min(flights, key=lambda f: (f[0], f[1]))
    return Manoeuvre(tr, line, start.psi + plan.final, plan)


def fly_plan(start: Start, line: Line, pilot: Pilot, plan: Plan,
             current: tuple[float, float] = (0.0, 0.0)) -> Manoeuvre:
    """The manoeuvre of `plan` (planned once, for a start like this one) flown from `start`, its
    landing corrected as plan_onto's is: a turn between legs planned before the run."""
    pilot, final = dataclasses.replace(pilot, amp=plan.amp, first=1.0), start.psi + plan.final
    if plan.single:
        return Manoeuvre(_single_turn(start, line, pilot, final, current), line, final, plan)
    steps = int(2 * TURN_MAX / GRID + STRAIGHT_MAX / GRID)
    tr, _, first, switch = _refined(start, line, pilot, current, start.psi + plan.first, plan.switch,
                                    final, steps)
    return Manoeuvre(tr, line, final, dataclasses.replace(plan, first=first - start.psi, switch=switch))


def _refined(start: Start, line: Line, pilot: Pilot, current: tuple[float, float], first: float,
             switch: float, final: float, steps: int) -> tuple[Track, float, float, float]:
    """The flight of a candidate, its landing corrected: the table's turns start from rest, the
    flight from the start's own state. (track, cross-track at its end, first heading, switch)."""

    def flown(first: float, switch: float) -> tuple[Track, float]:
        tr = fly(pilot, start.t, start.x, start.y, (start.v, start.r, start.psi),
                 _Phases(line, first, final, switch), current, steps)
        return tr, float(line.across(tr.x[-1], tr.y[-1]))

    track, c_end = flown(first, switch)
    best = (track, c_end, first, switch)
    tried = [(first, c_end)]
    for _ in range(REFINE):
        if abs(best[1]) < LANDED:
            break
        if not math.isnan(switch):
            switch -= best[1]
        elif len(tried) == 1:
            first += math.copysign(math.radians(2.0), best[1]) * (1 if first > start.psi else -1)
        else:
            (f0, c0), (f1, c1) = tried[-2], tried[-1]
            first = f1 - c1 * (f1 - f0) / (c1 - c0) if c1 != c0 else f1
        track, c_end = flown(first, switch)
        tried.append((first, c_end))
        if abs(c_end) < abs(best[1]):
            best = (track, c_end, first, switch)
    return best


def turn_back(start: Start, line: Line, pilot: Pilot, amp_max: float,
              current: tuple[float, float] = (0.0, 0.0)) -> Manoeuvre | None:
    """One turn onto `line` from a start across it and heading against it, at the rudder level
    that makes the turn's diameter the spacing: it begins and ends abeam, so the corners of a
    survey's short leg are passed close. None where even `amp_max` (rad) turns too wide (a
    Dubins-type turn is needed) or the lowest level too tight (a straight between two turns is
    quicker)."""
    side = math.copysign(1.0, float(line.across(start.x, start.y)) or 1.0)
    final = line.course + crab(line.course, current, pilot.u)
    turn = side * ((side * (final - start.psi)) % TAU)  # towards the line, however far that is
    final = start.psi + turn

    def landing(amp: float) -> tuple[Track, float]:
        tr = _single_turn(start, line, dataclasses.replace(pilot, amp=amp), final, current)
        return tr, side * float(line.across(tr.x[-1], tr.y[-1]))  # > 0: short of the line

    lo, hi = TURN_BACK_LOWEST * amp_max, amp_max
    wide, c_hi = landing(hi)
    if c_hi < 0.0:
        return None
    tight, c_lo = landing(lo)
    if c_lo > 0.0:
        return None
    best = min(((abs(c_hi), wide, hi), (abs(c_lo), tight, lo)), key=lambda b: b[0])
    # The turn's diameter goes nearly as 1 / level, so the landing is nearly linear in it: false
    # position there (Illinois) takes fewer flights than halving the interval, each some 20 ms
    # inside a control step when a re-plan asks for a turn back.
    kept = 0.0  # the end kept by the last try: > 0 the high, < 0 the low
    for _ in range(TURN_BACK_TRIES):
        if best[0] < LANDED:
            break
        if c_hi > c_lo:
            mid = 1.0 / (1.0 / lo + (1.0 / hi - 1.0 / lo) * c_lo / (c_lo - c_hi))
        else:
            mid = 0.5 * (lo + hi)
        tr, c = landing(mid)
        if c > 0.0:  # too tight at mid: the level lies below
            hi, c_hi = mid, c
            c_lo = 0.5 * c_lo if kept < 0.0 else c_lo
            kept = -1.0
        else:
            lo, c_lo = mid, c
            c_hi = 0.5 * c_hi if kept > 0.0 else c_hi
            kept = 1.0
        best = min(best, (abs(c), tr, mid), key=lambda b: b[0])
    return Manoeuvre(best[1], line, final, Plan(turn, math.nan, turn, best[2], single=True))


def _single_turn(start: Start, line: Line, pilot: Pilot, final: float, current: tuple[float, float]) -> Track:
    """One turn onto the heading `final`, flown until settled (sway and all)."""
    return fly(pilot, start.t, start.x, start.y, (start.v, start.r, start.psi),
               lambda s, x, y, t: None if settled(final - s[2], s[1]) and abs(s[0]) < SETTLED_V else final,
               current, int(TURN_MAX / GRID))
