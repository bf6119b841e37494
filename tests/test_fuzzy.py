"""Fuzzy adaptation gain (section III-C, eq 46): hand-written Mamdani evaluation against scikit-fuzzy.

The reference evaluation uses only scikit-fuzzy's own pieces: trimf for the input sets, an
output universe holding each singleton as a spike, np.fmin implication, np.fmax aggregation
and skfuzzy.defuzz(..., "centroid"). A spike of width 2h on an evenly spaced triple of points
has its centroid exactly at the singleton, so the library computes the Mamdani centroid of
singletons independently of the code under test.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from autopilot.controllers.fuzzy import (
    DEFAULT_SETS_PSI,
    DEFAULT_SETS_Y,
    DEFAULT_SINGLETONS,
    MAGNITUDE_RULES,
    PAPER_RULES,
    FuzzyError,
    FuzzyGain,
    FuzzySetError,
    InputSets,
    RuleBase,
    RuleBaseError,
    Singletons,
    Triangle,
)

skfuzzy = pytest.importorskip("skfuzzy")

SHARED_RULES = RuleBase((("NB", "VS"), ("NS", "M"), ("ZE", "M"), ("PS", "M"), ("PB", "VL")))
"""Three rules concluding M: with WIDE_SETS several fire together, exercising max aggregation."""

WIDE_SETS = InputSets((Triangle(-1.0, -1.0, 0.0), Triangle(-1.0, -0.5, 0.5), Triangle(-0.5, 0.0, 0.5),
                       Triangle(-0.5, 0.5, 1.0), Triangle(0.0, 1.0, 1.0)))
"""Not a partition: up to four sets overlap, so max and sum aggregation differ."""


def library_gamma(gain: FuzzyGain, e: float) -> float:
    lo, hi = gain.inputs.universe
    x = np.array([min(hi, max(lo, e))])  # the specified clamp to the input universe
    values = gain.outputs.values
    h = 1e-3 * min(b - a for a, b in itertools.pairwise(values))
    universe = np.array(sorted(v + d for v in values for d in (-h, 0.0, h)))
    aggregated = np.zeros_like(universe)
    for lin, lout in gain.rules.rules:
        t = gain.inputs[lin]
        strength = float(skfuzzy.trimf(x, [t.left, t.peak, t.right])[0])
        spike = (universe == values[gain.outputs.labels.index(lout)]).astype(float)
        aggregated = np.fmax(aggregated, np.fmin(strength, spike))  # Mamdani: min, then max
    return float(skfuzzy.defuzz(universe, aggregated, "centroid"))


def error_grid(sets: InputSets) -> np.ndarray:
    lo, hi = sets.universe
    rng = np.random.default_rng(0)
    return np.concatenate([np.linspace(1.5 * lo, 1.5 * hi, 301), sets.breakpoints(),
                           rng.uniform(lo, hi, 200)])


@pytest.mark.parametrize("rules", [PAPER_RULES, MAGNITUDE_RULES, SHARED_RULES],
                         ids=["paper", "magnitude", "shared"])
@pytest.mark.parametrize("sets", [DEFAULT_SETS_Y, DEFAULT_SETS_PSI, WIDE_SETS], ids=["y", "psi", "wide"])
def test_hand_written_evaluation_equals_scikit_fuzzy(rules: RuleBase, sets: InputSets) -> None:
    gain = FuzzyGain(sets, DEFAULT_SINGLETONS, rules)
    for e in error_grid(sets):
        assert gain(float(e)) == pytest.approx(library_gamma(gain, float(e)), rel=0, abs=1e-9), e


def test_paper_rule_base_known_values() -> None:
    g = FuzzyGain(DEFAULT_SETS_PSI)  # peaks at 0, +/-0.05, +/-0.3 rad
    assert g(0.0) == pytest.approx(0.002)  # ZE -> M, the paper's fixed gamma
    assert g(0.3) == pytest.approx(0.008) and g(5.0) == pytest.approx(0.008)  # PB -> VL, clamped
    assert g(-0.3) == pytest.approx(0.0005) and g(-5.0) == pytest.approx(0.0005)  # NB -> VS
    assert g(0.025) == pytest.approx(0.5 * 0.002 + 0.5 * 0.004)  # half ZE, half PS
    values = [g(e) for e in np.linspace(-0.4, 0.4, 161)]
    assert all(b >= a for a, b in itertools.pairwise(values))  # signed error, monotone


def test_magnitude_rule_base_is_even_and_grows_with_the_error() -> None:
    g = FuzzyGain(DEFAULT_SETS_Y, rules=MAGNITUDE_RULES)  # peaks at 0, +/-0.02, +/-0.1 m
    assert g(0.0) == pytest.approx(0.001)  # ZE -> S
    assert g(0.02) == pytest.approx(0.002) and g(-0.02) == pytest.approx(0.002)  # NS, PS -> M
    assert g(0.1) == pytest.approx(0.008) and g(-1.0) == pytest.approx(0.008)  # NB, PB -> VL
    es = np.linspace(0.0, 0.15, 61)
    assert [g(e) for e in es] == pytest.approx([g(-e) for e in es], abs=1e-15)
    assert all(g(b) >= g(a) for a, b in itertools.pairwise(es))


def test_shared_conclusions_aggregate_by_max_not_sum() -> None:
    g = FuzzyGain(WIDE_SETS, rules=SHARED_RULES)
    # At e = -0.25: NB 0.25 -> VS; NS 0.75, ZE 0.5, PS 0.25 -> M, whose height is max = 0.75.
    assert g(-0.25) == pytest.approx((0.25 * 0.0005 + 0.75 * 0.002) / 1.0, rel=1e-12)
    summed = (0.25 * 0.0005 + 1.5 * 0.002) / 1.75  # what a rule-by-rule weighted mean would give
    assert abs(g(-0.25) - summed) > 1e-5


def test_evaluation_takes_microseconds() -> None:
    g = FuzzyGain(DEFAULT_SETS_PSI)
    n = 20000
    start = time.perf_counter()
    for i in range(n):
        g(0.0001 * (i % 600) - 0.03)
    per_call_us = (time.perf_counter() - start) / n * 1e6
    assert per_call_us < 50.0  # measured about 3 us on the project's 2-core machine


def test_sets_and_singletons_are_validated() -> None:
    with pytest.raises(FuzzySetError, match="left <= peak <= right"):
        Triangle(0.0, -1.0, 1.0)
    with pytest.raises(FuzzySetError, match="finite"):
        Triangle(0.0, float("nan"), 1.0)
    with pytest.raises(FuzzySetError, match="0 < small < big"):
        InputSets.symmetric(0.2, 0.1)
    with pytest.raises(FuzzySetError, match="must increase"):
        Singletons((0.001, 0.002, 0.002, 0.004, 0.008))
    with pytest.raises(FuzzySetError, match="positive"):
        Singletons((-0.001, 0.002, 0.003, 0.004, 0.008))
    with pytest.raises(FuzzySetError, match="one distinct label"):
        InputSets(DEFAULT_SETS_Y.sets[:4])


def test_rule_bases_are_validated() -> None:
    with pytest.raises(RuleBaseError, match="unknown input set 'ZZ'"):
        FuzzyGain(DEFAULT_SETS_Y, rules=RuleBase((("ZZ", "M"),)))
    with pytest.raises(RuleBaseError, match="unknown output 'XL'"):
        FuzzyGain(DEFAULT_SETS_Y, rules=RuleBase((("ZE", "XL"),)))
    with pytest.raises(RuleBaseError, match="no rule fires"):
        FuzzyGain(DEFAULT_SETS_Y, rules=RuleBase((("ZE", "M"),)))  # nothing covers |e| > 0.02 m
    with pytest.raises(RuleBaseError, match="at least one rule"):
        RuleBase(())
    with pytest.raises(RuleBaseError, match="duplicate"):
        RuleBase((("ZE", "M"), ("ZE", "M")))
    assert issubclass(RuleBaseError, FuzzyError) and issubclass(FuzzyError, ValueError)
