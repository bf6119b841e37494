"""The autopilot's watch on the wall clock: telemetry silence, and who disarmed the vehicle.

Silence: no plausible state for `hold_timeout` wall s means the last command has been held
that long (the vehicle's zero-order hold); from then on neutral rudders are commanded every
NEUTRAL_PERIOD_S until telemetry returns. No state for `telemetry_timeout` ends the run.

Disarm: once our arm command is accepted, a HEARTBEAT from the vehicle saying disarmed is
noticed at once. One sent before our arm can still arrive after the ACK (reordered,
delayed), so a disarmed heartbeat counts once an armed one has been seen since the arm, or
once HEARTBEAT_GRACE_S have passed (vehicles beat at 1 Hz). It is acted on DISARM_SETTLE_S
later, so that a restart seen in the same burst of telemetry (a rebooted vehicle is
disarmed too) is handled as a restart. The policy is the loop's (autopilot.runtime.loop).
"""

from __future__ import annotations

from link.program.process import PeerLostError

NEUTRAL_PERIOD_S = 0.05  # wall s between neutral commands while telemetry is lost
HEARTBEAT_GRACE_S = 1.5  # wall s after our arm during which a disarmed heartbeat may predate it
DISARM_SETTLE_S = 0.1  # wall s between noticing a disarm and acting on it


class Supervisor:
    def __init__(self, hold_timeout: float, telemetry_timeout: float, now: float) -> None:
        self.hold_timeout, self.telemetry_timeout = hold_timeout, telemetry_timeout
        self.heard = now  # wall time of the last plausible state
        self.holding = False
        self.hold_latencies: list[float] = []  # wall s from the last telemetry to the first neutral
        self.next_neutral = 0.0
        self.neutral_sent = 0
        self.armed_at: float | None = None  # wall time our arm was accepted; None when not ours
        self.confirmed = False  # an armed heartbeat came after our arm
        self.disarmed_at: float | None = None  # wall time a disarm by others was noticed

    # --- arming ------------------------------------------------------------------------
    def armed(self, now: float) -> None:
        self.armed_at, self.confirmed, self.disarmed_at = now, False, None

    def released(self) -> None:
        """We disarm (the end of the run): the vehicle's disarm is ours from here on."""
        self.armed_at = self.disarmed_at = None

    def heartbeat(self, armed: bool, now: float) -> None:
        if self.armed_at is None:
            return
        if armed:
            self.confirmed, self.disarmed_at = True, None
        elif self.disarmed_at is None and (self.confirmed or now - self.armed_at > HEARTBEAT_GRACE_S):
            self.disarmed_at = now

    def disarm_due(self, now: float) -> bool:
        return self.disarmed_at is not None and now - self.disarmed_at >= DISARM_SETTLE_S

    # --- silence -----------------------------------------------------------------------
    def state(self, now: float) -> bool:
        """A plausible state arrived at `now`; True if it ends a hold."""
        self.heard = now
        if self.holding:
            self.holding = False
            return True
        return False

    def silence(self, now: float, t_run: float) -> bool:
        """True when a neutral command is due now; PeerLostError after the telemetry timeout."""
        silent = now - self.heard
        if silent > self.telemetry_timeout:
            raise PeerLostError(f"no telemetry from the vehicle for {self.telemetry_timeout:g} s "
                                f"(run time {t_run:.3f} s)")
        if silent <= self.hold_timeout:
            return False
        if not self.holding:
            self.holding = True
            self.hold_latencies.append(silent)
            self.next_neutral = now
        if now >= self.next_neutral:
            self.neutral_sent += 1
            self.next_neutral = now + NEUTRAL_PERIOD_S
            return True
        return False

    def wake(self, now: float) -> float:
        """Wall s until the next thing this watch must check."""
        due = self.next_neutral if self.holding else self.heard + self.hold_timeout
        if self.disarmed_at is not None:
            due = min(due, self.disarmed_at + DISARM_SETTLE_S)
        return max(due - now, 0.0)
