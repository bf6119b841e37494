"""A link-level fault injector: loss, duplication, reordering, delay and jitter, seeded.

It wraps a transport's `write`, so each side impairs what it sends; give the flags to both
sides (auv-hil forwards them) to impair both directions. Decisions come from one seeded
random stream per endpoint (the seed mixed with the endpoint's system and component ids),
a fixed number of draws per datagram, so a run's sequence of drops, copies and delays is a
function of the seed and of the order of the datagrams.

    loss       probability a datagram is dropped
    duplicate  probability a datagram is sent twice (the copy has its own delay)
    reorder    probability a datagram is held back and sent just after the next one
               (or after REORDER_MAX_HOLD_S if no next one comes)
    delay      wall s added to every datagram
    jitter     wall s; each datagram's extra delay is uniform in [0, jitter], so datagrams
               overtake each other when jitter exceeds their spacing

Delayed datagrams wait in a queue that the endpoint drains whenever it polls, sends or
waits (its waits end at the next release time), single-threaded, so nothing runs behind
the owner's back. What the tlog records is what the side meant to send, before the faults.
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import asdict, dataclass

from link.config.options import Section, build, opt
from link.program.clock import WALL, Clock

REORDER_MAX_HOLD_S = 0.05


class FaultError(ValueError):
    """Fault flags out of range."""


@dataclass(frozen=True, slots=True)
class FaultSpec:
    loss: float = opt(0.0, "drop probability", "-")
    duplicate: float = opt(0.0, "duplicate probability", "-")
    reorder: float = opt(0.0, "probability a datagram is sent after the next one", "-")
    delay: float = opt(0.0, "added delay", "wall s")
    jitter: float = opt(0.0, "extra delay uniform in [0, jitter]", "wall s")
    seed: int = opt(0, "seed of the fault decisions (mixed with this side's ids)")

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise FaultError(f"--fault-{name} is a probability in [0, 1], got {value}")
        for name in ("delay", "jitter"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 10.0):
                raise FaultError(f"--fault-{name} must be between 0 and 10 s, got {value}")

    @property
    def active(self) -> bool:
        return any((self.loss, self.duplicate, self.reorder, self.delay, self.jitter))


@dataclass(slots=True)
class FaultStats:
    offered: int = 0  # datagrams the endpoint wrote
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0  # datagrams handed to the real transport, copies included


class FaultyTransport:
    """A transport whose writes are impaired per `FaultSpec`; reads pass through."""

    def __init__(self, inner: object, spec: FaultSpec, salt: str = "", clock: Clock = WALL) -> None:
        self.inner = inner
        self.spec = spec
        self.clock = clock
        self.rng = random.Random(f"{spec.seed}/{salt}")  # str seeds hash deterministically
        self.stats = FaultStats()
        self._queue: list[tuple[float, int, bytes]] = []
        self._n = 0  # tie-breaker: equal release times keep their order
        self._held: tuple[float, bytes] | None = None

    def __getattr__(self, name: str) -> object:  # recv, fileno, local_address, ... of the inner
        return getattr(self.inner, name)

    def write(self, data: bytes) -> None:
        now = self.clock.now()
        self.pump(now)
        s, rng = self.spec, self.rng
        lose, dup, hold = rng.random(), rng.random(), rng.random()
        lag = s.delay + s.jitter * rng.random()
        lag2 = s.delay + s.jitter * rng.random()
        self.stats.offered += 1
        if lose < s.loss:
            self.stats.dropped += 1
            return
        if hold < s.reorder and self._held is None:
            self.stats.reordered += 1
            self._held = (now + REORDER_MAX_HOLD_S, data)
        else:
            self._emit(now + lag, data, now)
            self._release_held(now + lag, now)
        if dup < s.duplicate:
            self.stats.duplicated += 1
            self._emit(now + lag2, data, now)

    def _release_held(self, after: float, now: float) -> None:
        if self._held is not None:
            data, self._held = self._held[1], None
            self._emit(after, data, now)

    def _emit(self, due: float, data: bytes, now: float) -> None:
        if due <= now and not self._queue:
            self.stats.delivered += 1
            self.inner.write(data)  # type: ignore[attr-defined]
            return
        self._n += 1
        heapq.heappush(self._queue, (due, self._n, data))

    def pump(self, now: float | None = None) -> None:
        """Send every datagram whose release time has come."""
        now = self.clock.now() if now is None else now
        if self._held is not None and self._held[0] <= now:
            self._release_held(now, now)
        q = self._queue
        while q and q[0][0] <= now:
            _, _, data = heapq.heappop(q)
            self.stats.delivered += 1
            self.inner.write(data)  # type: ignore[attr-defined]

    def next_due(self) -> float | None:
        """Monotonic time of the next release, None when nothing waits."""
        due = self._queue[0][0] if self._queue else None
        if self._held is not None and (due is None or self._held[0] < due):
            due = self._held[0]
        return due

    def close(self) -> None:
        self.inner.close()  # type: ignore[attr-defined]

    def summary(self) -> dict[str, object]:
        return {**asdict(self.stats), **{f"spec_{k}": v for k, v in asdict(self.spec).items()}}


FAULTS = Section("faults", FaultSpec, prefix="fault-")  # on what this side sends; off by default


def faults_from(table: dict | None) -> FaultSpec | None:
    """The injector the `faults` table asks for; None when it impairs nothing."""
    spec = build(FaultSpec, table, "faults")
    return spec if spec.active else None
