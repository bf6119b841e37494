"""The simulated vehicle on the wire: telemetry out, arming and rudder commands in.

Two ways to run time:
- lockstep: step k's state goes out stamped t_k; the plant advances only when the rudder
  command stamped t_k has come back, so a run is deterministic; silence for
  `lockstep_timeout` seconds ends the run with PeerLostError, never a hang.
- realtime: the plant advances with the wall clock (times `speed`), applying the last
  command received (zero-order hold). No controller heartbeat or command for
  `failsafe_timeout` seconds puts the rudders to neutral, says so in STATUSTEXT, and
  hands control back when the link returns (ArduPilot GCS failsafe, PX4 offboard loss).
  The check runs every step, so neutral comes within the timeout plus one step.

Authority: only the configured controller (system and component id) is obeyed, and only
for messages addressed to this vehicle (or broadcast); the controller's silence is what
the failsafe watches, nobody else's traffic. Everything refused is counted by kind, said
in STATUSTEXT (at most once a second per kind, with the running count), carried in
SYS_STATUS (errors_comm: frames that are not MAVLink; errors_count1: signing rejections;
2: commands from others; 3: values refused; 4: failsafes) and written to the summary.
"""

from __future__ import annotations

import json
import logging
import math
import time
from array import array
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from link import messages as m
from link.cli import PeerLostError
from link.endpoint import Endpoint
from link.watch import LinkWatch, Periodic
from plant_sim.params import ParameterError
from plant_sim.plant import Plant, PlantState

log = logging.getLogger(__name__)
EARTH_RADIUS = 6_378_137.0  # m, WGS-84 equatorial
REANCHOR_BEHIND_S = 0.25  # realtime: further behind the wall clock than this, stop catching up
FORCE_ARM_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (ArduPilot, PX4)


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    mode: str = "lockstep"  # "lockstep" or "realtime"
    speed: float = 1.0  # realtime: model seconds per wall second
    duration: float | None = None  # model s; None runs until stopped
    lockstep_timeout: float = 5.0  # wall s without the awaited command
    lockstep_resend: float = 0.25  # wall s without the awaited command before the state is sent again
    wait_timeout: float = 60.0  # wall s for a controller to arm us
    failsafe_timeout: float = 0.5  # wall s of controller silence before neutral rudders
    telemetry: str = "odometry"  # "odometry", or "ardupilot" (ATTITUDE + LOCAL_POSITION_NED only)
    telemetry_rate: float = 50.0  # Hz of model time for the secondary messages
    datum_lat: float = 47.0  # deg
    datum_lon: float = 8.0  # deg
    datum_alt: float = 0.0  # m, MSL of the surface
    depth: float = 5.0  # m
    controller_system: int = 1  # the only sender whose commands are obeyed
    controller_component: int = 191  # MAV_COMP_ID_ONBOARD_COMPUTER, the autopilot's default
    report_interval: float = 1.0  # wall s between STATUSTEXT reports of one kind of refusal

    def __post_init__(self) -> None:
        if not (1 <= self.controller_system <= 255 and 0 <= self.controller_component <= 255):
            raise ParameterError(f"controller ids must be system 1-255 and component 0-255, "
                                 f"got {self.controller_system}/{self.controller_component}")
        if self.mode not in ("lockstep", "realtime"):
            raise ParameterError(f"mode must be 'lockstep' or 'realtime', got {self.mode!r}")
        if self.telemetry not in ("odometry", "ardupilot"):
            raise ParameterError(f"telemetry must be 'odometry' or 'ardupilot', got {self.telemetry!r}")
        for name in ("speed", "lockstep_timeout", "lockstep_resend", "wait_timeout", "failsafe_timeout",
                     "telemetry_rate", "report_interval"):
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
    """Per-step truth of the vehicle, kept for tests and studies (float64, 80 bytes a step)."""

    FIELDS = ("t", "x_n", "y_e", "psi", "v", "r", "alpha_s", "alpha_b", "vc_n", "vc_e")

    def __init__(self) -> None:
        self.data = array("d")

    def add(self, s: PlantState) -> None:
        self.data.extend((s.t, s.x_n, s.y_e, s.psi, s.v, s.r, s.alpha_s, s.alpha_b, s.vc_n, s.vc_e))

    @property
    def steps(self) -> int:
        return len(self.data) // len(self.FIELDS)

    def array(self) -> np.ndarray:
        return np.frombuffer(self.data, dtype=float).reshape(-1, len(self.FIELDS)) if self.data else \
            np.zeros((0, len(self.FIELDS)))

    def save(self, path: Path) -> None:
        data = self.array()
        np.savez(path, **{name: data[:, i] for i, name in enumerate(self.FIELDS)})


