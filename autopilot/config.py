"""Controller selection by name, with every gain settable by flag or by a JSON config file."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.controllers.adaptive import AdaptiveComputedTorque, FilterForm
from autopilot.controllers.base import Controller
from autopilot.controllers.feedback_linearization import FeedbackLinearization
from autopilot.controllers.fuzzy import (
    DEFAULT_SETS_PSI,
    DEFAULT_SETS_Y,
    MAGNITUDE_RULES,
    PAPER_RULES,
    FuzzyAdaptiveComputedTorque,
    FuzzyGain,
)
from link.coefficients import PAPER, Coefficients

CONTROLLERS = ("feedback_linearization", "adaptive", "fuzzy_adaptive")
ALIASES = {"fl": "feedback_linearization", "fuzzy": "fuzzy_adaptive"}
RULE_BASES = {"paper": PAPER_RULES, "magnitude": MAGNITUDE_RULES}
FILTER_FORMS = {"e+phi*edot": FilterForm.E_PLUS_PHI_EDOT, "edot+phi*e": FilterForm.EDOT_PLUS_PHI_E}
PAPER_GAINS = {"feedback_linearization": (5.0, 5.0), "adaptive": (10.0, 15.0)}  # sections IV-B, IV-C


class ConfigError(ValueError):
    """A controller configuration that names an unknown key or value."""


@dataclass(frozen=True, slots=True)
class ControllerSettings:
    """Defaults are the paper's: lambda = 5 for feedback linearization (IV-B); phi = 100,
    gamma_i = 0.002, lambda1 = 10, lambda2 = 15 for the adaptive laws (eqs 47-50)."""

    controller: str = "feedback_linearization"
    lambda1: float | None = None  # 1/s; None: the paper's for the controller
    lambda2: float | None = None  # 1/s
    phi: float = 100.0  # s (Y = e + phi e') or 1/s (Y = e' + phi e)
    gamma: float = 0.002  # diag Gamma of eq (44)
    filter_form: str = "e+phi*edot"
    rule_base: str = "paper"  # fuzzy_adaptive: "paper" (signed error) or "magnitude"
    nominal_scale: float = 1.0  # the controller's model: the paper's hydrodynamic terms times this
    accel_tau: float = 0.0  # s, low-pass of the acceleration estimate (0: plain backward difference)
    freeze_when_saturated: bool = True

    def __post_init__(self) -> None:
        name = ALIASES.get(self.controller, self.controller)
        if name not in CONTROLLERS:
            raise ConfigError(f"unknown controller {self.controller!r}; choose from {', '.join(CONTROLLERS)}")
        object.__setattr__(self, "controller", name)
        if self.rule_base not in RULE_BASES:
            raise ConfigError(f"unknown rule base {self.rule_base!r}; choose from {', '.join(RULE_BASES)}")
        if self.filter_form not in FILTER_FORMS:
            forms = ", ".join(FILTER_FORMS)
            raise ConfigError(f"unknown filter form {self.filter_form!r}; choose from {forms}")
        if not (math.isfinite(self.nominal_scale) and self.nominal_scale > 0):
            raise ConfigError(f"nominal_scale must be positive, got {self.nominal_scale}")

    @property
    def gains(self) -> tuple[float, float]:
        base = PAPER_GAINS["feedback_linearization" if self.controller == "feedback_linearization"
                           else "adaptive"]
        l1 = base[0] if self.lambda1 is None else self.lambda1
        l2 = (l1 if self.controller == "feedback_linearization" else base[1]) if self.lambda2 is None \
            else self.lambda2
        return l1, l2

    def nominal(self) -> Coefficients:
        return PAPER if self.nominal_scale == 1.0 else PAPER.scaled(self.nominal_scale)

    @property
    def needs_accelerations(self) -> bool:
        return self.controller != "feedback_linearization"

    @classmethod
    def from_file(cls, path: Path, **overrides: Any) -> ControllerSettings:
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise ConfigError(f"cannot read controller config {path}: {e}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"controller config {path} must hold a JSON object")
        return cls.from_mapping({**data, **overrides}, source=str(path))

    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str = "config") -> ControllerSettings:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            names = ", ".join(unknown)
            raise ConfigError(f"unknown key(s) {names} in {source}; known: {', '.join(sorted(known))}")
        try:
            return cls(**data)
        except TypeError as e:
            raise ConfigError(f"bad value in {source}: {e}") from None


def build_controller(s: ControllerSettings, rudder_limit: float | None = None) -> Controller:
    """The controller named by s; rudder_limit (rad) is where the wire saturates the command."""
    l1, l2 = s.gains
    if s.controller == "feedback_linearization":
        return FeedbackLinearization(s.nominal(), lambda1=l1, lambda2=l2)
    kwargs: dict[str, Any] = dict(lambda1=l1, lambda2=l2, phi=s.phi, gamma=s.gamma,
                                  form=FILTER_FORMS[s.filter_form], rudder_limit=rudder_limit,
                                  freeze_when_saturated=s.freeze_when_saturated,
                                  hold_without_acceleration=True)  # the first sample has no derivative
    if s.controller == "adaptive":
        return AdaptiveComputedTorque(s.nominal(), **kwargs)
    rules = RULE_BASES[s.rule_base]
    return FuzzyAdaptiveComputedTorque(s.nominal(), gain_y=FuzzyGain(DEFAULT_SETS_Y, rules=rules),
                                       gain_psi=FuzzyGain(DEFAULT_SETS_PSI, rules=rules), **kwargs)
