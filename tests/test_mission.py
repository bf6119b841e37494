"""Issue 23, mission files: QGroundControl plans and QGC WPL 110 waypoints files as routes in the
local frame, the items a vehicle in the horizontal plane cannot fly refused in one line, and a
mission flown by two processes over UDP to its last item."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autopilot.config import Settings
from autopilot.guidance import mission as gm
from autopilot.guidance import route as rt
from link.config.options import OptionError
from link.description import mission_files as mf
from tests import procs
from tests.recordings import rrd_statics

REALISTIC = {"limit": 0.4, "rate_limit": 2.0, "time_constant": 0.1}
WGS84_A, WGS84_F = 6378137.0, 1 / 298.257223563


def _plan(items: list[dict], home: list[float] | None = (47.0, 8.0, 0.0)) -> str:  # type: ignore[assignment]
    mission: dict = {"items": items, "version": 2}
    if home is not None:
        mission["plannedHomePosition"] = list(home)
    return json.dumps({"fileType": "Plan", "version": 1, "mission": mission})


def _item(command: int = 16, frame: int = 3, params: list | None = None) -> dict:
    return {"type": "SimpleItem", "command": command, "frame": frame,
            "params": params if params is not None else [0, 0, 0, None, 47.001, 8.0, 10]}


def test_the_example_plan_is_the_lawnmower_route_of_the_csv():
    """Two descriptions of one survey agree: the plan's geodetic items, mapped about its home,
    are the CSV's north and east (metres) to a millimetre, the home first."""
    flown = gm.to_route(mf.load("docs/missions/lawnmower.plan"), 0.5)
    csv = rt.load("docs/routes/lawnmower-2L.csv", 0.5)
    assert len(flown.waypoints) == len(csv.waypoints) == 12
    for a, b in zip(flown.waypoints, csv.waypoints, strict=True):
        assert math.hypot(a.north - b.north, a.east - b.east) < 1e-3
        assert a.radius == b.radius == 0.5


def test_the_example_waypoints_file_goes_out_across_and_home():
    """Item 0 is home (ArduPilot's); the return to launch is a last leg back to it."""
    m = mf.load("docs/missions/line-and-back.waypoints")
    assert m.home == (47.0, 8.0, 0.0) and [i.command for i in m.items] == [16, 16, 20]
    w = gm.to_route(m, 0.5).waypoints
    assert [(round(p.north, 3), round(p.east, 3)) for p in w] == [(0, 0), (40, 0), (40, -4), (0, 0)]


def test_a_latitude_step_is_the_meridian_arc():
    """Known answer: 0.001 deg north of 47 deg N is the WGS84 meridian radius of curvature
    times the angle, M = a (1 - e^2) / (1 - e^2 sin^2 phi)^1.5, to a centimetre (the arc's
    own curvature over 111 m is under a millimetre); a step east is the prime vertical's
    radius N cos(phi) times the angle."""
    e2 = WGS84_F * (2 - WGS84_F)
    phi = math.radians(47.0005)
    meridian = WGS84_A * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5
    north = gm.to_route(mf.Mission((mf.MissionItem(1, 16, 3, (0, 0, 0, 0, 47.001, 8.0, 0)),),
                                   (47.0, 8.0, 0.0)), 0.5).waypoints[1]
    assert north.north == pytest.approx(meridian * math.radians(0.001), abs=0.01)
    assert abs(north.east) < 1e-6
    prime = WGS84_A / math.sqrt(1 - e2 * math.sin(math.radians(47.0)) ** 2)
    east = gm.to_route(mf.Mission((mf.MissionItem(1, 16, 0, (0, 0, 0, 0, 47.0, 8.001, 0)),),
                                  (47.0, 8.0, 0.0)), 0.5).waypoints[1]
    assert east.east == pytest.approx(prime * math.cos(math.radians(47.0)) * math.radians(0.001), abs=0.01)


def test_local_items_and_acceptance_radii():
    """MAV_FRAME_LOCAL_NED items are metres already, and need no home; param2 is the radius."""
    m = mf.parse_plan(_plan([_item(frame=1, params=[0, 2.5, 0, 0, 10.0, -3.0, 0]),
                             _item(frame=1, params=[0, 0, 0, 0, 10.0, 5.0, 0])], home=None))
    w = gm.to_route(m, 0.5).waypoints
    assert [(p.north, p.east, p.radius) for p in w] == [(0, 0, 0.5), (10, -3, 2.5), (10, 5, 0.5)]