# Kinds of refusal: (SYS_STATUS slot, label for STATUSTEXT). Slot 0 is errors_comm, 1-4
# errors_count1-4; None: counted and summarized, not alarming (routing, timing, clamping).
REFUSALS: dict[str, tuple[int | None, str]] = {
    "unsigned": (1, "unsigned"),
    "bad_signature": (1, "wrongly signed"),
    "replay": (1, "replayed"),
    "not_controller": (2, "not from controller"),
    "bad_arm_params": (3, "bad arm params"),
    "nonfinite_controls": (3, "non-finite rudder"),
    "unsupported_group": (3, "other control group"),
    "unsupported_command": (None, "unsupported command"),
    "not_addressed": (None, "not addressed to us"),
    "disarmed": (None, "rudder while disarmed"),
    "stale": (None, "stale rudder"),
    "clamped": (None, "rudder clamped"),
    "bad": (0, "bad frame"),
    "truncated": (0, "truncated"),
    "oversize": (0, "oversize"),
    "malformed": (0, "malformed"),
    "unknown": (None, "unknown message"),
}
SIGNING_REFUSALS = ("unsigned", "bad_signature", "replay")
_LINK_COUNTERS = ("unsigned", "bad_signature", "replay", "bad", "truncated", "malformed", "unknown")


