"""The flavor's failsafes: what each watches, when it fires, and what it does (plant_sim.firmware.flavor).

- generic (Watch.CONTROLLER, Action.NEUTRAL): the controller's heartbeats and obeyed
  commands; silence puts the rudders to neutral until the link returns.
- PX4 offboard loss (Watch.SETPOINTS, Action.HOLD_MODE): only the controller's rudder
  setpoints feed it, heartbeats do not; it acts only in the offboard mode, switching to the
  hold mode for good (PX4 does not go back to OFFBOARD by itself).
- ground-station loss (Watch.GCS_HEARTBEAT): heartbeats from the ground station; it watches
  only once a ground station has been heard, and acts once while armed (ArduSub
  failsafe_gcs_check): warn, disarm, or a mode (FS_GCS_ENABLE 3: ALT_HOLD, 4: SURFACE),
  once per loss.

Refused traffic feeds none of them: the vehicle feeds a guard only with what it accepted, so
only the controller's heartbeats and the commands obeyed keep its link alive. A Guard is one
failsafe; Failsafes are the running vehicle's (the flavor's, and a ground station's if it has
one), fed, checked, and acted on.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from link.wire import messages as m
from link.wire.watch import LinkEvent, LinkWatch
from plant_sim.firmware.flavor import Action, Failsafe, Flavor, Watch
from plant_sim.firmware.gate import Gate
from plant_sim.firmware.vehicle_state import VehicleState

log = logging.getLogger(__name__)
Say = Callable[[int, str], None]


@dataclass(slots=True)
class Trip:
    """A guard's verdict: what to do now, and after how long a silence."""

    action: Action | str  # an Action, or the name of a mode to switch to
    silence: float  # s since the watched traffic was last heard
    regained: bool = False


class Guard:
    def __init__(self, spec: Failsafe, timeout: float, now: float,
                 action: Action | str | None = None) -> None:
        self.spec = spec
        self.action: Action | str | None = spec.action if action is None else action  # None: off
        self.watch = LinkWatch(timeout, now)
        self.heard = spec.watch is not Watch.GCS_HEARTBEAT  # a GCS guard starts with the first GCS
        self.fed = False  # the watched traffic has come at least once
        self.tripped = False  # acted on, waiting for the link (or for good, for a GCS guard)

    @property
    def timeout(self) -> float:
        return self.watch.timeout

    @timeout.setter
    def timeout(self, value: float) -> None:
        self.watch.timeout = value

    def feed(self, what: Watch, now: float) -> None:
        if what is self.spec.watch:
            self.watch.feed(now)
            self.heard = self.fed = True

    def fresh(self, now: float) -> bool:
        """Whether the watched traffic is coming now (PX4 takes OFFBOARD only with setpoints flowing)."""
        return self.fed and now - self.watch.last_heard <= self.watch.timeout

    def check(self, now: float, armed: bool, active: bool) -> Trip | None:
        """`active`: the guard applies now (PX4's offboard loss: in the offboard mode)."""
        if not self.heard:
            return None
        event = self.watch.update(now)
        if event is LinkEvent.LOST and armed and active and self.action is not None and not self.tripped:
            self.tripped = True
            return Trip(self.action, now - self.watch.last_heard)
        if event is LinkEvent.REGAINED and self.tripped:
            self.tripped = False  # a later loss fires again (ArduSub clears its GCS failsafe likewise)
            return Trip(self.action or Action.WARN, 0.0, regained=True)
        return None


class Failsafes:
    """The flavor's guard and the ground station's; a trip acts on the shared VehicleState
    (rudders neutral, disarmed, or a mode) and is said in STATUSTEXT."""

    def __init__(self, flavor: Flavor, state: VehicleState, gate: Gate, say: Say, now: float,
                 timeout: float | None = None, gcs_timeout: float | None = None) -> None:
        self.flavor, self.state, self.gate, self.say = flavor, state, gate, say
        fs = flavor.failsafe
        self.guard = Guard(fs, timeout or fs.timeout, now)
        self.gcs_guard = None if flavor.gcs_failsafe is None else Guard(
            flavor.gcs_failsafe, gcs_timeout or flavor.gcs_failsafe.timeout, now)
        self.latencies: list[float] = []  # wall s from the watched traffic's last word to action

    def feed(self, what: Watch, now: float) -> None:
        self.guard.feed(what, now)
        if self.gcs_guard is not None:
            self.gcs_guard.feed(what, now)

    def on_heartbeat(self, msg: m.Heartbeat, rx: m.Received, now: float) -> None:
        if self.gate.from_controller(rx):
            self.feed(Watch.CONTROLLER, now)
        # a ground station's heartbeat: ArduPilot goes by SYSID_MYGCS, PX4 by MAV_TYPE_GCS
        if (self.gate.from_gcs(rx) if self.flavor.name != "px4" else msg.type == m.MAV_TYPE_GCS):
            self.feed(Watch.GCS_HEARTBEAT, now)

    def check(self, now: float) -> None:
        trip = self.guard.check(now, self.state.armed, active=self._guarded())
        if trip is not None:
            self._on_trip(trip, self.guard, now)
        if self.gcs_guard is not None:
            trip = self.gcs_guard.check(now, self.state.armed, active=True)
            if trip is not None:
                self._on_trip(trip, self.gcs_guard, now)

    def _guarded(self) -> bool:
        """Whether the main failsafe applies now: PX4's offboard loss only in OFFBOARD."""
        return self.guard.spec.watch is not Watch.SETPOINTS or self.state.mode == self.flavor.offboard

    def _on_trip(self, trip: Trip, guard: Guard, now: float) -> None:
        what = {Watch.CONTROLLER: "controller link", Watch.SETPOINTS: "offboard setpoints",
                Watch.GCS_HEARTBEAT: "GCS heartbeat"}[guard.spec.watch]
        s = self.state
        if trip.regained:
            s.failsafe = False
            self.say(m.MAV_SEVERITY_NOTICE, f"failsafe cleared: {what} regained")
            return
        self.latencies.append(trip.silence)
        log.info("failsafe after %.4f s without %s (timeout %g s)", trip.silence, what, guard.timeout)
        if trip.action is Action.NEUTRAL:
            s.failsafe = True
            self.say(m.MAV_SEVERITY_CRITICAL, f"failsafe: {what} lost, rudders neutral")
        elif trip.action is Action.DISARM:
            s.armed, s.command, s.rc = False, (0.0, 0.0), None
            self.say(m.MAV_SEVERITY_CRITICAL, f"failsafe: {what} lost, disarmed")
        elif trip.action is Action.WARN:
            self.say(m.MAV_SEVERITY_WARNING, f"failsafe: {what} lost")
        else:
            mode = self.flavor.hold if trip.action is Action.HOLD_MODE else str(trip.action)
            s.mode = mode
            self.say(m.MAV_SEVERITY_CRITICAL, f"failsafe: {what} lost, mode {mode}")
