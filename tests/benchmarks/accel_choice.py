"""Measure the autopilot's choice of accelerations for the adaptive law's regressor.

    python tests/benchmarks/accel_choice.py [--duration 20]

The autopilot estimates ydd and psidd by differentiating telemetry (autopilot.control.estimation).
This compares, on the paper's task through the wire codec (float32 telemetry), the adaptive
law fed (a) that estimate with tau = 0, (b) with tau = 5 ms, and (c) the plant's exact
accelerations at t_k (available only in process: no MAVLink message carries psidd), and
prints the estimate's error against (c) and the tracking each gives.
"""

from __future__ import annotations

import argparse

import numpy as np

from autopilot.control.estimation import AccelerationEstimator
from autopilot.controllers.base import Measurement
from autopilot.recording import metrics
from autopilot.study import cosim
from plant_sim.model.plant import PlantState


def run(mode: str, tau: float, duration: float, dt: float) -> dict[str, float]:
    tables = cosim.tables_for("nominal", dt, control={"controller": "adaptive", "accel_tau": tau})
    est = AccelerationEstimator(tau)  # beside the autopilot's own, to score it against the truth
    err_ydd, err_psidd = [], []

    def measure(meas: Measurement, s: PlantState) -> Measurement:
        estimated = est(meas, dt)
        if not np.isnan(estimated.ydd):
            err_ydd.append(estimated.ydd - s.ydd)
            err_psidd.append(estimated.psidd - s.rdot)
        return meas if mode == "estimated" else meas._replace(ydd=s.ydd, psidd=s.rdot)

    sim = cosim.CoSimulation(tables, measure)
    if mode == "exact":
        sim.core.estimator = None  # the plant's accelerations go to the law as they are
    sim.run(duration)
    core = sim.core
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
