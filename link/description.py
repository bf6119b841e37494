"""What both sides know of the vehicle and the task: rudders, size, presets, the scenarios.

The rudders are part of the vehicle description both processes read: the simulator to move
them, the autopilot to scale its commands onto the wire (`full_scale`, rad per unit of a
normalized control). A preset is a table of Rudders keys; a scenario is a table per
section (vehicle side: plant, rudders; autopilot side: control, run) that each side reads
its own sections from. Presets and scenarios are data, layered under a config file and the
flags (link.options.merge), never applied by changing parsed arguments.

A config file (`--config FILE`, TOML or JSON) holds the same sections, e.g.

    [rudders]
    limit = 0.4
    [plant.current]
    mean = 0.2
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from link.options import OptionError, Options, Section, Table, merge, opt, read_table

WIRE_FULL_SCALE_RAD = 1000.0  # the paper's preset: wide enough for the ~140 rad its task asks for


class ParameterError(ValueError):
    """A vehicle configuration that cannot be simulated."""


def positive(name: str, value: float) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a positive finite number, got {value!r}")


def optional_positive(name: str, value: float | None) -> None:
    if value is not None:
        positive(name, value)


@dataclass(frozen=True, slots=True)
class Rudders:
    """Rudder actuators; None means absent (the paper preset has no limit, rate or lag)."""

    limit: float | None = opt(None, "|alpha| <= limit", "rad", flag="--rudder-limit")
    rate_limit: float | None = opt(None, "rudder rate limit", "rad/s", flag="--rudder-rate")
    time_constant: float | None = opt(None, "first-order rudder lag", "s", flag="--rudder-lag")
    full_scale: float = opt(WIRE_FULL_SCALE_RAD, "a normalized command of 1.0 on the wire", "rad",
                            flag="--full-scale")

    def __post_init__(self) -> None:
        optional_positive("rudder limit", self.limit)
        optional_positive("rudder rate_limit", self.rate_limit)
        optional_positive("rudder time_constant", self.time_constant)
        positive("rudder full_scale", self.full_scale)
        if self.limit is not None and self.limit > self.full_scale:
            raise ParameterError(
                f"rudder limit {self.limit} rad exceeds the wire's full scale {self.full_scale} rad"
            )


RUDDERS = Section("rudders", Rudders)  # both sides read this section


@dataclass(frozen=True, slots=True)
class Scale:
    """The vehicle's size and speed: the prime system (eqs 3-4) between the model and the wire.

    The plant and the controllers work in the paper's nondimensional units (lengths in L, time
    in L/U); MAVLink carries SI. At the wire (the vehicle's publisher, the autopilot's intake)
    a length is times L, a speed times U, a yaw rate times U/L, a time (stamps, periods) times
    L/U; angles and rudder angles are the same in both. L = U = 1 is the paper's vehicle.
    """

    length: float = opt(1.0, "the vehicle's length L", "m", flag="--vehicle-length")
    speed: float = opt(1.0, "its design speed U", "m/s", flag="--design-speed")

    def __post_init__(self) -> None:
        positive("vehicle length", self.length)
        positive("design speed", self.speed)

    @property
    def unit(self) -> bool:
        """The paper's vehicle (L = U = 1): model units are SI, nothing to scale."""
        return self.length == 1.0 and self.speed == 1.0

    @property
    def time(self) -> float:
        """SI seconds per model second, L / U."""
        return self.length / self.speed

    @property
    def rate(self) -> float:
        """rad/s per model rad per model s, U / L."""
        return self.speed / self.length


SCALE = Section("scale", Scale)  # both sides read this section
NONDIMENSIONAL = Scale()

RUDDER_PRESETS: MappingProxyType[str, Table] = MappingProxyType({
    # The paper's task: no rudder limit, rate or lag (MODEL.md section 3).
    "paper": {},
    # What a vehicle could fly: +/-0.4 rad (MSS uses 20 degrees), 0.1 s lag, 2 rad/s; the
    # range is the wire's full scale.
    "realistic": {"limit": 0.4, "rate_limit": 2.0, "time_constant": 0.1, "full_scale": 0.4},
})