class Vehicle:
    def __init__(self, cfg: VehicleConfig, plant: Plant, endpoint: Endpoint) -> None:
        self.cfg, self.plant, self.link = cfg, plant, endpoint
        now = time.monotonic()
        self.armed = False
        self.command = (0.0, 0.0)  # rad, the last applied (zero-order hold)
        self.command_stamp = -1  # realtime: time_usec of the last applied command
        self.awaited: int | None = None  # lockstep: the stamp whose command we wait for
        self.arrived: tuple[float, float] | None = None
        self.controller = (cfg.controller_system, cfg.controller_component)
        self.watch = LinkWatch(cfg.failsafe_timeout, now)
        self.failsafe = False
        self.failsafe_latencies: list[float] = []  # wall s from the controller's last word to neutral
        self.refused: Counter[str] = Counter()
        self.accepted_commands = 0  # from the controller (ints, not a Counter: this is per step)
        self.accepted_targets = 0
        self._reported: dict[str, int] = {}
        self._next_report: dict[str, float] = {}
        self.heartbeat = Periodic(1.0)
        self.sys_status = Periodic(1.0)
        self.report = Periodic(0.2)
        self.secondary_every = max(1, round(1.0 / (cfg.telemetry_rate * plant.params.dt)))
        self.trace = Trace()
        self.full_scale = plant.params.rudders.full_scale
        self.reanchors = 0
        self.started = now
        self._system_ids = (0, endpoint.codec.system)  # what "addressed to us" means: ours, or broadcast
        self._component_ids = (0, endpoint.codec.component)

    @property
    def accepted(self) -> dict[str, int]:
        return {"commands": self.accepted_commands, "targets": self.accepted_targets}

    @property
    def rejected(self) -> int:
        """Commands refused for their values or state (non-finite, disarmed), as before."""
        r = self.refused
        return r["nonfinite_controls"] + r["disarmed"] + r["bad_arm_params"] + r["unsupported_group"]

    # --- what comes in -------------------------------------------------------------
    def handle(self, rx: m.Received, now: float) -> None:
        msg = rx.msg
        kind = type(msg)  # not isinstance with a union: this runs for every command
        if kind is m.Heartbeat:
            if rx.system == self.controller[0] and rx.component == self.controller[1]:
                self.watch.feed(now)
        elif kind is m.ActuatorTarget or kind is m.CommandLong:
            if not (msg.target_system in self._system_ids and msg.target_component in self._component_ids):
                self.refused["not_addressed"] += 1
            elif rx.system != self.controller[0] or rx.component != self.controller[1]:
                self._refuse("not_controller", now, rx)
                if isinstance(msg, m.CommandLong):
                    self._ack(msg.command, m.MAV_RESULT_DENIED, rx)
            elif kind is m.CommandLong:
                self.watch.last_heard = now
                self._on_command(msg, rx, now)
            else:
                self.watch.last_heard = now
                self._on_target(msg, now)

    def _on_command(self, cmd: m.CommandLong, rx: m.Received, now: float) -> None:
        if cmd.command != m.MAV_CMD_COMPONENT_ARM_DISARM:
            self.refused["unsupported_command"] += 1
            self._ack(cmd.command, m.MAV_RESULT_UNSUPPORTED, rx)
            return
        p1, p2 = cmd.params[0], cmd.params[1]
        if p1 not in (0.0, 1.0) or not (p2 in (0.0, FORCE_ARM_MAGIC) or math.isnan(p2)):
            self._refuse("bad_arm_params", now, rx)
            self._ack(cmd.command, m.MAV_RESULT_DENIED, rx)
            return
        self.armed = p1 == 1.0
        if not self.armed:
            self.command = (0.0, 0.0)
        self.accepted_commands += 1
        self._ack(cmd.command, m.MAV_RESULT_ACCEPTED, rx)
        self.say(m.MAV_SEVERITY_INFO, "armed" if self.armed else "disarmed")

    def _ack(self, command: int, result: int, rx: m.Received) -> None:
        self.link.send(m.CommandAck(command, result, rx.system, rx.component))

    def _on_target(self, tgt: m.ActuatorTarget, now: float) -> None:
        if tgt.group != 0:
            self._refuse("unsupported_group", now)
            return
        alpha = rudders_from_controls(tgt.controls, self.full_scale)
        if alpha is None:
            self._refuse("nonfinite_controls", now)
            return
        if not self.armed:
            self.refused["disarmed"] += 1
            return
        c_s, c_b = tgt.controls[m.RUDDER_STERN], tgt.controls[m.RUDDER_BOW]
        if c_s > 1.0 or c_s < -1.0 or c_b > 1.0 or c_b < -1.0:
            self.refused["clamped"] += 1  # applied, clamped to full scale
        if self.cfg.mode == "lockstep":
            if tgt.time_usec == self.awaited:
                self.arrived = alpha
                self.accepted_targets += 1
        else:
            stamp = tgt.time_usec if tgt.time_usec is not None else -1
            if stamp < self.command_stamp:
                self.refused["stale"] += 1  # overtaken on the way (reordering)
                return
            self.command, self.command_stamp = alpha, stamp
            self.accepted_targets += 1

    def _refuse(self, kind: str, now: float, rx: m.Received | None = None) -> None:
        self.refused[kind] += 1
        if now >= self._next_report.get(kind, 0.0):
            self._say_refusals(kind, now, rx)

    def _say_refusals(self, kind: str, now: float, rx: m.Received | None = None) -> None:
        count = self.refused[kind]
        new = count - self._reported.get(kind, 0)
        if new <= 0:
            return
        self._reported[kind] = count
        self._next_report[kind] = now + self.cfg.report_interval
        src = (rx.system, rx.component) if rx is not None else (
            self.link.codec.stats.last_rejected_from if kind in SIGNING_REFUSALS else None)
        sender = f" {src[0]}/{src[1]}" if src else ""
        self.say(m.MAV_SEVERITY_WARNING, f"refused {new} {REFUSALS[kind][1]}{sender}; total {count}")

    def _collect_link_refusals(self, now: float) -> None:
        """Refusals counted below the vehicle (codec, endpoint) join the vehicle's counters."""
        s = self.link.codec.stats
        for kind in _LINK_COUNTERS:
            self.refused[kind] = getattr(s, kind)
        self.refused["oversize"] = self.link.oversize
        for kind in ("unsigned", "bad_signature", "replay", "bad", "truncated", "oversize", "malformed"):
            if self.refused[kind] > self._reported.get(kind, 0) and now >= self._next_report.get(kind, 0.0):
                self._say_refusals(kind, now)

    def sys_status_counts(self) -> tuple[int, tuple[int, int, int, int]]:
        slots = [0, 0, 0, 0, 0]
        for kind, (slot, _) in REFUSALS.items():
            if slot is not None:
                slots[slot] += self.refused[kind]
        slots[4] = len(self.failsafe_latencies)
        return slots[0], (slots[1], slots[2], slots[3], slots[4])

    # --- what goes out --------------------------------------------------------------
    def say(self, severity: int, text: str) -> None:
        log.info(text)
        self.link.send(m.StatusText(severity, text[:50]))  # STATUSTEXT holds 50 characters

    def housekeeping(self, now: float) -> None:
        if self.report.due(now):
            self._collect_link_refusals(now)
        if self.heartbeat.due(now):
            base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            status = m.MAV_STATE_CRITICAL if self.failsafe else (
                m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY)
            self.link.send(m.Heartbeat(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_GENERIC, base, 0, status))
            if self.cfg.mode == "lockstep" and not self.armed:
                # Waiting: the state once a second, so a controller sees where (and when) we are;
                # a restarted vehicle shows its boot time going backwards this way.
                self.link.send(odometry_of(self.plant.state(), self.cfg.depth))
        if self.sys_status.due(now):
            comm, counts = self.sys_status_counts()
            self.link.send(m.SysStatus(errors_comm=comm, drop_rate_comm_percent=self._drop_percent(),
                                       errors_count=counts))

    def _drop_percent(self) -> float:
        s = self.link.codec.stats
        total = s.decoded + s.lost
        return 100.0 * s.lost / total if total else 0.0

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
        received = self.link.receive(timeout)
        now = time.monotonic()  # after the wait: the time these arrived, not when we began waiting
        for rx in received:
            self.handle(rx, now)
        self.housekeeping(now)

    def _done(self) -> bool:
        d = self.cfg.duration
        return d is not None and self.plant.t >= d - 0.5 * self.plant.params.dt

    def wait_until_armed(self) -> None:
        deadline = time.monotonic() + self.cfg.wait_timeout
        while not self.armed:
            left = deadline - time.monotonic()
            if left <= 0:
                raise PeerLostError(f"no controller armed the vehicle within {self.cfg.wait_timeout:g} s "
                                    f"(listening via {self.link.url}, controller "
                                    f"{self.controller[0]}/{self.controller[1]})")
            self._pump(min(left, 0.2))

    def await_command(self) -> tuple[float, float] | None:
        """Lockstep: the command for the current step, or None if disarmed meanwhile."""
        self.awaited, self.arrived = stamp_us(self.plant.k, self.plant.params.dt), None
        deadline = time.monotonic() + self.cfg.lockstep_timeout
        resend = time.monotonic() + self.cfg.lockstep_resend
        while self.arrived is None and self.armed:
            now = time.monotonic()
            if now >= deadline:
                raise PeerLostError(f"lockstep: no rudder command for step t = {self.plant.t:.6f} s within "
                                    f"{self.cfg.lockstep_timeout:g} s; is the autopilot running?")
            if now >= resend:  # a lost datagram: say the state again rather than stall
                self.link.send(odometry_of(self.plant.state(), self.cfg.depth))
                resend = now + self.cfg.lockstep_resend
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
            if now - due > REANCHOR_BEHIND_S:
                # A stall (the machine, a debugger, SIGSTOP): go on from now rather than
                # race through the missed steps with stale commands.
                if not behind_warned:
                    log.warning("fell %.3f s behind real time; the clock restarts from now "
                                "(lower --speed if this repeats)", now - due)
                    behind_warned = True
                self.reanchors += 1
                start = now - (self.plant.k + 1) * period
            self._check_failsafe(time.monotonic())
            applied = self.command if self.armed and not self.failsafe else (0.0, 0.0)
            self.plant.step(applied)
            self.publish()
        self._linger()

    def _check_failsafe(self, now: float) -> None:
        event = self.watch.update(now)
        if event == "lost" and self.armed:
            self.failsafe = True
            latency = now - self.watch.last_heard
            self.failsafe_latencies.append(latency)
            self.say(m.MAV_SEVERITY_CRITICAL, "failsafe: controller link lost, rudders neutral")
            log.info("failsafe after %.4f s of controller silence (timeout %g s, step %.4f s)",
                     latency, self.cfg.failsafe_timeout, self.plant.params.dt / self.cfg.speed)
        elif event == "regained" and self.failsafe:
            self.failsafe = False
            self.say(m.MAV_SEVERITY_NOTICE, "failsafe cleared: controller link regained")

    def run(self) -> None:
        log.info("vehicle %d/%d on %s; controller %d/%d; signing %s", self.link.codec.system,
                 self.link.codec.component, self.link.describe(), *self.controller,
                 "on" if self.link.signing else "off")
        if self.cfg.mode == "lockstep":
            self.run_lockstep()
        else:
            self.run_realtime()

    # --- the record ------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        self._collect_link_refusals(time.monotonic())
        data = self.trace.array()
        comm, counts = self.sys_status_counts()
        return {
            "steps": self.plant.k, "t_end_s": self.plant.t, "armed": self.armed,
            "controller": f"{self.controller[0]}/{self.controller[1]}",
            "accepted": self.accepted,
            "refused": {kind: self.refused[kind] for kind in REFUSALS},
            "sys_status": {"errors_comm": comm, "errors_count": list(counts)},
            "failsafes": len(self.failsafe_latencies),
            "failsafe_latency_s": [round(x, 6) for x in self.failsafe_latencies],
            "failsafe_timeout_s": self.cfg.failsafe_timeout,
            "step_wall_s": self.plant.params.dt / self.cfg.speed,
            "clock_reanchors": self.reanchors,
            "nonfinite_state_values": int(np.count_nonzero(~np.isfinite(data))),
            "link": self.link.stats,
        }

    def write_summary(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.summary(), indent=2, sort_keys=True) + "\n")
        tmp.replace(path)  # a reader never sees half a summary
