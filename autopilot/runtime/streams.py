"""The vehicle's streams on this link: what the autopilot does not read, asked for at 1 Hz.

A vehicle streams its controller's link what its flight stack's defaults say (PX4's onboard
mode, ArduPilot's SRn_ parameters, plant_sim's --telemetry-rate: every secondary message at each
50 Hz step). Each message costs the companion computer its share of a wake-up, a decode and a
dispatch, whether read or not: at 50 Hz in real time the secondaries were a third of the
autopilot's CPU without recording (docs/testing.md, *CPU*). MAVLink's message-rate guide
(mavlink.io/en/guide/message_rates.html) names this use of MAV_CMD_SET_MESSAGE_INTERVAL,
"reducing unnecessary telemetry", and says the interval applies to the link the command came
on only, as PX4 (mavlink_receiver.cpp) and ArduPilot (GCS_Common.cpp) apply it: a ground
station's link keeps its rates.

What is slowed, once the first SETTLE_US of vehicle time under control shows what comes:
- GLOBAL_POSITION_INT: never read (the law steers by the local frame);
- SERVO_OUTPUT_RAW, when ACTUATOR_OUTPUT_STATUS comes (the authority watch reads that then);
- ATTITUDE and LOCAL_POSITION_NED, when the state is ODOMETRY (they make a state only without).
Slowed to UNREAD_HZ, not stopped, so that this side's tlog still has each one.

The requests go out one at a time from the control loop, after a step's command, never
blocking it: COMMAND_ACK names the command, not the message, so a second request waits for
the first's answer (retried every RETRY_S). An answer to a request sent more than once holds
the next request for RETRY_S: the answer to the other send, when it comes, then finds none
outstanding and is not taken for the next one's. A refusal leaves that rate as it was (DENIED: that
one; UNSUPPORTED, the command not done at all: the rest are not asked), and a vehicle silent
for the ack timeout is not asked for the rest. A restarted vehicle
has its defaults back: asked again (`reset`). At the run's end each rate changed is given back
to the vehicle's default (interval 0, `restore`), sent just before the disarm without waiting
(the disarm's own wait hears the answers): PX4 and ArduPilot keep a rate set this way until
they reboot, and the next program on this link may read what this one did not. Best effort: a
restore lost on the wire is not sent again; a run that ends on a lost vehicle or a lost
control does not try.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from link.wire import messages as m

UNREAD_HZ = 1.0  # Hz: what the autopilot does not read, still in its tlog
SETTLE_US = 500_000  # us of vehicle time under control before what comes is judged
RETRY_S = 0.5  # wall s between sends of an unanswered request
# the ids SET_MESSAGE_INTERVAL names them by: pymavlink's, not a hand-typed copy
ATTITUDE = mavlink2.MAVLINK_MSG_ID_ATTITUDE
LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
GLOBAL_POSITION_INT = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
SERVO_OUTPUT_RAW = mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
NAMES = {ATTITUDE: "ATTITUDE", LOCAL_POSITION_NED: "LOCAL_POSITION_NED",
         GLOBAL_POSITION_INT: "GLOBAL_POSITION_INT", SERVO_OUTPUT_RAW: "SERVO_OUTPUT_RAW"}
RESULTS = {m.MAV_RESULT_ACCEPTED: "accepted", m.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
           m.MAV_RESULT_DENIED: "denied", m.MAV_RESULT_UNSUPPORTED: "unsupported",
           m.MAV_RESULT_FAILED: "failed"}


def unread(odometry: bool, status_outputs: bool) -> list[int]:
    """The streamed messages this autopilot does not read, given what its vehicle sends."""
    ids = [GLOBAL_POSITION_INT]
    if status_outputs:
        ids.append(SERVO_OUTPUT_RAW)
    if odometry:
        ids += [ATTITUDE, LOCAL_POSITION_NED]
    return ids


@dataclass(slots=True)
class StreamTrim:
    """The requests' progress; every time given is read by the caller from its clock."""

    ack_timeout: float  # wall s a request may go unanswered before the vehicle is not asked again
    enabled: bool = True
    active: bool = False  # requests to judge or to send (the loop looks at this a step)
    results: dict[str, str] = field(default_factory=dict)  # message name -> the vehicle's answer
    restored: dict[str, str] = field(default_factory=dict)  # the same, to its default rate at the end
    _todo: list[int] | None = None  # None: not judged yet
    _first_us: int | None = None
    _sent_at: float | None = None  # wall s the current request was first sent
    _sends: int = 0  # of the current request
    _next_send: float = 0.0
    _restoring: list[str] = field(default_factory=list)  # restores sent, their answers awaited in order

    def __post_init__(self) -> None:
        self.active = self.enabled

    def judge(self, stamp_us: int, odometry: bool, status_outputs: bool) -> None:
        """After a controlled state: once SETTLE_US under control, what to ask for."""
        if not self.enabled or self._todo is not None:
            return
        if self._first_us is None:
            self._first_us = stamp_us
        elif stamp_us - self._first_us >= SETTLE_US:
            self._todo = unread(odometry, status_outputs)

    def due(self, now: float, target: tuple[int, int]) -> m.CommandLong | None:
        """The request to send now (the current one, first or again), or None."""
        if not self._todo or now < self._next_send:
            return None
        if self._sent_at is None:
            self._sent_at = now
        elif now - self._sent_at >= self.ack_timeout:
            self.results[NAMES[self._todo[0]]] = "no answer"
            self._todo, self.active = [], False  # a vehicle that does not answer is not asked again
            return None
        self._next_send = now + RETRY_S
        self._sends += 1
        interval_us = 1e6 / UNREAD_HZ
        return m.CommandLong(m.MAV_CMD_SET_MESSAGE_INTERVAL, (self._todo[0], interval_us, 0, 0, 0, 0, 0),
                             *target)

    def acked(self, ack: m.CommandAck, now: float) -> str | None:
        """A COMMAND_ACK heard at `now`: the current request's answer, said as a line (None: not
        ours)."""
        if ack.command != m.MAV_CMD_SET_MESSAGE_INTERVAL or ack.result == m.MAV_RESULT_IN_PROGRESS:
            return None  # IN_PROGRESS: its final ACK is the answer
        if self._restoring:
            self.restored[self._restoring.pop(0)] = RESULTS.get(ack.result, f"result {ack.result}")
            return None
        if not self._todo or self._sent_at is None:
            return None
        msg_id = self._todo.pop(0)
        result = RESULTS.get(ack.result, f"result {ack.result}")
        self.results[NAMES[msg_id]] = result
        # sent again, the request may have a second answer coming: the next waits it out
        self._sent_at, self._next_send = None, now + RETRY_S if self._sends > 1 else 0.0
        self._sends = 0
        if ack.result == m.MAV_RESULT_UNSUPPORTED:
            self._todo = []  # the vehicle does not do the command: the rest would be refused alike
        self.active = bool(self._todo)
        return f"asked the vehicle for {NAMES[msg_id]} at {UNREAD_HZ:g} Hz (not read here): {result}"

    def restore(self, target: tuple[int, int]) -> list[m.CommandLong]:
        """The requests that give each rate changed back to the vehicle's default; their
        answers, in the order sent, are taken by `acked` from then on."""
        names = [name for name in NAMES.values() if self.results.get(name) == "accepted"]
        self._restoring = names
        self.restored = dict.fromkeys(names, "no answer")
        ids = {name: msg_id for msg_id, name in NAMES.items()}
        return [m.CommandLong(m.MAV_CMD_SET_MESSAGE_INTERVAL, (ids[name], 0, 0, 0, 0, 0, 0), *target)
                for name in names]

    def reset(self) -> None:
        """The vehicle restarted: its streams are its defaults again."""
        self._todo, self._first_us, self._sent_at, self._next_send = None, None, None, 0.0
        self._sends = 0
        self._restoring = []
        self.active = self.enabled
