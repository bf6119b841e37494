"""Issue 22, routes: waypoints, legs in their own frames, manoeuvres flown on the model.

Known answers: the planning pilot's steady turn against a closed-form solve;
a frame's coordinates against the rotation, and a leg at 60 degrees flown exactly as the same
leg heading north (eqs 7-11 do not see the axes turn); a planned track's rates against central
differences of its values; plans that land on their line inside the rudders' fraction; and the
lawnmowers of the issue, flown in the co-simulation (which equals a lockstep run over UDP step
for step: tests/test_loopback.py), against its targets.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autopilot.config import Settings
from autopilot.control.frames import Frame
from autopilot.controllers.base import Measurement
from autopilot.guidance import manoeuvre as mv
from autopilot.guidance import route as rt
from autopilot.guidance.turning import steady_turn
from autopilot.study.cosim import CoSimulation, run, tables_for
from link.config.options import OptionError
from link.description.coefficients import PAPER
from tests import procs
from tests.recordings import rrd_row_counts, rrd_static_paths

REALISTIC = {"limit": 0.4, "rate_limit": 2.0, "time_constant": 0.1, "full_scale": 0.4}
PILOT = mv.Pilot.inside(PAPER, 0.4, 2.0, 0.6)


def test_the_pilot_turns_along_the_tightest_steady_turn():
    turn = steady_turn(PAPER, 0.4)  # tests/test_turning.py checks it: 0.680 L, the issue's
    v, r = -np.linalg.solve(PAPER.A(), PAPER.B() @ (PILOT.amp * np.array(PILOT.e)))  # eqs (10)-(11)
    assert r == pytest.approx(PILOT.omega, rel=1e-12) == pytest.approx(0.6 * turn.r, rel=1e-12)
    assert PILOT.e == pytest.approx((-1.0, 1.0)) and v == pytest.approx(0.6 * turn.v, rel=1e-12)


def _meas(x, y, psi, v=0.1, r=0.2) -> Measurement:
    xdot, ydot = math.cos(psi) - v * math.sin(psi), math.sin(psi) + v * math.cos(psi)
    return Measurement(3.0, y, psi, v, r, ydot, x=x, xdot=xdot)


def test_a_frame_turns_the_coordinates_and_keeps_the_body_rates():
    f = Frame(math.radians(60.0), 10.0, -4.0)
    w = _meas(12.0, -1.0, math.radians(75.0))
    m = f.of(w)
    dx, dy = 2.0, 3.0
    assert m.y == pytest.approx(-dx * math.sin(f.theta) + dy * math.cos(f.theta), abs=1e-12)
    assert m.x == pytest.approx(dx * math.cos(f.theta) + dy * math.sin(f.theta), abs=1e-12)
    assert m.psi == pytest.approx(math.radians(15.0), abs=1e-12) and (m.v, m.r) == (w.v, w.r)
    assert m.ydot == pytest.approx(math.sin(m.psi) + w.v * math.cos(m.psi), abs=1e-12)  # eq (9) in the frame
    assert f.point(m.x, m.y) == pytest.approx((w.x, w.y), abs=1e-12)


def test_a_leg_at_60_degrees_is_flown_as_the_same_leg_heading_north(tmp_path):
    course, start = math.radians(60.0), 10.0  # the vehicle 10 degrees off the leg's course, on it
    far = 200.0
    (tmp_path / "leg.csv").write_text(f"0,0\n{far * math.cos(course)},{far * math.sin(course)}\n")
    common = {"rudders": REALISTIC}
    turned = tables_for(None, dt=0.01, plant={"psi0": 60.0 + start, "y0": 0.0},
                        run={"waypoints": str(tmp_path / "leg.csv")}, **common)
    north = tables_for(None, dt=0.01, plant={"psi0": start, "y0": 0.0}, run={"reference": "line"}, **common)
    a, _, _ = run(turned, 20.0)
    b, _, _ = run(north, 20.0)
    # the same errors to float32 rounding of the wire (ODOMETRY's fields), whatever the axes
    assert np.max(np.abs(np.array(a.e_y) - np.array(b.e_y))) < 1e-5
    assert np.max(np.abs(np.array(a.alpha_b_cmd) - np.array(b.alpha_b_cmd))) < 1e-3
    assert np.max(np.abs(np.array(a.e_psi) - np.array(b.e_psi))) < 1e-5
    # and the errors are not trivially zero (a manoeuvre, quicker than a capture from 10 degrees,
    # leaves the sway channel no position error: the heading's carries the test)
    assert np.max(np.abs(a.e_psi)) > 1e-3


@pytest.fixture(scope="module")
def loop() -> mv.Manoeuvre:
    """A start 3 L off the line heading away from it, with yaw rate, sway and a current."""
    return mv.plan_onto(mv.Start(0.0, 0.0, 3.0, 0.1, 0.2, 2.0), mv.Line(0.0, 0.0, 0.0), PILOT, (0.03, 0.05))


def test_a_planned_track_s_rates_are_its_own(loop):
    tr, h = loop.track, 1e-6
    # off the grid's points, where the level held over each step (and so rdot, xdd, ydd) jumps
    for t in np.floor(np.linspace(0.0, tr.end - 0.02, 40) / mv.GRID) * mv.GRID + 0.37 * mv.GRID:
        lo, hi, mid = tr.sample(t - h), tr.sample(t + h), tr.sample(t)
        _, _, xdot, ydot, xdd, ydd, _, r, rdot, _ = mid
        diffs = [(hi[i] - lo[i]) / (2 * h) for i in (0, 1, 2, 3, 6, 7)]
        # the Hermite cubics' own rates differ from eqs (8)-(11) at their values by O(GRID^2)
        assert diffs == pytest.approx([xdot, ydot, xdd, ydd, r, rdot], abs=1e-4)


def test_a_plan_lands_on_its_line_inside_the_rudders_fraction(loop):
    tr, line = loop.track, loop.line
    assert abs(line.across(tr.x[-1], tr.y[-1])) < 0.02  # model lengths: the capture takes the rest
    assert abs(tr.psi[-1] - loop.heading) < math.radians(0.5) and abs(tr.r[-1]) < 0.01
    crab = math.remainder(loop.heading + math.asin(0.05), 2.0 * math.pi)  # of the 0.05 cross current
    assert crab == pytest.approx(0.0, abs=1e-12)  # a whole turn aside: the heading is continuous
    assert np.max(np.abs(tr.a)) <= PILOT.amp + 1e-12  # each rudder |a e| <= 0.6 of 0.4 rad
    assert np.max(np.abs(np.diff(tr.a))) / mv.GRID <= PILOT.rate + 1e-9  # and 0.6 of 2 rad/s


STARTS = [(20.0, math.pi), (20.0, 0.0), (-15.0, -2.0), (1.0, math.pi), (-0.5, 1.2)]


@pytest.mark.parametrize("y0, psi0", STARTS)
def test_starts_anywhere_are_planned_onto_the_line(y0, psi0):
    m = mv.plan_onto(mv.Start(0.0, 0.0, y0, 0.0, 0.0, psi0), mv.Line(0.0, 0.0, 0.0), PILOT)
    c = m.line.across(m.track.x, m.track.y)
    assert abs(c[-1]) < mv.LAND and abs(m.track.psi[-1] - m.heading) < math.radians(0.5)


@pytest.mark.parametrize("y0, psi0", [(1.0, math.pi), (-1.0, math.pi), (2.0, math.pi), (0.5, 0.0)])
def test_a_turn_between_legs_does_not_swing_past_the_next(y0, psi0):
    start = mv.Start(0.0, 0.0, y0, 0.0, 0.0, psi0)
    m = mv.plan_onto(start, mv.Line(0.0, 0.0, 0.0), PILOT, overshoot=mv.OVERSHOOT)
    c = m.line.across(m.track.x, m.track.y)
    assert abs(c[-1]) < mv.LAND and np.max(-math.copysign(1.0, y0) * c) <= mv.OVERSHOOT


# The issue's lawnmower: 6 legs of 50 L, at 2 L (about the tactical diameter) and 1 L apart.
@pytest.mark.slow
@pytest.mark.parametrize("route", ["docs/routes/lawnmower-2L.csv", "docs/routes/lawnmower-1L.csv"])
@pytest.mark.parametrize("law", ["fl", "adaptive", "fuzzy_adaptive"])
def test_the_lawnmower_is_flown_to_the_issue_s_targets(route, law):
    gains = {} if law == "fl" else {"lambda1": 5.0, "lambda2": 5.0}  # the issue's l = 5 for each
    tables = tables_for(None, dt=0.01, rudders=REALISTIC, control={"controller": law, **gains},
                        run={"waypoints": route})
    rec, core, _ = run(tables, 420.0)
    p = core.navigator.progress
    assert core.navigator.done and all(t is not None for t in p.reached)
    assert max(p.nearest) < 0.5  # every waypoint reached within 0.5 L
    assert max(p.overshoot.values()) <= 0.2  # L past each leg after its turn
    assert p.saturated_on_legs == 0.0 and p.replans == 0  # no saturation outside the turns
    assert np.max(np.abs(rec.e_y)) < 5e-3  # L from the planned reference, turns and all


def test_route_files_read_in_both_formats(tmp_path):
    csv = "# a survey\nnorth,east,radius\n0,0\n10,0,2\n10,-3\n"
    r = rt.parse(csv, toml=False, radius=0.5)
    assert [(w.north, w.east, w.radius) for w in r.waypoints] == [(0, 0, 0.5), (10, 0, 2), (10, -3, 0.5)]
    toml = "radius = 1.5\n[[waypoint]]\nnorth = 0\neast = 0\n[[waypoint]]\nnorth = 0\neast = 8\nradius = 3\n"
    t = rt.parse(toml, toml=True, radius=0.5)
    assert [(w.north, w.east, w.radius) for w in t.waypoints] == [(0, 0, 1.5), (0, 8, 3)]
    assert t.legs[0].course == pytest.approx(math.pi / 2) and t.legs[0].length == 8.0
    assert t.scaled(2.0).waypoints[1] == rt.Waypoint(0.0, 4.0, 1.5)


@pytest.mark.parametrize("text, toml, message", [
    ("0,0\n", False, "a route needs at least 2 waypoints, got 1"),
    ("0,0\n0,0\n", False, "waypoints 0 and 1 are the same point"),
    ("0,0\n1,x\n", False, "waypoint 1: east 'x' is not a number"),
    ("0,0\n1,nan\n", False, "waypoint 1: east nan m is not finite"),
    ("0,0\n1,2,3,4\n", False, "line 2: north,east\\[,radius\\] expected, got 4 fields"),
    ("0,0\n1,1,-2\n", False, "waypoint 1: radius -2.0 m must be positive"),
    ("[[waypoint]]\nnorth = 1\n", True, "waypoint 0: no east"),
    ("[[waypoint]\n", True, "not TOML"),
    ("0,0\n" * 1001, False, "1001 waypoints, at most 1000"),
])
def test_a_route_that_cannot_be_flown_is_refused_in_one_line(text, toml, message):
    with pytest.raises(rt.RouteError, match=message):
        rt.parse(text, toml, radius=0.5)


def test_a_route_is_refused_before_arming_without_limited_rudders_or_with_a_bad_file(tmp_path):
    with pytest.raises(OptionError, match=r"^--waypoints needs limited rudders"):
        Settings.from_tables(tables_for(run={"waypoints": "docs/routes/lawnmower-2L.csv"}))
    with pytest.raises(OptionError, match=r"^cannot read waypoints file .*missing\.csv"):
        Settings.from_tables(tables_for(rudders=REALISTIC, run={"waypoints": str(tmp_path / "missing.csv")}))
    (tmp_path / "bad.csv").write_text("0,0\n")
    with pytest.raises(OptionError, match=r"^waypoints file .*bad\.csv: a route needs at least 2 waypoints"):
        Settings.from_tables(tables_for(rudders=REALISTIC, run={"waypoints": str(tmp_path / "bad.csv")}))


def _flown(run_dir, *args: str) -> dict:
    proc = procs.run("autopilot.launch.hil", "--rudders", "realistic", "--dt", "0.01",
                     "--run-dir", str(run_dir), *args, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads((run_dir / "summary.json").read_text())


@pytest.mark.slow
def test_the_lawnmower_over_udp_in_lockstep_is_the_co_simulation_s(tmp_path):
    """Two processes over UDP, lockstep: the route's summary and its recording."""
    s = _flown(tmp_path, "--waypoints", "docs/routes/lawnmower-1L.csv", "--duration", "420")
    r = s["route"]
    assert r["complete"] and r["reached"] == r["waypoints"] == 12 and r["farthest_passed"] < 0.5
    assert max(r["overshoot"].values()) <= 0.2 and r["saturated_on_legs_s"] == 0.0 and r["replans"] == 0
    counts = rrd_row_counts(tmp_path / "autopilot.rrd")
    assert {"map/route", "map/route/waypoints"} <= rrd_static_paths(tmp_path / "autopilot.rrd")
    # one per turn, and the start's: 30 degrees off the first leg, a manoeuvre (6.6 L/U) is
    # quicker than the capture (20 L/U)
    assert counts["map/plan"] == r["manoeuvres"] == 6
    assert counts["events"] >= r["events"] and counts["map/planned"] == counts["map/actual"] > 100


