"""A mission's items as a route in the local frame (issue 23): what each item means for a vehicle
in the horizontal plane at a speed it holds.

- MAV_CMD_NAV_WAYPOINT: a waypoint; param2 is its acceptance radius (m), the default where 0.
  A hold time (param1 > 0) is refused: the vehicle cannot stop.
- MAV_CMD_NAV_RETURN_TO_LAUNCH: the route's last leg goes back to home; nothing may follow it.
- MAV_CMD_NAV_LOITER_UNLIM: a hold about its position until the run ends (--duration), param3
  its radius (m; positive clockwise, negative counter-clockwise, 0 the least), flown as a
  regular polygon of HOLD_SIDES legs whose turns the navigator plans as any others, entered at
  the vertex nearest the waypoint before it; nothing may follow it. The radius is at least
  the `hold` given (the config's HOLD_RADIUS_L), so that each side is long enough to turn onto
  and off (a vehicle at a speed it holds cannot hover on a point).
- MAV_CMD_DO_CHANGE_SPEED is refused: the model holds its speed (the paper's u = U).
- Anything else is refused before arming, in one line naming the item, its index and why.

The route begins at home (the local origin) and goes through the items in turn. Global items
(latitude, longitude) are mapped to north and east about `mission.home` by pymap3d's
geodetic2ned on WGS84: the file's home (the plan's plannedHomePosition, a waypoints file's item
0) for the checks before arming, the vehicle's HOME_POSITION once it is found; local
ones (MAV_FRAME_LOCAL_NED) are north and east in metres already. Altitude and depth are the
vertical plane's, which the model does not have: they are ignored, with a warning.
"""

from __future__ import annotations

import logging
import math

from autopilot.guidance.route import MAX_METRES, Route, RouteError, Waypoint
from link.description import mission_files as mf

log = logging.getLogger(__name__)

NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED = 16, 17, 20, 178
_REASONS = {DO_CHANGE_SPEED: "the vehicle holds its speed (the model's u = U)"}
HOLD_SIDES = 6  # a hold's polygon: turns of 60 degrees
_ENDS = {NAV_RETURN_TO_LAUNCH: "the return to launch", NAV_LOITER_UNLIM: "the hold"}


def command_name(command: int) -> str:
    """MAV_CMD's name for `command` (pymavlink's common dialect), or its number."""
    from pymavlink.dialects.v20 import common

    entry = common.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD {command}"


def to_route(mission: mf.Mission, radius: float, hold: float = 5.0) -> Route:
    """The route (metres) that flies `mission`; `radius` (m) where an item gives none, `hold`
    (m) the least radius of a hold."""
    home = Waypoint(0.0, 0.0, radius)
    points, of_point, high = [home], [0], False
    loop_from = None
    for k, item in enumerate(mission.items):
        where = f"item {item.seq} ({command_name(item.command)})"
        if k > 0 and mission.items[k - 1].command in _ENDS:
            before = mission.items[k - 1]
            raise RouteError(f"item {item.seq} comes after {_ENDS[before.command]} at item {before.seq}, "
                             "and would never be flown")
        if item.command == NAV_RETURN_TO_LAUNCH:
            points.append(home)
            of_point.append(k)
            continue
        if item.command not in (NAV_WAYPOINT, NAV_LOITER_UNLIM):
            reason = _REASONS.get(item.command, "not an item this vehicle flies")
            raise RouteError(f"{where}: {reason}")
        if item.command == NAV_WAYPOINT and item.params[0] > 0:
            raise RouteError(f"{where}: a hold of {item.params[0]:g} s, but the vehicle cannot stop")
        north, east = _position(item, mission.home, where)
        high = high or (math.isfinite(item.z) and item.z != 0.0)
        if item.command == NAV_LOITER_UNLIM:
            corners = _hold(north, east, item.params[2], hold, points[-1], radius)
            loop_from = len(points)  # the leg from the entry vertex to the next
            points.extend(corners)
            of_point.extend([k] * len(corners))
            continue
        accept = item.params[1] if math.isfinite(item.params[1]) and item.params[1] > 0 else radius
        points.append(Waypoint(north, east, accept))
        of_point.append(k)
    if high:
        log.warning("mission: altitudes and depths are ignored; the model is the horizontal plane")
    if len(points) < 2:
        raise RouteError("no waypoint to fly")
    return Route(tuple(points), loop_from, tuple(of_point[1:]))


def _hold(north: float, east: float, radius_param: float, least: float, before: Waypoint,
          accept: float) -> list[Waypoint]:
    """A hold's polygon about (north, east): its vertices from the entry round and back to it
    (HOLD_SIDES + 1 points), clockwise for a radius >= 0. The entry is a quarter round from
    `before`'s bearing against the way round, where a vehicle coming from `before` meets the
    circle about tangentially (the vertex nearest it would put the leg onto it on one line with
    the leg before, a turn of nothing)."""
    r = max(abs(radius_param) if math.isfinite(radius_param) else 0.0, least)
    turn = 1.0 if not radius_param < 0 else -1.0  # bearings grow clockwise (north 0, east 90)
    side = math.atan2(before.east - east, before.north - north) if (before.north, before.east) != (
        north, east) else 0.0
    entry = side - turn * math.pi / 2.0
    step = turn * 2.0 * math.pi / HOLD_SIDES
    return [Waypoint(north + r * math.cos(entry + i * step), east + r * math.sin(entry + i * step), accept)
            for i in range(HOLD_SIDES + 1)]


def _position(item: mf.MissionItem, home: tuple[float, float, float] | None,
              where: str) -> tuple[float, float]:
    """North and east (m) of `item` in the local frame about `home`."""
    if item.frame == mf.FRAME_LOCAL_NED:
        north, east = item.x, item.y
    elif item.frame in mf.GLOBAL_FRAMES:
        if home is None:
            raise RouteError(f"{where}: a latitude and longitude, but the mission gives no home")
        lat, lon = item.x, item.y
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            raise RouteError(f"{where}: latitude {lat} or longitude {lon} out of range")
        import pymap3d

        n, e, _ = pymap3d.geodetic2ned(lat, lon, 0.0, home[0], home[1], 0.0)
        north, east = float(n), float(e)
    else:
        raise RouteError(f"{where}: frame {item.frame} is not a position (global or MAV_FRAME_LOCAL_NED)")
    if not (math.isfinite(north) and math.isfinite(east)) or max(abs(north), abs(east)) > MAX_METRES:
        raise RouteError(f"{where}: {north:.6g} m north, {east:.6g} m east of home, beyond {MAX_METRES:g} m")
    return north, east
