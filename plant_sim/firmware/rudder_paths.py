"""The four ways a rudder command reaches the vehicle, each taken only where the flavor takes it
(plant_sim.firmware.flavor.ActuatorPath), and the servo calibration the PWM ones go through.

- SET_ACTUATOR_CONTROL_TARGET (generic): normalized and stamped. Obeyed only if its stamp
  (time_usec) lies in the vehicle's window: not before its boot, and not ahead of the newest
  state it has published (a controller answers states; it cannot answer one not yet sent). In
  lockstep it answers the awaited step; in real time the newest stamp wins.
- MAV_CMD_DO_SET_ACTUATOR (PX4) and MAV_CMD_DO_SET_SERVO (ArduPilot, PWM through Servo): no
  stamp, applied at once in the offboard mode.
- RC_CHANNELS_OVERRIDE (ArduPilot): pilot input from the ground station, held for
  RC_OVERRIDE_TIME in the hold mode.

Only what is obeyed feeds a watchdog (plant_sim.firmware.failsafe); the rest is counted by the Gate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from link.wire import messages as m
from plant_sim.firmware.flavor import ActuatorPath, Flavor, Watch
from plant_sim.firmware.gate import Gate
from plant_sim.firmware.timing import StepTiming
from plant_sim.firmware.vehicle_state import VehicleState

# The window's edges are widened by this much: a controller on ArduPilot telemetry echoes the
# state's time_boot_ms (ms, rounded), which may lie up to 0.5 ms after the state's time_usec.
STAMP_SLACK_US = 1000
RC_OVERRIDE_TIME_S = 3.0  # ArduPilot's RC_OVERRIDE_TIME default (RC_Channels_VarInfo.h)
PWM_MIN, PWM_MAX = 800, 2200  # us: what a servo command may ask (ArduPilot's SERVOn_MIN/MAX range)
Feed = Callable[[Watch, float], None]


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


class RudderPaths:
    """The rudder commands' handlers: each checks its path's authority and values, then applies
    the command to the shared VehicleState (or, in lockstep, hands it to the stepper)."""

    def __init__(self, flavor: Flavor, state: VehicleState, gate: Gate, timing: StepTiming, feed: Feed,
                 full_scale: float, boot_us: int, lockstep: bool) -> None:
        self.flavor, self.state, self.gate, self.timing, self.feed = flavor, state, gate, timing, feed
        self.full_scale = full_scale
        self.boot_us = boot_us  # the command window's lower edge: this run's first state (time_usec)
        self.lockstep = lockstep
        self.command_stamp = -1  # realtime: time_usec of the last applied command
        self.rc_timeout = RC_OVERRIDE_TIME_S
        self.servos = (Servo(), Servo())  # stern (servo and RC channel 1), bow (2)
        self.accepted = 0  # commands obeyed (an int, not a Counter: this is per step)

    def in_window(self, stamp: int) -> bool:
        """Whether a command stamped `stamp` (time_usec) can answer a state this vehicle published:
        not before its boot (its run's first state), not after its newest state."""
        return self.boot_us - STAMP_SLACK_US <= stamp <= self.state.newest_us + STAMP_SLACK_US

    def on_target(self, tgt: m.ActuatorTarget, rx: m.Received, now: float) -> bool:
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
        s = self.state
        if not s.armed:
            self.gate.refused["disarmed"] += 1
            return False
        if s.mode != self.flavor.offboard:
            self.gate.refused["wrong_mode"] += 1
            return False
        if self.lockstep:
            if stamp != s.awaited:
                return False  # an earlier step's answer, come again (a resent state): ignored
            s.arrived = alpha
            self.timing.obeyed(stamp, now)
        elif stamp < self.command_stamp:
            self.gate.refused["stale"] += 1  # overtaken on the way (reordering)
            return False
        else:
            s.command, self.command_stamp = alpha, stamp
            self.timing.obeyed(stamp, now)
        c_s, c_b = tgt.controls[m.RUDDER_STERN], tgt.controls[m.RUDDER_BOW]
        if c_s > 1.0 or c_s < -1.0 or c_b > 1.0 or c_b < -1.0:
            self.gate.refused["clamped"] += 1  # applied, clamped to full scale
        self.accepted += 1
        return True

    def _command_refused(self, path: ActuatorPath, rx: m.Received, now: float) -> int | None:
        """A rudder COMMAND_LONG's authority: UNSUPPORTED if the flavor takes none by `path`,
        DENIED if not from the controller; None if it may be obeyed."""
        if path not in self.flavor.paths:
            self.gate.refused["unsupported_command"] += 1
            return m.MAV_RESULT_UNSUPPORTED
        if not self.gate.from_controller(rx):
            self.gate.refuse("not_controller", now, rx)
            return m.MAV_RESULT_DENIED
        return None

    def on_set_actuator(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        """PX4: MAV_CMD_DO_SET_ACTUATOR, params 1-6 in -1..1 for actuator set 1-6 (param7 = 0, the
        only set PX4 handles); the rudders are actuators 1 (stern) and 2 (bow). A NaN releases
        the rudder (PX4 stores it: its output goes to its disarmed value, neutral here)."""
        refused = self._command_refused(ActuatorPath.DO_SET_ACTUATOR, rx, now)
        if refused is not None:
            return refused
        p = cmd.params
        if p[6] != 0.0 or any(math.isinf(x) for x in p[:6]):
            self.gate.refuse("bad_command", now, rx)
            return m.MAV_RESULT_DENIED
        self.feed(Watch.SETPOINTS, now)  # proof of life, in any mode
        alpha = tuple(0.0 if math.isnan(c) else m.from_normalized(c, self.full_scale) for c in p[:2])
        return self._apply_unstamped(alpha, (p[0], p[1]), now)  # type: ignore[arg-type]

    def on_set_servo(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        """ArduPilot: MAV_CMD_DO_SET_SERVO, param1 the servo (1: stern rudder, 2: bow), param2 PWM;
        a rudder is a servo with no function assigned, which DO_SET_SERVO drives (SRV_Channel)."""
        refused = self._command_refused(ActuatorPath.DO_SET_SERVO, rx, now)
        if refused is not None:
            return refused
        servo, pwm = cmd.params[0], cmd.params[1]
        if servo not in (1.0, 2.0) or not PWM_MIN <= pwm <= PWM_MAX:
            self.gate.refuse("bad_command", now, rx)
            return m.MAV_RESULT_DENIED
        controls = [m.to_normalized(x, self.full_scale) for x in self.state.command]
        controls[int(servo) - 1] = self.servos[int(servo) - 1].normalized(pwm)
        alpha = tuple(m.from_normalized(c, self.full_scale) for c in controls)
        return self._apply_unstamped(alpha, tuple(controls), now)  # type: ignore[arg-type]

    def on_rc_override(self, msg: m.RcOverride, rx: m.Received, now: float) -> None:
        """ArduPilot: RC_CHANNELS_OVERRIDE only from the GCS system id (others dropped silently,
        counted), as pilot input: it moves the rudders (channels 1 stern, 2 bow) in the hold
        (manual) mode while armed, for RC_OVERRIDE_TIME. 65535 leaves a channel alone, 0 releases it."""
        if ActuatorPath.RC_OVERRIDE not in self.flavor.paths or not self.gate.addressed(rx):
            return
        if not self.gate.from_gcs(rx):
            self.gate.refuse("not_gcs", now, rx)
            return
        self.feed(Watch.GCS_HEARTBEAT, now)  # ArduPilot counts an override as GCS contact
        s = self.state
        held = s.rc[0] if s.rc is not None else (0.0, 0.0)
        alpha = list(held)
        for i, ch in enumerate(msg.channels[:2]):
            if ch == 0:
                alpha[i] = 0.0
            elif ch != 0xFFFF:
                if not PWM_MIN <= ch <= PWM_MAX:
                    self.gate.refuse("bad_command", now, rx)
                    return
                alpha[i] = m.from_normalized(self.servos[i].normalized(ch), self.full_scale) or 0.0
        s.rc = ((alpha[0], alpha[1]), now + self.rc_timeout)
        self.timing.obeyed_unstamped(now)
        self.accepted += 1

    def _apply_unstamped(self, alpha: tuple[float, float], controls: tuple[float, float], now: float) -> int:
        """A rudder command without a stamp (a COMMAND_LONG): applied now if armed and in the
        offboard mode; else TEMPORARILY_REJECTED, and not kept (it was not carried out: entering
        the offboard mode waits for the next setpoint)."""
        if not self.state.armed:
            self.gate.refused["disarmed"] += 1
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        if self.state.mode != self.flavor.offboard:
            self.gate.refused["wrong_mode"] += 1
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        self.state.command = alpha
        self.timing.obeyed_unstamped(now)
        if any(c > 1.0 or c < -1.0 for c in controls):
            self.gate.refused["clamped"] += 1
        self.accepted += 1
        return m.MAV_RESULT_ACCEPTED