@pytest.mark.parametrize(("items", "home", "message"), [
    ([_item(178, 2, [1, 2, -1, 0, 0, 0, 0])], (47, 8, 0),
     r"^item 0 \(MAV_CMD_DO_CHANGE_SPEED\): the vehicle holds its speed"),
    ([_item(), _item(17), _item()], (47, 8, 0),
     r"^item 2 comes after the hold at item 1, and would never be flown"),
    ([_item(22)], (47, 8, 0), r"^item 0 \(MAV_CMD_NAV_TAKEOFF\): not an item this vehicle flies"),
    ([_item(), _item(20, 2, [0] * 7), _item()], (47, 8, 0),
     r"^item 2 comes after the return to launch at item 1, and would never be flown"),
    ([_item(params=[5, 0, 0, 0, 47.001, 8.0, 0])], (47, 8, 0),
     r"^item 0 \(MAV_CMD_NAV_WAYPOINT\): a hold of 5 s"),
    ([_item()], None,
     r"^item 0 \(MAV_CMD_NAV_WAYPOINT\): a latitude and longitude, but the mission gives no home"),
    ([_item(frame=2)], (47, 8, 0), r"^item 0 \(MAV_CMD_NAV_WAYPOINT\): frame 2 is not a position"),
    ([_item(params=[0, 0, 0, 0, 91.0, 8.0, 0])], (47, 8, 0), r"latitude 91.0 or longitude 8.0 out of range"),
    ([_item(params=[0, 0, 0, 0, 47.0, 8.0, 0])], (47, 8, 0), r"waypoints 0 and 1 are the same point"),
])
def test_items_a_horizontal_vehicle_cannot_fly_are_refused_with_their_index(items, home, message):
    m = mf.parse_plan(_plan(items, home))
    with pytest.raises(rt.RouteError, match=message):
        gm.to_route(m, 0.5)


@pytest.mark.parametrize(("text", "plan", "message"), [
    ("{", True, r"^not JSON"),
    ('{"fileType": "Mission"}', True, r'^not a QGroundControl plan'),
    ('{"fileType": "Plan", "mission": {}}', True, r"^no mission\.items"),
    (_plan([{"type": "ComplexItem", "complexItemType": "survey"}]), True,
     r"^item 0: a survey is not a MAVLink item"),
    (_plan([_item(params=[0, 0, 0])]), True, r"^item 0: 7 params expected"),
    (_plan([_item(params=[0, 0, 0, "x", 1, 2, 3])]), True, r"^item 0: param4 'x' is not a number"),
    (_plan([_item(command=-1)]), True, r"^item 0: command -1 is not an integer 0-65535"),
    (_plan([_item()], home=[47, 8]), True,
     r"^plannedHomePosition: \[latitude, longitude, altitude\] expected"),
    ("QGC WPL 120\n", False, r'^not a waypoints file: a first line "QGC WPL 110" expected'),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\n", False, r"^line 2: 12 fields expected, got 11"),
    ("QGC WPL 110\n1\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n", False, r"^line 2: index 1, expected 0"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tnan\t8\t0\t1\n", False, r"^item 0 \(home\): latitude nan"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t0\t1\n1\t0\t3\t16\t0\t0\t0\tinf\t47\t8\t0\t1\n", False,
     r"^line 3: param4 is infinite"),
])
def test_a_file_that_is_not_a_mission_is_refused_in_one_line(text, plan, message):
    with pytest.raises(mf.MissionFileError, match=message):
        mf.parse_plan(text) if plan else mf.parse_wpl(text)


def test_a_mission_is_a_route_option_like_waypoints(tmp_path):
    """--mission needs limited rudders as --waypoints does, not both at once, and a bad file is
    refused before anything starts, with the file's name."""
    base = {"rudders": REALISTIC}
    s = Settings.from_tables({**base, "run": {"mission": "docs/missions/line-and-back.waypoints"}})
    assert s.navigator() is not None and not s.navigator().open_end
    with pytest.raises(OptionError, match=r"^--mission needs limited rudders"):
        Settings.from_tables({"run": {"mission": "docs/missions/lawnmower.plan"}})
    with pytest.raises(OptionError, match=r"^--waypoints and --mission each give the route: give one"):
        Settings.from_tables({**base, "run": {"mission": "docs/missions/lawnmower.plan",
                                              "waypoints": "docs/routes/lawnmower-2L.csv"}})
    (tmp_path / "speed.plan").write_text(_plan([_item(), _item(178, 2, [1, 2, -1, 0, 0, 0, 0])]))
    with pytest.raises(OptionError, match=r"^mission file .*speed\.plan: item 1 \(MAV_CMD_DO_CHANGE_SPEED\)"):
        Settings.from_tables({**base, "run": {"mission": str(tmp_path / "speed.plan")}})
    with pytest.raises(OptionError, match=r"^cannot read mission file .*missing\.plan"):
        Settings.from_tables({**base, "run": {"mission": str(tmp_path / "missing.plan")}})


