"""Whether the vehicle is still doing what this autopilot says: its mode, and its rudders.

Mode: once the mode the actuator profile is applied in has been accepted (or, with none to ask
for, once armed), every HEARTBEAT's custom_mode must stay that mode. Encodings (read at the
source): PX4 puts main_mode in bits 16-23 and sub_mode in bits 24-31 of custom_mode
(`src/modules/commander/px4_custom_mode.h`), OFFBOARD is main mode 6 with sub mode 0;
ArduPilot's custom_mode is the mode number (ArduCopter/ArduSub `send_heartbeat`:
`custom_mode = control_mode`), GUIDED 4, MANUAL 19 (ArduSub/mode.h). As with the armed bit
(autopilot.runtime.supervisor), a heartbeat saying another mode counts once one saying ours
has come since we asked, or HEARTBEAT_GRACE_S later (one sent before the change may arrive
after its ACK), and is acted on DISARM_SETTLE_S later (a restart seen meanwhile explains it).

Rudders: a command the vehicle refuses is counted two ways.
- COMMAND_ACK for the profile's command (DO_SET_ACTUATOR, DO_SET_SERVO) with any result but
  ACCEPTED (or IN_PROGRESS). ArduPilot answers DO_SET_SERVO with ACCEPTED or FAILED
  (`GCS_MAVLINK::handle_servorelay_message`, UNSUPPORTED without the servo-relay library);
  PX4's commander leaves DO_SET_ACTUATOR to the output functions and sends no ACK for it
  (`Commander::handle_command`, "ignore commands that are handled by other parts of the
  system"); both send UNSUPPORTED for a command they do not know. Over the last
  ACK_WINDOW_S of the injected clock, at least ACK_MIN answers and more than REFUSED_FRACTION
  of them refused: the vehicle is not taking our commands.
- The actual rudders (ACTUATOR_OUTPUT_STATUS, else SERVO_OUTPUT_RAW at 1500 +/- 400 us) against
  what they would be had each command been applied: the rudder description both sides read
  (limit, rate, lag: link.description.rudders) run on our commands. A report follows when
  both rudders lie within FOLLOW_TOLERANCE of full scale of that prediction at some command
  of the last FOLLOW_LAG_S of vehicle time (the path's latency). Over OUTPUT_WINDOW_S of the
  injected clock, at least OUTPUT_MIN reports and more than REFUSED_FRACTION not following:
  the rudders are not ours. This is the only evidence `target` and `rc-override` give, and
  on PX4 the only one for `do-set-actuator`.
The policy (say it, end the run with exit 3, or ask for the mode again once with --rearm) is
the loop's (autopilot.runtime.loop).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass

from autopilot.runtime.actuation import ENGAGE, Actuation, Profile
from autopilot.runtime.supervisor import DISARM_SETTLE_S, HEARTBEAT_GRACE_S
from link.description.rudders import Rudders
from link.wire import messages as m

ACK_WINDOW_S = 3.0  # injected-clock s of rudder ACKs judged together
ACK_MIN = 20  # answers in that window before a verdict
OUTPUT_WINDOW_S = 3.0  # injected-clock s of actual-rudder reports judged together
OUTPUT_MIN = 20
REFUSED_FRACTION = 0.5  # more than this share refused (or not following): not in control
FOLLOW_TOLERANCE = 0.05  # of full scale, per rudder
FOLLOW_LAG_S = 0.25  # vehicle s: how old the command an actual rudder shows may be
HISTORY = 512  # commands kept for the comparison (5 s at 100 Hz)
PX4_SUB_MODE_SHIFT = 24
PWM_TRIM_US, PWM_SPAN_US = 1500.0, 400.0  # SERVO_OUTPUT_RAW's convention here (docs/actuators.md)
RESULT_NAMES = {m.MAV_RESULT_TEMPORARILY_REJECTED: "TEMPORARILY_REJECTED", m.MAV_RESULT_DENIED: "DENIED",
                m.MAV_RESULT_UNSUPPORTED: "UNSUPPORTED", m.MAV_RESULT_FAILED: "FAILED"}
RUDDER_COMMANDS = {Profile.DO_SET_ACTUATOR: m.MAV_CMD_DO_SET_ACTUATOR,
                   Profile.DO_SET_SERVO: m.MAV_CMD_DO_SET_SERVO}


def custom_mode_of(autopilot: int, profile: Profile) -> tuple[str, int] | None:
    """The mode (name, HEARTBEAT.custom_mode) the vehicle applies `profile` in, if it has one."""
    engage = ENGAGE.get((autopilot, profile))
    if engage is None:
        return None
    name, (_base, main, sub) = engage
    if autopilot == m.MAV_AUTOPILOT_PX4:
        return name, (int(main) << 16) | (int(sub) << PX4_SUB_MODE_SHIFT)
    return name, int(main)


@dataclass(frozen=True, slots=True)
class Loss:
    """What the watch found: a mode not asked for (`mode`), or rudders not ours."""

    text: str
    mode: bool


class Window:
    """Verdicts (refused or not) over the last `seconds` of the injected clock."""

    def __init__(self, seconds: float, least: int) -> None:
        self.seconds, self.least = seconds, least
        self.items: deque[tuple[float, bool]] = deque()
        self.bad = 0

    def add(self, now: float, bad: bool) -> None:
        self.items.append((now, bad))
        self.bad += bad
        while self.items and self.items[0][0] < now - self.seconds:
            self.bad -= self.items.popleft()[1]

    def exceeded(self) -> bool:
        n = len(self.items)
        return n >= self.least and self.bad > REFUSED_FRACTION * n

    def clear(self) -> None:
        self.items.clear()
        self.bad = 0


class Twin:
    """What the rudders would be had every command been applied (normalized units), by the
    rudder description: limit, then the lag (exact over the interval), then the rate limit,
    as the vehicle moves them."""

    def __init__(self, rudders: Rudders | None, full_scale: float) -> None:
        r = rudders or Rudders(full_scale=full_scale)
        self.limit = math.inf if r.limit is None else r.limit / full_scale
        self.rate = math.inf if r.rate_limit is None else r.rate_limit / full_scale
        self.tau = r.time_constant
        self.history: deque[tuple[int, float, float]] = deque(maxlen=HISTORY)
        self.angles = [0.0, 0.0]
        self.last_us: int | None = None
        self.held = (0.0, 0.0)  # the last command, in force until the next

    def reset(self) -> None:
        self.history.clear()
        self.angles, self.last_us, self.held = [0.0, 0.0], None, (0.0, 0.0)

    def command(self, stamp_us: int, cs: float, cb: float, period: float = 0.01) -> None:
        """Our command for the state stamped `stamp_us`: the rudders one interval (`period`,
        vehicle s) after it. A longer gap since the last command is the last command held
        over all but that interval: after a second of neutral setpoints (PX4's proof of life)
        the first command moves the rudders for one period, not for the whole second."""
        gap = (stamp_us - self.last_us) * 1e-6 if self.last_us is not None and stamp_us > self.last_us \
            else period
        h = min(gap, period)
        if gap > h:
            self._move(self.held, gap - h)
        self._move((cs, cb), h)
        self.held, self.last_us = (cs, cb), stamp_us
        self.history.append((stamp_us, self.angles[0], self.angles[1]))

    def _move(self, command: tuple[float, float], h: float) -> None:
        """The rudders after `h` vehicle s of `command`: limit, lag (exact), rate limit."""
        gain = 1.0 if self.tau is None else 1.0 - math.exp(-h / self.tau)
        step = self.rate * h
        for i, c in enumerate(command):
            target = max(-self.limit, min(self.limit, max(-1.0, min(1.0, c))))
            self.angles[i] += max(-step, min(step, gain * (target - self.angles[i])))

    def follows(self, at_us: int, actual_s: float, actual_b: float) -> bool | None:
        """Whether actual rudders reported at vehicle time `at_us` show one of our commands of
        the last FOLLOW_LAG_S; None when no command of ours falls in that span."""
        earliest = at_us - round(FOLLOW_LAG_S * 1e6)
        seen = False
        for stamp, s, b in reversed(self.history):
            if stamp > at_us:
                continue
            if stamp < earliest:
                break
            seen = True
            if abs(actual_s - s) <= FOLLOW_TOLERANCE and abs(actual_b - b) <= FOLLOW_TOLERANCE:
                return True
        return False if seen else None


class AuthorityWatch:
    def __init__(self, actuation: Actuation, rudders: Rudders | None = None) -> None:
        self.profile = actuation.cfg.actuator
        self.full_scale = actuation.full_scale
        self.twin = Twin(rudders, actuation.full_scale)
        self.acks, self.reports = Window(ACK_WINDOW_S, ACK_MIN), Window(OUTPUT_WINDOW_S, OUTPUT_MIN)
        self.watching = False
        self.autopilot = m.MAV_AUTOPILOT_GENERIC
        self.wanted: tuple[str, int] | None = None  # (name, custom_mode) we asked for
        self.mode: int | None = None  # custom_mode of the last heartbeat
        self.since = 0.0  # injected-clock time the watch began
        self.confirmed = False  # a heartbeat with our mode came since
        self.changed_at: float | None = None  # when a mode not ours was noticed
        self.changed_to: int | None = None
        self.status_outputs = False  # ACTUATOR_OUTPUT_STATUS seen: SERVO_OUTPUT_RAW is not needed
        self.counts: Counter[str] = Counter()  # sent, accepted, refused, refused/<result>, outputs...
        self.mode_changes = 0

    # --- mode --------------------------------------------------------------------------
    def engaged(self, autopilot: int, now: float) -> None:
        """Armed and in the profile's mode (or with none to ask for): watch from `now`."""
        self.autopilot = autopilot
        wanted = custom_mode_of(autopilot, self.profile)
        if wanted is None and self.mode is not None:
            wanted = (describe(autopilot, self.mode), self.mode)  # none asked for: the one it is in
        self.wanted, self.since, self.confirmed = wanted, now, False
        self.changed_at = self.changed_to = None
        self.watching = True
        self.twin.reset()
        self.acks.clear()
        self.reports.clear()

    def released(self) -> None:
        """Our disarm, or a restart: nothing is ours until engaged again."""
        self.watching = False
        self.changed_at = None

    def heartbeat(self, hb: m.Heartbeat, now: float) -> None:
        self.mode = hb.custom_mode
        if not self.watching:
            return
        if self.wanted is None:
            self.wanted = (describe(self.autopilot, hb.custom_mode), hb.custom_mode)
            return
        if hb.custom_mode == self.wanted[1]:
            self.confirmed, self.changed_at = True, None
        elif self.changed_at is None and (self.confirmed or now - self.since > HEARTBEAT_GRACE_S):
            self.changed_at, self.changed_to = now, hb.custom_mode

    # --- rudders -----------------------------------------------------------------------
    def sent(self, stamp_us: int, alpha_s: float, alpha_b: float, period: float = 0.01) -> None:
        """A command sent for the state stamped `stamp_us`; `period`: the control period
        (vehicle s)."""
        if not self.watching:
            return
        self.counts["sent"] += 2 if self.profile is Profile.DO_SET_SERVO else 1
        fs = self.full_scale
        self.twin.command(stamp_us, m.to_normalized(alpha_s, fs), m.to_normalized(alpha_b, fs), period)

    def ack(self, ack: m.CommandAck, now: float) -> None:
        if not self.watching or ack.command != RUDDER_COMMANDS.get(self.profile) or \
                ack.result == m.MAV_RESULT_IN_PROGRESS:
            return
        refused = ack.result != m.MAV_RESULT_ACCEPTED
        if refused:
            self.counts["refused"] += 1
            self.counts[f"refused/{RESULT_NAMES.get(ack.result, str(ack.result))}"] += 1
        else:
            self.counts["accepted"] += 1
        self.acks.add(now, refused)

    def outputs(self, msg: m.ActuatorOutputs | m.ServoOutputRaw, now: float) -> None:
        if isinstance(msg, m.ActuatorOutputs):
            self.status_outputs = True
            values = msg.outputs
        elif self.status_outputs:
            return
        else:
            values = tuple((pwm - PWM_TRIM_US) / PWM_SPAN_US for pwm in msg.pwm_us)
        if not self.watching or len(values) <= m.RUDDER_BOW:
            return
        a_s, a_b = values[m.RUDDER_STERN], values[m.RUDDER_BOW]
        if not (math.isfinite(msg.time_s) and math.isfinite(a_s) and math.isfinite(a_b)):
            return
        follows = self.twin.follows(round(msg.time_s * 1e6), a_s, a_b)
        if follows is None:
            return
        self.counts["outputs_checked"] += 1
        if not follows:
            self.counts["outputs_not_following"] += 1
        self.reports.add(now, not follows)

    # --- verdict -----------------------------------------------------------------------
    def due(self, now: float, restarting: bool) -> Loss | None:
        """What ends our control now, if anything. `restarting`: states of a new time base are
        coming in (a restart would explain a mode change: look again later)."""
        if not self.watching:
            return None
        if self.changed_at is not None:  # the mode explains refused commands: it is said first
            if now - self.changed_at < DISARM_SETTLE_S:
                return None
            if restarting:
                self.changed_at = now
                return None
            return self._mode_loss()
        if self.acks.exceeded():
            return self._rudder_loss("refused", f"{self.acks.bad} of the last {len(self.acks.items)} "
                                     f"rudder commands acknowledged within {ACK_WINDOW_S:g} s were refused")
        if self.reports.exceeded():
            return self._rudder_loss("outputs", f"the actual rudders did not follow the commands in "
                                     f"{self.reports.bad} of {len(self.reports.items)} reports "
                                     f"within {OUTPUT_WINDOW_S:g} s")
        return None

    def _mode_loss(self) -> Loss:
        assert self.wanted is not None and self.changed_to is not None
        self.mode_changes += 1
        self.watching = False
        before = describe(self.autopilot, self.wanted[1])
        after = describe(self.autopilot, self.changed_to)
        return Loss(f"the vehicle left mode {before} for {after}, a mode this autopilot did not ask for",
                    True)

    def _rudder_loss(self, kind: str, what: str) -> Loss:
        self.counts[f"ended_by/{kind}"] += 1
        self.watching = False
        return Loss(f"the vehicle is not taking the rudder commands (--actuator {self.profile}): {what}",
                    False)

    def summary(self) -> dict[str, object]:
        return {"profile": str(self.profile), "mode": self.wanted[0] if self.wanted else None,
                "mode_changes": self.mode_changes, **dict(sorted(self.counts.items()))}


# Names for the operator: PX4's main modes (px4_custom_mode.h), ArduSub's modes (ArduSub/mode.h)
PX4_MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
                  8: "RATTITUDE"}
ARDUSUB_MODES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 7: "CIRCLE", 9: "SURFACE",
                 16: "POSHOLD", 19: "MANUAL", 20: "MOTOR_DETECT"}


def describe(autopilot: int, custom_mode: int) -> str:
    """`custom_mode` as the operator knows it: the mode's name where known, and the number."""
    if autopilot == m.MAV_AUTOPILOT_PX4:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> PX4_SUB_MODE_SHIFT) & 0xFF
        name = PX4_MAIN_MODES.get(main, f"main mode {main}") + (f" sub mode {sub}" if sub else "")
    elif autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA:
        name = ARDUSUB_MODES.get(custom_mode, "an unknown mode")
    else:
        return f"custom_mode {custom_mode}"
    return f"{name} (custom_mode {custom_mode})"
