"""The vehicle's mission, downloaded as a companion computer does (`--mission vehicle`), and the
active item told back to it as the route is flown (issue 23, part 3).

The download follows mavlink.io's mission protocol from the ground station's side:
MISSION_REQUEST_LIST, answered by MISSION_COUNT; MISSION_REQUEST_INT for each item, answered by
its MISSION_ITEM_INT; MISSION_ACK ACCEPTED at the end. A request unanswered for
ITEM_TIMEOUT_S is sent again, MAX_RETRIES times, then the download fails in one line. The
vehicle's home comes from HOME_POSITION (MAV_CMD_REQUEST_MESSAGE 242): latitudes and
longitudes are mapped about it. ArduPilot's item 0 is its home and is not flown.

Every field that comes off the wire is checked before it is used: the count against
MAX_ITEMS, each item's seq against the one asked for, the home's latitude and longitude in
range (the items' own positions are checked when the route is made of them).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from link.description import mission_files as mf
from link.program.process import ControlLostError
from link.wire import messages as m

ITEM_TIMEOUT_S = 1.5  # wall s before a request is sent again (the protocol's default)
MAX_RETRIES = 5
HOME_POSITION = 242


def _position(item: m.MissionItemInt) -> tuple[float, float]:
    """x and y as mission_files' items hold them: degrees in the global frames, metres else."""
    scale = 1e-7 if item.frame in mf.GLOBAL_FRAMES else 1e-4
    return item.x * scale, item.y * scale


def as_item(item: m.MissionItemInt) -> mf.MissionItem:
    x, y = _position(item)
    return mf.MissionItem(item.seq, item.command, item.frame, (*item.params, x, y, item.z))  # type: ignore[arg-type]


class Download:
    """One download over `send`/`receive` (a session's link), the rest pumped to the loop."""

    def __init__(self, send: Callable[[m.Message], None], receive: Callable[[float], list[m.Received]],
                 pump: Callable[[list[m.Received]], None], now: Callable[[], float],
                 vehicle: tuple[int, int]) -> None:
        self.send, self.receive, self.pump, self.now, self.vehicle = send, receive, pump, now, vehicle

    def _ask(self, request: m.Message, wanted: Callable[[m.Message], bool], what: str) -> m.Message:
        """`request` until a message `wanted` comes from the vehicle, resent every ITEM_TIMEOUT_S."""
        for _ in range(MAX_RETRIES + 1):
            self.send(request)
            deadline = self.now() + ITEM_TIMEOUT_S
            while (left := deadline - self.now()) > 0:
                received = self.receive(min(left, 0.05))
                for rx in received:
                    if (rx.system, rx.component) == self.vehicle and wanted(rx.msg):
                        return rx.msg
                self.pump(received)
        raise ControlLostError(f"the vehicle did not send {what} in {MAX_RETRIES + 1} tries "
                               f"{ITEM_TIMEOUT_S:g} s apart")

    def home(self) -> tuple[float, float, float]:
        params = (float(HOME_POSITION), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        cmd = m.CommandLong(m.MAV_CMD_REQUEST_MESSAGE, params, *self.vehicle)
        got = self._ask(cmd, lambda x: isinstance(x, m.HomePosition), "its HOME_POSITION")
        assert isinstance(got, m.HomePosition)
        lat, lon, alt = got.lat_deg, got.lon_deg, got.alt_m
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            raise ControlLostError(f"the vehicle's home is not a position: latitude {lat}, longitude {lon}")
        return lat, lon, alt * 1.0

    def items(self) -> list[m.MissionItemInt]:
        count = self._ask(m.MissionRequestList(*self.vehicle), lambda x: isinstance(x, m.MissionCount)
                          and x.mission_type == 0, "its MISSION_COUNT")
        assert isinstance(count, m.MissionCount)
        if count.count > mf.MAX_ITEMS + 1:
            raise ControlLostError(f"the vehicle's mission has {count.count} items, at most {mf.MAX_ITEMS}")
        out = []
        for seq in range(count.count):
            got = self._ask(m.MissionRequestInt(seq, *self.vehicle), lambda x, s=seq: _item_of(x, s),
                            f"mission item {seq}")
            assert isinstance(got, m.MissionItemInt)
            out.append(got)
        self.send(m.MissionAck(0, *self.vehicle))
        return out


def _item_of(msg: m.Message, seq: int) -> bool:
    return isinstance(msg, m.MissionItemInt) and msg.seq == seq and msg.mission_type == 0


def download(d: Download, item0_home: bool) -> mf.Mission:
    """The vehicle's mission and home; ArduPilot's item 0 (`item0_home`) left out."""
    home = d.home()
    items = d.items()
    flown = items[1:] if item0_home else items
    if not flown:
        raise ControlLostError("the vehicle has no mission to fly (MISSION_COUNT "
                               f"{len(items)}); upload one first")
    return mf.Mission(tuple(as_item(x) for x in flown), home)


def offset(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float]:
    """North and east (m) of position `a` from `b` (lat, lon deg; WGS84, pymap3d)."""
    import pymap3d

    n, e, _ = pymap3d.geodetic2ned(a[0], a[1], 0.0, b[0], b[1], 0.0)
    return float(n), float(e)


class ActiveItem:
    """The mission item the route is flying, told to the vehicle when it changes: leg k of the
    route flies the mission's item `items[k]` (a hold's legs all its one), which is seq
    items[k] + `first` on the vehicle (ArduPilot's home is its item 0)."""

    def __init__(self, send: Callable[[m.Message], None], vehicle: tuple[int, int], first: int,
                 items: tuple[int, ...]) -> None:
        self.send, self.vehicle, self.first, self.items = send, vehicle, first, items
        self.seq: int | None = None

    def update(self, leg: int) -> None:
        seq = self.items[leg] + self.first
        if seq != self.seq:
            self.seq = seq
            self.send(m.CommandLong(m.MAV_CMD_DO_SET_MISSION_CURRENT, (float(seq), 0, 0, 0, 0, 0, 0),
                                    *self.vehicle))
