"""Measure the autopilot's choice of accelerations for the adaptive law's regressor.

    python tests/benchmarks/accel_choice.py [--duration 20]

The autopilot estimates ydd and psidd by differentiating telemetry (autopilot.estimation).
This compares, on the paper's task through the wire codec (float32 telemetry), the adaptive
law fed (a) that estimate with tau = 0, (b) with tau = 5 ms, and (c) the plant's exact
accelerations at t_k (available only in process: no MAVLink message carries psidd), and
prints the estimate's error against (c) and the tracking each gives.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from autopilot import metrics
from autopilot.config import ControllerSettings, build_controller
from autopilot.core import Actuation, AutopilotCore, measurement_from_odometry
from autopilot.estimation import AccelerationEstimator
from autopilot.reference import PAPER_REFERENCE
from link.codec import PymavlinkCodec
from plant_sim.params import PlantParams
from plant_sim.plant import Plant
from plant_sim.vehicle import odometry_of, rudders_from_controls, stamp_us


def run(mode: str, tau: float, duration: float, dt: float) -> dict[str, float]:
    plant = Plant(PlantParams(dt=dt))
    ctrl = build_controller(ControllerSettings("adaptive"), rudder_limit=1000.0)
    core = AutopilotCore(ctrl, PAPER_REFERENCE, dt, None, rudder_limit=1000.0)
    est = AccelerationEstimator(tau)
    vehicle, autopilot, act = PymavlinkCodec(1, 1), PymavlinkCodec(1, 191), Actuation()
    err_ydd, err_psidd = [], []
    for _ in range(round(duration / dt)):
        s = plant.state()
        meas = measurement_from_odometry(autopilot.decode(vehicle.encode(odometry_of(s, 5.0)))[0].msg)
        estimated = est(meas, dt)
        if not np.isnan(estimated.ydd):
            err_ydd.append(estimated.ydd - s.ydd)
            err_psidd.append(estimated.psidd - s.rdot)
        meas = estimated if mode == "estimated" else dataclasses.replace(meas, ydd=s.ydd, psidd=s.rdot)
        alpha = core.step(meas)
        cmd = vehicle.decode(autopilot.encode(act.command(stamp_us(plant.k, dt), *alpha)))[0].msg
        plant.step(rudders_from_controls(cmd.controls, 1000.0))
    tr = core.trace()
    steady = metrics.steady_window(tr["t"], duration / 2)
    e_y, e_psi = np.array(err_ydd), np.array(err_psidd)
    return {"e_y": metrics.rms(tr["e_y"][steady]), "e_psi": metrics.rms(tr["e_psi"][steady]),
            "ydd_err_rms": float(np.sqrt(np.mean(e_y[len(e_y) // 2:] ** 2))),
            "psidd_err_rms": float(np.sqrt(np.mean(e_psi[len(e_psi) // 2:] ** 2)))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    args = ap.parse_args()
    print(f"adaptive law, paper task, {args.duration:g} s, dt {args.dt:g}; steady = second half")
    print(f"{'accelerations':28s} {'RMS e_y':>10s} {'RMS e_psi':>10s} {'ydd err':>10s} {'psidd err':>10s}")
    for label, mode, tau in (("estimated, tau = 0", "estimated", 0.0),
                             ("estimated, tau = 5 ms", "estimated", 5e-3),
                             ("exact (in process only)", "exact", 0.0)):
        r = run(mode, tau, args.duration, args.dt)
        print(f"{label:28s} {r['e_y']:10.3g} {r['e_psi']:10.3g} {r['ydd_err_rms']:10.3g}"
              f" {r['psidd_err_rms']:10.3g}")


if __name__ == "__main__":
    main()
