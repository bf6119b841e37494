"""In-process closed loops for tests: the plant and the autopilot's core in one process.

`run_exact` feeds the controller the plant's float64 state. `run_codec` passes every
ODOMETRY and SET_ACTUATOR_CONTROL_TARGET through the same MAVLink 2 codec as the wire
(float32 fields included), so it must agree with a two-process UDP run step for step.
"""

from __future__ import annotations

import math

from autopilot.controllers.base import Controller, Measurement
from autopilot.core import Actuation, AutopilotCore, measurement_from_odometry
from autopilot.reference import Reference
from link.codec import PymavlinkCodec
from plant_sim.params import PlantParams
from plant_sim.plant import Plant
from plant_sim.vehicle import odometry_of, rudders_from_controls, stamp_us


def exact_measurement(plant: Plant) -> Measurement:
    s = plant.state()
    return Measurement(t=s.t, y=s.y_e, psi=s.psi, v=s.v_g, r=s.r,
                       ydot=s.u_g * math.sin(s.psi) + s.v_g * math.cos(s.psi), ydd=s.ydd, psidd=s.rdot)


def run_exact(params: PlantParams, controller: Controller, reference: Reference,
              steps: int) -> tuple[AutopilotCore, Plant]:
    plant = Plant(params)
    core = AutopilotCore(controller, reference, params.dt)
    for _ in range(steps):
        plant.step(core.step(exact_measurement(plant)))
    return core, plant


def run_codec(params: PlantParams, controller: Controller, reference: Reference, steps: int,
              depth: float = 5.0) -> tuple[AutopilotCore, list[tuple[float, ...]]]:
    plant = Plant(params)
    core = AutopilotCore(controller, reference, params.dt)
    act = Actuation(full_scale=params.rudders.full_scale)
    vehicle, autopilot = PymavlinkCodec(1, 1), PymavlinkCodec(1, 191)
    truth = []
    for _ in range(steps):
        s = plant.state()
        truth.append((s.t, s.x_n, s.y_e, s.psi, s.v, s.r))
        od = autopilot.decode(vehicle.encode(odometry_of(s, depth)))[0].msg
        alpha = core.step(measurement_from_odometry(od))
        cmd = vehicle.decode(autopilot.encode(act.command(stamp_us(plant.k, params.dt), *alpha)))[0].msg
        applied = rudders_from_controls(cmd.controls, params.rudders.full_scale)
        assert applied is not None
        plant.step(applied)
    s = plant.state()
    truth.append((s.t, s.x_n, s.y_e, s.psi, s.v, s.r))
    return core, truth
