"""The autopilot process's loop: find the vehicle, arm it, control on each telemetry step,
disarm at the end. All waits are bounded; silence ends the run with PeerLostError."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

from autopilot.controllers.base import Measurement
from autopilot.core import Actuation, AutopilotCore, measurement_from_ned, measurement_from_odometry
from autopilot.telemetry import Telemetry
from link import messages as m
from link.cli import PeerLostError
from link.endpoint import Endpoint
from link.watch import Periodic

log = logging.getLogger(__name__)
VEHICLE_TYPES = {m.MAV_TYPE_SUBMARINE, 10, 11, 1, 2}  # submarine, ground rover, boat, fixed wing, quad


@dataclass(frozen=True, slots=True)
class LoopConfig:
    duration: float = 20.0  # model s
    wait_timeout: float = 30.0  # wall s for the vehicle's first heartbeat
    telemetry_timeout: float = 5.0  # wall s of telemetry silence that ends the run
    ack_timeout: float = 3.0  # wall s for COMMAND_ACK, over retries
    map_every: int = 20  # steps between path points in the recording
    progress: float | None = None  # model s between progress lines on stderr


@dataclass(slots=True)
class LinkHealth:
    """Wall-clock figures of the link, reported per second and in the summary."""

    steps: int = 0
    window_start: float = 0.0
    window_steps: int = 0
    compute_s: float = 0.0  # telemetry arrival -> command sent, summed
    step_intervals: list[float] = field(default_factory=list)  # wall s between states


class ControlLoop:
    def __init__(self, cfg: LoopConfig, core: AutopilotCore, actuation: Actuation, endpoint: Endpoint,
                 telemetry: Telemetry) -> None:
        self.cfg, self.core, self.act, self.link, self.tel = cfg, core, actuation, endpoint, telemetry
        self.vehicle: tuple[int, int] | None = None
        self.vehicle_armed = False
        self.heartbeat = Periodic(1.0)
        self.health = LinkHealth()
        self._last_stamp = -1
        self._attitude: m.Attitude | None = None
        self._odometry_seen = False
        self._acks: dict[int, int] = {}
        self._last_state_wall: float | None = None
        self.t = 0.0
        self._next_progress = cfg.progress or 0.0

    # --- connection and arming --------------------------------------------------------
    def _send_heartbeat(self, now: float) -> None:
        if self.heartbeat.due(now):
            self.link.send(m.Heartbeat(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID))

    def wait_for_vehicle(self) -> tuple[int, int]:
        deadline = time.monotonic() + self.cfg.wait_timeout
        while self.vehicle is None:
            if time.monotonic() > deadline:
                raise PeerLostError(f"no vehicle heartbeat on {self.link.url} "
                                    f"within {self.cfg.wait_timeout:g} s")
            for rx in self.link.receive(0.2):
                if isinstance(rx.msg, m.Heartbeat) and rx.msg.type in VEHICLE_TYPES:
                    self.vehicle = (rx.system, rx.component)
            self._send_heartbeat(time.monotonic())
        log.info("vehicle %d/%d found on %s", *self.vehicle, self.link.url)
        return self.vehicle

    def set_armed(self, arm: bool) -> bool:
        """MAV_CMD_COMPONENT_ARM_DISARM, retried until acknowledged or ack_timeout."""
        assert self.vehicle is not None
        cmd = m.CommandLong(m.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0),
                            *self.vehicle)
        self._acks.pop(m.MAV_CMD_COMPONENT_ARM_DISARM, None)
        deadline = time.monotonic() + self.cfg.ack_timeout
        while time.monotonic() < deadline:
            self.link.send(cmd)
            retry = time.monotonic() + 0.5
            while time.monotonic() < min(retry, deadline):
                self._dispatch(self.link.receive(0.05), control=False)
                result = self._acks.get(m.MAV_CMD_COMPONENT_ARM_DISARM)
                if result is not None:
                    return result == m.MAV_RESULT_ACCEPTED
        return False

    # --- messages ----------------------------------------------------------------------
    def _dispatch(self, received: list[m.Received], control: bool = True) -> None:
        for rx in received:
            msg = rx.msg
            if isinstance(msg, m.Odometry):
                self._odometry_seen = True
                if control:
                    stamp = rx.time_usec or round(msg.time_s * 1e6)
                    self._on_state(stamp, measurement_from_odometry(msg), msg.x)
            elif isinstance(msg, m.Attitude):
                self._attitude = msg
            elif isinstance(msg, m.LocalPositionNed):
                if control and not self._odometry_seen and self._attitude is not None:
                    meas = measurement_from_ned(self._attitude, msg)
                    self._on_state(round(msg.time_s * 1e6), meas, msg.x)
            elif isinstance(msg, m.ActuatorOutputs):
                self._on_outputs(msg)
            elif isinstance(msg, m.CommandAck):
                self._acks[msg.command] = msg.result
            elif isinstance(msg, m.StatusText):
                self.tel.event(self.t, msg.text, "WARN" if msg.severity <= m.MAV_SEVERITY_WARNING else "INFO")
                log.info("vehicle says: %s", msg.text)
            elif isinstance(msg, m.Heartbeat) and (rx.system, rx.component) == self.vehicle:
                self.vehicle_armed = msg.armed

    def _on_outputs(self, msg: m.ActuatorOutputs) -> None:
        if len(msg.outputs) > m.RUDDER_BOW:
            fs = self.act.full_scale
            self.tel.scalars(msg.time_s, {"rudder/stern/actual": msg.outputs[m.RUDDER_STERN] * fs,
                                          "rudder/bow/actual": msg.outputs[m.RUDDER_BOW] * fs})

    def _on_state(self, stamp: int, meas: Measurement, north: float) -> None:
        if stamp <= self._last_stamp:
            return  # a repeat (lockstep resend) or a late datagram
        arrived = time.monotonic()
        self._last_stamp, self.t = stamp, meas.t
        if meas.t >= self.cfg.duration - 0.5 * self.core.dt_nominal:
            return
        alpha_s, alpha_b = self.core.step(meas)
        self.link.send(self.act.command(stamp, alpha_s, alpha_b))
        self._record(meas, north, alpha_s, alpha_b, arrived)

    def _record(self, meas: Measurement, north: float, alpha_s: float, alpha_b: float,
                arrived: float) -> None:
        h = self.health
        now = time.monotonic()
        h.compute_s += now - arrived
        h.steps += 1
        if self._last_state_wall is not None:
            h.step_intervals.append(arrived - self._last_state_wall)
        self._last_state_wall = arrived
        row = self.core.rows[-1]
        values = {"state/y": meas.y, "state/psi": meas.psi, "reference/y": row[3], "reference/psi": row[4],
                  "error/y": row[5], "error/psi": row[6],
                  "rudder/stern/commanded": alpha_s, "rudder/bow/commanded": alpha_b}
        values.update(self.core.controller.terms())
        self.tel.scalars(meas.t, values)
        if h.steps % self.cfg.map_every == 1:
            # The reference gives y_d only: the desired path is drawn at the vehicle's north.
            self.tel.path_point(meas.t, "map/actual", north, meas.y)
            self.tel.path_point(meas.t, "map/desired", north, row[3])
        self._health_window(now, meas.t)
        self._progress(meas.t)

    def _progress(self, t: float) -> None:
        every = self.cfg.progress
        if every and t >= self._next_progress:
            log.info("model time %.3f s", t)
            self._next_progress = (math.floor(t / every) + 1) * every

    def _health_window(self, now: float, t: float) -> None:
        h = self.health
        h.window_steps += 1
        if now - h.window_start >= 1.0:
            rate = h.window_steps / (now - h.window_start) if h.window_start else 0.0
            recent = h.step_intervals[-h.window_steps:] or [0.0]
            self.tel.scalars(t, {"link/rate_hz": rate, "link/step_latency_ms": 1e3 * max(recent),
                                 "link/lost": float(self.link.codec.stats.lost)})
            h.window_start, h.window_steps = now, 0

    # --- the run ------------------------------------------------------------------------
    def run(self) -> None:
        self.wait_for_vehicle()
        if not self.set_armed(True):
            raise PeerLostError("the vehicle did not accept the arm command")
        self.tel.event(self.t, "armed")
        last_heard = time.monotonic()
        while self.t < self.cfg.duration - 0.5 * self.core.dt_nominal:
            received = self.link.receive(0.1)
            now = time.monotonic()
            if received:
                last_heard = now
                self._dispatch(received)
            elif now - last_heard > self.cfg.telemetry_timeout:
                raise PeerLostError(f"no telemetry from the vehicle for {self.cfg.telemetry_timeout:g} s "
                                    f"(model time {self.t:.3f} s)")
            self._send_heartbeat(now)
        self.set_armed(False)
        self.tel.event(self.t, "disarmed")
