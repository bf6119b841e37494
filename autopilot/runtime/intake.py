"""What the autopilot takes from the link: states of the vehicle found, plausible, newest first.

- only the vehicle found (its system and component id) is listened to; others are counted;
- a state is an ODOMETRY, or (from a vehicle that sends none, as ArduPilot) a
  LOCAL_POSITION_NED with the latest ATTITUDE, when their stamps lie within one period (and the
  millisecond of their resolution) of each other: a position is never paired with a stale
  heading (`unpaired`), so when one half stops no state is made, and the loop holds, then
  gives the vehicle up; implausible values (link.wire.sanity) are counted and dropped, so no
  NaN reaches the controller;
- only a state that advances the time base is heard: a stale or repeated one says nothing
  of the vehicle's life (a dead vehicle's spoofed or a frozen clock's states do not keep the
  link alive), so a stream that does not advance for the telemetry timeout is lost;
- of the states one poll brings, only the newest is controlled on (a backlog after a stall
  is skipped, not replayed); an older stamp is stale and dropped; a repeated stamp (the
  lockstep vehicle saying its state again) marks a resend of the command already sent;
- a stamp more than REBOOT_BACKSTEP_S of vehicle time older than the last is a restart only
  on evidence one spoofed frame cannot give: RESTART_STATES such states in a row, each no
  older than the one before (a new time base), none of the old time base among or after them,
  the old base silent meanwhile for at least RESTART_STATES - 1 measured periods of wall time,
  and no armed HEARTBEAT from the vehicle since they began (a rebooted vehicle is disarmed).
  Until then the old time base is followed, and those states are dropped and counted
  (`stale`, `stale/backstep`), not acted on;
- a stamp further ahead of the last than the wall time since the last advancing state, plus
  JUMP_PERIODS periods (one spoofed ODOMETRY 30 s ahead, 10 ms after a genuine state, would
  end the run), is held for the same evidence: RESTART_STATES in a row, each no older than
  the one before, the time base followed silent meanwhile; until then dropped and counted
  (`stale/ahead`). A vehicle back from a gap in real time is taken at once (its clock moved
  no faster than ours); one running faster than real time, after RESTART_STATES states.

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
JUMP_PERIODS = 10  # a stamp further ahead of the last than this many periods: a new time base
PAIR_SLACK_US = 1000  # ATTITUDE and LOCAL_POSITION_NED are stamped in whole ms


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
    heard: bool = False  # a state advanced the time base (a new or a restarted one)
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
        self.odometry_seen = False
        self.old_heard = -1.0  # wall time of the last state on the time base followed
        self.candidate: list[int] | None = None  # a possible new time base: [states, last stamp, ahead]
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
                self._classify(state, poll)
        poll.heard = poll.newest is not None
        return poll

    def _state(self, rx: m.Received, poll: Poll) -> State | None:
        msg = rx.msg
        kind = type(msg)
        if kind is m.Odometry:
            self.odometry_seen = True
            problem = sanity.odometry_problem(msg)
            if problem is None:
                return State(rx.time_usec if rx.time_usec is not None else round(msg.time_s * 1e6), msg)
        elif kind is m.Attitude:
            problem = sanity.attitude_problem(msg)
            if problem is None:
                self._attitude = msg
        elif kind is m.LocalPositionNed:
            problem = sanity.local_position_problem(msg)
            if problem is None and not self.odometry_seen and self._attitude is not None:
                stamp_us = round(msg.time_s * 1e6)
                if abs(stamp_us - round(self._attitude.time_s * 1e6)) <= self._period * 1e6 + PAIR_SLACK_US:
                    return State(stamp_us, None, self._attitude, msg)
                self.refused["unpaired"] += 1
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
            self._new_base(s, poll, last, ahead=False)
            return
        if last >= 0 and s.stamp_us - last > (JUMP_PERIODS * self._period + self._now - self.old_heard) * 1e6:
            self._new_base(s, poll, last, ahead=True)  # further ahead than the silence explains
            return
        if poll.restart_from_us is None and s.stamp_us > last:  # the time base followed: alive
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

    def _new_base(self, s: State, poll: Poll, last: int, ahead: bool) -> None:
        """A stamp far from the time base followed (older, or `ahead`): one more state of a new
        time base, taken once there is the evidence (see the module's docstring); a new base
        behind is a restart."""
        c = self.candidate
        if c is not None and s.stamp_us >= c[1] and c[2] == ahead:
            c[0] += 1
            c[1] = s.stamp_us
        else:
            c = self.candidate = [1, s.stamp_us, ahead]
        if c[0] >= RESTART_STATES and self._now - self.old_heard >= (RESTART_STATES - 1) * self._period:
            poll.newest = s  # (a state of the old base in this poll would have reset `c`)
            if not ahead:
                poll.restart_from_us = last
            self.candidate = None
            return
        self.refused["stale"] += 1
        self.refused["stale/ahead" if ahead else "stale/backstep"] += 1
