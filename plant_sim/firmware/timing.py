"""How the vehicle's steps went in wall time, measured on the vehicle's own clock only.

Per step (float64 arrays, 8 bytes a step each):
- latency: from the state's ODOMETRY sent to the first command obeyed that answers it
  (its stamp is the state's): the controller's turnaround plus the link both ways, the figure a
  real vehicle sees. Measured on one clock, so neither side's clock has to be trusted.
- work (lockstep): from that command's arrival to the next state sent: the vehicle's step.
- lateness (realtime): how long after its scheduled time a step began (its jitter).
- missed (realtime): steps taken, armed and out of failsafe, before the command answering
  the previous state had come, so the rudders held an older command for one more step. A
  profile without stamps (DO_SET_ACTUATOR, DO_SET_SERVO, RC override) answers with the first
  command after the state.
"""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np

PERCENTILES = (50, 99)


def figures_us(values: array) -> dict[str, float | int]:
    """count, p50, p99, mean and max of wall-second samples, in microseconds."""
    if not values:
        return {"count": 0}
    data = np.frombuffer(values, dtype=float) * 1e6
    out: dict[str, float | int] = {"count": len(values)}
    for p, v in zip(PERCENTILES, np.percentile(data, PERCENTILES), strict=True):
        out[f"p{p}_us"] = round(float(v), 1)
    out["mean_us"] = round(float(data.mean()), 1)
    out["max_us"] = round(float(data.max()), 1)
    return out


class StepTiming:
    def __init__(self, lockstep: bool) -> None:
        self.lockstep = lockstep  # in real time a command's arrival is not where a step starts
        self.latency = array("d")
        self.work = array("d")
        self.lateness = array("d")
        self.missed = 0
        self._stamp = -1  # the newest state published (time_usec) and when it went out (wall s)
        self._sent_at = 0.0
        self._answered = True
        self._arrived: float | None = None
        self._commanding = False  # a command obeyed since arming: from then on, one is due every step

    def published(self, stamp: int, now: float) -> None:
        if self._arrived is not None:
            if self.lockstep:
                self.work.append(now - self._arrived)
            self._arrived = None
        self._stamp, self._sent_at, self._answered = stamp, now, False

    def obeyed(self, stamp: int, now: float) -> None:
        """A command obeyed, stamped `stamp`, arrived at `now`."""
        if stamp == self._stamp:
            self._answer(now)

    def obeyed_unstamped(self, now: float) -> None:
        """A command without a stamp (a COMMAND_LONG, an RC override) obeyed at `now`: the first
        since the newest state went out is taken as its answer, all a vehicle can know of it."""
        self._answer(now)

    def _answer(self, now: float) -> None:
        self._commanding = True
        if not self._answered:
            self._answered = True
            self.latency.append(now - self._sent_at)
            self._arrived = now

    def started(self, late: float, controlled: bool) -> None:
        """Realtime: a step begins `late` s after its scheduled time; `controlled`: armed and
        not in failsafe. A command is due once the controller's first was obeyed (PX4's offboard
        setpoints are refused for the first second, until the mode is engaged)."""
        self.lateness.append(late)
        if not controlled:
            self._commanding = False
        elif self._commanding and not self._answered:
            self.missed += 1

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"latency": figures_us(self.latency)}
        if self.work:
            out["work"] = figures_us(self.work)
        if self.lateness:
            out["lateness"] = figures_us(self.lateness)
            out["missed_steps"] = self.missed
        return out
