"""The autopilot's session with one vehicle: finding it, commands until acknowledged, arming,
and the mode in which the vehicle applies the actuator profile's commands.

Everything received while a command waits for its COMMAND_ACK goes to `on_received` (the
control loop, which defers states until armed), so the session never decides what a state
means; the loop never retries a command itself. Every wait reads the injected clock.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable

from autopilot.runtime.actuation import ENGAGE, PROOF_OF_LIFE_S, Actuation
from autopilot.runtime.loop_config import LoopConfig
from link.program.clock import Clock
from link.program.process import ControlLostError, PeerLostError
from link.wire import messages as m
from link.wire.endpoint import Endpoint
from link.wire.watch import Periodic

log = logging.getLogger(__name__)

VEHICLE_TYPES = {m.MAV_TYPE_SUBMARINE, 10, 11, 1, 2}  # submarine, ground rover, boat, fixed wing, quad
ARM_RETRY_S = 0.5  # wall s between arm commands until acknowledged
# wall s between keep-alives while a command waits: well inside the shortest failsafe timeout a
# vehicle here has (the generic flavor's 0.5 s, equal to ARM_RETRY_S) and PX4's 2 Hz offboard minimum
KEEPALIVE_S = 0.1


class Session:
    def __init__(self, cfg: LoopConfig, actuation: Actuation, endpoint: Endpoint, clock: Clock,
                 on_received: Callable[[list[m.Received]], None]) -> None:
        self.cfg, self.act, self.link, self.clock = cfg, actuation, endpoint, clock
        self.pump = on_received
        self.vehicle: tuple[int, int] | None = None  # (system, component): the only one commanded
        self.vehicle_autopilot = m.MAV_AUTOPILOT_GENERIC  # HEARTBEAT.autopilot of the vehicle found
        self.heartbeat = Periodic(1.0)
        self._acks: dict[int, int] = {}

    def target(self, ids: tuple[int, int]) -> None:
        self.vehicle = ids
        self.act = dataclasses.replace(self.act, target_system=ids[0], target_component=ids[1])

    def send_heartbeat(self, now: float) -> None:
        if self.heartbeat.due(now):
            self.link.send(m.Heartbeat(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID))

    def find(self) -> tuple[int, int]:
        """The first vehicle whose HEARTBEAT arrives within wait_timeout, else PeerLostError."""
        deadline = self.clock.now() + self.cfg.wait_timeout
        while self.vehicle is None:
            if self.clock.now() > deadline:
                raise PeerLostError(f"no vehicle heartbeat on {self.link.url} "
                                    f"within {self.cfg.wait_timeout:g} s")
            for rx in self.link.receive(0.2):
                if isinstance(rx.msg, m.Heartbeat) and rx.msg.type in VEHICLE_TYPES:
                    self.target((rx.system, rx.component))
                    self.vehicle_autopilot = rx.msg.autopilot
            self.send_heartbeat(self.clock.now())
        pin = getattr(getattr(self.link, "raw", None), "pin", None)
        if pin is not None:
            # udpin: only the vehicle is answered, at its address until silent for the hold
            # timeout (after which it is not steered anyway): then at the address its ids come from
            pin(*self.vehicle, self.cfg.hold_timeout)
        log.info("vehicle %d/%d found on %s; signing %s", *self.vehicle, self.link.describe(),
                 "on" if self.link.signing else "off")
        return self.vehicle

    def acked(self, ack: m.CommandAck) -> None:
        self._acks[ack.command] = ack.result

    def command(self, cmd: m.CommandLong, retry_rejected: bool = False,
                before: Callable[[], None] | None = None,
                keepalive: Callable[[], None] | None = None) -> int | None:
        """`cmd` every ARM_RETRY_S (after `before()`) until a COMMAND_ACK answers it (one saying
        TEMPORARILY_REJECTED is retried if `retry_rejected`) or ack_timeout passes; the last
        result (None: no answer). `keepalive()` every KEEPALIVE_S meanwhile, from the first
        send on: what feeds an armed vehicle's failsafe while its answer is awaited."""
        deadline = self.clock.now() + self.cfg.ack_timeout
        beat = Periodic(KEEPALIVE_S)
        beat.due(self.clock.now())  # the command itself is the first word
        while self.clock.now() < deadline:
            if before is not None:
                before()
            self._acks.pop(cmd.command, None)
            self.link.send(cmd)
            retry = self.clock.now() + ARM_RETRY_S
            while (now := self.clock.now()) < min(retry, deadline):
                wait = min(0.05, min(retry, deadline) - now)
                if keepalive is not None:
                    wait = max(min(wait, beat.next - now), 0.0)
                self.pump(self.link.receive(wait))
                result = self._acks.get(cmd.command)
                rejected = result == m.MAV_RESULT_TEMPORARILY_REJECTED
                if result is not None and not (retry_rejected and rejected):
                    return result
                # after a receive that found no answer: an answer waiting unread (this process
                # descheduled) is read first, not overtaken by a keep-alive the vehicle then refuses
                if keepalive is not None and beat.due(self.clock.now()):
                    keepalive()
        return self._acks.get(cmd.command)

    def arm(self, arm: bool, keepalive: Callable[[], None] | None = None) -> bool:
        """MAV_CMD_COMPONENT_ARM_DISARM, retried until acknowledged or ack_timeout."""
        assert self.vehicle is not None
        cmd = m.CommandLong(m.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0),
                            *self.vehicle)
        return self.command(cmd, keepalive=keepalive) == m.MAV_RESULT_ACCEPTED

    def engage(self, send_neutral: Callable[[], None]) -> str | None:
        """The mode in which the vehicle applies this profile's commands, if its autopilot has
        one (autopilot.runtime.actuation.ENGAGE): PX4's OFFBOARD after a second of neutral setpoints
        (PX4 takes it only with setpoints flowing), ArduPilot's GUIDED or MANUAL. Its name."""
        assert self.vehicle is not None
        mode = ENGAGE.get((self.vehicle_autopilot, self.act.cfg.actuator))
        if mode is None:
            return None
        name, params = mode
        if self.vehicle_autopilot == m.MAV_AUTOPILOT_PX4:
            self._proof_of_life(PROOF_OF_LIFE_S, send_neutral)
        cmd = m.CommandLong(m.MAV_CMD_DO_SET_MODE, (*params, 0, 0, 0, 0), *self.vehicle)  # type: ignore[arg-type]
        result = self.command(cmd, retry_rejected=True, before=send_neutral)
        if result != m.MAV_RESULT_ACCEPTED:
            raise ControlLostError(f"the vehicle did not take mode {name} for --actuator "
                                   f"{self.act.cfg.actuator} (COMMAND_ACK result {result})")
        log.info("vehicle in mode %s for --actuator %s", name, self.act.cfg.actuator)
        return name

    def _proof_of_life(self, seconds: float, send_neutral: Callable[[], None]) -> None:
        """Neutral setpoints at 10 Hz for `seconds`, everything received pumped to the loop."""
        end = self.clock.now() + seconds
        while (now := self.clock.now()) < end:
            send_neutral()
            until = min(end, now + 0.1)
            while (now := self.clock.now()) < until:
                self.pump(self.link.receive(until - now))
