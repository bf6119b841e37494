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

Refused traffic feeds none of them: the vehicle feeds a guard only with what it accepted.
"""

from __future__ import annotations

from dataclasses import dataclass

from link.wire.watch import LinkEvent, LinkWatch
from plant_sim.firmware.flavor import Action, Failsafe, Watch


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