@pytest.mark.slow
def test_a_bad_mission_ends_the_autopilot_with_one_line(tmp_path):
    (tmp_path / "takeoff.plan").write_text(_plan([_item(22)]))
    proc = procs.run("autopilot", "--rudders", "realistic", "--mission", str(tmp_path / "takeoff.plan"),
                     "--run-dir", str(tmp_path / "run"), timeout=120)
    assert proc.returncode == 2
    line = procs.one_line_error(proc.stderr, "auv-autopilot")
    assert "takeoff.plan: item 0 (MAV_CMD_NAV_TAKEOFF): not an item this vehicle flies" in line


@pytest.mark.slow
def test_a_mission_flown_over_udp_ends_at_its_last_item(tmp_path):
    """Two processes in lockstep: every waypoint of the line and back reached, and the run ends
    (exit 0) when the return to launch is complete, long before --duration."""
    proc = procs.run("autopilot.launch.hil", "--rudders", "realistic", "--dt", "0.01", "--duration", "300",
                     "--mission", "docs/missions/line-and-back.waypoints", "--run-dir", str(tmp_path),
                     timeout=600)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    r = s["route"]
    assert r["complete"] and r["reached"] == r["waypoints"] == 4 and r["farthest_passed"] < 0.5
    assert max(r["overshoot"].values()) <= 0.2 and r["saturated_on_legs_s"] == 0.0
    # the legs' length (40 + 4 + 40.2 L) at about U, and the turns: well short of the 300 s asked
    assert 84.0 < s["steps"] * 0.01 < 150.0


def _farthest_north(run_dir, *args: str) -> tuple[float, float, str]:
    """(the vehicle's farthest north, waypoint 1's north as the recording drew it, stderr), m."""
    proc = procs.run("autopilot.launch.hil", "--rudders", "realistic", "--dt", "0.01", "--duration", "300",
                     "--mission", "docs/missions/line-and-back.waypoints", "--run-dir", str(run_dir), *args,
                     timeout=600)
    assert proc.returncode == 0, proc.stderr
    r = json.loads((run_dir / "summary.json").read_text())["route"]
    assert r["complete"] and r["reached"] == r["waypoints"] == 4
    drawn = rrd_statics(run_dir / "autopilot.rrd")["map/route/waypoints"]["Points2D:positions"][0]
    with np.load(run_dir / "vehicle_trace.npz") as trace:
        return float(trace["x"].max()), -float(drawn[1][1]), proc.stderr  # the map draws (east, -north)


@pytest.mark.slow
def test_latitudes_and_longitudes_are_mapped_about_the_vehicles_home(tmp_path):
    """The vehicle's home (its local origin) 0.0001 deg north of the file's: the items are mapped
    about the vehicle's, which it says in HOME_POSITION, since its local positions are from
    there. Known answer: waypoint 1 at 28.883 m north of the vehicle's origin (pymap3d), not
    40 m, and the vehicle flies there: its farthest north is the waypoint's plus the turn's
    swing past it (a few metres; the turn's shape, a turn back or two turns, is chosen by the
    corners it passes, which differ as the return leg does). Mapped about the file's home it
    would reach 40 m."""
    together, wp_together, _ = _farthest_north(tmp_path / "a")
    apart, wp_apart, said = _farthest_north(tmp_path / "b", "--datum-lat", "47.0001")
    assert "mission mapped about the vehicle's home (47.0001000, 8.0000000), 11.1 m from the file's" in said
    assert wp_together == pytest.approx(40.0, abs=0.01) and wp_apart == pytest.approx(28.883, abs=0.01)
    for farthest, wp in ((together, wp_together), (apart, wp_apart)):
        assert 0.0 < farthest - wp < 4.5
    assert apart < together - 10.0


