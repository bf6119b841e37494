"""The vehicle's size and speed, which both sides read: the prime system between model and wire."""

from __future__ import annotations

from dataclasses import dataclass

from link.config.options import Section, opt
from link.description.rudders import positive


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
