"""Timers on the monotonic clock: periodic sends (heartbeat) and a link-loss watch."""

from __future__ import annotations

import enum
import math


class Periodic:
    """True once per period; catches up by skipping, never by bursting."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._next = -math.inf

    @property
    def next(self) -> float:
        """When it is next due (-inf before the first)."""
        return self._next

    def due(self, now: float) -> bool:
        if now < self._next:
            return False
        # On the beat's phase; a beat missed by a whole period (or the first) restarts it from now.
        self._next += self.period
        if self._next <= now:
            self._next = now + self.period
        return True


class LinkEvent(enum.Enum):
    LOST = "lost"
    REGAINED = "regained"


class LinkWatch:
    """Lost when nothing was heard for `timeout` seconds (ArduPilot GCS failsafe style).

    `update` returns a LinkEvent on a transition and None otherwise.
    """

    def __init__(self, timeout: float, now: float) -> None:
        self.timeout = timeout
        self.last_heard = now
        self.is_lost = False
        self.losses = 0

    def feed(self, now: float) -> None:
        self.last_heard = now

    def update(self, now: float) -> LinkEvent | None:
        silent = now - self.last_heard > self.timeout
        if silent and not self.is_lost:
            self.is_lost = True
            self.losses += 1
            return LinkEvent.LOST
        if not silent and self.is_lost:
            self.is_lost = False
            return LinkEvent.REGAINED
        return None
