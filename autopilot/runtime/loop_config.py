"""What the control loop is told: how long it controls, and every timeout it waits by."""

from __future__ import annotations

import math
from dataclasses import dataclass

from link.config.options import opt


@dataclass(frozen=True, slots=True)
class LoopConfig:
    duration: float = opt(20.0, "run time to control (counted from the first state controlled)", "model s")
    wait_timeout: float = opt(30.0, "wait for the vehicle's first heartbeat", "wall s")
    telemetry_timeout: float = opt(5.0, "telemetry silence that ends the run", "wall s")
    hold_timeout: float = opt(0.3, "telemetry silence before neutral commands", "wall s")
    ack_timeout: float = opt(3.0, "wait for COMMAND_ACK, over retries", "wall s")
    map_every: int = opt(20, "steps between path points in the recording")
    progress: float | None = opt(None, "log the run time every this many s", "model s")
    rearm: bool = opt(False, "re-arm once a vehicle that someone else disarmed (else the run ends, exit 3)")
    preflight: bool = opt(True,
                          "check the vehicle's state telemetry before arming (autopilot.runtime.preflight)")
    min_rate: float = opt(5.0, "pre-flight: the slowest state telemetry the law is run on",
                          "Hz of vehicle time")
    preflight_timeout: float = opt(3.0, "pre-flight: wait for the vehicle's first state", "wall s")
    slow_unread: bool = opt(True, "ask the vehicle for the messages this autopilot does not read at 1 Hz "
                                   "on its link (SET_MESSAGE_INTERVAL; autopilot.runtime.streams)")

    def __post_init__(self) -> None:
        for name in ("duration", "wait_timeout", "telemetry_timeout", "ack_timeout", "min_rate",
                     "preflight_timeout"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"--{name.replace('_', '-')} must be positive, got {value}")
        if not (math.isfinite(self.hold_timeout) and 0 < self.hold_timeout < self.telemetry_timeout):
            raise ValueError(f"--hold-timeout must be positive and below --telemetry-timeout "
                             f"({self.telemetry_timeout:g} s), got {self.hold_timeout}")
