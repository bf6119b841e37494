"""A tuned rule base for the fuzzy gain (issue 13, item 3): searched on training draws, judged on
held-out draws.

Search space: the symmetric rule bases, one output label (VS .. VL) for NB and PB, one for NS and
PS, one for ZE: 125 candidates (the magnitude rules are one of them), plus the paper's signed
rules for reference; both channels use the same rules, as the shipped ones do.
Objective, on the training draws (`--draws N --seed S`) of the selected scenarios, lower better:
    J = mean over scenarios and draws of (r_y + r_psi) / 2,
    r = steady RMS error of the candidate / that of the fixed-gain law on the same draw,
so J < 1 is better than the fixed gain. The law's other settings are the fixed-gain case's
(lambda = 5 unless --sweep sets it; every --sweep must then give one value).
Judgement: the best candidate beside FL, the fixed gain and the shipped rule bases on held-out
draws (`--held-out M`, seed S + 1: another stream), through the study's paired intervals and
verdicts (claim 3).

    auv-compare --tune-rules --draws 10 --held-out 100 --duration 60 --scenarios authority
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from autopilot.controllers import fuzzy
from autopilot.controllers.fuzzy import OUTPUT_LABELS


def as_text(rules: fuzzy.RuleBase) -> str:
    """A rule base as --rules takes it: the outputs of NB, NS, ZE, PS, PB."""
    return ",".join(dict(rules.rules)[label] for label in fuzzy.INPUT_LABELS)


PAPER_RULES = as_text(fuzzy.PAPER_RULES)  # VS,S,M,L,VL
MAGNITUDE_RULES = as_text(fuzzy.MAGNITUDE_RULES)  # VL,M,S,M,VL
SYMMETRIC = tuple(f"{o},{i},{z},{i},{o}" for o in OUTPUT_LABELS for i in OUTPUT_LABELS for z in OUTPUT_LABELS)
BASE = {"controller": "adaptive", "lambda1": 5.0, "lambda2": 5.0}


def fixed_settings(grid: Sequence[tuple[str, list[Any]]]) -> dict[str, Any]:
    """The tuned law's settings besides its rules: BASE and each --sweep's single value."""
    if any(len(values) != 1 for _, values in grid):
        raise ValueError("--tune-rules takes each --sweep with one value (the law's fixed settings)")
    return {**BASE, **{k: values[0] for k, values in grid}}


def candidates(base: dict[str, Any], make: Callable[[str, dict[str, Any]], Any]) -> tuple[Any, list[Any]]:
    """The fixed-gain case and one fuzzy case per candidate rule base."""
    fixed = make("fixed gain", dict(base))
    fuzzy = {**base, "controller": "fuzzy_adaptive"}
    return fixed, [make(f"rules={r}", {**fuzzy, "rules": r}) for r in (*SYMMETRIC, PAPER_RULES)]


def objective(results: list[dict[str, Any]], fixed: str) -> dict[str, float]:
    """J per candidate label (see the module docstring)."""
    steady = {(r["scenario"], r["case"], r["draw"]):
              (r["metrics"]["e_y"]["steady"]["rms"], r["metrics"]["e_psi"]["steady"]["rms"]) for r in results}
    out: dict[str, list[float]] = {}
    for (scenario, case, draw), (ey, epsi) in steady.items():
        if case == fixed:
            continue
        by, bpsi = steady[scenario, fixed, draw]
        out.setdefault(case, []).append(0.5 * (ey / by + epsi / bpsi))
    return {case: float(np.mean(r)) if np.all(np.isfinite(r)) else float("inf") for case, r in out.items()}


def summary(j: dict[str, float], train: dict[str, Any]) -> dict[str, Any]:
    best = min(j, key=lambda c: j[c])
    return {"best": best.removeprefix("rules="), "J_best": j[best], "J_paper": j[f"rules={PAPER_RULES}"],
            "J_magnitude": j[f"rules={MAGNITUDE_RULES}"], "objective": j, "training": train}
