"""Fuzzy adaptation gain, section III-C, eq (46), as read in docs/model.md section 6.

Per channel (sway y, heading psi) a Mamdani system maps the tracking error e (m or rad) to an
adaptation gain gamma: five triangular input sets NB, NS, ZE, PS, PB on e, five singleton
outputs VS, S, M, L, VL, min/max inference and centroid defuzzification. With singleton
outputs the centroid is the weighted mean of the singletons,

    gamma(e) = sum_k h_k s_k / sum_k h_k,   h_k = max over rules concluding k of mu_rule(e),

(with one rule per output, as in both shipped rule bases, h_k is simply that rule's strength).
The error is clamped to the universe of the input sets, so the outer sets act as shoulders.

Sets, singletons and rules are data (frozen, validated dataclasses). Defaults:
  singletons VS, S, M, L, VL = 0.0005, 0.001, 0.002, 0.004, 0.008: a factor-2 ladder with M the
      paper's fixed gamma = 0.002 (eq 48), so the fuzzy law spans gamma / 4 .. 4 gamma;
  sway input sets: peaks at 0, +/-0.02, +/-0.1 m; heading: 0, +/-0.05, +/-0.3 rad. Chosen from
      the paper's task with the fixed-gain law: |e_y| peaks near 0.14 m and |e_psi| starts at
      0.52 rad (psi0 = 30 degrees) in the first 0.5 s, then stay below about 0.015 m, 0.09 rad;
      so PB/NB cover the start and NS..PS the steady state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from autopilot.controllers.adaptive import PAPER_GAMMA, AdaptiveComputedTorque
from link.description.coefficients import Coefficients

INPUT_LABELS = ("NB", "NS", "ZE", "PS", "PB")
OUTPUT_LABELS = ("VS", "S", "M", "L", "VL")


class FuzzyError(ValueError):
    """A fuzzy system that cannot be evaluated as configured."""


class FuzzySetError(FuzzyError):
    """A membership function or singleton set that is malformed."""


class RuleBaseError(FuzzyError):
    """Rules naming unknown sets, or leaving part of the input universe with no rule firing."""


@dataclass(frozen=True, slots=True)
class Triangle:
    """Triangular membership: 0 at `left` and `right`, 1 at `peak` (left == peak is a shoulder)."""

    left: float
    peak: float
    right: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(x) for x in (self.left, self.peak, self.right)):
            raise FuzzySetError(f"triangle corners must be finite, got {self}")
        if not (self.left <= self.peak <= self.right and self.left < self.right):
            raise FuzzySetError(f"triangle needs left <= peak <= right and left < right, got {self}")

    def degree(self, x: float) -> float:
        return _degree(x, self.left, self.peak, self.right)


def _degree(x: float, a: float, b: float, c: float) -> float:
    """Membership of x in the triangle (a, b, c); a == b (or b == c) is a vertical side at 1."""
    if x < a or x > c:
        return 0.0
    if x <= b:
        return 1.0 if b == a else (x - a) / (b - a)
    return 1.0 if c == b else (c - x) / (c - b)


@dataclass(frozen=True, slots=True)
class InputSets:
    """Named triangles on the error; the universe is [min left, max right]."""

    sets: tuple[Triangle, ...]
    labels: tuple[str, ...] = INPUT_LABELS

    def __post_init__(self) -> None:
        if len(self.sets) != len(self.labels) or len(set(self.labels)) != len(self.labels):
            raise FuzzySetError(f"need one distinct label per input set, got {self.labels} for "
                                f"{len(self.sets)} sets")

    @classmethod
    def symmetric(cls, small: float, big: float) -> InputSets:
        """NB, NS, ZE, PS, PB peaking at -big, -small, 0, small, big; a Ruspini partition."""
        if not (math.isfinite(big) and 0.0 < small < big):
            raise FuzzySetError(f"symmetric sets need 0 < small < big, got small = {small}, big = {big}")
        return cls((Triangle(-big, -big, -small), Triangle(-big, -small, 0.0), Triangle(-small, 0.0, small),
                    Triangle(0.0, small, big), Triangle(small, big, big)))

    @property
    def universe(self) -> tuple[float, float]:
        return min(s.left for s in self.sets), max(s.right for s in self.sets)

    def breakpoints(self) -> list[float]:
        return sorted({x for s in self.sets for x in (s.left, s.peak, s.right)})

    def __getitem__(self, label: str) -> Triangle:
        return self.sets[self.labels.index(label)]


@dataclass(frozen=True, slots=True)
class Singletons:
    """Crisp output values (the adaptation gain gamma) of the labels VS .. VL, increasing."""

    values: tuple[float, ...]
    labels: tuple[str, ...] = OUTPUT_LABELS

    def __post_init__(self) -> None:
        if len(self.values) != len(self.labels) or len(set(self.labels)) != len(self.labels):
            raise FuzzySetError(f"need one distinct label per singleton, got {self.labels} for {self.values}")
        if not all(math.isfinite(v) and v > 0.0 for v in self.values):
            raise FuzzySetError(f"adaptation gains must be positive and finite, got {self.values}")
        if any(b <= a for a, b in zip(self.values, self.values[1:], strict=False)):
            raise FuzzySetError(f"singletons {self.labels} must increase, got {self.values}")


@dataclass(frozen=True, slots=True)
class RuleBase:
    """IF error IS <input label> THEN gamma IS <output label>, one pair per rule."""

    rules: tuple[tuple[str, str], ...]

    def __post_init__(self) -> None:
        if not self.rules:
            raise RuleBaseError("a rule base needs at least one rule")
        if len(set(self.rules)) != len(self.rules):
            raise RuleBaseError(f"duplicate rules in {self.rules}")


PAPER_RULES = RuleBase((("NB", "VS"), ("NS", "S"), ("ZE", "M"), ("PS", "L"), ("PB", "VL")))
"""Section III-C as printed: signed error, NB -> VS ... PB -> VL."""

MAGNITUDE_RULES = RuleBase((("NB", "VL"), ("NS", "M"), ("ZE", "S"), ("PS", "M"), ("PB", "VL")))
"""|e| small -> small gain, large -> large: the usual design (docs/model.md section 6)."""

# gamma / 4 .. 4 gamma around the paper's gamma (scaling by powers of 2 is exact in floats)
DEFAULT_SINGLETONS = Singletons(tuple(PAPER_GAMMA * f for f in (0.25, 0.5, 1.0, 2.0, 4.0)))
DEFAULT_SETS_Y = InputSets.symmetric(0.02, 0.1)  # m
DEFAULT_SETS_PSI = InputSets.symmetric(0.05, 0.3)  # rad


@dataclass(frozen=True, slots=True)
class FuzzyGain:
    """One channel's Mamdani system: error -> gamma (eq 46). Call it with the error."""

    inputs: InputSets
    outputs: Singletons = DEFAULT_SINGLETONS
    rules: RuleBase = PAPER_RULES
    # (lo, hi, ((singleton, ((left, peak, right), ...)), ...)): per output in order, the sets of
    # the rules concluding it, in rule order; the hot path's floats
    plan: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for lin, lout in self.rules.rules:
            if lin not in self.inputs.labels:
                raise RuleBaseError(f"rule ({lin} -> {lout}) names unknown input set {lin!r}; "
                                    f"known: {self.inputs.labels}")
            if lout not in self.outputs.labels:
                raise RuleBaseError(f"rule ({lin} -> {lout}) names unknown output {lout!r}; "
                                    f"known: {self.outputs.labels}")
        self._check_coverage()
        outputs = tuple(
            (value, tuple((t.left, t.peak, t.right) for t in
                          (self.inputs[lin] for lin, lout in self.rules.rules if lout == label)))
            for label, value in zip(self.outputs.labels, self.outputs.values, strict=True))
        object.__setattr__(self, "plan", (*self.inputs.universe, outputs))

    def _check_coverage(self) -> None:
        # The total firing strength is piecewise linear with kinks only at set corners, so it is
        # positive on the whole universe iff it is positive at every corner inside it.
        lo, hi = self.inputs.universe
        used = [self.inputs[lin] for lin, _ in self.rules.rules]
        for x in self.inputs.breakpoints():
            if lo <= x <= hi and sum(t.degree(x) for t in used) <= 0.0:
                raise RuleBaseError(f"no rule fires at error {x}: the rules leave a gap in the universe "
                                    f"[{lo}, {hi}]")

    def __call__(self, e: float) -> float:
        """gamma(e): clamp, fuzzify (triangles), max-aggregate per singleton, centroid."""
        lo, hi, outputs = self.plan
        e = lo if e < lo else hi if e > hi else e  # clamp: the outer sets act as shoulders
        num = den = 0.0
        for value, sets in outputs:
            h = 0.0  # max aggregation of the rules concluding this singleton
            for a, b, c in sets:
                if not (e < a or e > c):  # _degree's own test: off the support (most) it is 0
                    mu = _degree(e, a, b, c)
                    if mu > h:
                        h = mu
            if h:  # a singleton no rule fires for adds exactly 0 to both sums
                num += h * value
                den += h
        return num / den  # weighted mean of singletons; den > 0 by _check_coverage


