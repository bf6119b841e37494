"""Run time from vehicle time, and the control period measured from the vehicle's own stamps.

Vehicle time is what the vehicle stamps (ODOMETRY.time_usec, ATTITUDE.time_boot_ms): seconds
since its boot, so it says nothing about this run; a real vehicle has always booted long
before. It is only compared with the same vehicle's earlier stamps. Run time is model
seconds since the first state this autopilot controlled: `--duration`, `--transient`, the
summary's windows and the reference's phase count in it. In lockstep against a vehicle that
starts with the autopilot, run time 0 is vehicle time 0, so the paper's run is reproduced
exactly. After a vehicle restart (its stamps jump back) run time goes on from where it was.

The period is the median of the last PERIOD_WINDOW stamp intervals: a 1 kHz or a 10 Hz
vehicle, lost samples and network jitter (stamps are the vehicle's, not arrival times) do
not move it. An interval longer than GAP_PERIODS periods is a gap: no law integrates across it.
"""

from __future__ import annotations

from collections import deque
from statistics import median_low

PERIOD_WINDOW = 15  # intervals in the median
MIN_INTERVALS = 3  # before this many, no gap is judged and the nominal period stands
GAP_PERIODS = 10  # an interval this many periods long is a telemetry gap


class TimeBase:
    def __init__(self, nominal_period: float) -> None:
        self.nominal_period = nominal_period  # s; the flag, used until the stamps have said better
        self.anchor_us: int | None = None  # the vehicle stamp at run time `offset_s`
        self.offset_s = 0.0
        self.last_us = -1  # the newest stamp taken
        self.vehicle_start_s: float | None = None  # vehicle time of run time 0, for the summary
        self._intervals: deque[int] = deque(maxlen=PERIOD_WINDOW)  # us
        self._period_us: int | None = None
        self.period = nominal_period  # s: the measured period (nominal until MIN_INTERVALS seen)

    @property
    def started(self) -> bool:
        return self.anchor_us is not None

    def run_time(self, stamp_us: int) -> float:
        """Model s since this run's first controlled state, of a state stamped `stamp_us`."""
        if self.anchor_us is None:
            return 0.0
        return self.offset_s + (stamp_us - self.anchor_us) * 1e-6

    def take(self, stamp_us: int) -> bool:
        """A new, newer state is controlled; True if a gap came before it."""
        if self.anchor_us is None:
            self.anchor_us, self.last_us, self.vehicle_start_s = stamp_us, stamp_us, stamp_us * 1e-6
            return False
        interval = stamp_us - self.last_us
        gap = self._period_us is not None and interval > GAP_PERIODS * self._period_us
        self.last_us = stamp_us
        if interval > 0:
            window = self._intervals
            full = len(window) == PERIOD_WINDOW
            # The steady case (a full window, one interval out and an equal one in, both the
            # median) leaves the window's contents as they were: no sort on the per-step path.
            same = full and interval == window[0] == self._period_us
            window.append(interval)
            if not same and len(window) >= MIN_INTERVALS:
                self._period_us = median_low(window)
                self.period = self._period_us / 1e6
        return gap

    def restart(self, stamp_us: int) -> None:
        """The vehicle's clock began again at `stamp_us`: run time continues one period on."""
        self.offset_s = self.run_time(self.last_us) + self.period
        self.anchor_us = self.last_us = stamp_us
