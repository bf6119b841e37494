"""The paper's claims as paired comparisons, and the settings swept before a verdict.

Claim 2: the adaptive law (eq 44) tracks better than feedback linearization at equal gains.
Claim 3: the fuzzy adaptation gain (eq 46) tracks better than the fixed gain.
Each adaptive case is judged against the FL case with its gains and model, each fuzzy case
against the fixed-gain case equal to it in every other setting: found from the cases' settings,
so a sweep's variants are paired with their own counterparts. montecarlo.verdicts turns the
paired intervals into verdicts; a claim is refuted only if every setting tried refutes it.

    auv-compare --draws 50 --sweep gamma=0.002,0.2,20 --sweep phi=1,100
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from typing import Any

from autopilot.config import ControllerKind, ControllerSettings, build_controller

CLAIMS = {
    "2": "the adaptive law tracks better than feedback linearization at equal gains",
    "3": "the fuzzy adaptation gain tracks better than the fixed gain",
}
_DEFAULTS = ControllerSettings()
FUZZY_ONLY = ("rule_base", "rules", "fuzzy_scale", "singleton_ratio")


class SweepError(ValueError):
    """A --sweep that names no setting of the laws, or a value they refuse."""


def _fixed_gain(s: ControllerSettings) -> ControllerSettings:
    """The fixed-gain law with every other setting of this fuzzy one."""
    return dataclasses.replace(s, controller=ControllerKind.ADAPTIVE,
                               **{k: getattr(_DEFAULTS, k) for k in FUZZY_ONLY})


def pairs(cases: Sequence[Any]) -> dict[str, list[tuple[str, str]]]:
    """Per claim, the (case, against) labels to compare (cases: objects with .label, .settings)."""
    out: dict[str, list[tuple[str, str]]] = {claim: [] for claim in CLAIMS}
    settings = [(c.label, c.settings) for c in cases]
    for label, s in settings:
        if s.controller is ControllerKind.FUZZY_ADAPTIVE:
            plain = _fixed_gain(s)
            out["3"] += [(label, other) for other, t in settings if t == plain][:1]
        elif s.controller is ControllerKind.ADAPTIVE:
            out["2"] += [(label, other) for other, t in settings if t.controller is
                         ControllerKind.FEEDBACK_LINEARIZATION and t.gains == s.gains
                         and t.nominal() == s.nominal()][:1]
    return {k: v for k, v in out.items() if v}


def parse_sweep(texts: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """KEY=V1,V2,... per --sweep; V1/V2/... for rules (a rule base is itself comma-separated)."""
    known = {f.name for f in dataclasses.fields(ControllerSettings)} - {"controller", "model"}
    grid = []
    for text in texts:
        key, sep, values = text.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in known or not values:
            raise SweepError(f"--sweep takes KEY=V1,V2,... with KEY one of {', '.join(sorted(known))}; "
                             f"got {text!r}")
        sep = "/" if key == "rules" or "/" in values else ","  # a rule base is itself comma-separated
        grid.append((key, [_value(v) for v in values.split(sep)]))
    return grid


def _value(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text.strip()


def swept(cases: Sequence[Any], grid: list[tuple[str, list[Any]]], make: Any) -> list[Any]:
    """Each adaptive case once per point of the grid (labelled by it); FL cases unchanged; the
    fixed-gain law takes only the points' other settings (a fuzzy-only key does not change it).
    `make(label, control)` builds a case; every variant's law is built once here, to refuse early."""
    if not grid:
        return list(cases)
    out: dict[str, Any] = {}
    for case in cases:
        kind = case.settings.controller
        if kind is ControllerKind.FEEDBACK_LINEARIZATION:
            out.setdefault(case.label, case)
            continue
        for point in itertools.product(*(values for _, values in grid)):
            changes = {k: v for k, v in zip((k for k, _ in grid), point, strict=True)
                       if kind is ControllerKind.FUZZY_ADAPTIVE or k not in FUZZY_ONLY}
            label = " ".join([case.label, *(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                                            for k, v in changes.items())])
            if label in out:
                continue
            variant = make(label, {**case.control, **changes})
            try:
                build_controller(variant.settings)  # the law refuses what it cannot run (e.g. SPR)
            except (TypeError, ValueError) as e:
                raise SweepError(f"--sweep {label}: {e}") from None
            out[label] = variant
    return list(out.values())
