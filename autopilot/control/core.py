"""One control step with no I/O: telemetry in, rudder command out.

The process loop (autopilot.runtime.loop) and the in-process loops of tests and studies call the
same code, so a trajectory over UDP can be compared with one in memory step for step.
"""

from __future__ import annotations

import math
from array import array
from collections import namedtuple

import numpy as np

from autopilot.control.estimation import AccelerationEstimator, CurrentObserver
from autopilot.control.frames import Frame
from autopilot.control.navigator import Navigator
from autopilot.controllers.base import Controller, Measurement, saturate
from autopilot.guidance import capture
from autopilot.guidance import manoeuvre as mv
from autopilot.guidance.reference import Reference
from link import signals as sig
from link.description.scale import Scale
from link.wire import messages as m


def measurement_from_odometry(od: m.Odometry, t: float | None = None) -> Measurement:
    """ODOMETRY carries body-frame velocities over ground: ydot = u sin psi + v cos psi (9).

    `t` is the run time of the state (model s); by default the vehicle's own stamp.
    """
    psi = od.yaw
    c, s = math.cos(psi), math.sin(psi)
    return Measurement(od.time_s if t is None else t, od.y, psi, od.v, od.r, od.u * s + od.v * c,
                       math.nan, math.nan, od.x, od.u * c - od.v * s)


def unwrap_yaw(psi: float, previous: float | None) -> float:
    """`psi` moved by whole turns to within pi of `previous`: a continuous heading from
    wrapped samples (ATTITUDE's yaw is -pi..pi, as is ODOMETRY's quaternion). A sample within
    pi of the previous one is returned unchanged, so a continuous heading is untouched."""
    if previous is None:
        return psi
    d = psi - previous
    if -math.pi <= d <= math.pi or not math.isfinite(d):
        return psi
    return previous + math.remainder(d, 2 * math.pi)


def measurement_from_ned(att: m.Attitude, pos: m.LocalPositionNed, t: float | None = None) -> Measurement:
    """ATTITUDE + LOCAL_POSITION_NED (what ArduPilot sends): body sway from NED velocity.

    psi is the wire's yaw (-pi..pi); AutopilotCore.step makes it continuous (unwrap_yaw)."""
    psi = att.yaw
    v = -pos.vx * math.sin(psi) + pos.vy * math.cos(psi)
    return Measurement(t=pos.time_s if t is None else t, y=pos.y, psi=psi, v=v, r=att.yawspeed, ydot=pos.vy,
                       x=pos.x, xdot=pos.vx)


def to_model(meas: Measurement, scale: Scale) -> Measurement:
    """A measurement off the wire (SI) in the model's units (the prime system, eqs 3-4): lengths
    over L, speeds over U, the yaw rate over U/L, accelerations over U^2/L; angles unchanged.
    `meas.t` is already run time in model seconds (the loop divides by L/U)."""
    L, U = scale.length, scale.speed
    acc = U * U / L
    return Measurement(meas.t, meas.y / L, meas.psi, meas.v / U, meas.r / scale.rate, meas.ydot / U,
                       meas.ydd / acc, meas.psidd * L * L / (U * U), meas.x / L, meas.xdot / U)


REPLAN_SATURATED = 0.5  # model s of a saturated command after which a route's reference is re-planned
LOST = (0.5, 0.5)  # |e_y| (model lengths), |e_psi| (rad) beyond which it is re-planned

# The trace's columns, names of link.signals: alpha_s_cmd, alpha_b_cmd are the commanded rudders.
TRACE_FIELDS = (sig.T, sig.Y, sig.PSI, sig.Y_D, sig.PSI_D, sig.E_Y, sig.E_PSI,
                sig.ALPHA_S_CMD, sig.ALPHA_B_CMD)
TraceRow = namedtuple("TraceRow", TRACE_FIELDS)  # one step of the trace, read by name


