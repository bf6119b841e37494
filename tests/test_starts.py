"""Issue 22, the starts Monte Carlo (autopilot.study.starts, `auv-compare --starts N`).

Known answers: the draws' ranges and their model factors (the existing draws'); the crab in
closed form; the capture rule on constructed traces; a start already captured (capture time 0,
ratio 1, nothing saturated); a start the capture planner refuses and runs that fail or leave
mid-run (lost draws, counted, no crash); the summary's rates, quantiles with lost draws and
paired differences on constructed results; the command end to end in process.
"""

from __future__ import annotations

import json
import math

import pytest

from autopilot.study import command, montecarlo, starts
from autopilot.study.cosim import CoSimulation

FL = next(c for c in starts.STARTS_CASES if c.label == "FL l=5")
EXACT = montecarlo.Draw(0, {}, 1)  # the controller's model is the plant's


def _draw(y0: float = 0.0, psi0: float = 0.0, current: float = 0.0, towards: float = 0.0) -> starts.StartDraw:
    return starts.StartDraw(0, y0, psi0, current, towards, EXACT)


def test_the_draws_are_seeded_inside_their_ranges_on_the_existing_model_draws():
    a, b = starts.draws(50, seed=3), starts.draws(50, seed=3)
    assert a == b and a != starts.draws(50, seed=4)
    assert [d.model for d in a] == montecarlo.draws(50, 3, 0.3)
    assert all(abs(d.y0) <= 20.0 and abs(d.psi0) <= math.pi and 0.0 <= d.current <= 0.1 for d in a)
    assert max(abs(d.y0) for d in a) > 15.0 and max(abs(d.psi0) for d in a) > 2.8  # the ranges are used


def test_the_crab_holds_the_line_with_the_rudders_neutral():
    assert starts.crab(1.0, 0.0) == 0.0
    assert starts.crab(1.0, 0.1) == pytest.approx(-math.asin(0.1), rel=1e-15)  # -5.74 deg
    psi = starts.crab(1.0, -0.05)
    assert math.sin(psi) + -0.05 == pytest.approx(0.0, abs=1e-15)  # ydot = u sin psi + vc_e = 0
    d = _draw(current=0.1, towards=math.pi / 2)
    assert d.vc_ne == pytest.approx((0.0, 0.1), abs=1e-15)
    with pytest.raises(ValueError):
        starts.crab(1.0, 1.0)


def test_the_ratio_of_a_lost_draw_is_infinite_and_of_a_start_on_the_line_one():
    assert starts.ratio(6.0, 3.0) == 2.0
    assert starts.ratio(math.inf, 3.0) == math.inf and starts.ratio(math.nan, 3.0) == math.inf
    assert starts.ratio(0.0, 0.0) == 1.0 and starts.ratio(0.5, 0.0) == math.inf


def _trace(y: list[float], dt: float = 1.0) -> starts.Trace:
    return starts.Trace([k * dt for k in range(len(y))], y, [0.0] * len(y), [False] * len(y))


def test_the_capture_is_the_first_sample_from_which_the_bands_hold_for_ten():
    inside, out = 0.01, 0.2
    assert starts.capture_index(_trace([inside] * 11)) == 0  # 0..10: held for 10
    assert starts.capture_index(_trace([inside] * 10)) is None  # 0..9: only 9
    y = [out] * 3 + [inside] * 5 + [out] + [inside] * 11
    assert starts.capture_index(_trace(y)) == 9  # the first stay is broken; the second holds
    heading = _trace([inside] * 12)
    heading.e_psi[4] = math.radians(2.5)  # out of the heading band at one sample
    assert starts.capture_index(heading) is None


def test_a_start_on_the_line_is_captured_at_once():
    row = starts.evaluate(FL, _draw())
    assert row["outcome"] == "captured" and row["t_capture"] == 0.0 and row["t_dubins"] == 0.0
    assert row["ratio"] == 1.0
    assert row["saturated_percent"] == 0.0
    assert row["e_y_rms"] == pytest.approx(0.0, abs=1e-12)
    assert row["e_psi_rms_deg"] == pytest.approx(0.0, abs=1e-9)


