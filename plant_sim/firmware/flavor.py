"""How the simulated vehicle presents itself: the conventions of the autopilot it emulates, as data.

A Flavor says what HEARTBEAT tells (autopilot type, custom-mode encoding), which modes
exist (one holds the rudders neutral, one applies an offboard controller's rudder commands),
which actuator paths are obeyed, which telemetry goes out every step, what the failsafe
watches and what it does, what the parameters are called and how their values are encoded,
and which capability bits AUTOPILOT_VERSION sets (only what this vehicle implements).

Sources (the PX4-Autopilot and ArduPilot trees, read through the project's search tool):
- PX4 `src/modules/commander/px4_custom_mode.h`: custom_mode holds main_mode in bits 16-23
  and sub_mode in bits 24-31; MANUAL = 1, OFFBOARD = 6, STABILIZED = 7.
- PX4 offboard loss (`COM_OF_LOSS_T`, default 1 s; action `COM_OBL_RC_ACT`): it watches the
  offboard setpoints, not heartbeats, and the vehicle leaves OFFBOARD for good: a controller
  must ask for OFFBOARD again. PX4 removed SET_ACTUATOR_CONTROL_TARGET from its receiver
  (v1.14); actuators are set with MAV_CMD_DO_SET_ACTUATOR, params 1-6 in -1..1, NaN for an
  actuator left alone, param7 the index of the set (0: "Offboard Actuator Set 1-6").
- ArduSub `ArduSub/mode.h`: STABILIZE 0, ALT_HOLD 2, GUIDED 4, SURFACE 9, POSHOLD 16, MANUAL 19
  (custom_mode is the mode number). `ArduSub/failsafe.cpp` `failsafe_gcs_check`: GCS heartbeat
  loss after `FS_GCS_TIMEOUT` (default 5 s, ArduSub/config.h) from the GCS system id
  (`SYSID_MYGCS`, 255), only once a GCS has been heard, acted on once while armed;
  `FS_GCS_ENABLE` 0 off, 1 warn, 2 disarm (the default), 3 ALT_HOLD, 4 SURFACE.
  RC_CHANNELS_OVERRIDE is taken only from SYSID_MYGCS (GCS_Common.cpp
  handle_rc_channels_override), for RC_OVERRIDE_TIME (default 3 s).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink2

from link.wire import messages as m
from plant_sim.firmware.publisher import TelemetryKind


class FlavorName(enum.StrEnum):
    GENERIC = "generic"
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class ActuatorPath(enum.StrEnum):
    """The ways a rudder command may arrive."""

    TARGET = "target"  # SET_ACTUATOR_CONTROL_TARGET, normalized, stamped (lockstep needs the stamp)
    DO_SET_ACTUATOR = "do-set-actuator"  # COMMAND_LONG/INT 187, normalized params 1-6
    DO_SET_SERVO = "do-set-servo"  # COMMAND_LONG/INT 183, one servo, PWM
    RC_OVERRIDE = "rc-override"  # RC_CHANNELS_OVERRIDE, PWM per channel, from the GCS id only


class Watch(enum.StrEnum):
    """What a failsafe watches."""

    CONTROLLER = "controller"  # generic: the controller's heartbeats and obeyed commands
    SETPOINTS = "setpoints"  # PX4: the controller's rudder commands, in the offboard mode
    GCS_HEARTBEAT = "gcs-heartbeat"  # ArduSub: heartbeats from the GCS system id


class Action(enum.StrEnum):
    NEUTRAL = "neutral"  # rudders neutral until the link returns (generic)
    HOLD_MODE = "hold-mode"  # switch to the hold mode; the controller must ask for its mode again
    WARN = "warn"  # say so only
    DISARM = "disarm"


@dataclass(frozen=True, slots=True)
class Failsafe:
    watch: Watch
    action: Action
    timeout_param: str  # the parameter that holds its timeout (s)
    timeout: float  # s, the flavor's default


@dataclass(frozen=True, slots=True)
class Flavor:
    name: str
    autopilot: int  # HEARTBEAT.autopilot
    modes: MappingProxyType[str, int]  # name -> HEARTBEAT.custom_mode
    hold: str  # the mode at boot and after a failsafe: rudders neutral
    offboard: str  # the mode in which the controller's rudder commands are applied
    paths: frozenset[ActuatorPath]
    telemetry: TelemetryKind  # what goes out every step
    failsafe: Failsafe
    gcs_failsafe: Failsafe | None  # a second failsafe on the ground station's heartbeat
    names: MappingProxyType[str, str]  # the vehicle's setting -> this flavor's parameter name
    bytewise_params: bool  # PX4: an integer's bits in the float; else the integer's value as a float
    capabilities: int  # AUTOPILOT_VERSION: the bits of what this vehicle implements
    mode_flags: MappingProxyType[str, int] = field(default_factory=lambda: MappingProxyType({}))
    # base_mode's standard flags per mode (beyond CUSTOM_MODE_ENABLED and SAFETY_ARMED)

    def mode_name(self, custom_mode: int) -> str | None:
        for name, value in self.modes.items():
            if value == custom_mode:
                return name
        return None

    def base_mode(self, mode: str, armed: bool) -> int:
        """HEARTBEAT.base_mode: custom mode on, the mode's standard flags, armed."""
        armed_flag = m.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        return m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | self.mode_flags.get(mode, 0) | armed_flag


