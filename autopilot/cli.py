"""auv-autopilot: the trajectory-tracking controller as a MAVLink 2 offboard process."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.config import (
    ALIASES,
    CONTROLLERS,
    FILTER_FORMS,
    RULE_BASES,
    ControllerSettings,
    build_controller,
)
from autopilot.core import Actuation, AutopilotCore
from autopilot.estimation import AccelerationEstimator
from autopilot.loop import ControlLoop, LoopConfig
from autopilot.reference import FLYABLE_REFERENCE, PAPER_REFERENCE, Reference
from autopilot.summary import format_summary, tracking_summary, write_summary
from autopilot.telemetry import Telemetry
from link.cli import EXIT_OK, OneLineParser, defer_signals, run_main
from link.clock import WALL
from link.endpoint import Endpoint
from link.faults import add_fault_args, faults_from
from link.signing import add_signing_args, signing_from

REFERENCES: dict[str, Reference] = {"paper": PAPER_REFERENCE, "flyable": FLYABLE_REFERENCE}
SETTINGS_FLAGS = ("controller", "lambda1", "lambda2", "phi", "gamma", "filter_form", "rule_base",
                  "nominal_scale", "accel_tau")


def default_run_dir() -> Path:
    return Path("logs") / time.strftime("%Y%m%d-%H%M%S")


def add_controller_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("controller (defaults: the paper's gains; flags override --config)")
    g.add_argument("--config", type=Path, help="JSON object of the settings below, e.g. {\"phi\": 50}")
    g.add_argument("--controller", choices=CONTROLLERS + tuple(ALIASES))
    g.add_argument("--lambda1", type=float, help="sway error pole, 1/s (eq 21); FL 5, adaptive 10")
    g.add_argument("--lambda2", type=float, help="yaw error pole, 1/s (eq 22); FL lambda1, adaptive 15")
    g.add_argument("--phi", type=float, help="filtered error Y = e + phi e' (eq 35); 100")
    g.add_argument("--gamma", type=float, help="adaptation gain gamma_i (eq 44); 0.002")
    g.add_argument("--filter-form", choices=sorted(FILTER_FORMS))
    g.add_argument("--rule-base", choices=sorted(RULE_BASES), help="fuzzy gain rules (eq 46)")
    g.add_argument("--nominal-scale", type=float,
                   help="the controller's model: every hydrodynamic coefficient of the paper times this")
    g.add_argument("--accel-tau", type=float, help="s, low-pass of the acceleration estimate; 0")
    p.add_argument("--reference", choices=sorted(REFERENCES), default="paper")
    p.add_argument("--full-scale", type=float, default=1000.0,
                   help="rad per unit normalized rudder command (the vehicle's rudder range)")
    p.add_argument("--duration", type=float, default=20.0,
                   help="run time to control, model s (counted from the first state controlled)")
    p.add_argument("--dt", type=float, default=1e-3, help="nominal control period, model s")
    p.add_argument("--transient", type=float, default=2.0,
                   help="run time excluded from the steady metrics, model s")


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-autopilot", description=__doc__)
    p.add_argument("--connect", default="udpin:0.0.0.0:14540", help="pymavlink connection string")
    p.add_argument("--system", type=int, default=1)
    p.add_argument("--component", type=int, default=191, help="191: MAV_COMP_ID_ONBOARD_COMPUTER")
    add_controller_args(p)
    p.add_argument("--run-dir", type=Path, default=None, help="default: logs/<date-time>")
    p.add_argument("--no-recording", action="store_true", help="no .rrd (summary and trace still written)")
    p.add_argument("--viewer", action="store_true", help="also stream to a spawned rerun viewer")
    p.add_argument("--viewer-url", default=None, help="also stream to a running viewer (gRPC URL)")
    p.add_argument("--wait-timeout", type=float, default=30.0, help="wall s for the vehicle's heartbeat")
    p.add_argument("--telemetry-timeout", type=float, default=5.0, help="wall s of silence that ends the run")
    p.add_argument("--progress", type=float, default=None, help="log the run time every this many model s")
    p.add_argument("--rearm", action="store_true",
                   help="re-arm once a vehicle that someone else disarmed (default: end the run, exit 3)")
    p.add_argument("--truth", type=Path, default=None,
                   help="JSON of true parameter series from a launcher, for the recording only "
                        "(the controller never sees it)")
    p.add_argument("--hold-timeout", type=float, default=0.3,
                   help="wall s of telemetry silence after which rudders are commanded neutral")
    p.add_argument("--tlog", type=Path, default=None, help="also write this side's MAVProxy-format tlog here")
    add_signing_args(p)
    add_fault_args(p)
    return p


def log_truth(tel: Telemetry, path: Path) -> None:
    """{"t": [...], "p_true/1": [...], ...}: drawn beside the estimates, nothing else."""
    try:
        data = json.loads(path.read_text())
        times = [float(t) for t in data.pop("t")]
        series = {name: [float(x) for x in values] for name, values in data.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise ValueError(f"cannot read --truth {path}: {e}") from None
    for i, t in enumerate(times):
        tel.scalars(t, {name: values[i] for name, values in series.items()})


def settings_from(args: argparse.Namespace) -> ControllerSettings:
    given = {k: getattr(args, k) for k in SETTINGS_FLAGS if getattr(args, k) is not None}
    if args.config is not None:
        return ControllerSettings.from_file(args.config, **given)
    return ControllerSettings.from_mapping(given, source="flags")


def build_core(args: argparse.Namespace) -> AutopilotCore:
    for name in ("dt", "full_scale", "duration"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {value}")
    settings = settings_from(args)
    controller = build_controller(settings, rudder_limit=args.full_scale)
    estimator = AccelerationEstimator(settings.accel_tau) if settings.needs_accelerations else None
    return AutopilotCore(controller, REFERENCES[args.reference], args.dt, estimator,
                         rudder_limit=args.full_scale)


def link_summary(loop: ControlLoop, wall: float) -> dict[str, Any]:
    h = loop.health
    intervals = np.array(h.step_intervals) if h.step_intervals else np.zeros(1)
    return {**loop.link.stats,
            "mean_step_ms": round(1e3 * float(intervals.mean()), 4),
            "p99_step_ms": round(1e3 * float(np.percentile(intervals, 99)), 4),
            "mean_compute_us": round(1e6 * h.compute_s / max(h.steps, 1), 2),
            "wall_s": round(wall, 3)}


def finish(args: argparse.Namespace, run_dir: Path, loop: ControlLoop, wall: float) -> dict[str, Any]:
    trace = loop.core.trace()
    np.savez(run_dir / "autopilot_trace.npz", **trace)
    summary = tracking_summary(trace, args.transient)
    summary.update(controller=repr(loop.core.controller), wall_s=wall,
                   steps_per_s=summary["steps"] / wall if wall > 0 else 0.0,
                   link=link_summary(loop, wall), recording_counts=loop.tel.counts(),
                   time=loop.time_bases(),
                   final_terms=loop.core.controller.terms(), safety=loop.safety())
    write_summary(run_dir / "summary.json", summary)
    return summary


def open_telemetry(args: argparse.Namespace, run_dir: Path) -> Telemetry:
    rrd = None if args.no_recording else run_dir / "autopilot.rrd"
    tel = Telemetry(rrd, spawn_viewer=args.viewer, connect_url=args.viewer_url,
                    recording_name=run_dir.name)
    return tel


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> int:
        core = build_core(args)
        run_dir = args.run_dir or default_run_dir()
        cfg = LoopConfig(duration=args.duration, wait_timeout=args.wait_timeout,
                         telemetry_timeout=args.telemetry_timeout, progress=args.progress,
                         hold_timeout=args.hold_timeout, rearm=args.rearm)
        with Endpoint(args.connect, args.system, args.component, tlog=args.tlog, signing=signing_from(args),
                      faults=faults_from(args)) as link:
            # Created once the link is open: a refused start leaves no empty run directory.
            run_dir.mkdir(parents=True, exist_ok=True)
            with open_telemetry(args, run_dir) as tel:
                summary = control(args, cfg, core, link, tel, run_dir)
        print(format_summary(summary))
        return EXIT_OK

    return run_main("auv-autopilot", body)


def control(args: argparse.Namespace, cfg: LoopConfig, core: AutopilotCore, link: Endpoint,
            tel: Telemetry, run_dir: Path) -> dict[str, Any]:
    """Run the loop; the summary is written however it ends."""
    if args.truth is not None:
        log_truth(tel, args.truth)
    loop = ControlLoop(cfg, core, Actuation(full_scale=args.full_scale), link, tel)
    start = WALL.now()
    try:
        loop.run()
    finally:
        defer_signals()  # a stop from here on must not cut the summary or the recording short
        summary = finish(args, run_dir, loop, WALL.now() - start)
    loop.check_controlled()
    return summary


if __name__ == "__main__":
    sys.exit(main())