@dataclass(frozen=True, slots=True)
class Scenario:
    """A column of the comparison study: tables for the sections both sides read."""

    name: str
    description: str
    tables: dict[str, Table]  # read only (a dict, not a mapping proxy: runs are sent to workers)


def _scenario(name: str, description: str, **tables: Table) -> Scenario:
    return Scenario(name, description, tables)


SCENARIOS: MappingProxyType[str, Scenario] = MappingProxyType({s.name: s for s in (
    _scenario("nominal", "the paper's task, exact model"),
    _scenario("model_off", "controller's model 30 % off the plant", control={"nominal_scale": 1.3}),
    _scenario("current", "ocean current 0.2 m/s east + Gauss-Markov (sigma 0.05)",
              plant={"current": {"mean": 0.2, "sigma": 0.05, "v_max": 0.4, "seed": 1}}),
    _scenario("drift", "plant coefficients drift +30 % over 10 s",
              plant={"drift": {"delta": 0.3, "ramp_time": 10.0}}),
    _scenario("drag", "cross-flow drag on (unmodelled)", plant={"drag": {}}),
    _scenario("realistic", "rudders +/-0.4 rad, 2 rad/s, lag 0.1 s; flyable reference, psi0 = 20 deg",
              rudders=RUDDER_PRESETS["realistic"], plant={"psi0": 20.0}, run={"reference": "flyable"}),
    # Inside authority (issue 13): the plant's demand on the reference, computed by
    # autopilot.launch.authority, is 32 % of the rudders' +/-0.4 rad and 3 % of their 2 rad/s;
    # with the current at its clip (0.025 m/s, held by sway: the heading is the reference's) 69 %.
    # psi0 = 11.31 deg starts on the reference's heading, atan(0.2): a start 3.7 deg off it
    # saturates the rudders and leaves the laws at lambda 10/15 in a limit cycle at the limits;
    # 8.7 deg off, or 0.2 m off, leaves every law saturated for good (measured, 60 s runs).
    _scenario("authority", "realistic rudders; y_d = 0.5 sin 0.4t (demand 32 % of the limit), started "
              "on its heading",
              rudders=RUDDER_PRESETS["realistic"], plant={"psi0": 11.31}, run={"reference": "inside"}),
    _scenario("authority_current", "as authority, current 0.015 m/s east + Gauss-Markov (sigma 0.003), "
              "at most 0.025 m/s (demand <= 69 %)", rudders=RUDDER_PRESETS["realistic"],
              plant={"psi0": 11.31, "current": {"mean": 0.015, "sigma": 0.003, "v_max": 0.025, "seed": 1}},
              run={"reference": "inside"}),
)})


def add_preset_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("presets (layered: scenario, then --rudders, then --config, then the flags)")
    g.add_argument("--scenario", choices=list(SCENARIOS), help="a scenario of the study (default: none)")
    g.add_argument("--rudders", choices=list(RUDDER_PRESETS), help="rudder preset (default: paper)")
    g.add_argument("--config", type=Path, metavar="FILE",
                   help="TOML or JSON: a table per section, keys as the flags below (default: none)")


def layered(options: Options, ns: argparse.Namespace) -> dict[str, Table]:
    """The tables of `options`' sections: scenario < rudder preset < config file < flags."""
    names = [s.name for s in options.sections]
    scenario = SCENARIOS[ns.scenario].tables if getattr(ns, "scenario", None) else {}
    preset = {"rudders": RUDDER_PRESETS[ns.rudders]} if getattr(ns, "rudders", None) else {}
    file: dict[str, Any] = read_table(ns.config) if getattr(ns, "config", None) else {}
    foreign = sorted(set(file) - set(names))
    if foreign:
        raise OptionError(f"unknown section(s) {', '.join(foreign)} in {ns.config}; "
                          f"known: {', '.join(names)}")
    return merge({k: v for k, v in scenario.items() if k in names}, preset, file, options.tables(ns))