_MANUAL, _STAB, _GUIDED = (m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, m.MAV_MODE_FLAG_STABILIZE_ENABLED,
                            m.MAV_MODE_FLAG_GUIDED_ENABLED)
# What every flavor here implements: MAVLink 2, COMMAND_INT, the parameter protocol, the mission
# protocol with MISSION_ITEM_INT and its three plan types (no FTP); plus the parameter encoding
# and the actuator message the flavor takes.
_CAPS = mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | \
    mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT | \
    mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
_C_CAST = mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
_SET_ACTUATOR_TARGET = 1024  # MAV_PROTOCOL_CAPABILITY_SET_ACTUATOR_TARGET, now RESERVED3 in common.xml

PX4_MAIN_MODE_SHIFT = 16  # px4_custom_mode: main_mode is the third byte of custom_mode


def _px4_mode(main: int) -> int:
    return main << PX4_MAIN_MODE_SHIFT


# The vehicle's settings that are parameters, and each flavor's names for them. The names a
# flavor's autopilot has are used where it has one; the rest carry the prefix AUV_.
_COMMON_NAMES = {
    "rudder_limit": "AUV_RUD_LIMIT", "rudder_rate": "AUV_RUD_RATE",
    "telemetry_rate": "AUV_TEL_RATE", "controller_system": "AUV_CTRL_SYSID",
    "controller_component": "AUV_CTRL_COMPID",
}

GENERIC = Flavor(
    name="generic", autopilot=m.MAV_AUTOPILOT_GENERIC,
    modes=MappingProxyType({"OFFBOARD": 0, "HOLD": 1}), hold="HOLD", offboard="OFFBOARD",
    paths=frozenset({ActuatorPath.TARGET}), telemetry=TelemetryKind.ODOMETRY,
    failsafe=Failsafe(Watch.CONTROLLER, Action.NEUTRAL, "AUV_FS_TIMEOUT", 0.5), gcs_failsafe=None,
    names=MappingProxyType({**_COMMON_NAMES, "failsafe_timeout": "AUV_FS_TIMEOUT",
                            "gcs_system": "AUV_GCS_SYSID"}),
    bytewise_params=False, capabilities=_CAPS | _C_CAST | _SET_ACTUATOR_TARGET,
)

PX4 = Flavor(
    name="px4", autopilot=m.MAV_AUTOPILOT_PX4,
    modes=MappingProxyType({"MANUAL": _px4_mode(1), "STABILIZED": _px4_mode(7), "OFFBOARD": _px4_mode(6)}),
    hold="MANUAL", offboard="OFFBOARD",
    paths=frozenset({ActuatorPath.DO_SET_ACTUATOR}), telemetry=TelemetryKind.ODOMETRY,
    failsafe=Failsafe(Watch.SETPOINTS, Action.HOLD_MODE, "COM_OF_LOSS_T", 1.0),
    gcs_failsafe=Failsafe(Watch.GCS_HEARTBEAT, Action.WARN, "COM_DL_LOSS_T", 10.0),
    names=MappingProxyType({**_COMMON_NAMES, "failsafe_timeout": "COM_OF_LOSS_T",
                            "gcs_timeout": "COM_DL_LOSS_T", "gcs_system": "AUV_GCS_SYSID"}),
    bytewise_params=True, capabilities=_CAPS | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    # PX4's HEARTBEAT.hpp: MANUAL_INPUT with manual control, STABILIZE with attitude control,
    # AUTO|GUIDED|STABILIZE with auto control (OFFBOARD has neither manual nor auto control)
    mode_flags=MappingProxyType({"MANUAL": _MANUAL, "STABILIZED": _MANUAL | _STAB, "OFFBOARD": 0}),
)

ARDUPILOT = Flavor(
    name="ardupilot", autopilot=m.MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes=MappingProxyType({"STABILIZE": 0, "ALT_HOLD": 2, "GUIDED": 4, "SURFACE": 9, "POSHOLD": 16,
                            "MANUAL": 19}),
    hold="MANUAL", offboard="GUIDED",
    paths=frozenset({ActuatorPath.DO_SET_SERVO, ActuatorPath.RC_OVERRIDE}), telemetry=TelemetryKind.ARDUPILOT,
    failsafe=Failsafe(Watch.GCS_HEARTBEAT, Action.DISARM, "FS_GCS_TIMEOUT", 5.0), gcs_failsafe=None,
    names=MappingProxyType({**_COMMON_NAMES, "failsafe_timeout": "FS_GCS_TIMEOUT",
                            "gcs_system": "SYSID_MYGCS"}),
    bytewise_params=False, capabilities=_CAPS | _C_CAST,
    # ArduSub's GCS_MAVLink_Sub.cpp base_mode(): STABILIZE|MANUAL_INPUT always, GUIDED in the
    # guided modes
    mode_flags=MappingProxyType({name: _MANUAL | _STAB | (_GUIDED if name in ("GUIDED", "POSHOLD") else 0)
                                 for name in ("STABILIZE", "ALT_HOLD", "GUIDED", "SURFACE", "POSHOLD",
                                              "MANUAL")}),
)

FLAVORS: MappingProxyType[str, Flavor] = MappingProxyType({f.name: f for f in (GENERIC, PX4, ARDUPILOT)})
