"""Typed MAVLink messages in SI units (seconds, metres, radians), independent of the codec.

Only the messages this system speaks. Times are seconds since the sender's boot; the
codec converts to the wire's microseconds and milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

# MAVLink enum values used here (common.xml), named so the rest of the code reads plainly.
MAV_TYPE_GCS = 6
MAV_TYPE_SUBMARINE = 12
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_SET_SERVO = 183
MAV_CMD_DO_SET_ACTUATOR = 187
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_GET_HOME_POSITION = 410
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_REQUEST_PROTOCOL_VERSION = 519
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5  # a final ACK follows
MAV_PARAM_TYPE_UINT8, MAV_PARAM_TYPE_INT32, MAV_PARAM_TYPE_REAL32 = 1, 6, 9
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6


# The per-step messages (Odometry, Attitude, LocalPositionNed, ActuatorTarget) are named
# tuples, the others frozen dataclasses: both immutable and read by name, but a named tuple is
# built in 0.4 us where a frozen dataclass of ODOMETRY's 13 fields took 2.5 us, and each step
# builds two on each side. (A named tuple compares equal to any tuple of the same values, so
# compare messages of one type only.)


@dataclass(frozen=True, slots=True)
class Heartbeat:
    type: int
    autopilot: int
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = MAV_STATE_STANDBY

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)


class Odometry(NamedTuple):
    """ODOMETRY: pose in local NED, velocities and rates in the body frame (FRD)."""

    time_s: float
    x: float  # m, north
    y: float  # m, east
    z: float  # m, down
    yaw: float  # rad, clockwise from north
    u: float  # m/s, body forward, over ground
    v: float  # m/s, body right (sway), over ground
    w: float  # m/s, body down
    r: float  # rad/s, yaw rate
    roll: float = 0.0  # rad
    pitch: float = 0.0  # rad
    p: float = 0.0  # rad/s
    q: float = 0.0  # rad/s


class Attitude(NamedTuple):
    time_s: float
    roll: float  # rad
    pitch: float  # rad
    yaw: float  # rad
    rollspeed: float  # rad/s
    pitchspeed: float  # rad/s
    yawspeed: float  # rad/s


class LocalPositionNed(NamedTuple):
    time_s: float
    x: float  # m
    y: float  # m
    z: float  # m
    vx: float  # m/s, north
    vy: float  # m/s, east
    vz: float  # m/s, down


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float  # MSL
    relative_alt_m: float
    vx: float  # m/s, north
    vy: float  # m/s, east
    vz: float  # m/s, down
    heading: float  # rad, [0, 2 pi)


@dataclass(frozen=True, slots=True)
class SysStatus:
    """NaN battery fields are the spec's "unknown" (voltage UINT16_MAX, current and remaining -1)."""

    load_percent: float = 0.0
    voltage_v: float = math.nan
    current_a: float = math.nan
    remaining_percent: float = math.nan
    errors_comm: int = 0
    drop_rate_comm_percent: float = 0.0
    errors_count: tuple[int, int, int, int] = (0, 0, 0, 0)  # autopilot-specific; the vehicle's use:
    # (signing rejections, commands refused for authority, bad values refused, failsafes)
    sensors: tuple[int, int, int] = (0, 0, 0)  # onboard_control_sensors present, enabled, health


@dataclass(frozen=True, slots=True)
class SystemTime:
    unix_s: float  # s since the Unix epoch (0: unknown)
    time_s: float  # s since boot


@dataclass(frozen=True, slots=True)
class ExtendedSysState:
    landed_state: int  # MAV_LANDED_STATE
    vtol_state: int = 0  # MAV_VTOL_STATE_UNDEFINED: not a VTOL


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    """BATTERY_STATUS, one pack; NaN is the spec's "unknown" for current and remaining."""

    cells_v: tuple[float, ...]  # up to 10 cells
    current_a: float = math.nan
    remaining_percent: float = math.nan
    battery_id: int = 0
    function: int = 1  # MAV_BATTERY_FUNCTION_ALL
    type: int = 1  # MAV_BATTERY_TYPE_LIPO
    charge_state: int = 1  # MAV_BATTERY_CHARGE_STATE_OK

    @property
    def voltage_v(self) -> float:
        return sum(self.cells_v)


