"""Clocks: the one place the programs read the time, so that tests can drive it by hand.

Three time bases run through the system and are never mixed:

- wall time (a Clock's `now()`, monotonic seconds): timeouts, failsafes, resends, rates;
- vehicle time (the vehicle's own stamps, time_usec / time_boot_ms, seconds since its
  boot): compared only with the same vehicle's earlier stamps;
- run time (autopilot.runtime.timebase): model seconds since the first state this autopilot
  controlled in this run; durations, summary windows and the reference's phase.

A loop is given a Clock (asyncio's loop clock and simple-pid's `time_fn` are the pattern);
`MonotonicClock` in production, `SimClock` in tests, which advances only when told, so a
timing test is exact to the step and independent of how busy the machine is.
"""

from __future__ import annotations

import math
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic scale (its origin means nothing): deadlines and intervals."""
        ...

    def unix(self) -> float:
        """Seconds since the Unix epoch: only for stamps that must be calendar time (signing
        timestamps, tlog records), never for a deadline."""
        ...


class MonotonicClock:
    """The wall clock: time.monotonic(), immune to NTP steps."""

    __slots__ = ()

    def now(self) -> float:
        return time.monotonic()

    def unix(self) -> float:
        return time.time()

    def __repr__(self) -> str:
        return "MonotonicClock()"


class SimClock:
    """A clock that moves only when advanced (by a test, or by a simulated link while it waits)."""

    __slots__ = ("epoch", "t")

    def __init__(self, start: float = 0.0, epoch: float = 1_765_000_000.0) -> None:
        self.t = float(start)
        self.epoch = epoch  # Unix s at t = 0 (December 2025): calendar stamps move with the clock

    def now(self) -> float:
        return self.t

    def unix(self) -> float:
        return self.epoch + self.t

    def advance(self, seconds: float) -> None:
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"a clock advances by a finite, non-negative time, got {seconds}")
        self.t += seconds

    def advance_to(self, t: float) -> None:
        """Move to `t` if it is later; a clock never runs backwards."""
        if t > self.t:
            self.t = t

    def __repr__(self) -> str:
        return f"SimClock(t={self.t!r})"


WALL = MonotonicClock()
