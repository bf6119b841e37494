"""The autopilot process's loop: find the vehicle, arm it, control on each telemetry step,
disarm at the end. All waits are bounded; silence ends the run with PeerLostError.

What comes in is trusted only as far as it must be:
- telemetry counts only from the vehicle found (its system and component id), and only
  when plausible (link.sanity: finite, within physical bounds); everything else is
  counted and dropped, so no NaN reaches the controller;
- of the states one poll brings, only the newest is controlled on (a backlog after a
  stall is skipped, not replayed); an older stamp is stale and dropped; a repeated stamp
  (the lockstep vehicle saying its state again) is answered with the command already
  computed for it, so a lost command costs a resend, not the run;
- a stamp more than REBOOT_BACKSTEP_S of model time older than the last is a vehicle
  restart: said, the time base re-synchronised, the vehicle armed again.

No plausible telemetry for `hold_timeout` wall s: the last command has been held that
long (the vehicle's zero-order hold), and from then on the autopilot commands neutral
rudders every NEUTRAL_PERIOD_S until telemetry returns; a model-time gap of more than
RESYNC_GAP_STEPS control periods restarts the controller's time base, so no law integrates
across the gap. No telemetry for `telemetry_timeout` ends the run with PeerLostError.
"""

from __future__ import annotations

import logging
import math
import time
from array import array
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from autopilot.controllers.base import Measurement
from autopilot.core import Actuation, AutopilotCore, measurement_from_ned, measurement_from_odometry
from autopilot.telemetry import Telemetry
from link import messages as m
from link import sanity
from link.cli import PeerLostError
from link.endpoint import Endpoint
from link.watch import Periodic

log = logging.getLogger(__name__)
VEHICLE_TYPES = {m.MAV_TYPE_SUBMARINE, 10, 11, 1, 2}  # submarine, ground rover, boat, fixed wing, quad
REBOOT_BACKSTEP_S = 1.0  # model s: telemetry time going back further than this is a vehicle restart
REBOOT_BACKSTEP_US = round(REBOOT_BACKSTEP_S * 1e6)
NEUTRAL_PERIOD_S = 0.05  # wall s between neutral commands while telemetry is lost
RESYNC_GAP_STEPS = 25  # control periods of model time missing: the controller's time base restarts
VEHICLE_COUNTERS = ("errors_comm", "signing", "authority", "values", "failsafes")  # its SYS_STATUS


@dataclass(frozen=True, slots=True)
class LoopConfig:
    duration: float = 20.0  # model s
    wait_timeout: float = 30.0  # wall s for the vehicle's first heartbeat
    telemetry_timeout: float = 5.0  # wall s of telemetry silence that ends the run
    hold_timeout: float = 0.3  # wall s of telemetry silence before neutral commands
    ack_timeout: float = 3.0  # wall s for COMMAND_ACK, over retries
    map_every: int = 20  # steps between path points in the recording
    progress: float | None = None  # model s between progress lines on stderr

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hold_timeout) and 0 < self.hold_timeout < self.telemetry_timeout):
            raise ValueError(f"--hold-timeout must be positive and below --telemetry-timeout "
                             f"({self.telemetry_timeout:g} s), got {self.hold_timeout}")