@dataclass(frozen=True, slots=True)
class VfrHud:
    airspeed: float  # m/s (a vehicle in water: speed through the water)
    groundspeed: float  # m/s
    heading_deg: int  # 0..359
    throttle_percent: int
    alt_m: float  # MSL
    climb: float  # m/s, up


@dataclass(frozen=True, slots=True)
class FileTransfer:
    """FILE_TRANSFER_PROTOCOL: the MAVLink FTP header and data (mavlink.io/en/services/ftp.html)."""

    seq: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int
    data: bytes
    target_system: int = 0
    target_component: int = 0
    target_network: int = 0


@dataclass(frozen=True, slots=True)
class ServoOutputRaw:
    time_s: float
    pwm_us: tuple[int, ...]  # 8 outputs, microseconds


@dataclass(frozen=True, slots=True)
class ActuatorOutputs:
    """ACTUATOR_OUTPUT_STATUS: actual normalized actuator positions (same scale as commands)."""

    time_s: float
    outputs: tuple[float, ...]


class ActuatorTarget(NamedTuple):
    """SET_ACTUATOR_CONTROL_TARGET: normalized controls, group 0; time echoes the state's."""

    time_s: float
    controls: tuple[float, ...]  # 8 values, nominally in [-1, 1]
    target_system: int = 1
    target_component: int = 1
    time_usec: int | None = None  # the exact wire stamp, kept for lockstep matching
    group: int = 0  # group_mlx; only group 0 (the rudders) is used


@dataclass(frozen=True, slots=True)
class CommandLong:
    command: int
    params: tuple[float, float, float, float, float, float, float]
    target_system: int = 1
    target_component: int = 1
    confirmation: int = 0


@dataclass(frozen=True, slots=True)
class CommandInt:
    """COMMAND_INT: params 1-4 as COMMAND_LONG's, x and y (int32, e.g. degE7) and z (float)."""

    command: int
    params: tuple[float, float, float, float]
    x: int = 0
    y: int = 0
    z: float = 0.0
    target_system: int = 1
    target_component: int = 1
    frame: int = 0

    def as_long(self) -> CommandLong:
        """The same command with COMMAND_LONG's seven params (x, y as floats, as the spec maps them)."""
        return CommandLong(self.command, (*self.params, float(self.x), float(self.y), self.z),
                           self.target_system, self.target_component)


@dataclass(frozen=True, slots=True)
class SetMode:
    """SET_MODE (deprecated for MAV_CMD_DO_SET_MODE, still sent by ground stations)."""

    target_system: int
    base_mode: int
    custom_mode: int


@dataclass(frozen=True, slots=True)
class RcOverride:
    """RC_CHANNELS_OVERRIDE: 18 channels, PWM us; 0 (or, for 9-18, UINT16_MAX) leaves one alone."""

    channels: tuple[int, ...]
    target_system: int = 1
    target_component: int = 1


@dataclass(frozen=True, slots=True)
class ParamValue:
    name: str
    value: float
    type: int
    count: int
    index: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    name: str
    value: float
    type: int
    target_system: int = 1
    target_component: int = 1


@dataclass(frozen=True, slots=True)
class ParamRequestRead:
    name: str
    index: int  # -1: by name
    target_system: int = 1
    target_component: int = 1


@dataclass(frozen=True, slots=True)
class ParamRequestList:
    target_system: int = 1
    target_component: int = 1


@dataclass(frozen=True, slots=True)
class AutopilotVersion:
    capabilities: int
    flight_sw_version: int
    uid: int
    vendor_id: int = 0
    product_id: int = 0


@dataclass(frozen=True, slots=True)
class HomePosition:
    time_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float  # MSL
    x: float  # m, local NED
    y: float
    z: float


@dataclass(frozen=True, slots=True)
class GpsRaw:
    """GPS_RAW_INT. eph, epv: dimensionless HDOP/VDOP (UINT16_MAX on the wire if unknown)."""

    time_s: float
    fix_type: int  # 3: 3D fix
    lat_deg: float
    lon_deg: float
    alt_m: float
    ground_speed: float  # m/s
    course: float  # rad, [0, 2 pi)
    satellites: int
    eph: float = 1.0
    epv: float = 1.0


@dataclass(frozen=True, slots=True)
class MissionRequestList:
    target_system: int = 1
    target_component: int = 1
    mission_type: int = 0


@dataclass(frozen=True, slots=True)
class MissionCount:
    count: int
    target_system: int = 0
    target_component: int = 0
    mission_type: int = 0