@pytest.mark.slow
def test_a_turn_back_in_real_time(tmp_path):
    """The same navigator on the wall clock: a leg, a turn back onto a leg 3 L across, the leg
    home. The vehicle runs on its own until the autopilot arms it (some L along the first leg:
    it starts heading along it), so the first waypoint lies behind it."""
    (tmp_path / "back.csv").write_text("0,0\n20,0\n20,-3\n8,-3\n")
    s = _flown(tmp_path / "run", "--mode", "realtime", "--psi0", "0",
               "--waypoints", str(tmp_path / "back.csv"), "--duration", "40")
    r = s["route"]
    assert r["complete"] and r["reached"] >= 3 and max(r["nearest"][1:]) < 0.5
    assert max(r["overshoot"].values()) <= 0.2 and r["saturated_on_legs_s"] == 0.0


@pytest.mark.parametrize("prepared", [False, True])
def test_a_prepared_navigator_builds_no_turn_table_in_its_first_step(prepared):
    """The live loop prepares the navigator before arming (ControlLoop.run): the turn tables,
    most of the start's plan, are then not built in the first step, the vehicle armed."""
    tables = tables_for(None, dt=0.01, rudders=REALISTIC, plant={"y0": 20.0, "psi0": 180.0},
                        run={"reference": "line"})
    sim = CoSimulation(tables)
    mv.turn_table.cache_clear()
    if prepared:
        sim.core.navigator.prepare()
    before = mv.turn_table.cache_info()
    sim.step()  # the start: a manoeuvre onto the line, planned on the tables
    after = mv.turn_table.cache_info()
    looked_up = (after.hits + after.misses) - (before.hits + before.misses)
    assert sim.core.navigator.manoeuvre is not None and looked_up >= 2  # the pilot's and the quick one's
    assert (after.misses - before.misses == 0) is prepared


def test_a_settled_turn_of_the_table_stays_where_it_settled():
    """The table flies every turn at once and freezes each where it settles: its position is
    no farther than the time it took at the speed u (in still water), and a turn of zero took
    none. (The flight's step once added in place, and a settled turn ran on to the slowest's end.)"""
    tab = mv.turn_table(PILOT)
    assert np.all(np.hypot(tab.x, tab.y) <= PILOT.u * tab.time * (1.0 + 1e-9) + 1e-12)
    still = np.abs(tab.dpsi) < mv.SETTLED[0]
    assert still.any() and np.all(tab.x[still] == 0.0) and np.all(tab.y[still] == 0.0)
