"""Mission items as ground stations write them, read from the two files users already have.

- A QGroundControl plan (`.plan`, JSON): `mission.items`, each a SimpleItem with `command`,
  `frame` and seven `params` (a null param is NaN, as QGC writes an unset yaw), and
  `mission.plannedHomePosition` [lat, lon, alt] (QGC's Plan File Format,
  docs.qgroundcontrol.com, qgc-dev-guide/file_formats/plan.html). A ComplexItem (a survey, a
  corridor) has no MAVLink form of its own and is refused with its index.
- A `QGC WPL 110` text file (what MAVProxy's `wp save` and Mission Planner write): one item a
  line, `INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 P5/X/LAT P6/Y/LON P7/Z/ALT AUTOCONTINUE`,
  tab-separated (mavlink.io, File Formats). Its item 0 is the home position, as ArduPilot's
  mission is (its seq 0 is home).

Both give the items in the MISSION_ITEM_INT sense (MAVLink common.xml): param5 and param6 are
latitude and longitude in degrees in the global frames, x and y in metres in the local ones.
What the items mean for a vehicle in the horizontal plane is the autopilot's business
(autopilot.guidance.mission); here only their form is checked.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from link.program.files import read_regular

MAX_ITEMS = 1000  # MISSION_COUNT is 16-bit, but a survey of a few hundred legs is the most we fly

# MAV_FRAME (common.xml): where an item's x, y, z are
FRAME_GLOBAL, FRAME_LOCAL_NED, FRAME_MISSION, FRAME_GLOBAL_RELATIVE_ALT = 0, 1, 2, 3
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT = 5, 6, 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
GLOBAL_FRAMES = frozenset((FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_INT,
                           FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT,
                           FRAME_GLOBAL_TERRAIN_ALT_INT))
POSITION_FRAMES = GLOBAL_FRAMES | {FRAME_LOCAL_NED, FRAME_MISSION}  # the frames an item may be in here



class MissionFileError(ValueError):
    """A mission file that cannot be read as one."""


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One item: its index in the file, MAV_CMD, MAV_FRAME and params 1-7 (MISSION_ITEM_INT's)."""

    seq: int
    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]

    @property
    def x(self) -> float:
        return self.params[4]

    @property
    def y(self) -> float:
        return self.params[5]

    @property
    def z(self) -> float:
        return self.params[6]


@dataclass(frozen=True, slots=True)
class Mission:
    """The items to fly, and the home (lat, lon deg, alt m) the file gives, if any."""

    items: tuple[MissionItem, ...]
    home: tuple[float, float, float] | None


def _params(raw: object, where: str) -> tuple[float, float, float, float, float, float, float]:
    if not isinstance(raw, list) or len(raw) != 7:
        raise MissionFileError(f"{where}: 7 params expected")
    out = []
    for k, p in enumerate(raw):
        if p is None:
            out.append(math.nan)  # QGC writes an unset param (a yaw left to the vehicle) as null
            continue
        if isinstance(p, bool) or not isinstance(p, int | float):
            raise MissionFileError(f"{where}: param{k + 1} {p!r} is not a number")
        if math.isinf(p):
            raise MissionFileError(f"{where}: param{k + 1} is infinite")
        out.append(float(p))
    return tuple(out)  # type: ignore[return-value]


def _integer(raw: object, where: str, what: str, high: int) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or not 0 <= raw <= high:
        raise MissionFileError(f"{where}: {what} {raw!r} is not an integer 0-{high}")
    return raw


def _home(raw: object) -> tuple[float, float, float]:
    numbers = isinstance(raw, list) and all(type(v) in (int, float) for v in raw)
    if not numbers or len(raw) != 3 or not all(math.isfinite(v) for v in raw):  # type: ignore[arg-type]
        raise MissionFileError("plannedHomePosition: [latitude, longitude, altitude] expected")
    lat, lon, alt = (float(v) for v in raw)
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise MissionFileError(f"plannedHomePosition: latitude {lat} or longitude {lon} out of range")
    return lat, lon, alt


def parse_plan(text: str) -> Mission:
    """A QGroundControl `.plan`: its mission's items and planned home."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise MissionFileError(f"not JSON: {e.msg} (line {e.lineno})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError('not a QGroundControl plan: "fileType": "Plan" expected')
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFileError("no mission.items")
    raw_items = mission["items"]
    if len(raw_items) > MAX_ITEMS:
        raise MissionFileError(f"{len(raw_items)} items, at most {MAX_ITEMS}")
    items = []
    for i, raw in enumerate(raw_items):
        where = f"item {i}"
        if not isinstance(raw, dict):
            raise MissionFileError(f"{where}: an object expected")
        if raw.get("type") != "SimpleItem":
            kind = raw.get("complexItemType", raw.get("type"))
            raise MissionFileError(f"{where}: a {kind} is not a MAVLink item; give its waypoints as "
                                   "simple items")
        items.append(MissionItem(i, _integer(raw.get("command"), where, "command", 65535),
                                 _integer(raw.get("frame"), where, "frame", 255),
                                 _params(raw.get("params"), where)))
    home = mission.get("plannedHomePosition")
    return Mission(tuple(items), None if home is None else _home(home))


def parse_wpl(text: str) -> Mission:
    """A `QGC WPL 110` file: item 0 is home (ArduPilot's), the rest are flown."""
    lines = [line.strip() for line in text.splitlines()]
    lines = [line for line in lines if line and not line.startswith("#")]
    if not lines or lines[0].split() != ["QGC", "WPL", "110"]:
        raise MissionFileError('not a waypoints file: a first line "QGC WPL 110" expected')
    if len(lines) - 1 > MAX_ITEMS + 1:
        raise MissionFileError(f"{len(lines) - 1} items, at most {MAX_ITEMS}")
    rows = []
    for n, line in enumerate(lines[1:], start=1):
        fields = line.split()  # tabs as the format says; spaces as some tools write
        where = f"line {n + 1}"
        if len(fields) != 12:
            raise MissionFileError(f"{where}: 12 fields expected, got {len(fields)}")
        try:
            index, _current, frame, command = (int(f) for f in fields[:4])
            params = [float(f) for f in fields[4:11]]
        except ValueError:
            raise MissionFileError(f"{where}: a field is not a number") from None
        if index != n - 1:
            raise MissionFileError(f"{where}: index {index}, expected {n - 1}")
        rows.append(MissionItem(index, _integer(command, where, "command", 65535),
                                _integer(frame, where, "frame", 255), _params(params, where)))
    if not rows:
        raise MissionFileError("no items")
    home_item, flown = rows[0], rows[1:]
    home = (home_item.x, home_item.y, home_item.z)
    if not all(math.isfinite(v) for v in home) or not (-90 <= home[0] <= 90 and -180 <= home[1] <= 180):
        raise MissionFileError(f"item 0 (home): latitude {home[0]} or longitude {home[1]} out of range")
    return Mission(tuple(flown), home)


def load(path: Path | str) -> Mission:
    """The mission in the file at `path`: a `.plan`, or a `QGC WPL 110` file otherwise."""
    text = read_regular(path, "mission file").decode("utf-8", errors="replace")
    try:
        return parse_plan(text) if str(path).endswith(".plan") else parse_wpl(text)
    except MissionFileError as e:
        raise MissionFileError(f"mission file {path}: {e}") from None
