"""The autopilot's configuration, declared once (link.config.options): the controller, the run, the
loop, the vehicle's rudders and the link's faults; and what is built from it.

Every flag of auv-autopilot, every key of its config file and every line of its --help comes
from these declarations; a launcher (autopilot.launch) passes them through by the same ones.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from autopilot.control.core import AutopilotCore
from autopilot.control.estimation import AccelerationEstimator, CurrentObserver
from autopilot.control.navigator import FAR, Navigator
from autopilot.controllers.adaptive import (
    PAPER_GAMMA,
    PAPER_LAMBDA1,
    PAPER_LAMBDA2,
    PAPER_PHI,
    AdaptiveComputedTorque,
    FilterForm,
    ParameterBox,
    Robust,
    nominal_parameters,
)
from autopilot.controllers.alos import Allocation, AlosController, HeadingGains
from autopilot.controllers.base import Controller
from autopilot.controllers.feedback_linearization import PAPER_LAMBDA, FeedbackLinearization
from autopilot.controllers.fuzzy import (
    DEFAULT_SETS_PSI,
    DEFAULT_SETS_Y,
    INPUT_LABELS,
    MAGNITUDE_RULES,
    OUTPUT_LABELS,
    PAPER_RULES,
    FuzzyAdaptiveComputedTorque,
    FuzzyGain,
    InputSets,
    Singletons,
    Triangle,
)
from autopilot.controllers.fuzzy import RuleBase as FuzzyRules
from autopilot.controllers.trial import TrialLaw
from autopilot.guidance import trials
from autopilot.guidance.capture import Authority
from autopilot.guidance.demand import demand
from autopilot.guidance.los import AlosGains
from autopilot.guidance.manoeuvre import Pilot
from autopilot.guidance.mission import to_route as mission_route
from autopilot.guidance.reference import REFERENCES, ReferenceError, ReferenceName
from autopilot.guidance.route import DEFAULT_RADIUS_L, Route, Waypoint
from autopilot.guidance.route import load as load_route
from autopilot.guidance.trials import RudderPair
from autopilot.runtime.actuation import Actuation, ActuatorConfig
from autopilot.runtime.loop import LoopConfig
from link.config.options import OptionError, Options, Section, Table, build, opt
from link.description.coefficients import PAPER, Coefficients, overridden
from link.description.mission_files import GLOBAL_FRAMES, Mission, MissionFileError
from link.description.mission_files import load as load_mission
from link.description.rudders import RUDDERS, Rudders
from link.description.scale import DT_RANGE_MODEL_S, SCALE, Scale
from link.program.files import InputFileError
from link.wire.endpoint import WAIT, WaitConfig
from link.wire.faults import FAULTS, FaultSpec, faults_from


class ConfigError(OptionError):
    """A controller configuration that names an unknown key or value."""


class ControllerKind(enum.StrEnum):
    FEEDBACK_LINEARIZATION = "feedback_linearization"  # section III-A, eqs (17)-(24)
    ADAPTIVE = "adaptive"  # adaptive computed torque, eqs (25)-(45)
    FUZZY_ADAPTIVE = "fuzzy_adaptive"  # eq (46): gamma per channel from a fuzzy system
    ALOS = "alos"  # adaptive line-of-sight guidance and a heading autopilot (Fossen 2023): the baseline

    @classmethod
    def _missing_(cls, value: object) -> ControllerKind | None:
        return {"fl": cls.FEEDBACK_LINEARIZATION, "fuzzy": cls.FUZZY_ADAPTIVE}.get(str(value))


class RuleBase(enum.StrEnum):
    PAPER = "paper"  # signed error (eq 46 as printed)
    MAGNITUDE = "magnitude"  # |error|


class FilterFormName(enum.StrEnum):
    E_PLUS_PHI_EDOT = "e+phi*edot"
    EDOT_PLUS_PHI_E = "edot+phi*e"


RULES = {RuleBase.PAPER: PAPER_RULES, RuleBase.MAGNITUDE: MAGNITUDE_RULES}


def _scaled(sets: InputSets, factor: float) -> InputSets:
    if factor == 1.0:
        return sets
    return InputSets(tuple(Triangle(t.left * factor, t.peak * factor, t.right * factor) for t in sets.sets),
                     sets.labels)
FILTER_FORMS = {FilterFormName.E_PLUS_PHI_EDOT: FilterForm.E_PLUS_PHI_EDOT,
                FilterFormName.EDOT_PLUS_PHI_E: FilterForm.EDOT_PLUS_PHI_E}


# Stated bounds of the gains (docs/safety.md), far outside anything the laws are run at (the
# paper's: lambda 5-15 1/s, phi 100 s, gamma 0.002) yet small enough that lambda^2 times an error
# of the sanity bounds (link.wire.sanity), or gamma times the regressor, stays a finite float.
# Nonpositive values are the laws' to refuse (by name, with the reason), not these.
GAIN_LIMITS: dict[str, tuple[float, str]] = {
    "lambda1": (1e4, "1/s"), "lambda2": (1e4, "1/s"), "phi": (1e4, "s"), "gamma": (1e6, ""),
    "nominal_scale": (100.0, ""), "box_factor": (100.0, ""), "fuzzy_scale": (1e6, ""),
    "singleton_ratio": (100.0, ""), "accel_tau": (1e3, "s"),
    "look_ahead": (1e4, "L"), "crab_gain": (1e4, "rad/(L s)"), "heading_omega": (1e3, "rad/s"),
}
_ALOS = AlosGains()
_HEADING = HeadingGains()
MIN_NOMINAL_SCALE = 0.01  # the controller's model a hundredth of the paper's, or more


VEHICLE_MISSION = "vehicle"  # --mission: the vehicle's own, downloaded over the mission protocol
# vehicle lengths: a hold's least radius (LOITER_UNLIM), its six sides 5 L long, each long enough
# to turn onto and off at 60 degrees a corner inside the manoeuvres' 60 % of the rudders
HOLD_RADIUS_L = 5.0

@dataclass(frozen=True, slots=True)
class ControllerSettings:
    """Defaults are the paper's (each law holds its own: PAPER_LAMBDA, PAPER_LAMBDA1, ...)."""

    controller: ControllerKind = opt(ControllerKind.FEEDBACK_LINEARIZATION, "the law (fl, fuzzy: aliases)")
    lambda1: float | None = opt(None, f"sway error pole (eq 21); none: FL {PAPER_LAMBDA:g}, adaptive "
                                      f"{PAPER_LAMBDA1:g}", "1/s")
    lambda2: float | None = opt(None, f"yaw error pole (eq 22); none: FL lambda1, adaptive {PAPER_LAMBDA2:g}",
                                "1/s")
    phi: float = opt(PAPER_PHI, "filtered error Y = e + phi e' (eq 35)", "s")
    gamma: float = opt(PAPER_GAMMA, "adaptation gain gamma_i, diag Gamma of eq (44)", "-")
    filter_form: FilterFormName = opt(FilterFormName.E_PLUS_PHI_EDOT, "Y = e + phi e' or e' + phi e")
    rule_base: RuleBase = opt(RuleBase.PAPER, "fuzzy gain rules (eq 46)")
    nominal_scale: float = opt(1.0, "the controller's model: the paper's hydrodynamic terms times this", "-")
    model: Coefficients = opt(PAPER, "override a coefficient of the controller's model, e.g. --model-set "
                                     "Y_v=-0.12 (repeatable; then times --nominal-scale)",
                              flag="--model-set", table=overridden)
    accel_tau: float = opt(0.0, "low-pass of the acceleration estimate (0: backward difference)", "s")
    freeze_when_saturated: bool = opt(True, "hold adaptation while a command is scaled to the range")
    robust: str = opt("none", "robust modification of eq (44): none, sigma:S (sigma-modification, a leak "
                              "sigma Gamma (p_hat - p_hat0)) or deadzone:D (no adaptation while |Y| <= D)")
    box_factor: float = opt(3.0, "projection box: each p_i within this factor of the model's", "-")
    rules: str = opt("", "fuzzy rules as the outputs of NB,NS,ZE,PS,PB, e.g. VL,M,S,M,VL (over "
                         "--rule-base)")
    fuzzy_scale: float = opt(1.0, "the fuzzy input sets' corners times this (both channels)", "-")
    singleton_ratio: float = opt(2.0, "fuzzy singletons VS..VL: gamma times this to the -2..2", "-")
    look_ahead: float = opt(_ALOS.delta, "ALOS look-ahead distance Delta", "L")
    crab_gain: float = opt(_ALOS.gamma, "ALOS crab-angle adaptation gain gamma", "rad/(L s)")
    crab_max: float = opt(_ALOS.beta_max, "ALOS projection bound on the crab estimate", "rad")
    crab_zone: float = opt(_ALOS.zone, "ALOS adapts while |cross-track| < this times Delta (inf: always)",
                           "-")
    allocation: Allocation = opt(_HEADING.allocation, "ALOS rudder direction of the yaw channel")
    heading_omega: float = opt(_HEADING.omega, "ALOS heading loop natural frequency", "rad/s")
    turn_fraction: float = opt(_HEADING.turn_fraction, "ALOS reference yaw rate: at most this of the "
                               "steady turn rate with the rudders at their limit", "-")
    turn_accel_fraction: float = opt(_HEADING.turn_accel_fraction, "ALOS reference yaw acceleration: at most "
                                     "this of the one the rudders' limit gives from rest", "-")

    def __post_init__(self) -> None:
        for name, kind in (("controller", ControllerKind), ("rule_base", RuleBase),
                           ("filter_form", FilterFormName), ("allocation", Allocation)):
            value = getattr(self, name)
            try:
                object.__setattr__(self, name, kind(value))
            except ValueError:
                choices = ", ".join(k.value for k in kind)
                what = name.replace("_", " ")
                raise ConfigError(f"unknown {what} {value!r}; choose from {choices}") from None
        if not (math.isfinite(self.nominal_scale) and self.nominal_scale > 0):
            raise ConfigError(f"nominal_scale must be positive, got {self.nominal_scale}")
        self._check_bounds()
        for name in ("fuzzy_scale", "singleton_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > (1.0 if name == "singleton_ratio" else 0.0)):
                raise ConfigError(f"{name} must be {'> 1' if name == 'singleton_ratio' else 'positive'}, "
                                  f"got {value}")
        if self.rules:
            self.rule_set()  # names every problem of a custom rule base now
        try:
            Robust.parse(self.robust)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        try:
            self.alos_gains()
        except ValueError as e:
            raise ConfigError(str(e)) from None

    def _check_bounds(self) -> None:
        """Each gain at most its GAIN_LIMITS: the commands they make stay finite (a lambda of
        1e300 squares to inf)."""
        for name, (high, unit) in GAIN_LIMITS.items():
            value = getattr(self, name)
            if value is not None and value > high:
                raise ConfigError(f"{name} must be at most {high:g}{' ' + unit if unit else ''}, got {value}")
        if self.nominal_scale < MIN_NOMINAL_SCALE:
            raise ConfigError(f"nominal_scale must be at least {MIN_NOMINAL_SCALE:g}, "
                              f"got {self.nominal_scale}")
        if not (math.isfinite(self.accel_tau) and self.accel_tau >= 0):
            raise ConfigError(f"accel_tau must be >= 0, got {self.accel_tau}")

    def alos_gains(self, limit: float = _HEADING.limit,
                   rate_limit: float | None = _HEADING.rate_limit) -> tuple[AlosGains, HeadingGains]:
        """The ALOS law's guidance and heading gains, for rudders of `limit` (rad) and
        `rate_limit` (rad per model s; None: none)."""
        return (AlosGains(self.look_ahead, self.crab_gain, self.crab_max, self.crab_zone),
                HeadingGains(self.allocation, omega=self.heading_omega, turn_fraction=self.turn_fraction,
                             turn_accel_fraction=self.turn_accel_fraction, limit=limit,
                             rate_limit=rate_limit))

    def rule_set(self) -> FuzzyRules:
        """The fuzzy rule base: `rules` when given (one output label per input set), else by name."""
        if not self.rules:
            return RULES[self.rule_base]
        outputs = [x.strip() for x in self.rules.split(",")]
        if len(outputs) != len(INPUT_LABELS) or not set(outputs) <= set(OUTPUT_LABELS):
            raise ConfigError(f"rules must be {len(INPUT_LABELS)} of {','.join(OUTPUT_LABELS)} (the outputs "
                              f"of {','.join(INPUT_LABELS)}), got {self.rules!r}")
        return FuzzyRules(tuple(zip(INPUT_LABELS, outputs, strict=True)))

    def fuzzy_gains(self) -> tuple[FuzzyGain, FuzzyGain]:
        """The sway and heading systems of eq (46): the shipped sets times fuzzy_scale, singletons
        gamma * singleton_ratio^(-2..2) (the defaults give DEFAULT_SINGLETONS exactly)."""
        outputs = Singletons(tuple(self.gamma * self.singleton_ratio**k for k in (-2, -1, 0, 1, 2)))
        rules = self.rule_set()
        return tuple(FuzzyGain(_scaled(sets, self.fuzzy_scale), outputs, rules)  # type: ignore[return-value]
                     for sets in (DEFAULT_SETS_Y, DEFAULT_SETS_PSI))

    @property
    def gains(self) -> tuple[float, float]:
        """(lambda1, lambda2), 1/s: the ones given, else the paper's for the law."""
        if self.controller is ControllerKind.FEEDBACK_LINEARIZATION:
            l1 = PAPER_LAMBDA if self.lambda1 is None else self.lambda1
            return l1, l1 if self.lambda2 is None else self.lambda2
        return (PAPER_LAMBDA1 if self.lambda1 is None else self.lambda1,
                PAPER_LAMBDA2 if self.lambda2 is None else self.lambda2)

    def nominal(self) -> Coefficients:
        return self.model if self.nominal_scale == 1.0 else self.model.scaled(self.nominal_scale)

    @property
    def needs_accelerations(self) -> bool:
        return self.controller in (ControllerKind.ADAPTIVE, ControllerKind.FUZZY_ADAPTIVE)


class CaptureMode(enum.StrEnum):
    AUTO = "auto"  # on wherever the rudders are limited
    ON = "on"
    OFF = "off"


@dataclass(frozen=True, slots=True)
class RunConfig:
    reference: ReferenceName = opt(ReferenceName.PAPER, "the desired trajectory")
    capture: CaptureMode = opt(CaptureMode.AUTO, "start the reference at the vehicle's state and join "
                               "the path inside the rudders' authority (auto: when they are limited)")
    waypoints: str | None = opt(None, "a route to fly instead of --reference: a CSV (north,east[,radius]) "
                                "or TOML ([[waypoint]]) file, metres in the local frame")
    mission: str | None = opt(None, "a mission to fly instead of --reference: a QGroundControl .plan, "
                              "a QGC WPL 110 .waypoints file, or 'vehicle' (the one the vehicle holds, "
                              "downloaded before arming); the run ends when its last item is reached")
    manoeuvre: str | None = opt(None, "fly standard manoeuvres instead of a path, comma-separated: "
                                "zigzag-10-10, zigzag-20-20, turning-circle-starboard, turning-circle-port, "
                                "pull-out, multisine (autopilot.guidance.trials); the run ends after them")
    manoeuvre_rudders: RudderPair = opt(RudderPair.CORNER, "the rudders a manoeuvre deflects: the steady "
                                        "turn's corner, the yaw pair, the sway pair, or one alone")
    dt: float = opt(1e-3, "nominal control period (lockstep, and the first step)", "model s")
    transient: float = opt(2.0, "run time excluded from the steady metrics", "model s")

    def __post_init__(self) -> None:
        object.__setattr__(self, "reference", ReferenceName(self.reference))
        object.__setattr__(self, "capture", CaptureMode(self.capture))
        try:
            object.__setattr__(self, "manoeuvre_rudders", RudderPair(self.manoeuvre_rudders))
        except ValueError:
            raise OptionError(f"unknown --manoeuvre-rudders {self.manoeuvre_rudders!r}; choose from "
                              f"{', '.join(RudderPair)}") from None
        if self.manoeuvre is not None:
            try:
                trials.parse(self.manoeuvre)
            except trials.TrialError as e:
                raise OptionError(str(e)) from None
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise OptionError(f"--dt must be positive, got {self.dt}")
        low, high = DT_RANGE_MODEL_S
        if not low <= self.dt <= high:
            raise OptionError(f"--dt must be within [{low:g}, {high:g}] model s, got {self.dt}")
        if not (math.isfinite(self.transient) and self.transient >= 0):
            raise OptionError(f"--transient must be >= 0, got {self.transient}")


CONTROL = Section("control", ControllerSettings)
RUN = Section("run", RunConfig)
LOOP = Section("loop", LoopConfig)
ACTUATOR = Section("actuator", ActuatorConfig)
OPTIONS = Options(CONTROL, RUN, LOOP, ACTUATOR, RUDDERS, SCALE, FAULTS, WAIT)


FEASIBLE_WINDOW = 30.0  # model s of the path whose demand is judged before arming
# Of the rudders' limits a planned turn may ask; the law's feedback has the rest. With the realistic
# rudders' 0.1 s lag, FL at lambda = 5 tracks turns at 0.6 within 1e-3 L and saturates past 0.65.
MANOEUVRE_FRACTION = 0.6
FIRST_TURN_FRACTION = 0.85  # of the rudders' limits: an approach's first turn, where a straight follows


@dataclass(frozen=True, slots=True)
class Settings:
    """Everything the autopilot process is configured with, built from its tables."""

    control: ControllerSettings
    run: RunConfig
    loop: LoopConfig
    rudders: Rudders
    faults: FaultSpec | None
    wait: WaitConfig
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    scale: Scale = field(default_factory=Scale)

    def __post_init__(self) -> None:
        self.actuator.check(self.rudders.full_scale)  # a profile too coarse for the rudders' range
        if self.run.manoeuvre is not None:
            self._check_manoeuvre()
            return
        self._check_feasible()

    def _check_manoeuvre(self) -> None:
        """Manoeuvres fly no path: no route, no ALOS; the run lasts until they end (the loop's
        duration becomes their bound)."""
        if self.route_option() is not None:
            raise OptionError(f"--manoeuvre flies no path: give it or {self.route_option()}, not both")
        if self.control.controller is ControllerKind.ALOS:
            raise OptionError("--manoeuvre flies the rudders itself: --controller alos follows a line")
        trial = self.trial()
        object.__setattr__(self, "loop", dataclasses.replace(self.loop, duration=trial.max_duration))
        self.scale.check_period(self.run.dt)

    def trial(self) -> trials.Trial:
        """The manoeuvres of --manoeuvre on the controller's model, inside the rudders' limits."""
        assert self.run.manoeuvre is not None
        r = self.rudders
        limit = None if r.limit is None else min(r.limit, r.full_scale)
        rate = None if r.rate_limit is None else r.rate_limit * self.scale.time  # rad per model s
        try:
            return trials.Trial(trials.parse(self.run.manoeuvre), self.control.nominal(),
                                trials.Authority(limit, rate), self.run.manoeuvre_rudders)
        except trials.TrialError as e:
            raise OptionError(str(e)) from None

    def _check_feasible(self) -> None:
        """A path the rudders cannot fly even on it is refused before arming, where a capture
        is asked for (a run with --capture off may still fly it saturated, as a study does).
        A route needs the rudders' limits to plan its turns inside, and a file that reads."""
        a = self.authority()
        given = self.route_option()
        if given is not None:
            if self.control.controller is ControllerKind.ALOS:
                raise OptionError(f"{given} is flown by the navigator's legs and turns; --controller alos "
                                  "follows --reference line by itself")
            if a is None:
                raise OptionError(f"{given} needs limited rudders to plan its turns inside "
                                  "(--rudders realistic, or --rudder-limit), and --capture auto or on")
            self.route()
            return
        if a is None:
            return
        d = demand(REFERENCES[self.run.reference], a.plant, FEASIBLE_WINDOW, dt=0.01)
        angle, rate = d.fraction(a.limit, a.rate_limit or math.inf)
        if angle > 1.0 or rate > 1.0:
            T = self.scale.time
            limit_rate = "no rate limit" if a.rate_limit is None else f"{a.rate_limit / T:.3g} rad/s"
            raise OptionError(
                f"--reference {self.run.reference} asks {max(d.angle):.3g} rad and {max(d.rate) / T:.3g} "
                f"rad/s of the rudders on the path itself, beyond their {a.limit:.3g} rad and {limit_rate}; "
                "choose --reference flyable or inside, or --capture off to fly it saturated")
        self.scale.check_period(self.run.dt)

    @classmethod
    def from_tables(cls, tables: Mapping[str, Table]) -> Settings:
        return cls(build(ControllerSettings, tables.get("control"), "control"),
                   build(RunConfig, tables.get("run"), "run"), build(LoopConfig, tables.get("loop"), "loop"),
                   build(Rudders, tables.get("rudders"), "rudders"), faults_from(tables.get("faults")),
                   build(WaitConfig, tables.get("wait"), "wait"),
                   build(ActuatorConfig, tables.get("actuator"), "actuator"),
                   build(Scale, tables.get("scale"), "scale"))

    def actuation(self) -> Actuation:
        return Actuation(full_scale=self.rudders.full_scale, cfg=self.actuator, rudders=self.rudders)

    def core(self) -> AutopilotCore:
        """Reference, controller, estimator; commands saturate at the wire's full scale."""
        s, limit = self.control, self.rudders.full_scale
        estimator = AccelerationEstimator(s.accel_tau) if s.needs_accelerations else None
        navigator = self.navigator()
        observer = None if navigator is None else self.observer()
        rate = None if self.rudders.rate_limit is None else self.rudders.rate_limit * self.scale.time
        if self.run.manoeuvre is not None:
            return AutopilotCore(TrialLaw(self.trial()), REFERENCES[ReferenceName.LINE], self.run.dt,
                                 full_scale=limit)
        law = build_controller(s, full_scale=limit, limit=self.rudders.limit, rate_limit=rate)
        return AutopilotCore(law, REFERENCES[self.run.reference],
                             self.run.dt, estimator, full_scale=limit, authority=self.authority(),
                             navigator=navigator, observer=observer)

    def route(self) -> Route | None:
        """The route flown (model lengths): the waypoints file's, the mission file's (about its
        own home, until the vehicle's is known), or the line of --reference line (open-ended)
        where a capture is on; None for the paper's references and for --mission vehicle."""
        radius = DEFAULT_RADIUS_L * self.scale.length
        try:
            if self.run.waypoints is not None:
                return load_route(self.run.waypoints, radius).scaled(self.scale.length)
            if self.run.mission == VEHICLE_MISSION:
                return None  # downloaded once the vehicle is found (attach_mission)
            if self.run.mission is not None:
                try:
                    hold = HOLD_RADIUS_L * self.scale.length
                    metres = mission_route(load_mission(self.run.mission), radius, hold)
                except ReferenceError as e:
                    raise OptionError(f"mission file {self.run.mission}: {e}") from None
                return metres.scaled(self.scale.length)
        except (ReferenceError, InputFileError, MissionFileError) as e:
            raise OptionError(str(e)) from None
        if self.run.reference is ReferenceName.LINE and self.authority() is not None:
            return Route((Waypoint(0.0, 0.0, DEFAULT_RADIUS_L), Waypoint(FAR, 0.0, DEFAULT_RADIUS_L)))
        return None

    def observer(self) -> CurrentObserver:
        """The current's estimate a route is crabbed and planned with, on the nominal model."""
        plant = self.control.nominal()
        a, b = plant.A(), plant.B()
        return CurrentObserver((float(a[0, 0]), float(a[0, 1])), (float(b[0, 0]), float(b[0, 1])), u=1.0)

    def geodetic_mission(self) -> Mission | None:
        """The --mission file's mission if it has latitudes and longitudes: mapped again about
        the vehicle's home once the vehicle is found (ControlLoop), since its local positions
        are from its own origin, which the file's home need not be."""
        if self.run.mission is None or self.run.mission == VEHICLE_MISSION:
            return None
        mission = load_mission(self.run.mission)  # read and checked once already (route())
        return mission if any(i.frame in GLOBAL_FRAMES for i in mission.items) else None

    def attach_mission(self, core: AutopilotCore, mission: Mission) -> Navigator:
        """`mission` flown by `core` from now on: the vehicle's (--mission vehicle), or a file's
        mapped again about the vehicle's home."""
        try:
            length = self.scale.length
            metres = mission_route(mission, DEFAULT_RADIUS_L * length, HOLD_RADIUS_L * length)
        except ReferenceError as e:
            raise OptionError(f"the vehicle's mission: {e}") from None
        navigator = self.navigator(metres.scaled(self.scale.length))
        assert navigator is not None  # a route option needs limited rudders (_check_feasible)
        core.navigator, core.observer = navigator, self.observer()
        return navigator

    def navigator(self, route: Route | None = None) -> Navigator | None:
        route, authority = route or self.route(), self.authority()
        if route is None or authority is None:
            return None
        pilot = Pilot.inside(authority.plant, authority.limit, authority.rate_limit, MANOEUVRE_FRACTION,
                             first_fraction=FIRST_TURN_FRACTION)
        return Navigator(route, pilot, authority, open_end=self.route_option() is None)

    def route_option(self) -> str | None:
        """The option that gives a route file (--waypoints or --mission), None for neither."""
        if self.run.waypoints is not None and self.run.mission is not None:
            raise OptionError("--waypoints and --mission each give the route: give one")
        return "--waypoints" if self.run.waypoints is not None else "--mission" if self.run.mission else None

    def authority(self) -> Authority | None:
        """What a capture may ask of the rudders, None when there is no capture."""
        r, mode = self.rudders, self.run.capture
        if self.control.controller is ControllerKind.ALOS or self.run.manoeuvre is not None:
            return None  # LOS is its own capture: global, from any heading and distance
        if mode is CaptureMode.OFF or (mode is CaptureMode.AUTO and r.limit is None):
            return None
        limit = r.full_scale if r.limit is None else min(r.limit, r.full_scale)
        rate = None if r.rate_limit is None else r.rate_limit * self.scale.time  # rad per model s
        return Authority(self.control.nominal(), limit, rate)


def build_controller(s: ControllerSettings, full_scale: float | None = None, limit: float | None = None,
                     rate_limit: float | None = None) -> Controller:
    """The controller named by s; full_scale (rad) is where the wire saturates the command;
    limit (rad) and rate_limit (rad per model s) are the rudders' (None: none), which ALOS
    keeps its reference inside."""
    if s.controller is ControllerKind.ALOS:
        design = min(x for x in (limit, full_scale, math.inf) if x is not None)
        los, heading = s.alos_gains(_HEADING.limit if math.isinf(design) else design, rate_limit)
        return AlosController(s.nominal(), los, heading)
    l1, l2 = s.gains
    if s.controller is ControllerKind.FEEDBACK_LINEARIZATION:
        return FeedbackLinearization(s.nominal(), lambda1=l1, lambda2=l2)
    kwargs: dict[str, Any] = dict(lambda1=l1, lambda2=l2, phi=s.phi, gamma=s.gamma,
                                  form=FILTER_FORMS[s.filter_form], full_scale=full_scale,
                                  freeze_when_saturated=s.freeze_when_saturated,
                                  hold_without_acceleration=True,  # the first sample has no derivative
                                  rate_limit=rate_limit if s.freeze_when_saturated else None,
                                  robust=Robust.parse(s.robust))
    if s.box_factor != 3.0:  # else the law's own default box (ParameterBox.around, factor 3)
        kwargs["box"] = ParameterBox.around(nominal_parameters(s.nominal()), s.box_factor)
    if s.controller is ControllerKind.ADAPTIVE:
        return AdaptiveComputedTorque(s.nominal(), **kwargs)
    gain_y, gain_psi = s.fuzzy_gains()
    return FuzzyAdaptiveComputedTorque(s.nominal(), gain_y=gain_y, gain_psi=gain_psi, **kwargs)
