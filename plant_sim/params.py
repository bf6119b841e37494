"""Frozen, validated configuration of the simulated vehicle."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from link.coefficients import PAPER, Coefficients


class ParameterError(ValueError):
    """A plant configuration that cannot be simulated."""


def _positive(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{name} must be a positive finite number, got {value!r}")


def _optional_positive(name: str, value: float | None) -> None:
    if value is not None:
        _positive(name, value)


@dataclass(frozen=True, slots=True)
class CrossFlowDrag:
    """Strip-theory cross-flow drag, eqs (5)-(6) with the lever arm z in the yaw integral.

    Nondimensional lengths (/ L): the hull runs from `tail` to `nose` about the origin.
    """

    cd: float = 0.5  # cross-flow drag coefficient Cd_y, -
    height: float = 0.1  # hull height h(z), constant, / L
    tail: float = -0.5  # / L
    nose: float = 0.5  # / L
    strips: int = 8  # Gauss-Legendre points

    def __post_init__(self) -> None:
        _positive("drag cd", self.cd)
        _positive("drag height", self.height)
        if not self.tail < self.nose:
            raise ParameterError(f"drag tail {self.tail} must lie behind nose {self.nose}")
        if not isinstance(self.strips, int) or not 1 <= self.strips <= 64:
            raise ParameterError(f"drag strips must be an integer in 1..64, got {self.strips!r}")


@dataclass(frozen=True, slots=True)
class Current:
    """Ocean current in the earth frame: speed Vc (m/s) towards beta_c (rad from north).

    Vc = mean + a first-order Gauss-Markov process, Vc' = -mu Vc + w, w ~ N(0, sigma^2)
    (Fossen), sampled exactly once per control period and clipped to [v_min, v_max].
    """

    mean: float = 0.0  # m/s
    beta_c: float = math.pi / 2  # rad, direction the current flows towards (pi/2: east)
    sigma: float = 0.0  # m/s / sqrt(s), white-noise intensity
    mu: float = 0.1  # 1/s, inverse time constant
    v_min: float = 0.0  # m/s
    v_max: float = 1.0  # m/s
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("mean", "beta_c", "sigma", "v_min", "v_max"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"current {name} must be finite")
        if self.sigma < 0:
            raise ParameterError(f"current sigma must be >= 0, got {self.sigma}")
        _positive("current mu", self.mu)
        if not self.v_min <= self.mean <= self.v_max:
            raise ParameterError(
                f"current mean {self.mean} m/s must lie within [v_min, v_max] = [{self.v_min}, {self.v_max}]"
            )


@dataclass(frozen=True, slots=True)
class Drift:
    """Gradual variation of the plant's coefficients: p(t) = p0 (1 + delta min(t/T, 1))."""

    delta: float = 0.0  # relative change at t >= T, -
    ramp_time: float = 10.0  # T, s

    def __post_init__(self) -> None:
        if not math.isfinite(self.delta) or self.delta <= -0.9:
            raise ParameterError(f"drift delta must be finite and > -0.9, got {self.delta}")
        _positive("drift ramp_time", self.ramp_time)

    def factor(self, t: float) -> float:
        return 1.0 + self.delta * min(t / self.ramp_time, 1.0)


@dataclass(frozen=True, slots=True)
class Rudders:
    """Rudder actuators; None means absent (the paper preset has no limit, rate or lag)."""

    limit: float | None = None  # rad, |alpha| <= limit
    rate_limit: float | None = None  # rad/s
    time_constant: float | None = None  # s, first-order lag
    full_scale: float = 1000.0  # rad: a normalized command of 1.0 on the wire

    def __post_init__(self) -> None:
        _optional_positive("rudder limit", self.limit)
        _optional_positive("rudder rate_limit", self.rate_limit)
        _optional_positive("rudder time_constant", self.time_constant)
        _positive("rudder full_scale", self.full_scale)
        if self.limit is not None and self.limit > self.full_scale:
            raise ParameterError(
                f"rudder limit {self.limit} rad exceeds the wire's full scale {self.full_scale} rad"
            )


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Everything the simulator needs. Times in model seconds (t' = t U / L)."""

    coefficients: Coefficients = PAPER
    u: float = 1.0  # cruise speed, m/s (u' = 1)
    dt: float = 1e-3  # control period, s
    substeps: int = 1  # RK4 steps per control period
    drag: CrossFlowDrag | None = None
    current: Current = field(default_factory=Current)
    drift: Drift = field(default_factory=Drift)
    rudders: Rudders = field(default_factory=Rudders)
    y0: float = 0.0  # m
    psi0: float = math.radians(30.0)  # rad
    x0: float = 0.0  # m

    def __post_init__(self) -> None:
        _positive("cruise speed u", self.u)
        _positive("control period dt", self.dt)
        if not isinstance(self.substeps, int) or not 1 <= self.substeps <= 1000:
            raise ParameterError(f"substeps must be an integer in 1..1000, got {self.substeps!r}")
        for name in ("x0", "y0", "psi0"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"initial {name} must be finite")
