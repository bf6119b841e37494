"""Before arming: what the vehicle is, and whether its telemetry can carry the control law.

`check` runs before every arm: a state must come from the vehicle found (ODOMETRY, or ATTITUDE
with LOCAL_POSITION_NED) within `preflight_timeout`, and the next ones at no less than
`min_rate` of vehicle time (a newer stamp within 1.5 of its periods); otherwise the run is
refused with a line naming what is missing or too slow. A vehicle that says the same stamp
again is a lockstep vehicle waiting to be armed (plant_sim says it every 0.1 s): its time
stands still until armed, and its pace is the loop's.

`survey` is `auv-autopilot --dry-run`: the same, plus AUTOPILOT_VERSION asked for, a window
of every message's rate, and which actuator profile the vehicle's autopilot takes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from autopilot.runtime.actuation import Profile
from autopilot.runtime.session import Session
from link.program.process import ControlLostError
from link.wire import messages as m

SETTLE_PERIODS = 1.5  # periods of --min-rate to wait for a second state
STATES_FOR_RATE = 3  # states with advancing stamps: two intervals, enough for a rate
AUTOPILOTS = {m.MAV_AUTOPILOT_GENERIC: "generic", m.MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot",
              m.MAV_AUTOPILOT_PX4: "PX4"}
# what each takes (the vehicle flavors' actuator paths)
PROFILE_OF = {m.MAV_AUTOPILOT_PX4: Profile.DO_SET_ACTUATOR,
              m.MAV_AUTOPILOT_ARDUPILOTMEGA: Profile.DO_SET_SERVO, m.MAV_AUTOPILOT_GENERIC: Profile.TARGET}
CAPABILITY_NAMES = {2: "PARAM_FLOAT", 4: "MISSION_INT", 8: "COMMAND_INT", 16: "PARAM_ENCODE_BYTEWISE",
                    32: "FTP", 1024: "SET_ACTUATOR_TARGET", 8192: "MAVLINK2", 131072: "PARAM_ENCODE_C_CAST"}


@dataclass(slots=True)
class Seen:
    kind: str | None = None  # "ODOMETRY" or "ATTITUDE + LOCAL_POSITION_NED"
    stamps: list[int] = field(default_factory=list)  # us, vehicle time
    attitude: bool = False
    version: m.AutopilotVersion | None = None
    heartbeat: m.Heartbeat | None = None

    @property
    def rate_hz(self) -> float | None:
        """States per second of vehicle time, or None while the stamps do not advance."""
        s = sorted(set(self.stamps))
        span = (s[-1] - s[0]) * 1e-6 if len(s) > 1 else 0.0
        return (len(s) - 1) / span if span > 0 else None

    @property
    def waiting(self) -> bool:
        """The same stamp said again, none newer: a lockstep vehicle waiting to be armed."""
        return len(self.stamps) > 1 and len(set(self.stamps)) == 1

    def take(self, rx: m.Received, vehicle: tuple[int, int]) -> None:
        if (rx.system, rx.component) != vehicle:
            return
        msg = rx.msg
        if isinstance(msg, m.Odometry):
            self.kind = "ODOMETRY"
            self.stamps.append(rx.time_usec if rx.time_usec is not None else round(msg.time_s * 1e6))
        elif isinstance(msg, m.Attitude):
            self.attitude = True
        elif isinstance(msg, m.LocalPositionNed) and self.attitude and self.kind != "ODOMETRY":
            self.kind = "ATTITUDE + LOCAL_POSITION_NED"
            self.stamps.append(round(msg.time_s * 1e6))
        elif isinstance(msg, m.AutopilotVersion):
            self.version = msg
        elif isinstance(msg, m.Heartbeat):
            self.heartbeat = msg


def observe(session: Session, seconds: float | None = None) -> Seen:
    """Messages of the vehicle until its state rate is known, or it is seen waiting (its stamp
    said again), or 1.5 periods of --min-rate pass with nothing newer (or `seconds` pass, if
    given); everything received is also handled as the control loop handles it (states deferred)."""
    assert session.vehicle is not None
    seen, clock = Seen(), session.clock
    deadline = clock.now() + (seconds if seconds is not None else session.cfg.preflight_timeout)
    settle = SETTLE_PERIODS / session.cfg.min_rate
    first_at: float | None = None
    while (now := clock.now()) < deadline:
        received = session.link.receive(min(0.05, deadline - now))
        for rx in received:
            seen.take(rx, session.vehicle)
        session.pump(received)
        if seen.stamps and first_at is None:
            first_at = clock.now()
        if seconds is None and first_at is not None and (
                seen.waiting or len(set(seen.stamps)) >= STATES_FOR_RATE or clock.now() - first_at >= settle):
            break
    return seen


def verdict(seen: Seen, session: Session) -> str | None:
    """Why the vehicle must not be armed, or None."""
    vs, vc = session.vehicle or (0, 0)
    if seen.kind is None:
        return (f"pre-flight: no state from vehicle {vs}/{vc} (ODOMETRY, or ATTITUDE with "
                f"LOCAL_POSITION_NED) within {session.cfg.preflight_timeout:g} s; not arming")
    if seen.waiting:
        return None  # its time stands still until armed: its rate is the loop's
    rate, floor = seen.rate_hz, session.cfg.min_rate
    if rate is None:
        return (f"pre-flight: one {seen.kind} and none newer within {SETTLE_PERIODS / floor:.3g} s: "
                f"slower than --min-rate {floor:g} Hz (too slow for the control law); not arming")
    if rate < floor:
        return (f"pre-flight: {seen.kind} at {rate:.3g} Hz of vehicle time, below --min-rate "
                f"{floor:g} Hz (too slow for the control law); not arming")
    return None


def check(session: Session) -> Seen:
    seen = observe(session)
    problem = verdict(seen, session)
    if problem is not None:
        raise ControlLostError(problem)
    return seen


def survey(session: Session, window: float = 2.0) -> tuple[list[tuple[str, str]], str | None]:
    """The dry run's report (label, text) and its pre-flight verdict."""
    assert session.vehicle is not None
    session.link.send(m.CommandLong(m.MAV_CMD_REQUEST_MESSAGE, (148.0, 0, 0, 0, 0, 0, 0), *session.vehicle))
    before = dict(session.link.codec.stats.by_type)
    start = session.clock.now()
    seen = observe(session, window)
    wall = max(session.clock.now() - start, 1e-9)
    after = session.link.codec.stats.by_type
    counts = {k: v - before.get(k, 0) for k, v in after.items() if v > before.get(k, 0)}
    return _report(session, seen, counts, wall), verdict(seen, session)


