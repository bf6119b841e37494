"""The navigator: where on a route the law is to be, and in which frame (issue 22).

The laws track y_d, psi_d in a fixed frame. On a route the navigator picks that frame and the
reference in it, each step:
- on a leg, the leg's own frame (autopilot.control.frames): the reference is the line with the
  crab heading (autopilot.guidance.reference.LineReference), joined by a capture from the
  vehicle's own state (autopilot.guidance.capture) when the start is on the leg's chart;
- off the chart (a start heading away, a turn between legs), a manoeuvre flown on the law's
  model (autopilot.guidance.manoeuvre) onto the leg's line, followed in a working frame that
  turns with it by steps of SWITCH, so the heading in it stays far from the sway law's
  singularity at pi/2; once it has settled, the leg's capture;
- each turn begins a lead before the leg's end: where a turn from rest lands on the next leg's
  line, or, for a turn back (more than TURN_BACK), where the planned turn reaches no farther than
  the corner. A leg too short for its turns in and out is flown through by one manoeuvre onto
  the leg after it (the lawnmower's short legs: a Dubins-type turn).
- a change of the current estimate moves the crab (a new capture, errors zero again), and the
  core asks a re-plan from the vehicle's state when the rudders stay saturated or the errors
  grow (AutopilotCore): the law is never left to wind up against a reference it cannot reach.
Every decision is an event with its run time, for the recording and the summary.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.control.frames import Frame
from autopilot.controllers.base import Measurement
from autopilot.guidance import capture
from autopilot.guidance import manoeuvre as mv
from autopilot.guidance.reference import LineReference, Reference, ReferenceError, ReferenceSample
from autopilot.guidance.route import Leg, Route

CHART = math.radians(60.0)  # heading from the leg's course (crab aside) captured on its own chart
SWITCH = math.pi / 4  # rad: a manoeuvre's working frame turns once its heading is this far from it
TURN_BACK = math.radians(135.0)  # a turn larger than this is planned as a turn back
REPLAN_GAP = 2.0  # model s between re-plans, at least
CURRENT_STEP = 0.02  # model speed: a change of the current estimate that moves the crab
FAR = 1e9  # model lengths: the open end of the last leg
LEAD_SEARCH, LEAD_STEPS = 4.0, 801  # model lengths: the leads a turn back is tried at (0.01 L apart)
AHEAD_TOLERANCE = (0.05, math.radians(2.0), 0.02)  # L, rad, rad per model s: a turn planned ahead is flown
LOOKAHEAD = 1.0  # L: the line-of-sight distance a manoeuvre's cross-track error is steered out over
ABEAM_STEP = 0.5  # model s: the most the point abeam moves off the manoeuvre's clock in a step
TRIM_GAIN = 0.5  # per model s: the leg's integral action on the law's steady errors
TRIM_MAX = (0.05, math.radians(2.0))  # L, rad: the most the trim moves the leg's reference
ABEAM_SNAP = 1e-6  # model s: a move of the point abeam smaller than this is noise (the total is re-measured)
QUICK = 5.0  # model s: a capture longer than this is weighed against a manoeuvre, the quicker flown
NEAR = (0.05, math.radians(3.0))  # cross-track (L), heading (rad): a start the law takes up unplanned


@dataclass(slots=True)
class Progress:
    """What the navigator has done, for the recording and the summary."""

    events: list[tuple[float, str]] = field(default_factory=list)
    nearest: list[float] = field(default_factory=list)  # model lengths, per waypoint
    reached: list[float | None] = field(default_factory=list)  # run time each was reached
    replans: int = 0
    manoeuvres: int = 0
    captures: int = 0
    overshoot: dict[int, float] = field(default_factory=dict)  # per leg joined: L past its line, at most
    saturated_on_legs: float = 0.0  # model s of saturated commands outside manoeuvres

    def say(self, t: float, text: str) -> None:
        self.events.append((t, text))


def _continuous(course: float, psi: float) -> float:
    """`course` moved by whole turns to within pi of the continuous heading `psi`."""
    return psi - math.remainder(psi - course, 2.0 * math.pi)


class Navigator:
    """A route's legs flown in turn by captures and manoeuvres; `open_end`: the last leg goes on
    beyond its end (a line to follow rather than a survey to finish)."""

    def __init__(self, route: Route, pilot: mv.Pilot, authority: capture.Authority,
                 open_end: bool = False, turn_back_amp: float | None = None) -> None:
        self.route, self.legs, self.pilot, self.authority = route, route.legs, pilot, authority
        self.turn_back_amp = pilot.amp if turn_back_amp is None else turn_back_amp  # rad, a turn back's most
        self.open_end = open_end
        self.after = [self._next(k) for k in range(len(self.legs))]  # the leg each one turns onto
        self.turns: list[mv.Plan | None] = [None] * len(self.legs)  # turns back, planned before the run
        self.leads = [self._lead(k) for k in range(len(self.legs))]
        self.leg = 0
        self.frame = Frame()
        self.manoeuvre: mv.Manoeuvre | None = None
        self.reference: Reference = LineReference()
        self.current = (0.0, 0.0)
        self.progress = Progress(nearest=[math.inf] * len(route.waypoints),
                                 reached=[None] * len(route.waypoints))
        self._planned_at: float | None = None
        self._side = 0.0  # the side of the target leg's line the turn onto it began on
        self._ahead: mv.Manoeuvre | None = None  # the next turn, planned on the leg
        self.trim = [0.0, 0.0]  # L, rad: taken off the leg's y_d and psi_d (note)
        self._untrimmed: ReferenceSample | None = None  # the leg's reference this step, once captured
        self._given: ReferenceSample | None = None  # the reference the law was given this step
        self.errors = (0.0, 0.0)  # L, rad: the law's errors from it (note)
        self.off_track = 0.0  # L: the vehicle's cross-track error from the manoeuvre's path (right +)
        self._lag = 0.0  # model s: how far the manoeuvre's point abeam of the vehicle is behind its clock
        self._crab_current = (0.0, 0.0)
        self.alpha = (0.0, 0.0)  # rad: the law's last command (stern, bow), what a capture starts from
        self.done = False

    def prepare(self) -> None:
        """The planning pilot's turn tables, built now rather than by the first plan: they are
        most of the start's plan, which a real-time loop would otherwise spend in its first
        step, the vehicle armed and drifting (docs/testing.md, stalls.py)."""
        mv.turn_table(self.pilot)
        mv.turn_table(self.pilot.quick)

    # -- the route's geometry, once ------------------------------------------------------------

    def _next(self, k: int) -> int | None:
        """The leg the end of leg k turns onto: the next one, or past legs too short to turn
        into and out of; after the last, the route's loop (a hold), if it has one."""
        j = k + 1
        if j == len(self.legs):
            return self.route.loop_from
        while j < len(self.legs) - 1 and self.legs[j].length < self._lead_in_out(j):
            j += 1
        return j

    def _lead_in_out(self, j: int) -> float:
        """The length leg j needs: the leads of the turns onto it and off it."""
        legs = self.legs
        into, out = self._turn_lead(legs[j - 1], legs[j]), self._turn_lead(legs[j], legs[j + 1])
        return math.inf if into is None or out is None else into + out

    def _turn_lead(self, leg: Leg, target: Leg) -> float | None:
        """How far before leg's end a turn from rest onto target's line lands on it (None: a turn
        back, which no lead lands)."""
        delta = math.remainder(target.course - leg.course, 2.0 * math.pi)
        if abs(delta) > TURN_BACK:
            return None
        x_t, y_t, _ = mv.turn_table(self.pilot).at(delta)
        d = leg.course - target.course
        corner = float(target.line.across(leg.end.north, leg.end.east))
        if abs(math.sin(d)) < 1e-6:
            return float(x_t)
        return float(x_t + (corner + y_t * math.cos(d)) / math.sin(d))

    def _lead(self, k: int) -> float:
        j = self.after[k]
        if j is None:
            return 0.0
        leg, target = self.legs[k], self.legs[j]
        lead = self._turn_lead(leg, target)
        if lead is None:  # may be < 0: the leg's line flown on past its end before turning
            return min(self._turn_back_lead(k, j), leg.length)
        return min(max(lead, 0.0), leg.length)

    def _turn_back_lead(self, k: int, j: int) -> float:
        """A turn back, planned before the run from the end of leg k (at rest, in still water):
        of the shapes that land without swinging past leg j, the one that passes the corners it
        flies by (waypoints k + 1 to j) the closest, moved along the leg's line to where it does
        (the farthest corner counted). Its plan is kept for the turn (self.turns); the lead
        returned may be < 0: the turn is best begun past the leg's end."""
        leg, target = self.legs[k], self.legs[j]
        start = mv.Start(0.0, leg.end.north, leg.end.east, 0.0, 0.0, leg.course)
        corners = self.route.waypoints[k + 1:j + 1]
        ahead = (math.cos(leg.course), math.sin(leg.course))
        leads = np.linspace(-LEAD_SEARCH, LEAD_SEARCH, LEAD_STEPS)

        def passing(tr: mv.Track) -> np.ndarray:
            far = np.zeros_like(leads)
            for w in corners:
                dx = tr.x[None, :] - leads[:, None] * ahead[0] - w.north
                dy = tr.y[None, :] - leads[:, None] * ahead[1] - w.east
                far = np.maximum(far, np.min(np.hypot(dx, dy), axis=1))
            return far

        shapes = [mv.plan_onto(start, target.line, self.pilot, (0.0, 0.0), mv.OVERSHOOT,
                               score=lambda tr: float(np.min(passing(tr))))]
        single = mv.turn_back(start, target.line, self.pilot, self.turn_back_amp)
        if single is not None:
            shapes.append(single)
        best = min(shapes, key=lambda m: float(np.min(passing(m.track))))
        self.turns[k] = best.plan
        return float(leads[int(np.argmin(passing(best.track)))])

    def _onto(self, start: mv.Start, target: Leg, current: tuple[float, float],
              overshoot: float = mv.OVERSHOOT) -> mv.Manoeuvre:
        """The manoeuvre from `start` onto target's line: between legs (a finite `overshoot`), a
        single turn back where the vehicle heads against it from across, sized to land
        (mv.turn_back), else the quickest plan that swings past the line by `overshoot` at most;
        an approach (inf), the quicker of the two."""
        back = None
        if abs(math.remainder(target.course - start.psi, 2.0 * math.pi)) > TURN_BACK:
            back = mv.turn_back(start, target.line, self.pilot, self.turn_back_amp, current)
            if back is not None and math.isfinite(overshoot):
                return back
        quickest = mv.plan_onto(start, target.line, self.pilot, current, overshoot)
        # an approach is judged by its time alone: a turn back sized to the distance is a slow one
        return back if back is not None and back.track.end <= quickest.track.end else quickest

    # -- each step -------------------------------------------------------------------------------

    def step(self, meas: Measurement, current: tuple[float, float]) -> ReferenceSample:
        """The reference at meas.t in self.frame; `meas` in the earth frame (continuous psi)."""
        self.current = current
        self._waypoints(meas)
        if self._planned_at is None:
            self.replan(meas, "start")
        elif self.manoeuvre is not None:
            # followed as a path, a manoeuvre's drift is steered out (_follow); the current
            # estimate wanders while the vehicle turns (the model's error is read as current),
            # and a re-plan on each move would flip the turns
            if meas.t - self._lag >= self.manoeuvre.track.end:
                self._join(meas, "settled on the leg")
        elif self._turn_due(meas):
            self._turn(meas)
        elif self._crab_moved() and not self._captured(meas.t) and meas.t - self._planned_at >= REPLAN_GAP:
            self._join(meas, "the current moved")
        self._given = self._leg(meas.t) if self.manoeuvre is None else self._follow(meas)
        return self._given

    def _leg(self, t: float) -> ReferenceSample:
        """The leg's reference at t, trimmed once its capture has ended: on a model that is off,
        a law with no integral holds the line with steady errors (FL, +/-30 %: some 0.5 deg of
        heading and 1e-3 L), which the trim, integrated from them in note(), takes out."""
        if not self._captured(t):
            self._untrimmed = None
            s = self.reference(t)
            if not (self.trim[0] or self.trim[1]):
                return s
            return ReferenceSample(s.y_d - self.trim[0], s.ydot_d, s.ydd_d, s.psi_d - self.trim[1],
                                   s.psidot_d, s.psidd_d)
        # the crab of the current estimate as it is now, rather than as it was planned with
        crab = mv.crab(self.target.course, self.current, self.pilot.u)
        self._untrimmed = ReferenceSample(0.0, 0.0, 0.0, crab, 0.0, 0.0)
        return ReferenceSample(-self.trim[0], 0.0, 0.0, crab - self.trim[1], 0.0, 0.0)

    def _captured(self, t: float) -> bool:
        """On a leg, its capture's reference has ended (the line itself from here)."""
        return self.manoeuvre is None and t >= getattr(self.reference, "end", -math.inf)

    def _abeam(self, meas: Measurement) -> tuple[float, ...]:
        """The manoeuvre's time whose point is abeam of the vehicle: the last one moved on by the
        step, then one Newton step along the track's velocity. The manoeuvre is followed as a path,
        not a clock: a lag along it, which a working frame turned 45 deg shows the sway channel as
        cross-track error (the costliest to remove), is none. Its Track.sample."""
        assert self.manoeuvre is not None
        tr = self.manoeuvre.track
        s = meas.t - self._lag
        sample = tr.sample(s)
        x, y, xdot, ydot = sample[:4]
        ds = ((meas.x - x) * xdot + (meas.y - y) * ydot) / max(xdot * xdot + ydot * ydot, 1e-12)
        if abs(ds) < ABEAM_SNAP:  # the noise of the wire's float32 positions: ignored, so that the
            return sample  # track's rudder level, held over each grid step, does not flicker at a grid point
        s = min(max(s + min(max(ds, -ABEAM_STEP), ABEAM_STEP), float(tr.ts[0])), tr.end)
        self._lag = meas.t - s
        return tr.sample(s)

    def note(self, meas: Measurement, local: Measurement, dt: float, saturated: bool,
             alpha: tuple[float, float] = (0.0, 0.0)) -> None:
        """After a step (`local`: meas in self.frame): how far past the leg it is joining the
        vehicle is (from the side it came from), saturation off the manoeuvres, and the trim's
        integral of the errors from the leg's own reference (held while saturated)."""
        self.alpha = alpha
        if self._given is not None:
            self.errors = (local.y - self._given.y_d, local.psi - self._given.psi_d)
        ref = self._untrimmed
        if ref is not None and self.manoeuvre is None and not saturated:
            for i, e in enumerate((local.y - ref.y_d, local.psi - ref.psi_d)):
                self.trim[i] = min(max(self.trim[i] + TRIM_GAIN * e * dt, -TRIM_MAX[i]), TRIM_MAX[i])
        p = self.progress
        if saturated and self.manoeuvre is None:
            p.saturated_on_legs += dt
        if self._side:
            c = float(self.target.line.across(meas.x, meas.y))
            p.overshoot[self.leg] = max(p.overshoot.get(self.leg, 0.0), -self._side * c)

    def _follow(self, meas: Measurement) -> ReferenceSample:
        """The manoeuvre's reference for `meas`, in its working frame: followed as a path. Its
        point abeam of the vehicle gives the heading, yaw rate and sway acceleration; the sway
        channel holds the plan's sway speed from the vehicle's own position (a sway position error
        of 0.1 L would ask lambda^2 0.1 = 2.5 L/s^2 at lambda = 5, far past what the rudders
        give), and the cross-track error from the path is steered out by heading, line-of-sight
        over LOOKAHEAD."""
        assert self.manoeuvre is not None
        x, y, xdot, ydot, xdd, ydd, psi, r, rdot, v = self._abeam(meas)
        if abs(psi - self.frame.theta) > SWITCH:
            self.frame = Frame(psi, x, y)
        course = math.atan2(ydot, xdot)
        self.off_track = -(meas.x - x) * math.sin(course) + (meas.y - y) * math.cos(course)
        th = self.frame.theta
        c, s = math.cos(th), math.sin(th)
        local = self.frame.of(meas)
        vc_side = mv.current_across(self.current, meas.psi)
        ydot_d = local.ydot - (meas.v - vc_side - v) * math.cos(local.psi)  # the plan's sway
        # the track was flown in the current estimated when it was planned: its heading holds
        # its course in that current, and in today's estimate it needs the crab's difference
        # (without it the line of sight settles at the off-track that turns by that difference)
        planned = self.manoeuvre.track.current
        drift = mv.crab(course, self.current, self.pilot.u) - mv.crab(course, planned, self.pilot.u)
        return ReferenceSample(local.y, ydot_d, -xdd * s + ydd * c,
                               psi - th + drift - math.atan(self.off_track / LOOKAHEAD), r, rdot)

    def replan(self, meas: Measurement, reason: str) -> bool:
        """A new reference from the vehicle's state onto the leg it is joining; False when one
        was planned less than REPLAN_GAP ago."""
        if self._planned_at is not None and meas.t - self._planned_at < REPLAN_GAP:
            return False
        if self._planned_at is not None:
            self.progress.replans += 1
        if self.manoeuvre is not None:
            self._fly_onto(meas, reason)
        else:
            self._join(meas, reason)
        return True

    # -- decisions -------------------------------------------------------------------------------

    @property
    def target(self) -> Leg:
        return self.legs[self.leg]

    def _join(self, meas: Measurement, reason: str) -> None:
        """The leg's own frame and a capture from the vehicle's state, or a manoeuvre when the
        state is off the leg's chart or no capture fits the rudders."""
        leg = self.target
        crab = mv.crab(leg.course, self.current, self.pilot.u)
        frame = Frame(_continuous(leg.course, meas.psi), leg.start.north, leg.start.east)
        local = frame.of(meas)
        if abs(local.psi - crab) < CHART:
            start = self._start(meas, local)
            try:
                vc_e = mv.current_across(self.current, leg.course)
                authority = dataclasses.replace(self.authority, vc_e=vc_e)
                plan: Reference | None = capture.plan(LineReference(crab), start, authority)
            except ReferenceError:  # on the line already, the errors left to the law; else a manoeuvre
                near = abs(local.y) < NEAR[0] and abs(local.psi - crab) < NEAR[1]
                plan = LineReference(crab) if near else None
            if isinstance(plan, capture.CaptureReference) and plan.end - meas.t > QUICK:
                m = self._manoeuvre_onto(meas, reason)
                if m.track.end < plan.end:
                    return self._fly(meas, reason, m)
            if plan is not None:
                return self._adopt(meas, frame, plan, reason)
        self._fly_onto(meas, reason)

    def _adopt(self, meas: Measurement, frame: Frame, plan: Reference, reason: str) -> None:
        """`plan` the reference of the leg being joined, in the leg's `frame`, from now."""
        leg = self.target
        local = frame.of(meas)
        if self.manoeuvre is not None:
            # the law's steady errors at the manoeuvre's end (its model's) carried as the leg's
            # trim, so that its command does not jump when the capture zeroes them
            self.trim = [min(max(e, -m), m) for e, m in zip(self.errors, TRIM_MAX, strict=True)]
        self.frame, self.reference, self.manoeuvre = frame, plan, None
        self._planned(meas.t, (f"capture of leg {leg.index} ({reason}): cross-track "
                               f"{local.y:.3g} L, heading {math.degrees(local.psi):.3g} deg off"))
        self.progress.captures += 1
        self._ahead = self._turn_ahead(frame.theta + mv.crab(leg.course, self.current, self.pilot.u))

    def _start(self, meas: Measurement, local: Measurement) -> capture.Start:
        """The capture's start: the state in the leg's frame, with the sway and yaw accelerations
        the law's model gives at its last command (eqs (10)-(11); ydd by differentiating eq (9)
        in a constant current), so that the capture asks no jump of the rudders."""
        a, b, u = self.authority.plant.A(), self.authority.plant.B(), self.pilot.u
        v = meas.v - mv.current_across(self.current, meas.psi)  # through the water
        vdot, rdot = (u * u * (b @ np.array(self.alpha)) + u * (a @ np.array([v, meas.r]))).tolist()
        c, s = math.cos(local.psi), math.sin(local.psi)
        ydd = u * meas.r * c + vdot * c - v * meas.r * s
        return capture.Start(meas.t, local.y, local.ydot, local.psi, local.r, ydd, rdot)

    def _fly_onto(self, meas: Measurement, reason: str, plan: mv.Plan | None = None) -> None:
        self._fly(meas, reason, self._manoeuvre_onto(meas, reason, plan))

    def _manoeuvre_onto(self, meas: Measurement, reason: str, plan: mv.Plan | None = None) -> mv.Manoeuvre:
        """The manoeuvre from the vehicle's state onto the leg it is joining: `plan`'s shape
        flown from here where it still lands, else the quickest (autopilot.guidance.manoeuvre)."""
        leg = self.target
        vc_side = mv.current_across(self.current, meas.psi)
        start = mv.Start(meas.t, meas.x, meas.y, meas.v - vc_side, meas.r, meas.psi)
        m = None if plan is None else mv.fly_plan(start, leg.line, self.pilot, plan, self.current)
        if m is None or abs(float(leg.line.across(m.track.x[-1], m.track.y[-1]))) > mv.LAND:
            turn = reason == "turn" or self._side != 0.0  # between legs: no swinging past the next
            m = self._onto(start, leg, self.current, mv.OVERSHOOT if turn else math.inf)
        return m

    def _fly(self, meas: Measurement, reason: str, m: mv.Manoeuvre) -> None:
        leg = self.target
        self.manoeuvre, self._lag, self.trim = m, 0.0, [0.0, 0.0]
        self.frame = Frame(meas.psi, meas.x, meas.y)
        self.progress.manoeuvres += 1
        self._planned(meas.t, f"manoeuvre onto leg {leg.index} ({reason}): "
                              f"{self.manoeuvre.track.end - meas.t:.3g} model s")

    def _planned(self, t: float, text: str) -> None:
        self._planned_at, self._crab_current = t, self.current
        self.progress.say(t, text)

    def _turn_due(self, meas: Measurement) -> bool:
        leg = self.target
        along = float(leg.line.along(meas.x, meas.y))
        j = self.after[self.leg]
        if j is None:
            if along >= leg.length and not self.done:
                self.done = True
                self.progress.say(meas.t, "route complete")
            return False
        return along >= leg.length - self.leads[self.leg]

    def _turn_ahead(self, heading: float) -> mv.Manoeuvre | None:
        """The turn at the end of the leg being joined, planned now (on the leg, far from it)
        from where it will begin: at the lead, on the line, at `heading`, at rest. Planning in
        the step that begins the turn would stall a real-time loop (a turn back's flights take
        some 0.1-0.3 s here)."""
        j = self.after[self.leg]
        if j is None:
            return None
        leg, target, plan = self.target, self.legs[j], self.turns[self.leg]
        along = leg.length - self.leads[self.leg]
        x, y = Frame(leg.course, leg.start.north, leg.start.east).point(along, 0.0)
        start = mv.Start(0.0, x, y, 0.0, 0.0, heading)
        try:
            m = None if plan is None else mv.fly_plan(start, target.line, self.pilot, plan, self.current)
            return m or self._onto(start, target, self.current, mv.OVERSHOOT)
        except ReferenceError:
            return None  # planned at the turn instead

    def _turn(self, meas: Measurement) -> None:
        j = self.after[self.leg]
        assert j is not None
        # the turn fires a fraction of a step past where it was planned to begin: begun that much
        # earlier, the reference is abeam of the vehicle (a frame turned later would otherwise see
        # the gap along the leg as a cross-track error, which sway is the costliest to remove)
        past = float(self.target.line.along(meas.x, meas.y)) - (self.target.length - self.leads[self.leg])
        plan, ahead, self.leg = self.turns[self.leg], self._ahead, j
        self._side = math.copysign(1.0, float(self.target.line.across(meas.x, meas.y)))
        self._ahead = None
        if ahead is not None and self._where_planned(meas, ahead):
            tr = ahead.track
            t0 = meas.t - past / self.pilot.u
            self.manoeuvre = dataclasses.replace(ahead, track=dataclasses.replace(tr, ts=tr.ts + t0))
            self._lag, self.trim = 0.0, [0.0, 0.0]
            self.frame = Frame(meas.psi, meas.x, meas.y)
            self.progress.manoeuvres += 1
            self._planned(meas.t, f"turn onto leg {j} (planned on the leg before): "
                                  f"{tr.end - tr.ts[0]:.3g} model s")
            return
        self._fly_onto(meas, "turn", plan)

    @staticmethod
    def _where_planned(meas: Measurement, m: mv.Manoeuvre) -> bool:
        """The vehicle is where, and heading as, the turn planned ahead begins."""
        tr = m.track
        near = math.hypot(meas.x - tr.x[0], meas.y - tr.y[0]) < AHEAD_TOLERANCE[0]
        return near and abs(meas.psi - tr.psi[0]) < AHEAD_TOLERANCE[1] and abs(meas.r) < AHEAD_TOLERANCE[2]

    def _crab_moved(self) -> bool:
        return math.dist(self.current, self._crab_current) > CURRENT_STEP

    def _waypoints(self, meas: Measurement) -> None:
        p = self.progress
        for i in range(max(0, self.leg - 1), min(len(p.nearest), self.leg + 3)):
            w = self.route.waypoints[i]
            d = math.hypot(meas.x - w.north, meas.y - w.east)
            if d < p.nearest[i]:
                p.nearest[i] = d
            if p.reached[i] is None and d <= w.radius:
                p.reached[i] = meas.t
                p.say(meas.t, f"waypoint {i} reached ({d:.3g} L)")