class AutopilotCore:
    """Reference + controller + per-step trace of what was measured and commanded."""

    def __init__(self, controller: Controller, reference: Reference, dt: float,
                 estimator: AccelerationEstimator | None = None, full_scale: float | None = None,
                 authority: capture.Authority | None = None, navigator: Navigator | None = None,
                 observer: CurrentObserver | None = None) -> None:
        self.controller, self.reference, self.dt_nominal = controller, reference, dt
        self.navigator = navigator  # set: a route, flown in the frames it picks (autopilot.control.navigator)
        self.observer = observer  # the current estimate the navigator crabs and plans with
        self._frame: Frame | None = None
        self._alpha = (0.0, 0.0)  # the last command, what the observer drives its model with
        self._saturated_for = 0.0  # model s the command has been saturated for
        self.desired: tuple[float, float] | None = None  # a route's reference, earth frame (model lengths)
        self.path = reference  # what the vehicle is to follow; `reference` may be a capture of it
        self.authority = authority  # set: each start is captured inside it (autopilot.guidance.capture)
        self.captures: list[capture.CaptureReference] = []
        self.estimator = estimator  # ydd, psidd for the adaptive laws' regressor
        self.full_scale = full_scale  # rad; commands beyond are scaled down (base.saturate)
        self.saturated = False
        # Flat float64 rows of TRACE_FIELDS: 72 B a step, where a list of tuples took 434 B
        # (tests/benchmarks/soak.py measured the growth over an hour of model time).
        self._rows = array("d")
        self.last: TraceRow | None = None  # the latest row, for telemetry
        self._t_prev: float | None = None
        self._psi_prev: float | None = None  # the last heading controlled on (unwrapped), kept over resync
        self._dt_first = dt  # s: the step's dt when there is no previous sample

    @property
    def steps(self) -> int:
        return len(self._rows) // len(TRACE_FIELDS)

    def resync(self, period: float | None = None) -> None:
        """Forget the previous sample: the next step's dt is `period` (the measured control
        period; the nominal one if not given), and filters start afresh."""
        self._t_prev = None
        self._dt_first = self.dt_nominal if period is None else period
        if self.estimator is not None:
            self.estimator.reset()

    def step(self, meas: Measurement) -> tuple[float, float]:
        t, t_prev = meas.t, self._t_prev
        dt = self._dt_first if t_prev is None else t - t_prev
        self._t_prev = t
        psi = unwrap_yaw(meas.psi, self._psi_prev)
        if psi != meas.psi:
            meas = meas._replace(psi=psi)
        if self.navigator is not None:
            self._psi_prev = psi
            return self._route_step(meas, dt)
        ref = self.reference(t)
        if self._psi_prev is None and self.authority is not None:
            ref = self._capture(meas)
        self._psi_prev = psi
        if self.estimator is not None:
            meas = self.estimator(meas, dt)
        alpha_s, alpha_b = self.controller.update(meas, ref, dt)
        alpha_s, alpha_b, self.saturated = saturate(alpha_s, alpha_b, self.full_scale)
        y, y_d, psi_d = meas.y, ref.y_d, ref.psi_d
        self.last = row = TraceRow(t, y, psi, y_d, psi_d, y - y_d, psi - psi_d, alpha_s, alpha_b)
        self._rows.extend(row)
        return alpha_s, alpha_b

    def _route_step(self, meas: Measurement, dt: float) -> tuple[float, float]:
        """One step on a route: the navigator's frame and reference; a re-plan when the rudders
        stay saturated or the errors grow (REPLAN_SATURATED, LOST)."""
        nav = self.navigator
        assert nav is not None
        current = (0.0, 0.0) if self.observer is None else self.observer.update(meas, self._alpha, dt)
        ref = nav.step(meas, current)
        if nav.frame is not self._frame:  # the frame's rates jump: the accelerations start afresh
            self._frame = nav.frame
            if self.estimator is not None:
                self.estimator.reset()
        local = nav.frame.of(meas)
        if self.estimator is not None:
            local = self.estimator(local, dt)
        law_view = Measurement(local.t, local.y, local.psi, local.v - mv.current_across(current, meas.psi),
                               local.r, local.ydot, local.ydd, local.psidd, local.x, local.xdot)
        alpha_s, alpha_b = self.controller.update(law_view, ref, dt)
        alpha_s, alpha_b, self.saturated = saturate(alpha_s, alpha_b, self.full_scale)
        self._alpha = (alpha_s, alpha_b)
        e_y, e_psi = local.y - ref.y_d, local.psi - ref.psi_d
        nav.note(meas, local, dt, self.saturated, self._alpha)
        off = abs(nav.off_track) if nav.manoeuvre is not None else abs(e_y)
        # a manoeuvre may saturate in its turns (the rudders' lag): only errors re-plan it
        turning = nav.manoeuvre is not None
        self._saturated_for = self._saturated_for + dt if self.saturated and not turning else 0.0
        if self._saturated_for >= REPLAN_SATURATED or off > LOST[0] or abs(e_psi) > LOST[1]:
            reason = "saturated" if self._saturated_for >= REPLAN_SATURATED else "errors grew"
            if nav.replan(meas, reason):
                self._saturated_for = 0.0
        self.desired = nav.frame.point(local.x, ref.y_d)  # where the reference is, abeam of the vehicle
        self.last = row = TraceRow(meas.t, local.y, local.psi, ref.y_d, ref.psi_d, e_y, e_psi,
                                   alpha_s, alpha_b)
        self._rows.extend(row)
        return alpha_s, alpha_b

    def _capture(self, meas: Measurement) -> capture.ReferenceSample:
        """Plan the capture of this state onto the path; its sample at the state's time."""
        assert self.authority is not None
        start = capture.Start(meas.t, meas.y, meas.ydot, meas.psi, meas.r)
        self.reference = plan = capture.plan(self.path, start, self.authority)
        self.captures.append(plan)
        return plan(meas.t)

    def trace(self) -> dict[str, np.ndarray]:
        data = np.frombuffer(self._rows, dtype=float).reshape(-1, len(TRACE_FIELDS)).copy()
        return {name: data[:, i] for i, name in enumerate(TRACE_FIELDS)}