def _report(session: Session, seen: Seen, counts: dict[str, int], wall: float) -> list[tuple[str, str]]:
    vs, vc = session.vehicle or (0, 0)
    hb, v = seen.heartbeat, seen.version
    ap = session.vehicle_autopilot
    lines = [("vehicle", f"{vs}/{vc} on {session.link.describe()}")]
    if hb is not None:
        name = AUTOPILOTS.get(hb.autopilot, "?")
        lines.append(("heartbeat", f"type {hb.type}, autopilot {hb.autopilot} ({name}), base_mode "
                                   f"{hb.base_mode}, custom_mode {hb.custom_mode}, "
                                   f"{'armed' if hb.armed else 'disarmed'}"))
    lines.append(("autopilot version", _version(v) if v is not None else "no AUTOPILOT_VERSION answered"))
    by_count = sorted(counts.items(), key=lambda kv: -kv[1])
    rates = ", ".join(f"{name} {n / wall:.3g}" for name, n in by_count)
    lines.append(("telemetry (Hz)", f"{rates} (over {wall:.2g} s of wall time)"))
    rate = seen.rate_hz
    how = f" at {rate:.4g} Hz of vehicle time" if rate else " (stamps not advancing)"
    lines.append(("state", "none" if seen.kind is None else f"{seen.kind}{how}"))
    mine, theirs = session.act.cfg.actuator, PROFILE_OF.get(ap)
    name = AUTOPILOTS.get(ap, "?")
    advice = "" if theirs in (None, mine) else f"; a {name} vehicle takes --actuator {theirs}"
    lines.append(("actuator profile", f"{mine}{advice}"))
    return lines


def _version(v: m.AutopilotVersion) -> str:
    sw = v.flight_sw_version
    names = [name for bit, name in sorted(CAPABILITY_NAMES.items()) if v.capabilities & bit]
    return (f"flight software {sw >> 24}.{(sw >> 16) & 0xFF}.{(sw >> 8) & 0xFF}, capabilities "
            f"0x{v.capabilities:x} ({', '.join(names) or 'none known'}), uid 0x{v.uid:x}")


def as_text(lines: list[tuple[str, str]], verdict_: str | None) -> str:
    out = [f"{label:<18}{text}" for label, text in lines]
    out.append(f"{'pre-flight':<18}{'ok: would arm' if verdict_ is None else verdict_}")
    return "\n".join(out)


def summary_of(seen: Seen) -> dict[str, Any]:
    return {"state": seen.kind, "rate_hz": seen.rate_hz}