def test_a_refused_start_is_a_lost_draw(monkeypatch):
    from autopilot.guidance import manoeuvre
    from autopilot.guidance.reference import ReferenceError

    def refuse(*args, **kwargs):
        raise ReferenceError("no turn onto the line")

    for name in ("plan_onto", "turn_back"):  # a start off the chart, with no turn to plan
        monkeypatch.setattr(manoeuvre, name, refuse)
    row = starts.evaluate(FL, _draw(y0=5.0, psi0=math.radians(170.0)))
    assert row["outcome"] == "refused" and not row["captured"]
    assert row["ratio"] == math.inf and row["t_capture"] == math.inf
    assert row["t_dubins"] == pytest.approx(starts.dubins_time(_draw(5.0, math.radians(170.0))), rel=1e-12)
    assert math.isnan(row["e_y_rms"])


def test_a_law_failing_or_leaving_mid_run_is_a_lost_draw(monkeypatch):
    steps = {"n": 0}
    original = CoSimulation.step

    def failing(self: CoSimulation) -> None:
        steps["n"] += 1
        if steps["n"] > 5:
            raise FloatingPointError("overflow")
        original(self)

    monkeypatch.setattr(CoSimulation, "step", failing)
    trace, outcome = starts.fly(FL, _draw())
    assert outcome == "diverged" and len(trace.t) == 6  # the start and five steps

    def leaving(self: CoSimulation) -> None:
        original(self)
        self.plant.x[1] = 150.0  # beyond DIVERGED_L

    monkeypatch.setattr(CoSimulation, "step", leaving)
    assert starts.fly(FL, _draw())[1] == "diverged"


def test_a_start_not_captured_by_the_deadline_is_missed(monkeypatch):
    monkeypatch.setattr(starts, "DEADLINE_RATIO", 0.0)
    monkeypatch.setattr(starts, "DEADLINE_SLACK", 1.0)  # capture by 1 L/U: 2 L off takes longer
    trace, outcome = starts.fly(FL, _draw(y0=2.0, psi0=0.1))
    assert outcome == "missed"
    assert trace.t[-1] == pytest.approx(1.0 + starts.HOLD + starts.STARTS_DT, abs=1e-9)  # given up at once
    assert starts.figures(trace, outcome, 2.8)["ratio"] == math.inf


def _result(case: str, draw: int, captured: bool, ratio: float = 1.0, e_y: float = 0.0) -> dict:
    lost = {"saturated_percent": math.nan, "e_y_rms": math.nan, "e_psi_rms_deg": math.nan}
    got = {"saturated_percent": 0.0, "e_y_rms": e_y, "e_psi_rms_deg": 0.1}
    return {"case": case, "draw": draw, "captured": captured, "wall_s": 1.0,
            "outcome": "captured" if captured else "refused", "ratio": ratio if captured else math.inf,
            **(got if captured else lost)}


def test_the_summary_counts_lost_draws_and_pairs_on_the_same_draws():
    results = [_result("A", 0, True, 1.0, 0.01), _result("A", 1, True, 2.0, 0.02), _result("A", 2, False),
               _result("A", 3, False),
               _result("B", 0, True, 1.5, 0.03), _result("B", 1, False), _result("B", 2, True, 3.0, 0.01),
               _result("B", 3, False)]
    s = starts.summarize(results, baseline="A")
    a, b = s["cases"]
    assert (a["captured"], a["capture_rate"], a["refused"]) == (2, 0.5, 2)
    assert a["ratio_median"] == 2.0 and a["ratio_p90"] == math.inf  # lost draws count as +inf
    assert a["ratio_median_captured"] == 1.0
    assert b["e_y_rms"]["mean"] == pytest.approx(0.02)
    (p,) = s["paired"]
    assert (p["case"], p["against"], p["n"], p["both_captured"]) == ("B", "A", 4, 1)
    assert p["captured"]["mean"] == 0.0
    assert p["ratio"]["mean"] == pytest.approx(0.5) and p["e_y_rms"]["mean"] == pytest.approx(0.02)
    assert p["ratio_win_rate"] == 0.25  # draw 2: B captured where A lost; draw 3 both lost, no win
    assert "| A | 2/4 (50 %) | 2 / 0 / 0 |" in starts.table(s)