class FuzzyAdaptiveComputedTorque(AdaptiveComputedTorque):
    """The adaptive law of eq (44) with Gamma from two fuzzy systems, eq (46).

    Everything but the gain is AdaptiveComputedTorque. Gamma = diag(g_y, g_y, g_y, g_y, g_psi,
    g_psi, g_psi, g_psi) with g_y = gain_y(e_y), g_psi = gain_psi(e_psi) each period. The paper
    does not say which parameters each channel's gain drives; here the sway error sets the gain of
    p1..p4 (the alpha_s row of W) and the heading error that of p5..p8 (the alpha_b row).
    With a time-varying Gamma, V of eq (36) gains a term p_tilde^T (d Gamma^-1/dt) p_tilde, so the
    proof of eq (45) no longer applies: boundedness then rests on the projection box.
    """

    name = "fuzzy_adaptive"
    TERM_NAMES = (*AdaptiveComputedTorque.TERM_NAMES, "gamma/y", "gamma/psi")

    def __init__(self, nominal: Coefficients, *, gain_y: FuzzyGain | None = None,
                 gain_psi: FuzzyGain | None = None, **kwargs: Any) -> None:
        self.gain_y = FuzzyGain(DEFAULT_SETS_Y) if gain_y is None else gain_y
        self.gain_psi = FuzzyGain(DEFAULT_SETS_PSI) if gain_psi is None else gain_psi
        super().__init__(nominal, **kwargs)

    def gains(self, e_y: float, e_psi: float) -> tuple[float, ...]:
        g_y, g_psi = self.gain_y(e_y), self.gain_psi(e_psi)  # eq (46), per channel
        return (g_y, g_y, g_y, g_y, g_psi, g_psi, g_psi, g_psi)

    @property
    def gamma_channels(self) -> tuple[float, float]:
        """(g_y, g_psi) used at the last update."""
        g = self.gamma_current
        return g[0], g[4]

    def _term_values(self) -> tuple[float, ...]:
        g = self._gains
        return (*super()._term_values(), g[0], g[4])  # gamma/y, gamma/psi (gamma_channels)
