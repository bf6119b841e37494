"""The rudders both processes read: the simulator to move them, the autopilot to scale its
commands onto the wire (`full_scale`, rad per unit of a normalized control), and the presets.

A preset is a table of Rudders keys, layered under a config file and the flags
(link.config.options.merge), never applied by changing parsed arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

from link.config.options import Section, Table, opt

WIRE_FULL_SCALE_RAD = 1000.0  # the paper's preset: wide enough for the ~140 rad its task asks for
MAX_FULL_SCALE_RAD = 10 * WIRE_FULL_SCALE_RAD  # beyond, a normalized command is a vanishing float32


class ParameterError(ValueError):
    """A vehicle configuration that cannot be simulated."""


def positive(name: str, value: float) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a positive finite number, got {value!r}")


def within(name: str, value: float, low: float, high: float, unit: str = "") -> None:
    """`value` in [low, high]: a stated range, so that nothing derived from it overflows."""
    if not isinstance(value, int | float) or not math.isfinite(value) or not low <= value <= high:
        raise ParameterError(f"{name} must be within [{low:g}, {high:g}]{' ' + unit if unit else ''}, "
                             f"got {value!r}")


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
        if self.full_scale > MAX_FULL_SCALE_RAD:
            raise ParameterError(f"rudder full_scale must be at most {MAX_FULL_SCALE_RAD:g} rad, "
                                 f"got {self.full_scale!r}")
        if self.limit is not None and self.limit > self.full_scale:
            raise ParameterError(
                f"rudder limit {self.limit} rad exceeds the wire's full scale {self.full_scale} rad"
            )


RUDDERS = Section("rudders", Rudders)  # both sides read this section


RUDDER_PRESETS: MappingProxyType[str, Table] = MappingProxyType({
    # The paper's task: no rudder limit, rate or lag (docs/model.md section 3).
    "paper": {},
    # What a vehicle could fly: +/-0.4 rad (MSS uses 20 degrees), 0.1 s lag, 2 rad/s; the
    # range is the wire's full scale.
    "realistic": {"limit": 0.4, "rate_limit": 2.0, "time_constant": 0.1, "full_scale": 0.4},
})
