"""The vehicle's commands: COMMAND_LONG (and COMMAND_INT as one) dispatched by number, arming and
disarming (MAV_CMD_COMPONENT_ARM_DISARM), and the modes (MAV_CMD_DO_SET_MODE, SET_MODE).

The rudder commands among them are the rudder paths' (plant_sim.firmware.rudder_paths), the ground
station's requests the Station's (plant_sim.firmware.station). Arming and modes are taken from the
controller or the ground station, as real autopilots allow; every COMMAND_LONG addressed to the
vehicle is acknowledged: UNSUPPORTED for what it does not do, from anyone; DENIED only for a
command it knows, refused for its sender or its values.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from link.wire import messages as m
from link.wire.endpoint import Endpoint
from link.wire.sanity import whole
from plant_sim.firmware.failsafe import Failsafes
from plant_sim.firmware.flavor import PX4_MAIN_MODE_SHIFT, Flavor, Watch
from plant_sim.firmware.gate import Gate
from plant_sim.firmware.mission_server import MAV_CMD_DO_SET_MISSION_CURRENT, MissionServer
from plant_sim.firmware.publisher import Publisher
from plant_sim.firmware.rudder_paths import RudderPaths
from plant_sim.firmware.station import Station
from plant_sim.firmware.vehicle_state import VehicleState

FORCE_ARM_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (ArduPilot, PX4)
Handler = Callable[[m.CommandLong, m.Received, float], int]


class Commands:
    def __init__(self, flavor: Flavor, state: VehicleState, gate: Gate, publisher: Publisher,
                 station: Station, failsafes: Failsafes, rudder_paths: RudderPaths,
                 missions: MissionServer) -> None:
        self.flavor, self.state, self.gate, self.publisher = flavor, state, gate, publisher
        self.station, self.failsafes, self.missions = station, failsafes, missions
        self.accepted = 0  # from the controller
        self.handlers: dict[int, Handler] = {
            m.MAV_CMD_COMPONENT_ARM_DISARM: self._on_arm, m.MAV_CMD_DO_SET_MODE: self._on_do_set_mode,
            m.MAV_CMD_DO_SET_ACTUATOR: rudder_paths.on_set_actuator,
            m.MAV_CMD_DO_SET_SERVO: rudder_paths.on_set_servo,
            MAV_CMD_DO_SET_MISSION_CURRENT: self._on_set_mission_current}

    def on_command(self, cmd: m.CommandLong, rx: m.Received, now: float, via: Endpoint) -> None:
        """COMMAND_LONG (or COMMAND_INT as one), answered on `via`, the link it came on."""
        if not self.gate.addressed(rx):
            return
        handler = self.handlers.get(cmd.command)
        if handler is not None:
            result = handler(cmd, rx, now)
        elif cmd.command in self.station.commands:
            result = self._station_command(cmd, rx, now, via)
        else:
            self.gate.refused["unsupported_command"] += 1
            result = m.MAV_RESULT_UNSUPPORTED
        self.publisher.ack(cmd.command, result, rx, via)
        self.station.after_ack()

    def _station_command(self, cmd: m.CommandLong, rx: m.Received, now: float, via: Endpoint) -> int:
        """A ground station's request (the Station's). The controller's link streams what the
        controller steers by: its rates are the controller's to change, or the state it needs
        could be stopped by anyone (ArduPilot's SYSID_ENFORCE, applied to the rates); and the
        steering ground station's, while the vehicle it armed is armed (an RC-override pilot on
        that link, which real ArduPilot lets set its link's rates as any GCS may)."""
        if (cmd.command == m.MAV_CMD_SET_MESSAGE_INTERVAL and via is self.publisher.link
                and not self.gate.from_controller(rx) and not self._steering(rx)):
            self.gate.refuse("interval_not_controller", now, rx)
            return m.MAV_RESULT_DENIED
        return self.station.commands[cmd.command](cmd, via)

    def _steering(self, rx: m.Received) -> bool:
        """`rx` from the ground station that armed the vehicle, still armed (it steers it)."""
        s = self.state
        return s.armed and self.gate.from_gcs(rx) and (rx.system, rx.component) == s.armed_by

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
        s = self.state
        # Released by the one that armed it (the controller, or an RC-override pilot's GCS id): a
        # disarm by anyone else, or a failsafe's, leaves it to be armed again; an arm of an armed
        # vehicle (accepted, as autopilots do) does not change who armed it.
        sender, was_armed = (rx.system, rx.component), s.armed
        s.armed = p1 == 1.0
        if not s.armed:
            s.command, s.rc = (0.0, 0.0), None
        if s.armed and not was_armed:
            s.armed_by = sender
        s.released = not s.armed and sender == s.armed_by
        if self.gate.from_controller(rx):
            self.accepted += 1
            self.failsafes.feed(Watch.CONTROLLER, now)
        self.publisher.say(m.MAV_SEVERITY_INFO, "armed" if s.armed else "disarmed")
        return m.MAV_RESULT_ACCEPTED

    def _on_set_mission_current(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        """MAV_CMD_DO_SET_MISSION_CURRENT: param1 the item (a download's numbering), from the
        controller or a ground station; DENIED for an item the mission does not have."""
        if not self._may_arm(rx, now):
            return m.MAV_RESULT_DENIED
        seq = whole(cmd.params[0], 0, 65536)
        if seq is None or not self.missions.set_current(seq):
            self.gate.refuse("bad_command", now, rx)
            return m.MAV_RESULT_DENIED
        return m.MAV_RESULT_ACCEPTED

    def _on_do_set_mode(self, cmd: m.CommandLong, rx: m.Received, now: float) -> int:
        """DO_SET_MODE: param1 base mode (CUSTOM_MODE_ENABLED), param2 the custom mode; PX4:
        param2 its main mode and param3 its sub mode (px4_custom_mode)."""
        px4 = self.flavor.name == "px4"
        sub = 0.0 if px4 and math.isnan(cmd.params[2]) else cmd.params[2]  # MAVSDK: NaN when unused
        # px4_custom_mode: main and sub mode are a byte each, in bits 16-23 and 24-31
        top = 256 if px4 else 2**32
        base, main = whole(cmd.params[0], 0, 256), whole(cmd.params[1], 0, top)
        sub_mode = whole(sub, 0, 256) if px4 else 0
        if base is None or main is None or sub_mode is None:
            self.gate.refuse("bad_command", now, rx)
            return m.MAV_RESULT_DENIED
        custom = (main << PX4_MAIN_MODE_SHIFT) | (sub_mode << (PX4_MAIN_MODE_SHIFT + 8)) if px4 else main
        return self._set_mode(base, custom, rx, now)

    def on_set_mode(self, msg: m.SetMode, rx: m.Received, now: float) -> None:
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
        guard = self.failsafes.guard
        needs_setpoints = guard.spec.watch is Watch.SETPOINTS
        if name == self.flavor.offboard and needs_setpoints and not guard.fresh(now):
            # PX4 takes OFFBOARD only while setpoints stream (docs: offboard mode, "proof of life")
            self.publisher.say(m.MAV_SEVERITY_WARNING, f"{name} refused: no setpoints yet")
            return m.MAV_RESULT_TEMPORARILY_REJECTED
        if name != self.state.mode:
            self.state.mode = name
            guard.tripped = False
            self.publisher.say(m.MAV_SEVERITY_INFO, f"mode {name}")
        return m.MAV_RESULT_ACCEPTED
