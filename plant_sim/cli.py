"""auv-sim: the simulated AUV as a MAVLink 2 vehicle."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from link.cli import EXIT_OK, OneLineParser, defer_signals, run_main
from link.coefficients import PAPER, Coefficients
from link.endpoint import Endpoint
from link.faults import add_fault_args, faults_from
from link.signing import add_signing_args, signing_from
from plant_sim.params import CrossFlowDrag, Current, Drift, ParameterError, PlantParams, Rudders
from plant_sim.plant import Plant
from plant_sim.vehicle import Vehicle, VehicleConfig

PRESETS = {
    # The paper's task: no rudder limit, rate or lag; the wire's full scale is wide enough
    # for the ~200 rad the task asks for (MODEL.md section 3).
    "paper": Rudders(),
    # What a vehicle could fly: +/-0.4 rad (MSS uses 20 degrees), 0.1 s lag, 2 rad/s.
    "realistic": Rudders(limit=0.4, rate_limit=2.0, time_constant=0.1, full_scale=0.4),
}


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-sim", description=__doc__)
    p.add_argument("--connect", default="udpout:127.0.0.1:14540",
                   help="pymavlink connection string (default: send to an offboard controller on 14540)")
    p.add_argument("--system", type=int, default=1)
    p.add_argument("--component", type=int, default=1)
    p.add_argument("--controller-system", type=int, default=1,
                   help="system id of the only controller obeyed (default: the autopilot's, 1)")
    p.add_argument("--controller-component", type=int, default=191,
                   help="its component id (default: the autopilot's, 191)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--speed", type=float, default=1.0, help="realtime: model seconds per wall second")
    p.add_argument("--duration", type=float, default=None, help="model s; default: until stopped")
    p.add_argument("--until-disarmed", action="store_true",
                   help="end the run (exit 0) once the controller that armed the vehicle disarms it")
    p.add_argument("--boot-time", type=float, default=0.0,
                   help="s: the vehicle's clock (time since boot) at the start, as a vehicle that has "
                        "been up that long stamps its telemetry; default 0")
    p.add_argument("--lockstep-timeout", type=float, default=5.0, help="wall s")
    p.add_argument("--lockstep-resend", type=float, default=0.25,
                   help="wall s without the awaited command before the state is sent again")
    p.add_argument("--wait-timeout", type=float, default=60.0, help="wall s for a controller to arm us")
    p.add_argument("--failsafe-timeout", type=float, default=0.5, help="wall s")
    p.add_argument("--telemetry", choices=("odometry", "ardupilot"), default="odometry")
    p.add_argument("--telemetry-rate", type=float, default=50.0, help="Hz of model time")
    p.add_argument("--dt", type=float, default=1e-3, help="control period, model s")
    p.add_argument("--substeps", type=int, default=1, help="RK4 steps per control period")
    p.add_argument("--rudders", choices=sorted(PRESETS), default="paper")
    p.add_argument("--rudder-limit", type=float, help="rad")
    p.add_argument("--rudder-rate", type=float, help="rad/s")
    p.add_argument("--rudder-lag", type=float, help="time constant, s")
    p.add_argument("--full-scale", type=float, help="rad per unit normalized command")
    p.add_argument("--drag", action="store_true", help="cross-flow drag, eqs (5)-(6)")
    p.add_argument("--current-speed", type=float, default=0.0, help="m/s")
    p.add_argument("--current-direction", type=float, default=90.0, help="deg from north, towards")
    p.add_argument("--current-sigma", type=float, default=0.0, help="Gauss-Markov intensity")
    p.add_argument("--current-max", type=float, default=1.0, help="m/s")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drift", type=float, default=0.0, help="relative coefficient change at --drift-time")
    p.add_argument("--drift-time", type=float, default=10.0, help="model s")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a true coefficient, e.g. --set m=0.04 (repeatable)")
    p.add_argument("--y0", type=float, default=0.0, help="m")
    p.add_argument("--psi0", type=float, default=30.0, help="deg")
    p.add_argument("--tlog", type=Path, help="write a MAVProxy-format telemetry log here")
    p.add_argument("--trace", type=Path, help="write the per-step truth (.npz) here")
    p.add_argument("--summary", type=Path, help="write the vehicle summary (.json: refusals, failsafes) here")
    add_signing_args(p)
    add_fault_args(p)
    p.add_argument("--check", action="store_true", help="validate the configuration and exit")
    return p


def parse_overrides(items: list[str], base: Coefficients = PAPER) -> Coefficients:
    values = base.as_dict()
    for item in items:
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or math.isnan(number):
            raise ParameterError(f"--set expects NAME=NUMBER, got {item!r}")
        values[name.strip()] = number
    return Coefficients.from_dict(values)


def rudders_from(args: argparse.Namespace) -> Rudders:
    base = PRESETS[args.rudders]
    changes = {k: v for k, v in (("limit", args.rudder_limit), ("rate_limit", args.rudder_rate),
                                 ("time_constant", args.rudder_lag), ("full_scale", args.full_scale))
               if v is not None}
    return dataclasses.replace(base, **changes)


def plant_params(args: argparse.Namespace) -> PlantParams:
    current = Current(mean=args.current_speed, beta_c=math.radians(args.current_direction),
                      sigma=args.current_sigma, v_max=max(args.current_max, args.current_speed),
                      seed=args.seed)
    return PlantParams(
        coefficients=parse_overrides(args.set), dt=args.dt, substeps=args.substeps,
        drag=CrossFlowDrag() if args.drag else None, current=current,
        drift=Drift(delta=args.drift, ramp_time=args.drift_time), rudders=rudders_from(args),
        y0=args.y0, psi0=math.radians(args.psi0),
    )


def vehicle_config(args: argparse.Namespace) -> VehicleConfig:
    return VehicleConfig(mode=args.mode, speed=args.speed, duration=args.duration,
                         lockstep_timeout=args.lockstep_timeout, lockstep_resend=args.lockstep_resend,
                         wait_timeout=args.wait_timeout,
                         failsafe_timeout=args.failsafe_timeout, telemetry=args.telemetry,
                         telemetry_rate=args.telemetry_rate, controller_system=args.controller_system,
                         controller_component=args.controller_component, boot_time=args.boot_time,
                         until_disarmed=args.until_disarmed)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> int:
        params, cfg = plant_params(args), vehicle_config(args)
        signing, faults = signing_from(args), faults_from(args)
        if args.check:
            return EXIT_OK
        with Endpoint(args.connect, args.system, args.component, tlog=args.tlog, signing=signing,
                      faults=faults) as link:
            vehicle = Vehicle(cfg, Plant(params), link)
            try:
                vehicle.run()
            finally:
                defer_signals()  # a stop from here on must not cut the records short
                if args.trace is not None:
                    vehicle.trace.save(args.trace)
                if args.summary is not None:
                    vehicle.write_summary(args.summary)
        return EXIT_OK

    return run_main("auv-sim", body)


if __name__ == "__main__":
    sys.exit(main())
