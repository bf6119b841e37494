"""The vehicle's size and speed, which both sides read: the prime system between model and wire."""

from __future__ import annotations

from dataclasses import dataclass

from link.config.options import Section, opt
from link.description.rudders import ParameterError, positive, within

# Stated bounds (docs/safety.md). A vehicle from a 1 cm model to a 1 km hull, 1 cm/s to 100 m/s:
# beyond them L/U and its products with stamps and rates leave the float32 the wire carries.
LENGTH_RANGE_M = (0.01, 1000.0)
SPEED_RANGE_M_S = (0.01, 100.0)
# The control period in model s (t' = t U / L): above 1 the paper's reference (y_d = 2 sin 2t,
# period pi) is sampled three times a period, too coarse to track; below 1e-5, 1e5 steps a model
# second. On the wire (times L / U) at least 10 us: stamps are whole microseconds (ODOMETRY
# time_usec), so a shorter period rounds by more than 10 %.
DT_RANGE_MODEL_S = (1e-5, 1.0)
MIN_WIRE_PERIOD_S = 1e-5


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
        within("vehicle length", self.length, *LENGTH_RANGE_M, "m")
        within("design speed", self.speed, *SPEED_RANGE_M_S, "m/s")

    def check_period(self, dt: float) -> None:
        """Refuse a control period (model s) whose wire period, dt L / U, whole-us stamps cannot carry."""
        if not dt * self.time >= MIN_WIRE_PERIOD_S:
            raise ParameterError(f"control period dt = {dt:g} model s is {dt * self.time:g} s on the wire "
                                 f"(times L/U = {self.time:g} s); at least {MIN_WIRE_PERIOD_S:g} s "
                                 f"(stamps are whole microseconds)")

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


def control_period(name: str, dt: float) -> None:
    """A control period in model s within DT_RANGE_MODEL_S."""
    within(name, dt, *DT_RANGE_MODEL_S, "model s")
