"""The simulated vehicle on the wire: the supervisor that steps the plant, obeys, and fails safe.

Two ways to run time:
- lockstep: step k's state goes out stamped t_k; the plant advances only when the rudder
  command stamped t_k has come back, so a run is deterministic. No command for
  `lockstep_resend` wall s: the state is said again; for `lockstep_timeout`: PeerLostError.
- realtime: the plant advances with the wall clock (times `speed`), applying the last
  command received (zero-order hold). No controller heartbeat or command for
  `failsafe_timeout` wall s puts the rudders to neutral, says so in STATUSTEXT, and hands
  control back when the link returns (ArduPilot GCS failsafe, PX4 offboard loss). The check
  runs every step, so neutral comes within the timeout plus one step. A stall of more than
  REANCHOR_BEHIND_S re-anchors the schedule at now instead of racing through missed steps.

In both, a rudder command is obeyed only if its stamp (time_usec) lies in the vehicle's window:
not before its boot, and not ahead of the newest state it has published (a controller answers
states; it cannot answer one not yet sent). Refused commands of any kind feed no watchdog: only
the controller's heartbeats and the commands obeyed keep the link alive. The plant is checked
after every step (Plant.divergence): a diverging plant is said in STATUSTEXT and ends the run
(PlantDivergedError, exit 3) instead of putting absurd numbers on the wire.

The pieces: the Gate says who may command (plant_sim.gate), the Publisher says what the
vehicle tells the world (plant_sim.publisher), and this module decides when. Every wait and
deadline is read from the injected clock (link.clock), so tests drive it exactly.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from link import messages as m
from link.clock import WALL, Clock
from link.endpoint import Endpoint
from link.files import write_json
from link.options import opt
from link.process import PeerLostError
from link.watch import LinkEvent, LinkWatch, Periodic
from plant_sim.gate import REFUSALS, Gate
from plant_sim.params import ParameterError
from plant_sim.plant import Plant
from plant_sim.publisher import Publisher, TelemetryKind, Trace, odometry_of
from plant_sim.timing import StepTiming

__all__ = ["REFUSALS", "Mode", "PlantDivergedError", "TelemetryKind", "Trace", "Vehicle", "VehicleConfig",
           "odometry_of", "rudders_from_controls", "stamp_us"]

log = logging.getLogger(__name__)
REANCHOR_BEHIND_S = 0.25  # realtime: further behind the wall clock than this, stop catching up
FORCE_ARM_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (ArduPilot, PX4)
LINGER_S = 2.0  # wall s after the last step for the controller to disarm
# The window's edges are widened by this much: a controller on ArduPilot telemetry echoes the
# state's time_boot_ms (ms, rounded), which may lie up to 0.5 ms after the state's time_usec.
STAMP_SLACK_US = 1000


class PlantDivergedError(PeerLostError):
    """The plant left the physical envelope (plant_sim.plant.Plant.divergence): the run cannot go
    on. A PeerLostError so that run_main ends the vehicle with a one-line error and exit 3."""


class Mode(enum.StrEnum):
    LOCKSTEP = "lockstep"  # the plant steps when the command for the last state has come
    REALTIME = "realtime"  # the plant steps with the wall clock, holding the last command


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    mode: Mode = opt(Mode.LOCKSTEP, "how the plant's time runs")
    speed: float = opt(1.0, "realtime: model seconds per wall second", "-")
    duration: float | None = opt(None, "model time to run; none: until stopped", "model s")
    lockstep_timeout: float = opt(5.0, "lockstep: silence before the controller is given up", "wall s")
    lockstep_resend: float = opt(0.25, "lockstep: silence before the state is sent again", "wall s")
    wait_timeout: float = opt(60.0, "wait for a controller to arm the vehicle", "wall s")
    failsafe_timeout: float = opt(0.5, "controller silence before neutral rudders", "wall s")
    telemetry: TelemetryKind = opt(TelemetryKind.ODOMETRY, "the telemetry messages sent every step")
    telemetry_rate: float = opt(50.0, "rate of the secondary messages", "Hz of model time")
    datum_lat: float = opt(47.0, "latitude of the local origin", "deg")
    datum_lon: float = opt(8.0, "longitude of the local origin", "deg")
    datum_alt: float = opt(0.0, "MSL altitude of the surface", "m")
    depth: float = opt(5.0, "depth the vehicle holds", "m")
    controller_system: int = opt(1, "system id of the only controller obeyed (the autopilot's)")
    controller_component: int = opt(191, "its component id (191: MAV_COMP_ID_ONBOARD_COMPUTER)")
    report_interval: float = opt(1.0, "between STATUSTEXT reports of one kind of refusal", "wall s")
    boot_time: float = opt(0.0, "the vehicle's clock (time since boot) at the start, as a vehicle "
                                "up that long stamps its telemetry", "s")
    until_disarmed: bool = opt(False, "end the run (exit 0) once the controller that armed the vehicle "
                                      "disarms it")

    def __post_init__(self) -> None:
        if not (1 <= self.controller_system <= 255 and 0 <= self.controller_component <= 255):
            raise ParameterError(f"controller ids must be system 1-255 and component 0-255, "
                                 f"got {self.controller_system}/{self.controller_component}")
        object.__setattr__(self, "mode", Mode(self.mode))  # a name from code, checked like a flag
        object.__setattr__(self, "telemetry", TelemetryKind(self.telemetry))
        for name in ("speed", "lockstep_timeout", "lockstep_resend", "wait_timeout", "failsafe_timeout",
                     "telemetry_rate", "report_interval"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f"{name} must be a positive finite number, got {value}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise ParameterError(f"duration must be positive, got {self.duration}")
        # time_boot_ms (ATTITUDE, LOCAL_POSITION_NED) is a uint32: it wraps after 49.7 days.
        if not (math.isfinite(self.boot_time) and 0 <= self.boot_time < 49 * 86400):
            raise ParameterError(f"boot time must be between 0 and 49 days (time_boot_ms is 32 bits), "
                                 f"got {self.boot_time} s")
        if self.mode is Mode.LOCKSTEP and self.telemetry is TelemetryKind.ARDUPILOT:
            raise ParameterError("lockstep needs ODOMETRY (its time_usec stamps each step); "
                                 "use --telemetry ardupilot with --mode realtime")


def stamp_us(k: int, dt: float) -> int:
    """time_usec of step k of a vehicle that booted at model time 0 (the in-process study)."""
    return round(k * dt * 1e6)


def rudders_from_controls(controls: tuple[float, ...], full_scale: float) -> tuple[float, float] | None:
    """Normalized controls to rudder angles (rad), alpha = clip(c, -1, 1) full_scale.

    None when a control is not finite: such a command is refused, never applied.
    """
    alpha_s = m.from_normalized(controls[m.RUDDER_STERN], full_scale)
    alpha_b = m.from_normalized(controls[m.RUDDER_BOW], full_scale)
    if alpha_s is None or alpha_b is None:
        return None
    return (alpha_s, alpha_b)


class Vehicle:
    def __init__(self, cfg: VehicleConfig, plant: Plant, endpoint: Endpoint, clock: Clock = WALL) -> None:
        self.cfg, self.plant, self.link, self.clock = cfg, plant, endpoint, clock
        self.full_scale = plant.params.rudders.full_scale
        every = max(1, round(1.0 / (cfg.telemetry_rate * plant.params.dt)))  # steps between secondaries
        self.publisher = Publisher(endpoint, telemetry=cfg.telemetry, depth=cfg.depth,
                                   datum=(cfg.datum_lat, cfg.datum_lon, cfg.datum_alt), secondary_every=every,
                                   full_scale=self.full_scale, boot_s=cfg.boot_time)
        self.gate = Gate(endpoint, (cfg.controller_system, cfg.controller_component), self.publisher.say,
                         cfg.report_interval)
        self.armed = False
        self.was_armed = False
        self.command = (0.0, 0.0)  # rad, the last applied (zero-order hold)
        self.command_stamp = -1  # realtime: time_usec of the last applied command
        self.awaited: int | None = None  # lockstep: the stamp whose command we wait for
        self.arrived: tuple[float, float] | None = None
        self.watch = LinkWatch(cfg.failsafe_timeout, clock.now())
        self.failsafe = False
        self.failsafe_latencies: list[float] = []  # wall s from the controller's last word to neutral
        self.accepted_commands = 0  # from the controller (ints, not a Counter: this is per step)
        self.accepted_targets = 0
        self.report = Periodic(0.2)  # wall s between collections of the link's refusal counters
        self.reanchors = 0
        self.diverged: str | None = None  # why the plant was stopped, if it diverged
        self.timing = StepTiming(lockstep=cfg.mode is Mode.LOCKSTEP)
        # The command window's edges (time_usec): this run's first state, and its newest one
        # published (set by _publish, read for every command)
        self.boot_us = self.publisher.stamp_us(0.0)
        self.newest_us = self.publisher.stamp_us(plant.t)

    @property
    def refused(self) -> Any:
        return self.gate.refused

    @property
    def trace(self) -> Trace:
        return self.publisher.trace

    @property
    def accepted(self) -> dict[str, int]:
        return {"commands": self.accepted_commands, "targets": self.accepted_targets}

    # --- what comes in -------------------------------------------------------------
    def handle(self, rx: m.Received, now: float) -> None:
        msg = rx.msg
        kind = type(msg)  # not isinstance with a union: this runs for every command
        if kind is m.Heartbeat:
            if self.gate.from_controller(rx):
                self.watch.feed(now)
        elif kind is m.ActuatorTarget or kind is m.CommandLong:
            refusal = self.gate.judge(rx, now)
            if refusal == "not_controller" and kind is m.CommandLong:
                self.publisher.ack(msg.command, m.MAV_RESULT_DENIED, rx)
            if refusal is not None:
                return
            if kind is m.CommandLong:
                obeyed = self._on_command(msg, rx, now)
            else:
                obeyed = self._on_target(msg, rx, now)
            if obeyed:  # a refused command (stale, forged stamp, bad value) keeps no link alive
                self.watch.feed(now)

    def _on_command(self, cmd: m.CommandLong, rx: m.Received, now: float) -> bool:
        if cmd.command != m.MAV_CMD_COMPONENT_ARM_DISARM:
            self.gate.refused["unsupported_command"] += 1
            self.publisher.ack(cmd.command, m.MAV_RESULT_UNSUPPORTED, rx)
            return False
        p1, p2 = cmd.params[0], cmd.params[1]
        if p1 not in (0.0, 1.0) or not (p2 in (0.0, FORCE_ARM_MAGIC) or math.isnan(p2)):
            self.gate.refuse("bad_arm_params", now, rx)
            self.publisher.ack(cmd.command, m.MAV_RESULT_DENIED, rx)
            return False
        self.armed = p1 == 1.0
        self.was_armed |= self.armed
        if not self.armed:
            self.command = (0.0, 0.0)
        self.accepted_commands += 1
        self.publisher.ack(cmd.command, m.MAV_RESULT_ACCEPTED, rx)
        self.publisher.say(m.MAV_SEVERITY_INFO, "armed" if self.armed else "disarmed")
        return True

    def in_window(self, stamp: int) -> bool:
        """Whether a command stamped `stamp` (time_usec) can answer a state this vehicle published:
        not before its boot (its run's first state), not after its newest state."""
        return self.boot_us - STAMP_SLACK_US <= stamp <= self.newest_us + STAMP_SLACK_US

    def _on_target(self, tgt: m.ActuatorTarget, rx: m.Received, now: float) -> bool:
        """True if the command was obeyed (applied, or taken as the awaited step's in lockstep)."""
        if tgt.group != 0:
            self.gate.refuse("unsupported_group", now)
            return False
        alpha = rudders_from_controls(tgt.controls, self.full_scale)
        if alpha is None:
            self.gate.refuse("nonfinite_controls", now)
            return False
        stamp = tgt.time_usec if tgt.time_usec is not None else -1
        if not self.in_window(stamp):
            self.gate.refuse("out_of_window", now, rx)  # e.g. 2^63: would be obeyed, and all after it stale
            return False
        if not self.armed:
            self.gate.refused["disarmed"] += 1
            return False
        if self.cfg.mode is Mode.LOCKSTEP:
            if stamp != self.awaited:
                return False  # an earlier step's answer, come again (a resent state): ignored
            self.arrived = alpha
            self.timing.obeyed(stamp, now)
        elif stamp < self.command_stamp:
            self.gate.refused["stale"] += 1  # overtaken on the way (reordering)
            return False
        else:
            self.command, self.command_stamp = alpha, stamp
            self.timing.obeyed(stamp, now)
        c_s, c_b = tgt.controls[m.RUDDER_STERN], tgt.controls[m.RUDDER_BOW]
        if c_s > 1.0 or c_s < -1.0 or c_b > 1.0 or c_b < -1.0:
            self.gate.refused["clamped"] += 1  # applied, clamped to full scale
        self.accepted_targets += 1
        return True

    # --- the wall clock ------------------------------------------------------------------
    def _pump(self, timeout: float) -> None:
        self._handle_all(self.link.receive(timeout))

    def _pump_by(self, deadline: float) -> None:
        """What arrives before `deadline`, waking on time for it (Endpoint.receive_by)."""
        self._handle_all(self.link.receive_by(deadline))

    def _handle_all(self, received: list[m.Received]) -> None:
        now = self.clock.now()  # after the wait: the time these arrived, not when we began waiting
        for rx in received:
            self.handle(rx, now)
        self.housekeeping(now)

    def _publish(self) -> None:
        """The state after the step just taken, to the wire; its send time for StepTiming."""
        self.newest_us = self.publisher.stamp_us(self.plant.t)
        self.publisher.step(self.plant.state(accelerations=False), self.plant.k)
        self.timing.published(self.newest_us, self.clock.now())

    def _say_state_again(self) -> None:
        """The newest state once more (lockstep: waiting, or its answer lost)."""
        self.publisher.odometry(self.plant.state(accelerations=False))

    def housekeeping(self, now: float) -> None:
        if self.report.due(now):
            self.gate.collect_link_refusals(now)
        beat = self.publisher.housekeeping(now, armed=self.armed, failsafe=self.failsafe,
                                           figures=self._status)
        if beat and self.cfg.mode is Mode.LOCKSTEP and not self.armed:
            # Waiting: the state once a second, so a controller sees where (and when) we are;
            # a restarted vehicle shows its boot time going backwards this way.
            self._say_state_again()

    def _status(self) -> tuple[int, tuple[int, int, int, int], float]:
        """SYS_STATUS's figures: refusals by slot, and the percentage of frames lost."""
        s = self.link.codec.stats
        total = s.decoded + s.lost
        comm, counts = self.gate.sys_status_counts(len(self.failsafe_latencies))
        return comm, counts, 100.0 * s.lost / total if total else 0.0

    def _done(self) -> bool:
        if self.cfg.until_disarmed and self.was_armed and not self.armed:
            return True
        d = self.cfg.duration
        return d is not None and self.plant.t >= d - 0.5 * self.plant.params.dt

    def wait_until_armed(self) -> None:
        deadline = self.clock.now() + self.cfg.wait_timeout
        while not self.armed:
            left = deadline - self.clock.now()
            if left <= 0:
                raise PeerLostError(f"no controller armed the vehicle within {self.cfg.wait_timeout:g} s "
                                    f"(listening via {self.link.url}, controller "
                                    f"{self.gate.controller[0]}/{self.gate.controller[1]})")
            self._pump(min(left, 0.2))

    def await_command(self) -> tuple[float, float] | None:
        """Lockstep: the command for the current step, or None if disarmed meanwhile."""
        self.awaited, self.arrived = self.newest_us, None
        start = self.clock.now()
        deadline, resend = start + self.cfg.lockstep_timeout, start + self.cfg.lockstep_resend
        while self.arrived is None and self.armed:
            now = self.clock.now()
            if now >= deadline:
                raise PeerLostError(f"lockstep: no rudder command for step t = {self.plant.t:.6f} s within "
                                    f"{self.cfg.lockstep_timeout:g} s; is the autopilot running?")
            if now >= resend:  # a lost datagram: say the state again rather than stall
                self._say_state_again()
                resend = now + self.cfg.lockstep_resend
            self._pump(min(deadline, resend) - now)
        return self.arrived

    def run_lockstep(self) -> None:
        while True:
            self.wait_until_armed()
            self._publish()
            while not self._done():
                alpha = self.await_command()
                if alpha is None:
                    break  # disarmed: hold time until armed again
                self.command = alpha
                self.plant.step(alpha)
                self._check_plant()
                self._publish()
            if self._done():
                self._linger()
                return

    def _linger(self) -> None:
        """After the last step: give the controller a moment to disarm, then stop. In lockstep
        the last state is said again every `lockstep_resend`, as any awaited state is: if it was
        lost, the controller would wait for it (and never reach its end) instead of disarming."""
        start = self.clock.now()
        deadline = start + min(self.cfg.lockstep_timeout, LINGER_S)
        resend = start + self.cfg.lockstep_resend if self.cfg.mode is Mode.LOCKSTEP else math.inf
        while self.armed and (now := self.clock.now()) < deadline:
            if now >= resend:
                self._say_state_again()
                resend = now + self.cfg.lockstep_resend
            self._pump(min(0.05, max(resend - now, 0.0)))

    def run_realtime(self) -> None:
        period = self.plant.params.dt / self.cfg.speed  # wall s a step
        start = self.clock.now()
        self._publish()
        while not self._done():
            due = start + (self.plant.k + 1) * period
            if (now := self.clock.now()) >= due:
                self._pump(0.0)  # late: still read what came meanwhile before judging the link
            while (now := self.clock.now()) < due:
                self._pump_by(due)
            if now - due > REANCHOR_BEHIND_S:
                start = self._reanchor(now, due, period)
            self._check_failsafe(self.clock.now())
            self.timing.started(now - due, self.armed and not self.failsafe)
            applied = self.command if self.armed and not self.failsafe else (0.0, 0.0)
            self.plant.step(applied)
            self._check_plant()
            self._publish()
        self._linger()

    def _check_plant(self) -> None:
        """After every step: a diverged plant is said (CRITICAL) and ends the run, before its state
        is published. The trace keeps the states up to the last one inside the envelope."""
        reason = self.plant.divergence()
        if reason is None:
            return
        self.diverged = reason
        self.publisher.say(m.MAV_SEVERITY_CRITICAL, f"plant diverged: {reason}")
        raise PlantDivergedError(f"the plant diverged at model time {self.plant.t:.4f} s "
                                 f"(step {self.plant.k}): {reason}; the run is stopped (the last command was "
                                 f"{self.command[0]:.4g}, {self.command[1]:.4g} rad)")

    def _reanchor(self, now: float, due: float, period: float) -> float:
        """A stall (the machine, a debugger, SIGSTOP): go on from now rather than race through
        the missed steps with stale commands. Returns the schedule's new start."""
        if not self.reanchors:
            log.warning("fell %.3f s behind real time; the clock restarts from now "
                        "(lower --speed if this repeats)", now - due)
        self.reanchors += 1
        return now - (self.plant.k + 1) * period

    def _check_failsafe(self, now: float) -> None:
        event = self.watch.update(now)
        if event is LinkEvent.LOST and self.armed:
            self.failsafe = True
            latency = now - self.watch.last_heard
            self.failsafe_latencies.append(latency)
            self.publisher.say(m.MAV_SEVERITY_CRITICAL, "failsafe: controller link lost, rudders neutral")
            log.info("failsafe after %.4f s of controller silence (timeout %g s, step %.4f s)",
                     latency, self.cfg.failsafe_timeout, self.plant.params.dt / self.cfg.speed)
        elif event is LinkEvent.REGAINED and self.failsafe:
            self.failsafe = False
            self.publisher.say(m.MAV_SEVERITY_NOTICE, "failsafe cleared: controller link regained")

    def run(self) -> None:
        log.info("vehicle %d/%d on %s; controller %d/%d; signing %s; booted %g s ago",
                 self.link.codec.system, self.link.codec.component, self.link.describe(),
                 *self.gate.controller, "on" if self.link.signing else "off", self.cfg.boot_time)
        if self.cfg.mode is Mode.LOCKSTEP:
            self.run_lockstep()
        else:
            self.run_realtime()

    # --- the record ------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        self.gate.collect_link_refusals(self.clock.now())
        data = self.trace.array()
        comm, counts = self.gate.sys_status_counts(len(self.failsafe_latencies))
        return {
            "steps": self.plant.k, "t_end_s": self.plant.t, "armed": self.armed,
            "boot_time_s": self.cfg.boot_time,
            "controller": f"{self.gate.controller[0]}/{self.gate.controller[1]}",
            "accepted": self.accepted,
            "refused": self.gate.summary(),
            "sys_status": {"errors_comm": comm, "errors_count": list(counts)},
            "failsafes": len(self.failsafe_latencies),
            "failsafe_latency_s": [round(x, 6) for x in self.failsafe_latencies],
            "failsafe_timeout_s": self.cfg.failsafe_timeout,
            "step_wall_s": self.plant.params.dt / self.cfg.speed,
            "clock_reanchors": self.reanchors,
            "diverged": self.diverged,
            "nonfinite_state_values": int(np.count_nonzero(~np.isfinite(data))),
            "link": self.link.stats,
            "timing": self.timing.summary(),
        }

    def write_summary(self, path: Path) -> None:
        write_json(path, self.summary())
