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

The pieces: the Gate says who may command (plant_sim.firmware.gate), the Publisher says what the
vehicle tells the world (plant_sim.firmware.publisher), and this module decides when. Every wait and
deadline is read from the injected clock (link.program.clock), so tests drive it exactly.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from link.config.options import opt
from link.description.scale import NONDIMENSIONAL, Scale
from link.program.clock import WALL, Clock
from link.program.files import write_json
from link.program.process import PeerLostError
from link.wire import messages as m
from link.wire.endpoint import Endpoint
from link.wire.watch import LinkWatch, Periodic
from plant_sim.firmware.failsafe import Guard, Trip
from plant_sim.firmware.flavor import (
    FLAVORS,
    PX4_MAIN_MODE_SHIFT,
    Action,
    ActuatorPath,
    Flavor,
    FlavorName,
    Watch,
)
from plant_sim.firmware.gate import REFUSALS, Gate
from plant_sim.firmware.param_protocol import Param, ParamServer
from plant_sim.firmware.publisher import GCS_RATES_HZ, Publisher, TelemetryKind, Trace, odometry_of
from plant_sim.firmware.station import Station
from plant_sim.firmware.timing import StepTiming
from plant_sim.model.params import ParameterError
from plant_sim.model.plant import Plant

__all__ = ["REFUSALS", "Mode", "PlantDivergedError", "TelemetryKind", "Trace", "Vehicle", "VehicleConfig",
           "odometry_of", "rudders_from_controls"]

log = logging.getLogger(__name__)
REANCHOR_BEHIND_S = 0.25  # realtime: further behind the wall clock than this, stop catching up
FORCE_ARM_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (ArduPilot, PX4)
LINGER_S = 2.0  # wall s after the last step for the controller to disarm
# The window's edges are widened by this much: a controller on ArduPilot telemetry echoes the
# state's time_boot_ms (ms, rounded), which may lie up to 0.5 ms after the state's time_usec.
STAMP_SLACK_US = 1000
WAITING_STATE_S = 0.1  # lockstep, not armed: the state said again this often (wall s)
RC_OVERRIDE_TIME_S = 3.0  # ArduPilot's RC_OVERRIDE_TIME default (RC_Channels_VarInfo.h)
PWM_MIN, PWM_MAX = 800, 2200  # us: what a servo command may ask (ArduPilot's SERVOn_MIN/MAX range)
# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR_*): what the simulation emulates from its truth
# (gyro, accelerometer, compass, depth, a global fix, the rudders' outputs), present, enabled
# and healthy; PREARM_CHECK in health: nothing stops arming (MAVSDK's is_armable reads it).
SENSORS = 1 | 2 | 4 | 8 | 32 | 32768
MOTOR_OUTPUTS = 32768
PREARM_CHECK = 0x10000000
_PARAM_MESSAGES = (m.ParamRequestList, m.ParamRequestRead, m.ParamSet)
_ANSWERED = (m.Timesync, m.Ping, m.MissionRequestList)  # plant_sim.firmware.station.Station.answer


