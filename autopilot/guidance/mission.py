"""A mission's items as a route in the local frame (issue 23): what each item means for a vehicle
in the horizontal plane at a speed it holds.

- MAV_CMD_NAV_WAYPOINT: a waypoint; param2 is its acceptance radius (m), the default where 0.
  A hold time (param1 > 0) is refused: the vehicle cannot stop.
- MAV_CMD_NAV_RETURN_TO_LAUNCH: the route's last leg goes back to home; nothing may follow it.
- MAV_CMD_DO_CHANGE_SPEED is refused: the model holds its speed (the paper's u = U).
- Anything else (MAV_CMD_NAV_LOITER_UNLIM among them, for now) is refused before arming, in one
  line naming the item, its index and why.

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
_REASONS = {
    DO_CHANGE_SPEED: "the vehicle holds its speed (the model's u = U)",
    NAV_LOITER_UNLIM: "a hold circle is not flown yet",
}


def command_name(command: int) -> str:
    """MAV_CMD's name for `command` (pymavlink's common dialect), or its number."""
    from pymavlink.dialects.v20 import common

    entry = common.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD {command}"


def to_route(mission: mf.Mission, radius: float) -> Route:
    """The route (metres) that flies `mission`; `radius` (m) where an item gives none."""
    home = Waypoint(0.0, 0.0, radius)
    points, high = [home], False
    for k, item in enumerate(mission.items):
        where = f"item {item.seq} ({command_name(item.command)})"
        if item.command == NAV_RETURN_TO_LAUNCH:
            if k + 1 < len(mission.items):
                after = mission.items[k + 1]
                raise RouteError(f"item {after.seq} comes after the return to launch at item {item.seq}, "
                                 "and would never be flown")
            points.append(home)
            break
        if item.command != NAV_WAYPOINT:
            reason = _REASONS.get(item.command, "not an item this vehicle flies")
            raise RouteError(f"{where}: {reason}")
        if item.params[0] > 0:
            raise RouteError(f"{where}: a hold of {item.params[0]:g} s, but the vehicle cannot stop")
        north, east = _position(item, mission.home, where)
        high = high or (math.isfinite(item.z) and item.z != 0.0)
        accept = item.params[1] if math.isfinite(item.params[1]) and item.params[1] > 0 else radius
        points.append(Waypoint(north, east, accept))
    if high:
        log.warning("mission: altitudes and depths are ignored; the model is the horizontal plane")
    if len(points) < 2:
        raise RouteError("no waypoint to fly")
    return Route(tuple(points))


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