@dataclass(frozen=True, slots=True)
class MissionRequestInt:
    seq: int
    target_system: int = 0
    target_component: int = 0
    mission_type: int = 0


@dataclass(frozen=True, slots=True)
class MissionRequest(MissionRequestInt):
    """MISSION_REQUEST: the deprecated float form of the request, answered with MISSION_ITEM."""


@dataclass(frozen=True, slots=True)
class MissionItem:
    """MISSION_ITEM, the deprecated float form: x and y are latitude and longitude in degrees in
    the global frames, metres in the local ones (common.xml); older ground stations still send it."""

    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]  # param1-4
    x: float
    y: float
    z: float
    target_system: int = 0
    target_component: int = 0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = 0


@dataclass(frozen=True, slots=True)
class MissionItemInt:
    """MISSION_ITEM_INT: x and y are latitude and longitude in 1e-7 deg in the global frames,
    metres times 1e4 in the local ones (common.xml); z is metres."""

    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]  # param1-4
    x: int
    y: int
    z: float
    target_system: int = 0
    target_component: int = 0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = 0


@dataclass(frozen=True, slots=True)
class MissionAck:
    type: int  # MAV_MISSION_RESULT
    target_system: int = 0
    target_component: int = 0
    mission_type: int = 0


@dataclass(frozen=True, slots=True)
class MissionClearAll:
    target_system: int = 1
    target_component: int = 1
    mission_type: int = 0


@dataclass(frozen=True, slots=True)
class MissionSetCurrent:
    seq: int
    target_system: int = 1
    target_component: int = 1


@dataclass(frozen=True, slots=True)
class MissionCurrent:
    seq: int
    total: int = 0  # items in the mission (UINT16_MAX: none)
    mission_state: int = 0  # MISSION_STATE


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    seq: int


@dataclass(frozen=True, slots=True)
class Timesync:
    """TIMESYNC: tc1 0 is a request; the answer carries the responder's time (ns) and echoes ts1."""

    tc1: int
    ts1: int


@dataclass(frozen=True, slots=True)
class Ping:
    """PING (deprecated for TIMESYNC, still sent by MAVSDK): targets 0/0 is a request."""

    time_usec: int
    seq: int
    target_system: int = 0
    target_component: int = 0


@dataclass(frozen=True, slots=True)
class CommandAck:
    command: int
    result: int
    target_system: int = 0
    target_component: int = 0


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


Message = (
    Heartbeat | Odometry | Attitude | LocalPositionNed | GlobalPosition | SysStatus | ServoOutputRaw
    | ActuatorOutputs | ActuatorTarget | CommandLong | CommandAck | StatusText | CommandInt | SetMode
    | RcOverride | ParamValue | ParamSet | ParamRequestRead | ParamRequestList | AutopilotVersion
    | HomePosition | GpsRaw | MissionRequestList | MissionCount | MissionRequestInt | MissionItemInt
    | MissionAck | MissionClearAll | MissionSetCurrent | MissionCurrent | MissionItemReached | Timesync | Ping
    | SystemTime | ExtendedSysState | BatteryStatus | VfrHud | FileTransfer
)


class Received(NamedTuple):
    """A decoded message with its sender's ids and wire stamp (None where it has none)."""

    msg: Message
    system: int
    component: int
    time_usec: int | None = None


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a pure rotation about the down axis."""
    return (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))


def quaternion_to_euler(q: tuple[float, ...] | list[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a unit quaternion (w, x, y, z), aerospace ZYX."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


RUDDER_STERN, RUDDER_BOW = 0, 1
"""Channels of the rudders in SET_ACTUATOR_CONTROL_TARGET.controls and ACTUATOR_OUTPUT_STATUS."""


def to_normalized(alpha: float, full_scale: float) -> float:
    """Rudder angle (rad) to a normalized control: alpha = control * full_scale."""
    return alpha / full_scale


def from_normalized(control: float, full_scale: float) -> float | None:
    """Normalized control to rudder angle (rad): clip(control, -1, 1) * full_scale.

    None when the control is not finite: such a value is refused, never applied.
    """
    if not math.isfinite(control):
        return None
    return max(-1.0, min(1.0, control)) * full_scale


def to_pwm(control: float) -> int:
    """Normalized control to servo PWM, 1500 +/- 400 us, as SERVO_OUTPUT_RAW reports it."""
    return round(1500 + 400 * max(-1.0, min(1.0, control)))