class PlantDivergedError(PeerLostError):
    """The plant left the physical envelope (plant_sim.model.plant.Plant.divergence): the run cannot go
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
    flavor: FlavorName = opt(FlavorName.GENERIC, "the autopilot the vehicle presents itself as "
                                                 "(plant_sim.firmware.flavor)")
    failsafe_timeout: float | None = opt(None, "silence before the flavor's failsafe (generic: controller "
                                               "0.5; px4: setpoints 1; ardupilot: GCS 5)", "wall s")
    gcs_timeout: float | None = opt(None, "px4: ground-station silence before its warning (10)", "wall s")
    gcs_system: int = opt(255, "system id of the ground station (arms, sets modes; ArduPilot's SYSID_MYGCS)")
    telemetry: TelemetryKind = opt(TelemetryKind.ODOMETRY, "the telemetry messages sent every step")
    telemetry_rate: float = opt(50.0, "rate of the secondary messages", "Hz of vehicle time")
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
        object.__setattr__(self, "flavor", FlavorName(self.flavor))  # a name from code, checked like a flag
        if not 1 <= self.gcs_system <= 255:
            raise ParameterError(f"gcs system id must be 1-255, got {self.gcs_system}")
        for name in ("speed", "lockstep_timeout", "lockstep_resend", "wait_timeout", "failsafe_timeout",
                     "gcs_timeout", "telemetry_rate", "report_interval"):
            value = getattr(self, name)
            if value is not None and (not math.isfinite(value) or value <= 0):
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
        if self.mode is Mode.LOCKSTEP and self.flavor != "generic":
            raise ParameterError(f"lockstep needs a stamped rudder command (SET_ACTUATOR_CONTROL_TARGET), "
                                 f"which --flavor {self.flavor} does not take; use --mode realtime")

    @property
    def the_flavor(self) -> Flavor:
        return FLAVORS[self.flavor]

    @property
    def the_telemetry(self) -> TelemetryKind:
        """What goes out every step: the flavor's, or for generic the --telemetry chosen."""
        return self.telemetry if self.flavor == "generic" else self.the_flavor.telemetry


def rudders_from_controls(controls: tuple[float, ...], full_scale: float) -> tuple[float, float] | None:
    """Normalized controls to rudder angles (rad), alpha = clip(c, -1, 1) full_scale.

    None when a control is not finite: such a command is refused, never applied.
    """
    alpha_s = m.from_normalized(controls[m.RUDDER_STERN], full_scale)
    alpha_b = m.from_normalized(controls[m.RUDDER_BOW], full_scale)
    if alpha_s is None or alpha_b is None:
        return None
    return (alpha_s, alpha_b)


@dataclass(slots=True)
class Servo:
    """A rudder's servo output as ArduPilot calibrates it (SERVOn_MIN, _TRIM, _MAX, _REVERSED):
    trim is neutral, min and max full scale either way."""

    min: int = 1100
    trim: int = 1500
    max: int = 1900
    reversed: bool = False

    def normalized(self, pwm: float) -> float:
        c = (pwm - self.trim) / ((self.max - self.trim) if pwm >= self.trim else (self.trim - self.min))
        return -c if self.reversed else c

    def problem(self, **change: float) -> str | None:
        low, trim, high = (change.get(k, getattr(self, k)) for k in ("min", "trim", "max"))
        if not PWM_MIN <= low < trim < high <= PWM_MAX:
            return f"{PWM_MIN} <= min < trim < max <= {PWM_MAX} us wanted, got {low:g}, {trim:g}, {high:g}"
        return None