def test_the_baseline_is_alos_when_it_runs():
    results = [_result("FL l=5", 0, True), _result(starts.BASELINE, 0, True)]
    assert starts.summarize(results)["baseline"] == starts.BASELINE
    assert starts.summarize(results[:1])["baseline"] == "FL l=5"


def test_the_command_writes_every_draw_and_the_summary(tmp_path, capsys):
    out = tmp_path / "starts"
    argv = ["--starts", "2", "--cases", "1", "--scheduler", "none", "--out", str(out)]  # case 1: FL
    assert command.main(argv) == 0
    doc = json.loads((out / "starts.json").read_text())  # strict JSON: a lost ratio is null
    assert doc["dt"] == starts.STARTS_DT and len(doc["draws"]) == 2
    assert [r["draw"] for r in doc["draws"]] == [0, 1]
    # seed 1: draw 0 (-8.9 L, 144 deg) is off the capture's chart (a planned turn first); draw 1 on it
    assert [r["outcome"] for r in doc["draws"]] == ["captured", "captured"]
    assert all(r["ratio"] > 1.0 for r in doc["draws"])
    assert doc["summary"]["cases"][0]["n"] == 2
    assert "| FL l=5 |" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["--starts", "-1"], ["--starts", "2", "--cases", "7"],
                                  ["--starts", "2", "--starts-dt", "0.5"]])
def test_bad_starts_arguments_are_one_line_and_write_nothing(tmp_path, capsys, argv):
    out = tmp_path / "starts"
    assert command.main([*argv, "--scheduler", "none", "--out", str(out)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("auv-compare: error:")
    assert not out.exists()


def test_the_default_study_keeps_its_control_period():
    args = command.parser().parse_args([])
    assert args.dt == 1e-3 and args.starts == 0  # --dt is also the vehicle's (plant.dt): untouched
    assert command.parser().parse_args(["--starts", "5"]).starts_dt == starts.STARTS_DT == 0.01


@pytest.mark.slow
@pytest.mark.parametrize("index", [22, 26])
def test_a_start_whose_manoeuvre_the_model_error_spoilt_is_captured(index):
    """Seed 1's draws 22 and 26 (a model +/-30 % off, FL at lambda = 5): flown as trajectories in
    time, their manoeuvres fell behind, the sway channel saturated on the lag, and the re-plans
    cycled until the deadline. Followed as paths, both are captured, and held unsaturated."""
    draw = starts.draws(index + 1, seed=1)[index]
    out = starts.evaluate(starts.STARTS_CASES[1], draw)
    assert out["outcome"] == "captured"  # by the deadline, 4 x Dubins + 20 L/U
    assert out["saturated_percent"] == 0.0 and out["e_y_rms"] < 0.01  # L, over 100 L/U after capture


@pytest.mark.slow
def test_a_leg_is_held_at_the_true_crab_on_neutral_rudders_with_the_model_off():
    """Seed 1's draw 6 (a model +/-30 % off, a 0.09 U current): FL alone holds the line with a
    steady heading error (0.5 deg from the crab) on held rudders and sliding. With the leg's
    trim and the crab of the current estimate as it converges, it settles where the truth says
    a line is held: the heading -asin(vc_e / u), no sway, the rudders neutral."""
    draw = starts.draws(7, seed=1)[6]
    sim = CoSimulation(starts.tables(starts.STARTS_CASES[1], draw, starts.STARTS_DT))
    for _ in range(round(150.0 / starts.STARTS_DT)):
        sim.step()
    _, y, psi, v, _ = sim.plant.x[:5]
    row = sim.core.last
    assert abs(y) < 1e-4 and abs(v) < 1e-4  # L, U
    assert math.remainder(psi - starts.crab(starts.SURGE_U, draw.vc_ne[1]), 2 * math.pi) == pytest.approx(
        0.0, abs=math.radians(0.01))
    assert max(abs(row.alpha_s_cmd), abs(row.alpha_b_cmd)) < 1e-3  # rad
