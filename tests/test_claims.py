"""Claims as paired comparisons and their verdicts (issue 13, items 3 and 5).

Known answers: each adaptive case is paired with FL at its gains, each fuzzy case with the
fixed-gain case equal in every other setting (a sweep's variants with their own counterparts);
made-up intervals give the verdict rule by hand (some setting below 0 supports, every setting
above 0 refutes, anything else shows neither); a bad --sweep is one line and exit 2.
"""

from __future__ import annotations

import pytest

from autopilot.study import cases as study_cases
from autopilot.study import claims, montecarlo
from tests.procs import one_line_error, run


def test_each_law_is_paired_with_its_counterpart():
    got = claims.pairs(study_cases.CASES)
    assert got["2"] == [("adaptive", "FL l=10/15"), ("adaptive l=5", "FL l=5")]
    assert got["3"] == [("fuzzy (paper rules)", "adaptive"), ("fuzzy (magnitude)", "adaptive"),
                        ("fuzzy (paper rules) l=5", "adaptive l=5"),
                        ("fuzzy (magnitude) l=5", "adaptive l=5")]


def test_a_sweep_pairs_each_variant_with_its_own():
    grid = claims.parse_sweep(["gamma=0.2,20"])
    cases = claims.swept([study_cases.CASES[i] for i in (1, 2, 3)], grid, study_cases.Case)
    assert [c.label for c in cases] == ["FL l=10/15", "adaptive gamma=0.2", "adaptive gamma=20",
                                        "fuzzy (paper rules) gamma=0.2", "fuzzy (paper rules) gamma=20"]
    got = claims.pairs(cases)
    assert got["2"] == [("adaptive gamma=0.2", "FL l=10/15"), ("adaptive gamma=20", "FL l=10/15")]
    assert got["3"] == [("fuzzy (paper rules) gamma=0.2", "adaptive gamma=0.2"),
                        ("fuzzy (paper rules) gamma=20", "adaptive gamma=20")]
    rules = claims.parse_sweep(["rules=VL,M,S,M,VL/S,M,L,M,S"])
    assert rules == [("rules", ["VL,M,S,M,VL", "S,M,L,M,S"])]
    assert claims.parse_sweep(["rules=VS,VL,VL,VL,VS"]) == [("rules", ["VS,VL,VL,VL,VS"])]


def _summary(cis: dict[str, list[float]], lost: tuple[str, ...] = ()) -> dict:
    """Paired differences with these intervals against a comparator whose mean is 10 (delta 0.5);
    the cases named in `lost` left the task on one draw."""
    paired = []
    for case, ci in cis.items():
        d = {"mean": sum(ci) / 2, "ci95": ci, "win_rate": 0.5}
        paired.append({"scenario": "s", "case": case, "against": "base", "e_y_steady_rms": d,
                       "e_psi_steady_rms": d})
    base = {"mean": 10.0}
    rows = [{"scenario": "s", "case": c, "lost": int(c in lost), "e_y_steady_rms": base,
             "e_psi_steady_rms": base} for c in ("base", *cis)]
    return {"paired": paired, "cases": rows}


@pytest.mark.parametrize(("cis", "expected"), [
    ({"a": [-2.0, -1.0], "b": [1.0, 2.0]}, "supported"),  # one setting better by more than delta
    ({"a": [1.0, 2.0], "b": [-0.4, 3.0]}, "refuted"),  # none can be better by delta (0.5)
    ({"a": [-0.3, -0.1]}, "refuted"),  # better, surely, but by less than delta: a claim of "better" fails
    ({"a": [1.0, 2.0], "b": [-1.0, 3.0]}, "not shown"),  # one refutes, one shows neither
    ({"a": [-1.0, 1.0]}, "not shown"),
])
def test_the_verdict_rule(cis, expected):
    (row, _) = montecarlo.verdicts(_summary(cis), {"2": [(c, "base") for c in cis]})
    assert row["verdict"] == expected and row["scenario"] == "s" and row["metric"] == "e_y_steady_rms"
    assert [s["case"] for s in row["settings"]] == list(cis)
    assert all(s["delta"] == 0.5 for s in row["settings"])


def test_a_setting_where_a_law_left_the_task_does_not_count():
    cis = {"a": [-2.0, -1.0], "b": [1.0, 2.0]}
    (row, _) = montecarlo.verdicts(_summary(cis, lost=("a",)), {"2": [(c, "base") for c in cis]})
    assert row["verdict"] == "refuted"  # a's support does not count: a lost a draw
    assert [s["verdict"] for s in row["settings"]] == ["excluded", "refuted"]
    (row, _) = montecarlo.verdicts(_summary(cis, lost=("base",)), {"2": [(c, "base") for c in cis]})
    assert row["verdict"] == "no reasonable setting"
    run = {"metrics": {"finite": True, "e_y": {"steady": {"rms": 0.2}}}}
    assert montecarlo.lost(run) and not montecarlo.lost({"metrics": {"finite": True,
                                                                    "e_y": {"steady": {"rms": 0.05}}}})


@pytest.mark.slow
@pytest.mark.parametrize(("flag", "says"), [("nope=1", "--sweep takes KEY=V1,V2"),
                                            ("phi=0.01", "not strictly positive real")])
def test_a_bad_sweep_is_one_line(flag, says):
    r = run("autopilot.study.command", "--draws", "2", "--duration", "0.1", "--sweep", flag)
    assert r.returncode == 2
    assert says in one_line_error(r.stderr, "auv-compare")