class Vehicle:
    def __init__(self, cfg: VehicleConfig, plant: Plant, endpoint: Endpoint, clock: Clock = WALL,
                 gcs_links: tuple[Endpoint, ...] = (), scale: Scale = NONDIMENSIONAL) -> None:
        self.cfg, self.plant, self.link, self.clock = cfg, plant, endpoint, clock
        self.scale = scale  # model units <-> the wire's SI (link.description.scale.Scale)
        self.links = [endpoint, *gcs_links]  # the first is the controller's (offboard) link
        self.gcs_links = gcs_links
        self.flavor = flavor = cfg.the_flavor
        self.mode = flavor.offboard if flavor.name == "generic" else flavor.hold  # generic: as always
        self.full_scale = plant.params.rudders.full_scale
        self.publisher = Publisher(endpoint, telemetry=cfg.the_telemetry, depth=cfg.depth,
                                   datum=(cfg.datum_lat, cfg.datum_lon, cfg.datum_alt),
                                   secondary_every=self._every(cfg.telemetry_rate),
                                   full_scale=self.full_scale, boot_s=cfg.boot_time, scale=scale)
        for link in gcs_links:
            self.publisher.add_link(link, {msg: self._every(hz) for msg, hz in GCS_RATES_HZ.items()})
            endpoint.wake_with(link)  # type: ignore[arg-type]
        self.gate = Gate(endpoint, (cfg.controller_system, cfg.controller_component), self.publisher.say,
                         cfg.report_interval, cfg.gcs_system, self.links)
        self.armed = False
        self.was_armed = False
        self.command = (0.0, 0.0)  # rad, the last applied (zero-order hold)
        self.command_stamp = -1  # realtime: time_usec of the last applied command
        self.rc: tuple[tuple[float, float], float] | None = None  # RC override: rudders, wall time until
        self.rc_timeout = RC_OVERRIDE_TIME_S
        self.servos = (Servo(), Servo())  # stern (servo and RC channel 1), bow (2)
        self.awaited: int | None = None  # lockstep: the stamp whose command we wait for
        self.arrived: tuple[float, float] | None = None
        now = clock.now()
        fs = flavor.failsafe
        self.guard = Guard(fs, cfg.failsafe_timeout or fs.timeout, now)
        self.gcs_guard = None if flavor.gcs_failsafe is None else Guard(
            flavor.gcs_failsafe, cfg.gcs_timeout or flavor.gcs_failsafe.timeout, now)
        self.failsafe = False  # rudders neutral until the controller's link returns (generic)
        self.failsafe_latencies: list[float] = []  # wall s from the watched traffic's last word to action
        self.accepted_commands = 0  # from the controller (ints, not a Counter: this is per step)
        self.accepted_targets = 0
        self.report = Periodic(0.2)  # wall s between collections of the link's refusal counters
        self.waiting = Periodic(WAITING_STATE_S)
        self.reanchors = 0
        self.diverged: str | None = None  # why the plant was stopped, if it diverged
        self.timing = StepTiming(lockstep=cfg.mode is Mode.LOCKSTEP)
        # The command window's edges (time_usec): this run's first state, and its newest one
        # published (set by _publish, read for every command)
        self.boot_us = self.publisher.stamp_us(0.0)
        self.newest_us = self.publisher.stamp_us(plant.t)
        self.station = Station(flavor, self.publisher, endpoint.codec.system, self.wire_dt,
                               lambda: self.plant.state(accelerations=False), self._sys_status)
        self.params = ParamServer(vehicle_parameters(self), flavor.bytewise_params, self.publisher.say)
        self._commands = {
            m.MAV_CMD_COMPONENT_ARM_DISARM: self._on_arm, m.MAV_CMD_DO_SET_MODE: self._on_do_set_mode,
            m.MAV_CMD_DO_SET_ACTUATOR: self._on_set_actuator, m.MAV_CMD_DO_SET_SERVO: self._on_set_servo}

    @property
    def wire_dt(self) -> float:
        """s of vehicle time a step (the model's dt times L/U)."""
        return self.plant.params.dt * self.scale.time

    def _every(self, hz: float) -> int:
        """Steps between messages sent at `hz` of vehicle time."""
        return max(1, round(1.0 / (hz * self.wire_dt)))

    @property
    def telemetry_rate(self) -> float:
        return 1.0 / (self.publisher.secondary_every * self.wire_dt)

    def set_telemetry_rate(self, hz: float) -> None:
        every = self._every(hz)
        pub, out = self.publisher, self.publisher.outs[0]
        for msg, n in pub.controller_rates(every).items():
            if n != 1:
                pub.set_every(out, msg, n)
        pub.secondary_every = every

    @property
    def watch(self) -> LinkWatch:
        return self.guard.watch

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
    def handle(self, rx: m.Received, now: float, via: Endpoint | None = None) -> None:
        """One message; `via`: the link it came on (replies go back on it), None the controller's."""
        msg = rx.msg
        kind = type(msg)  # not isinstance with a union: this runs for every command
        if kind is m.ActuatorTarget:
            if self.gate.judge(rx, now) is None and self._on_target(msg, rx, now):
                self._fed(Watch.CONTROLLER, now)  # a refused command keeps no link alive
                self._fed(Watch.SETPOINTS, now)
        elif kind is m.Heartbeat:
            self._on_heartbeat(msg, rx, now)
        elif kind is m.CommandLong or kind is m.CommandInt:
            self._on_command(msg if kind is m.CommandLong else msg.as_long(), rx, now, via or self.link)
        elif kind is m.SetMode:
            self._on_set_mode(msg, rx, now, via or self.link)
        elif kind is m.RcOverride:
            self._on_rc_override(msg, rx, now)
        elif kind in _PARAM_MESSAGES and self.gate.addressed(rx):
            self.params.handle(msg, (via or self.link).send)
        elif kind in _ANSWERED and (kind is not m.MissionRequestList or self.gate.addressed(rx)):
            self.station.answer(msg, rx, via or self.link, self.cfg.boot_time + self.plant.t)

    def _fed(self, what: Watch, now: float) -> None:
        self.guard.feed(what, now)
        if self.gcs_guard is not None:
            self.gcs_guard.feed(what, now)

    def _on_heartbeat(self, msg: m.Heartbeat, rx: m.Received, now: float) -> None:
        if self.gate.from_controller(rx):
            self._fed(Watch.CONTROLLER, now)
        # a ground station's heartbeat: ArduPilot goes by SYSID_MYGCS, PX4 by MAV_TYPE_GCS
        if (self.gate.from_gcs(rx) if self.flavor.name != "px4" else msg.type == m.MAV_TYPE_GCS):
            self._fed(Watch.GCS_HEARTBEAT, now)

    def _on_command(self, cmd: m.CommandLong, rx: m.Received, now: float, via: Endpoint) -> None:
        """COMMAND_LONG (or COMMAND_INT as one): UNSUPPORTED for what this vehicle does not do,
        from anyone; DENIED only for a command it knows, refused for its sender or its values."""
        if not self.gate.addressed(rx):
            return
        handler = self._commands.get(cmd.command)
        if handler is not None:
            result = handler(cmd, rx, now)
        elif cmd.command in self.station.commands:
            result = self.station.commands[cmd.command](cmd, via)
        else:
            self.gate.refused["unsupported_command"] += 1
            result = m.MAV_RESULT_UNSUPPORTED
        self.publisher.ack(cmd.command, result, rx, via)
        self.station.after_ack()

    def _may_arm(self, rx: m.Received, now: float) -> bool:
        """Arming and modes: the controller or the ground station (as real autopilots allow)."""
        if self.gate.from_controller(rx) or self.gate.from_gcs(rx):
            return True
        self.gate.refuse("not_controller", now, rx)
        return False

    def _on_arm(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        if not self._may_arm(rx, now):
            return m.MAV_RESULT_DENIED
        p1, p2 = cmd.params[0], cmd.params[1]
        if p1 not in (0.0, 1.0) or not (p2 in (0.0, FORCE_ARM_MAGIC) or math.isnan(p2)):
            self.gate.refuse("bad_arm_params", now, rx)
            return m.MAV_RESULT_DENIED
        self.armed = p1 == 1.0
        self.was_armed |= self.armed
        if not self.armed:
            self.command, self.rc = (0.0, 0.0), None
        if self.gate.from_controller(rx):
            self.accepted_commands += 1
            self._fed(Watch.CONTROLLER, now)
        self.publisher.say(m.MAV_SEVERITY_INFO, "armed" if self.armed else "disarmed")
        return m.MAV_RESULT_ACCEPTED

    def _on_do_set_mode(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        """DO_SET_MODE: param1 base mode (CUSTOM_MODE_ENABLED), param2 the custom mode; PX4:
        param2 its main mode and param3 its sub mode (px4_custom_mode)."""
        base, main, sub = cmd.params[0], cmd.params[1], cmd.params[2]
        if not all(x == x and 0 <= x < 2**32 for x in (base, main)):
            self.gate.refuse("bad_command", now, rx)
            return m.MAV_RESULT_DENIED
        custom = int(main)
        if self.flavor.name == "px4":
            sub = 0 if sub != sub else sub  # MAVSDK sends NaN for an unused param
            custom = (int(main) << PX4_MAIN_MODE_SHIFT) | (int(sub) << (PX4_MAIN_MODE_SHIFT + 8))
        return self._set_mode(int(base), custom, rx, now)

    def _on_set_mode(self, msg: m.SetMode, rx: m.Received, now: float, via: Endpoint) -> None:
        """SET_MODE (deprecated, still sent by ground stations): no COMMAND_ACK (ArduPilot stopped
        sending one in 2020); the heartbeat tells the result."""
        if self.gate.addressed(rx, component=False):
            self._set_mode(msg.base_mode, msg.custom_mode, rx, now)

    def _set_mode(self, base: int, custom: int, rx: m.Received, now: float) -> int:
        if not self._may_arm(rx, now):
            return m.MAV_RESULT_DENIED
        name = self.flavor.mode_name(custom)
        if not base & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or name is None:
            self.gate.refuse("bad_mode", now, rx)
            return m.MAV_RESULT_DENIED
        needs_setpoints = self.guard.spec.watch is Watch.SETPOINTS
        if name == self.flavor.offboard and needs_setpoints and not self.guard.fresh(now):
            # PX4 takes OFFBOARD only while setpoints stream (docs: offboard mode, "proof of life")
            self.publisher.say(m.MAV_SEVERITY_WARNING, f"{name} refused: no setpoints yet")
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        if name != self.mode:
            self.mode = name
            self.guard.tripped = False
            self.publisher.say(m.MAV_SEVERITY_INFO, f"mode {name}")
        return m.MAV_RESULT_ACCEPTED

    def _rudder_command_refused(self, path: ActuatorPath, rx: m.Received, now: float) -> int | None:
        """A rudder COMMAND_LONG's authority: UNSUPPORTED if the flavor takes none by `path`,
        DENIED if not from the controller; None if it may be obeyed."""
        if path not in self.flavor.paths:
            self.gate.refused["unsupported_command"] += 1
            return m.MAV_RESULT_UNSUPPORTED
        if not self.gate.from_controller(rx):
            self.gate.refuse("not_controller", now, rx)
            return m.MAV_RESULT_DENIED
        return None

    def _on_set_actuator(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        """PX4: MAV_CMD_DO_SET_ACTUATOR, params 1-6 in -1..1 for actuator set 1-6 (param7 = 0, the
        only set PX4 handles); the rudders are actuators 1 (stern) and 2 (bow). A NaN releases
        the rudder (PX4 stores it: its output goes to its disarmed value, neutral here)."""
        refused = self._rudder_command_refused(ActuatorPath.DO_SET_ACTUATOR, rx, now)
        if refused is not None:
            return refused
        p = cmd.params
        if p[6] != 0.0 or any(math.isinf(x) for x in p[:6]):
            self.gate.refuse("bad_command", now, rx)
            return m.MAV_RESULT_DENIED
        self._fed(Watch.SETPOINTS, now)  # proof of life, in any mode
        alpha = tuple(0.0 if math.isnan(c) else m.from_normalized(c, self.full_scale) for c in p[:2])
        return self._apply_unstamped(alpha, (p[0], p[1]), now)  # type: ignore[arg-type]

    def _on_set_servo(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        """ArduPilot: MAV_CMD_DO_SET_SERVO, param1 the servo (1: stern rudder, 2: bow), param2 PWM;
        a rudder is a servo with no function assigned, which DO_SET_SERVO drives (SRV_Channel)."""
        refused = self._rudder_command_refused(ActuatorPath.DO_SET_SERVO, rx, now)
        if refused is not None:
            return refused
        servo, pwm = cmd.params[0], cmd.params[1]
        if servo not in (1.0, 2.0) or not PWM_MIN <= pwm <= PWM_MAX:
            self.gate.refuse("bad_command", now, rx)
            return m.MAV_RESULT_DENIED
        controls = [m.to_normalized(x, self.full_scale) for x in self.command]
        controls[int(servo) - 1] = self.servos[int(servo) - 1].normalized(pwm)
        alpha = tuple(m.from_normalized(c, self.full_scale) for c in controls)
        return self._apply_unstamped(alpha, tuple(controls), now)  # type: ignore[arg-type]

    def _on_rc_override(self, msg: m.RcOverride, rx: m.Received, now: float) -> None:
        """ArduPilot: RC_CHANNELS_OVERRIDE only from the GCS system id (others dropped silently,
        counted), as pilot input: it moves the rudders (channels 1 stern, 2 bow) in the hold
        (manual) mode while armed, for RC_OVERRIDE_TIME. 65535 leaves a channel alone, 0 releases it."""
        if ActuatorPath.RC_OVERRIDE not in self.flavor.paths or not self.gate.addressed(rx):
            return
        if not self.gate.from_gcs(rx):
            self.gate.refuse("not_gcs", now, rx)
            return
        self._fed(Watch.GCS_HEARTBEAT, now)  # ArduPilot counts an override as GCS contact
        held = self.rc[0] if self.rc is not None else (0.0, 0.0)
        alpha = list(held)
        for i, ch in enumerate(msg.channels[:2]):
            if ch == 0:
                alpha[i] = 0.0
            elif ch != 0xFFFF:
                if not PWM_MIN <= ch <= PWM_MAX:
                    self.gate.refuse("bad_command", now, rx)
                    return
                alpha[i] = m.from_normalized(self.servos[i].normalized(ch), self.full_scale) or 0.0
        self.rc = ((alpha[0], alpha[1]), now + self.rc_timeout)
        self.timing.obeyed_unstamped(now)
        self.accepted_targets += 1

    def _apply_unstamped(self, alpha: tuple[float, float], controls: tuple[float, float], now: float) -> int:
        """A rudder command without a stamp (a COMMAND_LONG): applied now if armed and in the
        offboard mode; else TEMPORARILY_REJECTED, and not kept (it was not carried out: entering
        the offboard mode waits for the next setpoint)."""
        if not self.armed:
            self.gate.refused["disarmed"] += 1
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        if self.mode != self.flavor.offboard:
            self.gate.refused["wrong_mode"] += 1
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        self.command = alpha
        self.timing.obeyed_unstamped(now)
        if any(c > 1.0 or c < -1.0 for c in controls):
            self.gate.refused["clamped"] += 1
        self.accepted_targets += 1
        return m.MAV_RESULT_ACCEPTED

    def in_window(self, stamp: int) -> bool:
        """Whether a command stamped `stamp` (time_usec) can answer a state this vehicle published:
        not before its boot (its run's first state), not after its newest state."""
        return self.boot_us - STAMP_SLACK_US <= stamp <= self.newest_us + STAMP_SLACK_US

    def _on_target(self, tgt: m.ActuatorTarget, rx: m.Received, now: float) -> bool:
        """True if the command was obeyed (applied, or taken as the awaited step's in lockstep)."""
        if ActuatorPath.TARGET not in self.flavor.paths:
            self.gate.refused["unsupported_message"] += 1  # PX4 dropped the message; ArduPilot never had it
            return False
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
        if self.mode != self.flavor.offboard:
            self.gate.refused["wrong_mode"] += 1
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
        for link in self.gcs_links:  # a ground station's link: its datagrams woke the wait too
            for rx in link.poll():
                self.handle(rx, now, link)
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
        self.publisher.housekeeping(now, heartbeat=self._heartbeat, status=self._sys_status)

    def _heartbeat(self) -> m.Heartbeat:
        status = m.MAV_STATE_CRITICAL if self.failsafe or self.guard.tripped else (
            m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY)
        f = self.flavor
        return m.Heartbeat(m.MAV_TYPE_SUBMARINE, f.autopilot, f.base_mode(self.mode, self.armed),
                           f.modes[self.mode], status)

    def _sys_status(self) -> m.SysStatus:
        """Refusals by slot, the percentage of frames lost, the sensors emulated (all healthy,
        the rudders' outputs not while a failsafe holds them; the pre-arm check passes), and the
        battery as the spec's "unknown": the simulation has none."""
        s = self.link.codec.stats
        total = s.decoded + s.lost
        comm, counts = self.gate.sys_status_counts(len(self.failsafe_latencies))
        health = SENSORS & ~(MOTOR_OUTPUTS if self.failsafe or self.guard.tripped else 0)
        return m.SysStatus(errors_comm=comm, drop_rate_comm_percent=100.0 * s.lost / total if total else 0.0,
                           errors_count=counts, sensors=(SENSORS, SENSORS, health | PREARM_CHECK))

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
            self._pump(min(left, WAITING_STATE_S))
            if not self.armed and self.cfg.mode is Mode.LOCKSTEP and self.waiting.due(self.clock.now()):
                # Waiting: the state every WAITING_STATE_S, so a controller sees where (and when)
                # we are, and that our time stands still (a lockstep vehicle waiting, not a slow
                # one: autopilot.runtime.preflight); a restarted vehicle shows its boot time going back.
                self._say_state_again()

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
        period = self.wire_dt / self.cfg.speed  # wall s a step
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
            applied = self._applied(now)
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

    def _applied(self, now: float) -> tuple[float, float]:
        """Realtime: the rudders this step. Disarmed or failsafe: neutral. The offboard mode: the
        controller's command. The hold mode: neutral, or an RC override (pilot input) in force."""
        if not self.armed or self.failsafe:
            return (0.0, 0.0)
        if self.mode == self.flavor.offboard:
            return self.command
        if self.mode == self.flavor.hold and self.rc is not None and now < self.rc[1]:
            return self.rc[0]
        return (0.0, 0.0)

    def _check_failsafe(self, now: float) -> None:
        trip = self.guard.check(now, self.armed, active=self._guarded())
        if trip is not None:
            self._on_trip(trip, self.guard, now)
        if self.gcs_guard is not None:
            trip = self.gcs_guard.check(now, self.armed, active=True)
            if trip is not None:
                self._on_trip(trip, self.gcs_guard, now)

    def _guarded(self) -> bool:
        """Whether the main failsafe applies now: PX4's offboard loss only in OFFBOARD."""
        return self.guard.spec.watch is not Watch.SETPOINTS or self.mode == self.flavor.offboard

    def _on_trip(self, trip: Trip, guard: Guard, now: float) -> None:
        what = {Watch.CONTROLLER: "controller link", Watch.SETPOINTS: "offboard setpoints",
                Watch.GCS_HEARTBEAT: "GCS heartbeat"}[guard.spec.watch]
        if trip.regained:
            self.failsafe = False
            self.publisher.say(m.MAV_SEVERITY_NOTICE, f"failsafe cleared: {what} regained")
            return
        self.failsafe_latencies.append(trip.silence)
        log.info("failsafe after %.4f s without %s (timeout %g s)", trip.silence, what, guard.timeout)
        if trip.action is Action.NEUTRAL:
            self.failsafe = True
            self.publisher.say(m.MAV_SEVERITY_CRITICAL, f"failsafe: {what} lost, rudders neutral")
        elif trip.action is Action.DISARM:
            self.armed, self.command, self.rc = False, (0.0, 0.0), None
            self.publisher.say(m.MAV_SEVERITY_CRITICAL, f"failsafe: {what} lost, disarmed")
        elif trip.action is Action.WARN:
            self.publisher.say(m.MAV_SEVERITY_WARNING, f"failsafe: {what} lost")
        else:
            mode = self.flavor.hold if trip.action is Action.HOLD_MODE else str(trip.action)
            self.mode = mode
            self.publisher.say(m.MAV_SEVERITY_CRITICAL, f"failsafe: {what} lost, mode {mode}")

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
            "failsafe_timeout_s": self.guard.timeout,
            "flavor": self.flavor.name, "mode": self.mode,
            "params_refused": self.params.refused,
            "step_wall_s": self.wire_dt / self.cfg.speed,
            "clock_reanchors": self.reanchors,
            "diverged": self.diverged,
            "nonfinite_state_values": int(np.count_nonzero(~np.isfinite(data))),
            "link": self.link.stats,
            "timing": self.timing.summary(),
        }

    def write_summary(self, path: Path) -> None:
        write_json(path, self.summary())


def vehicle_parameters(v: Vehicle) -> list[Param]:
    """The running vehicle's settings a ground station may read and set, under the flavor's names."""
    names, real, integer = v.flavor.names, m.MAV_PARAM_TYPE_REAL32, m.MAV_PARAM_TYPE_INT32
    rudders = v.plant.rudders

    def set_rudders(**change: float | None) -> None:
        rudders.cfg = dataclasses.replace(rudders.cfg, **change)

    def set_controller(system: float | None = None, component: float | None = None) -> None:
        s, c = v.gate.controller
        v.gate.controller = (int(system) if system is not None else s,
                             int(component) if component is not None else c)

    params = [
        Param(names["failsafe_timeout"], real, 0.1, 120.0, lambda: v.guard.timeout,
              lambda x: setattr(v.guard, "timeout", x), "s before the failsafe"),
        Param(names["gcs_system"], integer, 1, 255, lambda: v.gate.gcs_system,
              lambda x: setattr(v.gate, "gcs_system", int(x)), "the ground station's system id"),
        Param(names["controller_system"], integer, 1, 255, lambda: v.gate.controller[0],
              lambda x: set_controller(system=x), "the controller's system id"),
        Param(names["controller_component"], integer, 0, 255, lambda: v.gate.controller[1],
              lambda x: set_controller(component=x), "the controller's component id"),
        Param(names["telemetry_rate"], real, 0.1, 1000.0, lambda: v.telemetry_rate,
              v.set_telemetry_rate, "Hz of model time, the controller link's secondary messages"),
        Param(names["rudder_limit"], real, 0.0, v.full_scale, lambda: rudders.cfg.limit or 0.0,
              lambda x: set_rudders(limit=x or None), "rad, 0: none"),
        Param(names["rudder_rate"], real, 0.0, 1000.0, lambda: rudders.cfg.rate_limit or 0.0,
              lambda x: set_rudders(rate_limit=x or None), "rad/s, 0: none"),
    ]
    if v.gcs_guard is not None:
        g = v.gcs_guard
        params.append(Param(names["gcs_timeout"], real, 1.0, 300.0, lambda: g.timeout,
                            lambda x: setattr(g, "timeout", x), "s before the GCS-loss warning"))
    if v.flavor.name == "ardupilot":
        params.append(Param("FS_GCS_ENABLE", integer, 0, 4, lambda: FS_GCS_ENABLE.index(v.guard.action),
                            lambda x: setattr(v.guard, "action", FS_GCS_ENABLE[int(x)]),
                            "0 off, 1 warn, 2 disarm, 3 ALT_HOLD, 4 SURFACE"))
        params.append(Param("RC_OVERRIDE_TIME", real, 0.0, 120.0, lambda: v.rc_timeout,
                            lambda x: setattr(v, "rc_timeout", x), "s an RC override holds"))
        params += servo_parameters(v)
    return params


# ArduSub's FS_GCS_ENABLE values (ArduSub/Parameters.cpp): what the GCS failsafe does
FS_GCS_ENABLE: tuple[Action | str | None, ...] = (None, Action.WARN, Action.DISARM, "ALT_HOLD", "SURFACE")


def servo_parameters(v: Vehicle) -> list[Param]:
    """ArduPilot's SERVOn_MIN/_TRIM/_MAX/_REVERSED for the rudders' servos 1 (stern) and 2 (bow);
    a set that breaks min < trim < max is refused."""
    out = []
    for n, servo in enumerate(v.servos, start=1):
        for key in ("min", "trim", "max"):
            out.append(Param(f"SERVO{n}_{key.upper()}", m.MAV_PARAM_TYPE_INT32, PWM_MIN, PWM_MAX,
                             lambda s=servo, k=key: getattr(s, k),
                             lambda x, s=servo, k=key: setattr(s, k, int(x)), "us",
                             lambda x, s=servo, k=key: s.problem(**{k: x})))
        out.append(Param(f"SERVO{n}_REVERSED", m.MAV_PARAM_TYPE_INT32, 0, 1,
                         lambda s=servo: float(s.reversed),
                         lambda x, s=servo: setattr(s, "reversed", bool(x)), "0 or 1"))
    return out