@dataclass(slots=True)
class LinkHealth:
    """Wall-clock figures of the link, reported per second and in the summary."""

    steps: int = 0
    window_start: float = 0.0
    window_steps: int = 0
    compute_s: float = 0.0  # telemetry arrival -> command sent, summed
    step_intervals: array = field(default_factory=lambda: array("d"))  # wall s between states, 8 B each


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
        self._last_command: m.ActuatorTarget | None = None
        self.t = 0.0
        self._next_progress = cfg.progress or 0.0
        self.refused: Counter[str] = Counter()  # foreign, implausible/<field>, stale, skipped, ...
        self.heard = time.monotonic()  # wall time of the last plausible state from the vehicle
        self.holding = False
        self.hold_latencies: list[float] = []  # wall s from the last telemetry to the first neutral
        self._next_neutral = 0.0
        self.resyncs = 0
        self.restarts = 0
        self._rearm = False
        self._resend_due = False
        self.neutral_sent = 0
        self._resync_gap_us = RESYNC_GAP_STEPS * core.dt_nominal * 1e6
        self.vehicle_counts: dict[str, int] = {}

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
        log.info("vehicle %d/%d found on %s; signing %s", *self.vehicle, self.link.describe(),
                 "on" if self.link.signing else "off")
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
    def _implausible(self, problem: str) -> None:
        self.refused["implausible"] += 1
        self.refused[f"implausible/{problem}"] += 1

    def _dispatch(self, received: list[m.Received], control: bool = True) -> None:
        # The per-step path (one ODOMETRY from the vehicle) comes first and is written for speed:
        # type() rather than isinstance, states as plain tuples (stamp, measurement, north).
        newest: tuple[int, Measurement, float] | None = None
        heard = False
        vsys, vcomp = self.vehicle or (-1, -1)
        for rx in received:
            if rx.system != vsys or rx.component != vcomp:
                self.refused["foreign"] += 1
                continue
            msg = rx.msg
            kind = type(msg)
            state = None
            if kind is m.Odometry:
                self._odometry_seen = True
                problem = sanity.odometry_problem(msg)
                if problem is not None:
                    self._implausible(problem)
                    continue
                stamp = rx.time_usec if rx.time_usec is not None else round(msg.time_s * 1e6)
                state = (stamp, measurement_from_odometry(msg), msg.x)
            elif kind is m.Attitude:
                problem = sanity.attitude_problem(msg)
                if problem is not None:
                    self._implausible(problem)
                    continue
                self._attitude = msg
            elif kind is m.LocalPositionNed:
                problem = sanity.local_position_problem(msg)
                if problem is not None:
                    self._implausible(problem)
                    continue
                if not self._odometry_seen and self._attitude is not None:
                    state = (round(msg.time_s * 1e6), measurement_from_ned(self._attitude, msg), msg.x)
            else:
                self._on_other(msg)
            if state is not None:
                heard = True
                if control:
                    newest = self._classify(state, newest)
        if heard:
            self.heard = now = time.monotonic()
        if newest is not None:
            self._on_state(newest, now)
        elif self._resend_due:
            if control and self._last_command is not None:
                self.link.send(self._last_command)  # the vehicle said a state again: our answer was lost
            self._resend_due = False

    def _on_other(self, msg: m.Message) -> None:
        if isinstance(msg, m.ActuatorOutputs):
            self._on_outputs(msg)
        elif isinstance(msg, m.CommandAck):
            self._acks[msg.command] = msg.result
        elif isinstance(msg, m.StatusText):
            self.tel.event(self.t, msg.text, "WARN" if msg.severity <= m.MAV_SEVERITY_WARNING else "INFO")
            log.info("vehicle says: %s", msg.text)
        elif isinstance(msg, m.Heartbeat):
            self.vehicle_armed = msg.armed
        elif isinstance(msg, m.SysStatus):
            self._on_sys_status(msg)

    def _classify(self, s: tuple[int, Measurement, float],
                  newest: tuple[int, Measurement, float] | None) -> tuple[int, Measurement, float] | None:
        """The newest new state of a poll; stale ones counted, repeats marked for a resend."""
        stamp = s[0]
        last = newest[0] if newest is not None else self._last_stamp
        if stamp > last:
            if newest is not None:
                self.refused["skipped"] += 1  # overtaken within the same poll
            return s
        if stamp < last - REBOOT_BACKSTEP_US:
            self._on_restart(last, s[1])
            return s
        if stamp < last:
            self.refused["stale"] += 1
        elif newest is None:
            self._resend_due = True  # the same stamp again
        return newest

    def _on_restart(self, last: int, meas: Measurement) -> None:
        self.restarts += 1
        text = f"vehicle restarted: its time went from {last * 1e-6:.3f} s back to {meas.t:.3f} s"
        log.warning(text)
        self.tel.event(self.t, text, "WARN")
        self._last_stamp = -1
        self._last_command = None
        self.core.resync()
        self._rearm = True

    def _on_outputs(self, msg: m.ActuatorOutputs) -> None:
        if len(msg.outputs) > m.RUDDER_BOW and sanity.finite(msg.time_s, *msg.outputs[:2]):
            fs = self.act.full_scale
            self.tel.scalars(msg.time_s, {"rudder/stern/actual": msg.outputs[m.RUDDER_STERN] * fs,
                                          "rudder/bow/actual": msg.outputs[m.RUDDER_BOW] * fs})

    def _on_sys_status(self, msg: m.SysStatus) -> None:
        counts = dict(zip(VEHICLE_COUNTERS, (msg.errors_comm, *msg.errors_count), strict=True))
        if counts != self.vehicle_counts:
            self.vehicle_counts = counts
            self.tel.scalars(self.t, {f"vehicle/refused/{k}": float(v) for k, v in counts.items()})

    def _on_state(self, s: tuple[int, Measurement, float], arrived: float) -> None:
        stamp, meas, north = s
        if stamp - self._last_stamp > self._resync_gap_us and self._last_stamp >= 0:
            self.resyncs += 1
            self.core.resync()  # telemetry came back after a gap: no law integrates across it
            log.info("telemetry gap of %.3f s of model time; time base re-synchronised",
                     (stamp - self._last_stamp) * 1e-6)
        if self.holding:
            self.holding = False
            log.info("telemetry regained at model time %.3f s; commanding again", meas.t)
            self.tel.event(meas.t, "telemetry regained", "INFO")
        self._last_stamp, self.t = stamp, meas.t
        if meas.t >= self.cfg.duration - 0.5 * self.core.dt_nominal:
            return
        alpha_s, alpha_b = self.core.step(meas)
        if not (math.isfinite(alpha_s) and math.isfinite(alpha_b)):
            self.refused["controller_nonfinite"] += 1
            if self.refused["controller_nonfinite"] == 1:
                log.warning("non-finite controller output at t = %.3f s; sending neutral", meas.t)
            alpha_s = alpha_b = 0.0
        self._last_command = self.act.command(stamp, alpha_s, alpha_b)
        self.link.send(self._last_command)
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
        row = self.core.last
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
            refused = sum(v for k, v in self.refused.items() if "/" not in k)
            self.tel.scalars(t, {"link/rate_hz": rate, "link/step_latency_ms": 1e3 * max(recent),
                                 "link/lost": float(self.link.codec.stats.lost),
                                 "link/refused": float(refused)})
            h.window_start, h.window_steps = now, 0

    # --- silence -----------------------------------------------------------------------
    def _check_silence(self, now: float) -> None:
        silent = now - self.heard
        if silent > self.cfg.telemetry_timeout:
            raise PeerLostError(f"no telemetry from the vehicle for {self.cfg.telemetry_timeout:g} s "
                                f"(model time {self.t:.3f} s)")
        if silent <= self.cfg.hold_timeout:
            return
        if not self.holding:
            self.holding = True
            self.hold_latencies.append(silent)
            log.warning("no telemetry for %.3f s: rudders neutral until it returns", silent)
            self.tel.event(self.t, "telemetry lost: commanding neutral rudders", "WARN")
            self._next_neutral = now
        if now >= self._next_neutral:
            self.link.send(self.act.command(max(self._last_stamp, 0), 0.0, 0.0))
            self.neutral_sent += 1
            self._next_neutral = now + NEUTRAL_PERIOD_S

    # --- the run ------------------------------------------------------------------------
    def run(self) -> None:
        self.wait_for_vehicle()
        if not self.set_armed(True):
            raise PeerLostError("the vehicle did not accept the arm command")
        self.tel.event(self.t, "armed")
        self.heard = time.monotonic()
        while self.t < self.cfg.duration - 0.5 * self.core.dt_nominal:
            now = time.monotonic()
            wake = self._next_neutral if self.holding else self.heard + self.cfg.hold_timeout
            self._dispatch(self.link.receive(min(0.1, max(wake - now, 0.0) + 1e-4)))
            now = time.monotonic()
            self._check_silence(now)
            if self._rearm:
                self._rearm = False
                if not self.set_armed(True):
                    raise PeerLostError("the restarted vehicle did not accept the arm command")
                self.tel.event(self.t, "armed again after the vehicle's restart")
            self._send_heartbeat(now)
        self.set_armed(False)
        self.tel.event(self.t, "disarmed")

    def safety(self) -> dict[str, Any]:
        """What was refused, held and re-synchronised: for the summary."""
        return {"refused": dict(sorted(self.refused.items())), "holds": len(self.hold_latencies),
                "neutral_sent": self.neutral_sent,
                "hold_latency_s": [round(x, 6) for x in self.hold_latencies],
                "hold_timeout_s": self.cfg.hold_timeout, "resyncs": self.resyncs,
                "vehicle_restarts": self.restarts, "vehicle_reported": self.vehicle_counts}
