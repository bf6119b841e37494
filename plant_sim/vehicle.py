"""The simulated vehicle on the wire: telemetry out, arming and rudder commands in.

Two ways to run time:
- lockstep: step k's state goes out stamped t_k; the plant advances only when the rudder
  command stamped t_k has come back, so a run is deterministic; silence for
  `lockstep_timeout` seconds ends the run with PeerLostError, never a hang.
- realtime: the plant advances with the wall clock (times `speed`), applying the last
  command received (zero-order hold). No controller heartbeat or command for
  `failsafe_timeout` seconds puts the rudders to neutral, says so in STATUSTEXT, and
  hands control back when the link returns (ArduPilot GCS failsafe, PX4 offboard loss).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from link import messages as m
from link.cli import PeerLostError
from link.endpoint import Endpoint
from link.watch import LinkWatch, Periodic
from plant_sim.params import ParameterError
from plant_sim.plant import Plant, PlantState

log = logging.getLogger(__name__)
EARTH_RADIUS = 6_378_137.0  # m, WGS-84 equatorial


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    mode: str = "lockstep"  # "lockstep" or "realtime"
    speed: float = 1.0  # realtime: model seconds per wall second
    duration: float | None = None  # model s; None runs until stopped
    lockstep_timeout: float = 5.0  # wall s without the awaited command
    wait_timeout: float = 60.0  # wall s for a controller to arm us
    failsafe_timeout: float = 0.5  # wall s of controller silence before neutral rudders
    telemetry: str = "odometry"  # "odometry", or "ardupilot" (ATTITUDE + LOCAL_POSITION_NED only)
    telemetry_rate: float = 50.0  # Hz of model time for the secondary messages
    datum_lat: float = 47.0  # deg
    datum_lon: float = 8.0  # deg
    datum_alt: float = 0.0  # m, MSL of the surface
    depth: float = 5.0  # m

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise ParameterError(f"mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        if self.telemetry not in ("odometry", "ardupilot"):
            raise ParameterError(f"telemetry must be 'odometry' or 'ardupilot', got {self.telemetry!r}")
        for name in ("speed", "lockstep_timeout", "wait_timeout", "failsafe_timeout", "telemetry_rate"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f"{name} must be a positive finite number, got {value}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ParameterError(f"duration must be positive, got {self.duration}")
        if self.mode == "lockstep" and self.telemetry == "ardupilot":
            raise ParameterError("lockstep needs ODOMETRY (its time_usec stamps each step); "
                                 "use --telemetry ardupilot with --mode realtime")


def stamp_us(k: int, dt: float) -> int:
    return round(k * dt * 1e6)


def odometry_of(s: PlantState, depth: float) -> m.Odometry:
    """The ODOMETRY a step publishes: NED pose, body-frame velocities over ground."""
    return m.Odometry(s.t, s.x_n, s.y_e, depth, s.psi, s.u_g, s.v_g, 0.0, s.r)


def rudders_from_controls(controls: tuple[float, ...], full_scale: float) -> tuple[float, float] | None:
    """Normalized controls to rudder angles (rad), alpha = clip(c, -1, 1) full_scale.

    None when a control is not finite: such a command is refused, never applied.
    """
    c_s, c_b = controls[m.RUDDER_STERN], controls[m.RUDDER_BOW]
    if not (math.isfinite(c_s) and math.isfinite(c_b)):
        return None
    return (max(-1.0, min(1.0, c_s)) * full_scale, max(-1.0, min(1.0, c_b)) * full_scale)


class Trace:
    """Per-step truth of the vehicle, kept for tests and studies (float64)."""

    FIELDS = ("t", "x_n", "y_e", "psi", "v", "r", "alpha_s", "alpha_b", "vc_n", "vc_e")

    def __init__(self) -> None:
        self.rows: list[tuple[float, ...]] = []

    def add(self, s: PlantState) -> None:
        self.rows.append((s.t, s.x_n, s.y_e, s.psi, s.v, s.r, s.alpha_s, s.alpha_b, s.vc_n, s.vc_e))

    def save(self, path: Path) -> None:
        data = np.array(self.rows, dtype=float).reshape(-1, len(self.FIELDS))
        np.savez(path, **{name: data[:, i] for i, name in enumerate(self.FIELDS)})


class Vehicle:
    def __init__(self, cfg: VehicleConfig, plant: Plant, endpoint: Endpoint) -> None:
        self.cfg, self.plant, self.link = cfg, plant, endpoint
        now = time.monotonic()
        self.armed = False
        self.command = (0.0, 0.0)  # rad, the last applied (zero-order hold)
        self.awaited: int | None = None  # lockstep: the stamp whose command we wait for
        self.arrived: tuple[float, float] | None = None
        self.controller: tuple[int, int] | None = None
        self.watch = LinkWatch(cfg.failsafe_timeout, now)
        self.failsafe = False
        self.rejected = 0  # commands refused (non-finite, disarmed)
        self.heartbeat = Periodic(1.0)
        self.sys_status = Periodic(1.0)
        self.secondary_every = max(1, round(1.0 / (cfg.telemetry_rate * plant.params.dt)))
        self.trace = Trace()
        self.full_scale = plant.params.rudders.full_scale

    # --- what comes in -------------------------------------------------------------
    def handle(self, rx: m.Received, now: float) -> None:
        msg = rx.msg
        if isinstance(msg, m.Heartbeat):
            if msg.type != m.MAV_TYPE_SUBMARINE:
                self.controller = self.controller or (rx.system, rx.component)
                self.watch.feed(now)
        elif isinstance(msg, m.CommandLong):
            self._on_command(msg, rx)
        elif isinstance(msg, m.ActuatorTarget):
            self._on_target(msg, now)

    def _addressed(self, target_system: int, target_component: int) -> bool:
        c = self.link.codec
        return target_system in (0, c.system) and target_component in (0, c.component)

    def _on_command(self, cmd: m.CommandLong, rx: m.Received) -> None:
        if not self._addressed(cmd.target_system, cmd.target_component):
            return
        if cmd.command != m.MAV_CMD_COMPONENT_ARM_DISARM:
            self._ack(cmd.command, m.MAV_RESULT_UNSUPPORTED, rx)
            return
        p1 = cmd.params[0]
        if p1 not in (0.0, 1.0):
            self._ack(cmd.command, m.MAV_RESULT_DENIED, rx)
            return
        self.armed = p1 == 1.0
        if not self.armed:
            self.command = (0.0, 0.0)
        self.controller = (rx.system, rx.component)
        self.watch.feed(time.monotonic())
        self._ack(cmd.command, m.MAV_RESULT_ACCEPTED, rx)
        self.say(m.MAV_SEVERITY_INFO, "armed" if self.armed else "disarmed")

    def _ack(self, command: int, result: int, rx: m.Received) -> None:
        self.link.send(m.CommandAck(command, result, rx.system, rx.component))

    def _on_target(self, tgt: m.ActuatorTarget, now: float) -> None:
        if not self._addressed(tgt.target_system, tgt.target_component):
            return
        self.watch.feed(now)
        alpha = rudders_from_controls(tgt.controls, self.full_scale)
        if not self.armed or alpha is None:
            self.rejected += 1
            return
        if self.cfg.mode == "lockstep":
            if tgt.time_usec == self.awaited:
                self.arrived = alpha
        else:
            self.command = alpha

    # --- what goes out --------------------------------------------------------------
    def say(self, severity: int, text: str) -> None:
        log.info(text)
        self.link.send(m.StatusText(severity, text))

    def housekeeping(self, now: float) -> None:
        if self.heartbeat.due(now):
            base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            status = m.MAV_STATE_CRITICAL if self.failsafe else (
                m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY)
            self.link.send(m.Heartbeat(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_GENERIC, base, 0, status))
        if self.sys_status.due(now):
            self.link.send(m.SysStatus(errors_comm=self.link.codec.stats.bad))

    def publish(self) -> None:
        s = self.plant.state()
        self.trace.add(s)
        if self.cfg.telemetry == "odometry":
            self.link.send(odometry_of(s, self.cfg.depth))
        if self.cfg.telemetry == "ardupilot" or self.plant.k % self.secondary_every == 0:
            self._publish_secondary(s)

    def _publish_secondary(self, s: PlantState) -> None:
        c, sn = math.cos(s.psi), math.sin(s.psi)
        vn, ve = s.u_g * c - s.v_g * sn, s.u_g * sn + s.v_g * c
        self.link.send(m.Attitude(s.t, 0.0, 0.0, s.psi, 0.0, 0.0, s.r))
        self.link.send(m.LocalPositionNed(s.t, s.x_n, s.y_e, self.cfg.depth, vn, ve, 0.0))
        if self.cfg.telemetry == "ardupilot" and self.plant.k % self.secondary_every:
            return
        lat = self.cfg.datum_lat + math.degrees(s.x_n / EARTH_RADIUS)
        lon = self.cfg.datum_lon + math.degrees(s.y_e / (EARTH_RADIUS * math.cos(math.radians(lat))))
        self.link.send(m.GlobalPosition(s.t, lat, lon, self.cfg.datum_alt - self.cfg.depth,
                                        -self.cfg.depth, vn, ve, 0.0, s.psi))
        controls = (s.alpha_s / self.full_scale, s.alpha_b / self.full_scale)
        self.link.send(m.ServoOutputRaw(s.t, tuple(m.to_pwm(x) for x in controls)))
        self.link.send(m.ActuatorOutputs(s.t, controls))

    # --- time ------------------------------------------------------------------------
    def _pump(self, timeout: float) -> None:
        now = time.monotonic()
        for rx in self.link.receive(timeout):
            self.handle(rx, now)
        self.housekeeping(time.monotonic())

    def _done(self) -> bool:
        d = self.cfg.duration
        return d is not None and self.plant.t >= d - 0.5 * self.plant.params.dt

    def wait_until_armed(self) -> None:
        deadline = time.monotonic() + self.cfg.wait_timeout
        while not self.armed:
            left = deadline - time.monotonic()
            if left <= 0:
                raise PeerLostError(f"no controller armed the vehicle within {self.cfg.wait_timeout:g} s "
                               f"(listening via {self.link.url})")
            self._pump(min(left, 0.2))

    def await_command(self) -> tuple[float, float] | None:
        """Lockstep: the command for the current step, or None if disarmed meanwhile."""
        self.awaited, self.arrived = stamp_us(self.plant.k, self.plant.params.dt), None
        deadline = time.monotonic() + self.cfg.lockstep_timeout
        resend = time.monotonic() + 0.25
        while self.arrived is None and self.armed:
            now = time.monotonic()
            if now >= deadline:
                raise PeerLostError(f"lockstep: no rudder command for step t = {self.plant.t:.6f} s within "
                               f"{self.cfg.lockstep_timeout:g} s; is the autopilot running?")
            if now >= resend:  # a lost datagram: say the state again rather than stall
                self.link.send(odometry_of(self.plant.state(), self.cfg.depth))
                resend = now + 0.25
            self._pump(min(deadline, resend) - now)
        return self.arrived

    def run_lockstep(self) -> None:
        while True:
            self.wait_until_armed()
            self.publish()
            while not self._done():
                alpha = self.await_command()
                if alpha is None:
                    break  # disarmed: hold time until armed again
                self.command = alpha
                self.plant.step(alpha)
                self.publish()
            if self._done():
                self._linger()
                return

    def _linger(self) -> None:
        """After the last step: give the controller a moment to disarm, then stop."""
        deadline = time.monotonic() + min(self.cfg.lockstep_timeout, 2.0)
        while self.armed and time.monotonic() < deadline:
            self._pump(0.05)

    def run_realtime(self) -> None:
        dt = self.plant.params.dt
        period = dt / self.cfg.speed
        start = time.monotonic()
        self.publish()
        behind_warned = False
        while not self._done():
            due = start + (self.plant.k + 1) * period
            while (now := time.monotonic()) < due:
                self._pump(due - now)
            if now - due > 10 * period and not behind_warned:
                log.warning("falling behind real time by %.3f s; lower --speed", now - due)
                behind_warned = True
            self._check_failsafe(time.monotonic())
            applied = self.command if self.armed and not self.failsafe else (0.0, 0.0)
            self.plant.step(applied)
            self.publish()
        self._linger()

    def _check_failsafe(self, now: float) -> None:
        event = self.watch.update(now)
        if event == "lost" and self.armed:
            self.failsafe = True
            self.say(m.MAV_SEVERITY_CRITICAL, "failsafe: controller link lost, rudders neutral")
        elif event == "regained" and self.failsafe:
            self.failsafe = False
            self.say(m.MAV_SEVERITY_NOTICE, "failsafe cleared: controller link regained")

    def run(self) -> None:
        if self.cfg.mode == "lockstep":
            self.run_lockstep()
        else:
            self.run_realtime()