def test_a_hold_is_a_polygon_about_its_point_flown_round_until_the_run_ends():
    """LOITER_UNLIM at (30, 0) m, radius 6 m clockwise, after a waypoint at (20, 0): six
    vertices 6 m from the centre, bearings growing by 60 degrees (clockwise), entered a quarter
    round from the waypoint's bearing (180 - 90 = 90 degrees: east of the centre), and back to
    the entry; the last leg turns onto the first of the hold. Counter-clockwise for a negative
    radius; the least radius where the item's is smaller."""
    m = mf.parse_plan(_plan([_item(frame=1, params=[0, 0, 0, 0, 20.0, 0.0, 0]),
                             _item(17, 1, [0, 0, 6.0, 0, 30.0, 0.0, 0])], home=None))
    r = gm.to_route(m, 0.5, hold=5.0)
    corners = r.waypoints[2:]
    assert len(corners) == gm.HOLD_SIDES + 1 and r.loop_from == 2
    bearings = [math.degrees(math.atan2(c.east, c.north - 30.0)) % 360 for c in corners]
    assert bearings == pytest.approx([90, 150, 210, 270, 330, 30, 90], abs=1e-9)
    assert all(math.hypot(c.north - 30.0, c.east) == pytest.approx(6.0, abs=1e-12) for c in corners)
    assert r.items == (0, 1, 1, 1, 1, 1, 1, 1)  # each leg's mission item: the hold's all item 1
    ccw = gm.to_route(mf.parse_plan(_plan([_item(17, 1, [0, 0, -2.0, 0, 30.0, 0.0, 0])], home=None)),
                      0.5, 5.0)
    b = [math.degrees(math.atan2(c.east, c.north - 30.0)) % 360 for c in ccw.waypoints[1:]]
    assert b[:3] == pytest.approx([270, 210, 150], abs=1e-9)  # from home's bearing 180, + 90
    assert math.hypot(ccw.waypoints[1].north - 30.0, ccw.waypoints[1].east) == pytest.approx(5.0)


def test_a_turn_of_nothing_is_held_not_divided_by():
    """A manoeuvre's track of one state (a turn between legs on one line) samples as that state."""
    from autopilot.guidance import manoeuvre as mv
    from link.description.coefficients import PAPER

    pilot = mv.Pilot.inside(PAPER, 0.4, 2.0, 0.6)
    track = mv.fly(pilot, 3.0, 1.0, 2.0, (0.0, 0.0, 0.5), lambda *_: None, (0.0, 0.0), 10)
    assert len(track.ts) == 1
    x, y, *_, psi, r, _rdot, v = track.sample(7.0)
    assert (x, y, psi, r, v) == (1.0, 2.0, 0.5, 0.0, 0.0)


@pytest.mark.slow
def test_a_hold_is_flown_round_its_point_until_duration(tmp_path):
    """Over UDP: a waypoint, then a hold of 6 m about (30, 0) m. The run lasts its --duration
    (the route never ends), and after the first lap the vehicle stays between 4.7 m (the
    polygon's sides are 5.2 m from the centre) and 10.5 m (its turns at 60 % of the rudders
    carry it outside the corners: 6.4-9.9 m measured), the rudders never saturated on a leg."""
    (tmp_path / "hold.plan").write_text(_plan([_item(frame=1, params=[0, 0.5, 0, 0, 20.0, 0.0, 0]),
                                               _item(17, 1, [0, 0, 6.0, 0, 30.0, 0.0, 0])], home=None))
    proc = procs.run("autopilot.launch.hil", "--rudders", "realistic", "--dt", "0.01", "--duration", "150",
                     "--mission", str(tmp_path / "hold.plan"), "--run-dir", str(tmp_path / "run"),
                     timeout=600)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["steps"] == 15000 and not s["route"]["complete"] and s["route"]["saturated_on_legs_s"] == 0.0
    with np.load(tmp_path / "run" / "vehicle_trace.npz") as trace:
        d = np.hypot(trace["x"] - 30.0, trace["y"])[len(trace["x"]) // 3:]
    assert d.min() > 4.7 and d.max() < 10.5


def test_a_plan_and_a_waypoints_file_of_one_mission_are_one_path_bit_for_bit(tmp_path):
    """The example lawnmower plan written out as a QGC WPL 110 file (home as item 0, the items'
    numbers as repr writes them, which float() reads back exactly): the two routes are equal."""
    plan = mf.load("docs/missions/lawnmower.plan")
    assert plan.home is not None
    rows = ["QGC WPL 110", "\t".join(map(repr, (0, 1, 0, 16, 0.0, 0.0, 0.0, 0.0, *plan.home, 1)))]
    for k, i in enumerate(plan.items, start=1):
        rows.append("\t".join(map(repr, (k, 0, i.frame, i.command, *i.params, 1))))
    (tmp_path / "lawnmower.waypoints").write_text("\n".join(rows) + "\n")
    wpl = mf.load(tmp_path / "lawnmower.waypoints")
    assert gm.to_route(wpl, 0.5) == gm.to_route(plan, 0.5)
