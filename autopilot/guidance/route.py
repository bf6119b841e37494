"""Routes: waypoints in the local frame, and the legs between them (issue 22).

A route file gives north and east in metres from the local origin (LOCAL_POSITION_NED's), with
an optional acceptance radius per waypoint:
- CSV: one waypoint a line, `north,east[,radius]`; a first line of names is skipped, and `#`
  starts a comment;
- TOML: `[[waypoint]]` tables with `north`, `east` and optional `radius`, and an optional
  top-level `radius` for all.
Each leg is a straight line from one waypoint to the next; on it the paper's coordinates hold
in the leg's own frame (autopilot.control.frames): y is the cross-track error, psi the heading
from the leg's course. The route is read in metres and kept in the model's lengths (over L).
"""

from __future__ import annotations

import csv
import io
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.guidance.manoeuvre import Line
from autopilot.guidance.reference import ReferenceError
from link.program.files import read_regular

MAX_WAYPOINTS = 1000  # a survey of a few hundred legs; beyond is a mistake, not a route
MAX_METRES = 1e6  # m from the origin: the local frame is flat for tens of km, not thousands
DEFAULT_RADIUS_L = 0.5  # vehicle lengths: the acceptance radius where a file gives none


class RouteError(ReferenceError):
    """A route file that cannot be flown as given."""


@dataclass(frozen=True, slots=True)
class Waypoint:
    """North and east (model lengths) and the acceptance radius (model lengths)."""

    north: float
    east: float
    radius: float


@dataclass(frozen=True, slots=True)
class Leg:
    """From waypoint `index` to the next: its line (through the first, along the course)."""

    index: int
    start: Waypoint
    end: Waypoint
    # derived once: the navigator reads them every control step
    course: float = field(init=False)
    length: float = field(init=False)
    line: Line = field(init=False)

    def __post_init__(self) -> None:
        dn, de = self.end.north - self.start.north, self.end.east - self.start.east
        object.__setattr__(self, "course", math.atan2(de, dn))
        object.__setattr__(self, "length", math.hypot(dn, de))
        object.__setattr__(self, "line", Line(self.start.north, self.start.east, self.course))


@dataclass(frozen=True, slots=True)
class Route:
    """Waypoints in turn; `loop_from`: the leg the last one turns onto, a hold flown until the
    run ends (None: the route ends at its last waypoint); `items`: the mission item each leg
    flies (None: not a mission)."""

    waypoints: tuple[Waypoint, ...]
    loop_from: int | None = None
    items: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.waypoints) < 2:
            raise RouteError(f"a route needs at least 2 waypoints, got {len(self.waypoints)}")
        for i, leg in enumerate(self.legs):
            if leg.length <= 1e-9:
                raise RouteError(f"waypoints {i} and {i + 1} are the same point: a leg needs a length")
        n = len(self.waypoints) - 1
        if self.loop_from is not None and not 0 <= self.loop_from < n:
            raise RouteError(f"a loop from leg {self.loop_from} of {n}")
        if self.items is not None and len(self.items) != n:
            raise RouteError(f"{len(self.items)} items for {n} legs")

    @property
    def legs(self) -> tuple[Leg, ...]:
        w = self.waypoints
        return tuple(Leg(i, w[i], w[i + 1]) for i in range(len(w) - 1))  # the navigator keeps its own

    def scaled(self, length: float) -> Route:
        """The route with every length divided by `length` (m: metres to the model's L)."""
        return Route(tuple(Waypoint(p.north / length, p.east / length, p.radius / length)
                           for p in self.waypoints), self.loop_from, self.items)


def _waypoint(row: dict[str, object], where: str, radius: float) -> Waypoint:
    values = []
    for key in ("north", "east", "radius"):
        raw = row.get(key, radius if key == "radius" else None)
        if raw is None:
            raise RouteError(f"{where}: no {key}")
        try:
            value = float(raw)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise RouteError(f"{where}: {key} {raw!r} is not a number") from None
        if not math.isfinite(value) or abs(value) > MAX_METRES:
            raise RouteError(f"{where}: {key} {value} m is not finite or beyond {MAX_METRES:g} m")
        values.append(value)
    if values[2] <= 0:
        raise RouteError(f"{where}: radius {values[2]} m must be positive")
    return Waypoint(*values)


def _rows_csv(text: str) -> list[dict[str, object]]:
    lines = [line.split("#", 1)[0] for line in text.splitlines()]
    rows = [r for r in csv.reader(io.StringIO("\n".join(lines))) if any(c.strip() for c in r)]
    if rows and not _numeric(rows[0][0]):
        rows = rows[1:]  # the names' line
    for i, r in enumerate(rows):
        if len(r) not in (2, 3):
            raise RouteError(f"line {i + 1}: north,east[,radius] expected, got {len(r)} fields")
    return [dict(zip(("north", "east", "radius"), (c.strip() for c in r), strict=False)) for r in rows]


def _numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _rows_toml(text: str) -> tuple[list[dict[str, object]], object]:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RouteError(f"not TOML: {e}") from None
    rows = doc.get("waypoint", [])
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise RouteError("[[waypoint]] tables expected")
    return rows, doc.get("radius")


def parse(text: str, toml: bool, radius: float) -> Route:
    """A route from a file's text (metres); `radius` (m) where a waypoint gives none."""
    if toml:
        rows, top = _rows_toml(text)
        if top is not None:
            radius = _waypoint({"north": 0, "east": 0, "radius": top}, "radius", radius).radius
    else:
        rows = _rows_csv(text)
    if len(rows) > MAX_WAYPOINTS:
        raise RouteError(f"{len(rows)} waypoints, at most {MAX_WAYPOINTS}")
    return Route(tuple(_waypoint(r, f"waypoint {i}", radius) for i, r in enumerate(rows)))


def load(path: Path | str, radius: float) -> Route:
    """The route in the file at `path` (.toml, or CSV otherwise), in metres."""
    text = read_regular(path, "waypoints file").decode("utf-8", errors="replace")
    try:
        return parse(text, str(path).endswith(".toml"), radius)
    except RouteError as e:
        raise RouteError(f"waypoints file {path}: {e}") from None
