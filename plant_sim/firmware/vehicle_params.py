"""The running vehicle's PARAM table: the settings a ground station may read and set, under the
flavor's names (plant_sim.firmware.flavor), each a getter and a setter on the part that holds it.
The protocol that serves them is plant_sim.firmware.param_protocol.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Protocol

from link.wire import messages as m
from plant_sim.firmware.failsafe import Failsafes
from plant_sim.firmware.flavor import Action, Flavor
from plant_sim.firmware.gate import Gate
from plant_sim.firmware.param_protocol import Param
from plant_sim.firmware.rudder_paths import PWM_MAX, PWM_MIN, RudderPaths, Servo
from plant_sim.model.plant import Plant

# ArduSub's FS_GCS_ENABLE values (ArduSub/Parameters.cpp): what the GCS failsafe does
FS_GCS_ENABLE: tuple[Action | str | None, ...] = (None, Action.WARN, Action.DISARM, "ALT_HOLD", "SURFACE")


class Tunable(Protocol):
    """What the table reads and sets: the vehicle (plant_sim.firmware.vehicle.Vehicle, which
    imports this module, hence a protocol)."""

    flavor: Flavor
    plant: Plant
    gate: Gate
    failsafes: Failsafes
    rudder_paths: RudderPaths

    @property
    def full_scale(self) -> float: ...

    @property
    def armed(self) -> bool: ...

    @property
    def telemetry_rate(self) -> float: ...

    def set_telemetry_rate(self, hz: float) -> None: ...


def vehicle_parameters(v: Tunable) -> list[Param]:
    """The running vehicle's settings a ground station may read and set, under the flavor's names."""
    names, real, integer = v.flavor.names, m.MAV_PARAM_TYPE_REAL32, m.MAV_PARAM_TYPE_INT32
    rudders, guard, paths = v.plant.rudders, v.failsafes.guard, v.rudder_paths

    def set_rudders(**change: float | None) -> None:
        rudders.cfg = dataclasses.replace(rudders.cfg, **change)

    def set_controller(system: float | None = None, component: float | None = None) -> None:
        s, c = v.gate.controller
        v.gate.controller = (int(system) if system is not None else s,
                             int(component) if component is not None else c)

    params = [
        Param(names["failsafe_timeout"], real, 0.1, 120.0, lambda: guard.timeout,
              lambda x: setattr(guard, "timeout", x), "s before the failsafe"),
        Param(names["gcs_system"], integer, 1, 255, lambda: v.gate.gcs_system,
              lambda x: setattr(v.gate, "gcs_system", int(x)), "the ground station's system id"),
        Param(names["controller_system"], integer, 1, 255, lambda: v.gate.controller[0],
              lambda x: set_controller(system=x), "the controller's system id"),
        Param(names["controller_component"], integer, 0, 255, lambda: v.gate.controller[1],
              lambda x: set_controller(component=x), "the controller's component id"),
        Param(names["telemetry_rate"], real, 0.1, 1000.0, lambda: v.telemetry_rate,
              v.set_telemetry_rate, "Hz of model time, the controller link's secondary messages"),
        Param(names["rudder_limit"], real, 0.0, v.full_scale, lambda: rudders.cfg.limit or 0.0,
              lambda x: set_rudders(limit=x or None), "rad, 0: none"),
        Param(names["rudder_rate"], real, 0.0, 1000.0, lambda: rudders.cfg.rate_limit or 0.0,
              lambda x: set_rudders(rate_limit=x or None), "rad/s, 0: none"),
    ]
    if v.failsafes.gcs_guard is not None:
        g = v.failsafes.gcs_guard
        params.append(Param(names["gcs_timeout"], real, 1.0, 300.0, lambda: g.timeout,
                            lambda x: setattr(g, "timeout", x), "s before the GCS-loss warning"))
    if v.flavor.name == "ardupilot":
        params.append(Param("FS_GCS_ENABLE", integer, 0, 4, lambda: FS_GCS_ENABLE.index(guard.action),
                            lambda x: setattr(guard, "action", FS_GCS_ENABLE[int(x)]),
                            "0 off, 1 warn, 2 disarm, 3 ALT_HOLD, 4 SURFACE"))
        params.append(Param("RC_OVERRIDE_TIME", real, 0.0, 120.0, lambda: paths.rc_timeout,
                            lambda x: setattr(paths, "rc_timeout", x), "s an RC override holds"))
        params += servo_parameters(paths.servos)
    return [_locked_while_armed(p, v) if _safety(p.name, names) else p for p in params]


def _safety(name: str, names: dict[str, str]) -> bool:
    """Who commands, what limits the rudders and the failsafe, and which way a rudder turns: not
    while armed (a servo's PWM calibration may be trimmed, as on ArduPilot)."""
    keys = ("failsafe_timeout", "gcs_system", "controller_system", "controller_component", "rudder_limit",
            "rudder_rate")
    return name in {names[k] for k in keys} or name == "FS_GCS_ENABLE" or name.endswith("_REVERSED")


def _locked_while_armed(p: Param, v: Tunable) -> Param:
    def check(x: float, rule: Callable[[float], str | None] | None = p.check) -> str | None:
        if v.armed:
            return "cannot change while armed"
        return rule(x) if rule is not None else None

    return dataclasses.replace(p, check=check)


def servo_parameters(servos: tuple[Servo, ...]) -> list[Param]:
    """ArduPilot's SERVOn_MIN/_TRIM/_MAX/_REVERSED for the rudders' servos 1 (stern) and 2 (bow);
    a set that breaks min < trim < max is refused."""
    out = []
    for n, servo in enumerate(servos, start=1):
        for key in ("min", "trim", "max"):
            out.append(Param(f"SERVO{n}_{key.upper()}", m.MAV_PARAM_TYPE_INT32, PWM_MIN, PWM_MAX,
                             lambda s=servo, k=key: getattr(s, k),
                             lambda x, s=servo, k=key: setattr(s, k, int(x)), "us",
                             lambda x, s=servo, k=key: s.problem(**{k: x})))
        out.append(Param(f"SERVO{n}_REVERSED", m.MAV_PARAM_TYPE_INT32, 0, 1,
                         lambda s=servo: float(s.reversed),
                         lambda x, s=servo: setattr(s, "reversed", bool(x)), "0 or 1"))
    return out
