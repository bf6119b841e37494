"""What the autopilot takes from the link: states of the vehicle found, plausible, newest first.

- only the vehicle found (its system and component id) is listened to; others are counted;
- a state is an ODOMETRY, or (from a vehicle that sends none, as ArduPilot) a
  LOCAL_POSITION_NED with the latest ATTITUDE; implausible values (link.wire.sanity) are counted
  and dropped, so no NaN reaches the controller;
- of the states one poll brings, only the newest is controlled on (a backlog after a stall
  is skipped, not replayed); an older stamp is stale and dropped; a repeated stamp (the
  lockstep vehicle saying its state again) marks a resend of the command already sent;
- a stamp more than REBOOT_BACKSTEP_S of vehicle time older than the last is a restart only
  on evidence one spoofed frame cannot give: RESTART_STATES such states in a row, each no
  older than the one before (a new time base), none of the old time base among or after them,
  the old base silent meanwhile for at least RESTART_STATES - 1 measured periods of wall time,
  and no armed HEARTBEAT from the vehicle since they began (a rebooted vehicle is disarmed).
  Until then the old time base is followed, and those states are dropped and counted
  (`stale`, `stale/backstep`), not acted on.

Everything else from the vehicle (heartbeat, acks, text, status, outputs) is handed on.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from autopilot.control.core import measurement_from_ned, measurement_from_odometry
from autopilot.controllers.base import Measurement
from link.wire import messages as m
from link.wire import sanity

REBOOT_BACKSTEP_S = 1.0  # vehicle s: its time going back further than this is a restart
REBOOT_BACKSTEP_US = round(REBOOT_BACKSTEP_S * 1e6)
RESTART_STATES = 5  # states of a new time base in a row before it is taken for a restart


@dataclass(slots=True)
class State:
    """One state of the vehicle: its stamp (vehicle time, us), and how to measure it at a run time."""

    stamp_us: int
    odometry: m.Odometry | None = None
    attitude: m.Attitude | None = None
    position: m.LocalPositionNed | None = None

    def measurement(self, t_run: float) -> Measurement:
        if self.odometry is not None:
            return measurement_from_odometry(self.odometry, t_run)
        assert self.attitude is not None and self.position is not None
        return measurement_from_ned(self.attitude, self.position, t_run)

    @property
    def north(self) -> float:
        return self.odometry.x if self.odometry is not None else self.position.x  # type: ignore[union-attr]


@dataclass(slots=True)
class Poll:
    """What one poll of the link brought, sorted."""

    newest: State | None = None
    heard: bool = False  # a plausible state arrived (new, repeated or stale)
    repeat: bool = False  # the last controlled state was said again
    restart_from_us: int | None = None  # set when the newest state is a restart; the stamp before
    others: list[m.Message] = field(default_factory=list)
    skipped: list[int] | None = None  # stamps of the states the newest overtook (the loop counts
    # those inside the run: a backlog before its first state or past its end is not the run's)


class Intake:
    def __init__(self) -> None:
        self.vehicle: tuple[int, int] = (-1, -1)
        self.last_us = -1  # stamp of the last state controlled on
        self.refused: Counter[str] = Counter()  # foreign, implausible/<field>, stale (+ skipped: the loop's)
        self._attitude: m.Attitude | None = None
        self._odometry_seen = False
        self.old_heard = -1.0  # wall time of the last state on the time base followed
        self.candidate: list[int] | None = None  # a possible new time base: [states, last stamp]
        self._now = self._period = 0.0  # of the poll being sorted

    def _implausible(self, problem: str) -> None:
        self.refused["implausible"] += 1
        self.refused[f"implausible/{problem}"] += 1

    def sort(self, received: list[m.Received], now: float = 0.0, period: float = 0.0) -> Poll:
        """`now`: wall time of arrival; `period`: the measured period (s), for restart evidence."""
        # The per-step path (one ODOMETRY from the vehicle) comes first and is written for speed.
        poll = Poll()
        self._now, self._period = now, period
        vsys, vcomp = self.vehicle
        for rx in received:
            if rx.system != vsys or rx.component != vcomp:
                self.refused["foreign"] += 1
                continue
            state = self._state(rx, poll)
            if state is not None:
                poll.heard = True
                self._classify(state, poll)
        return poll

    def _state(self, rx: m.Received, poll: Poll) -> State | None:
        msg = rx.msg
        kind = type(msg)
        if kind is m.Odometry:
            self._odometry_seen = True
            problem = sanity.odometry_problem(msg)
            if problem is None:
                return State(rx.time_usec if rx.time_usec is not None else round(msg.time_s * 1e6), msg)
        elif kind is m.Attitude:
            problem = sanity.attitude_problem(msg)
            if problem is None:
                self._attitude = msg
        elif kind is m.LocalPositionNed:
            problem = sanity.local_position_problem(msg)
            if problem is None and not self._odometry_seen and self._attitude is not None:
                return State(round(msg.time_s * 1e6), None, self._attitude, msg)
        else:
            poll.others.append(msg)
            if kind is m.Heartbeat and msg.armed:
                self.candidate = None  # the vehicle says it is armed: it has not rebooted
            return None
        if problem is not None:
            self._implausible(problem)
        return None

    def _classify(self, s: State, poll: Poll) -> None:
        """Keep the newest new state of a poll; count stale ones, mark repeats and restarts."""
        last = poll.newest.stamp_us if poll.newest is not None else self.last_us
        if s.stamp_us < last - REBOOT_BACKSTEP_US:
            self._backstep(s, poll, last)
            return
        if poll.restart_from_us is None:  # a state of the time base followed: it is alive
            self.candidate, self.old_heard = None, self._now
        if s.stamp_us > last:
            if poll.newest is not None:  # overtaken within the same poll
                if poll.skipped is None:
                    poll.skipped = []
                poll.skipped.append(poll.newest.stamp_us)
            poll.newest = s  # after a restart in this poll, a newer state of the new boot
        elif s.stamp_us < last:
            self.refused["stale"] += 1
        elif poll.newest is None:
            poll.repeat = True  # the same stamp again

    def _backstep(self, s: State, poll: Poll, last: int) -> None:
        """A stamp far older than the time base followed: one more state of a new time base,
        or a restart once there is the evidence (see the module's docstring)."""
        c = self.candidate
        if c is not None and s.stamp_us >= c[1]:
            c[0] += 1
            c[1] = s.stamp_us
        else:
            c = self.candidate = [1, s.stamp_us]
        if c[0] >= RESTART_STATES and self._now - self.old_heard >= (RESTART_STATES - 1) * self._period:
            poll.newest, poll.restart_from_us = s, last
            return
        self.refused["stale"] += 1
        self.refused["stale/backstep"] += 1
