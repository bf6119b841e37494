"""auv-hil: the simulated vehicle and the autopilot as two OS processes over UDP loopback.

Defaults: lockstep, the paper's scenario (y_d = 2 sin 2t, psi_d = sin 2t, psi0 = 30 deg),
feedback linearization at lambda = 5, 20 s of model time. Writes under logs/<run>/:
autopilot.rrd, vehicle.tlog, summary.json, and the per-step traces of both sides.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from autopilot.cli import add_controller_args, settings_from
from autopilot.summary import format_summary, write_summary
from link.cli import EXIT_LINK, EXIT_OK, Interrupted, OneLineParser, run_main
from link.clock import WALL
from link.faults import FAULT_FLAGS, add_fault_args
from link.signing import write_key

STOP_GRACE_S = 5.0  # wall s a child has to finish its recordings after SIGTERM

SIM_FLAGS = ("mode", "speed", "dt", "substeps", "rudders", "rudder_limit", "rudder_rate", "rudder_lag",
             "current_speed", "current_direction", "current_sigma", "current_max", "seed", "drift",
             "drift_time",
             "telemetry", "lockstep_timeout", "lockstep_resend", "failsafe_timeout", *FAULT_FLAGS)
AUTOPILOT_FLAGS = ("config", "controller", "lambda1", "lambda2", "phi", "gamma", "filter_form", "rule_base",
                   "nominal_scale", "accel_tau", "reference", "full_scale", "duration", "dt", "transient",
                   "progress", "hold_timeout", *FAULT_FLAGS)


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-hil", description=__doc__)
    add_controller_args(p)
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--speed", type=float, default=1.0, help="realtime: model s per wall s")
    p.add_argument("--substeps", type=int, default=1)
    p.add_argument("--rudders", choices=("paper", "realistic"), default="paper")
    p.add_argument("--rudder-limit", type=float)
    p.add_argument("--rudder-rate", type=float)
    p.add_argument("--rudder-lag", type=float)
    p.add_argument("--drag", action="store_true")
    p.add_argument("--current-speed", type=float)
    p.add_argument("--current-direction", type=float)
    p.add_argument("--current-sigma", type=float)
    p.add_argument("--current-max", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--drift", type=float)
    p.add_argument("--drift-time", type=float)
    p.add_argument("--telemetry", choices=("odometry", "ardupilot"))
    p.add_argument("--lockstep-timeout", type=float)
    p.add_argument("--failsafe-timeout", type=float)
    p.add_argument("--lockstep-resend", type=float, help="vehicle: wall s before it says a state again")
    p.add_argument("--hold-timeout", type=float, help="autopilot: wall s without telemetry before neutral")
    p.add_argument("--signing", action="store_true",
                   help="sign both sides with a fresh key (run dir/signing.key, mode 0600)")
    add_fault_args(p)
    p.add_argument("--run-dir", type=Path, default=None, help="default: logs/<date-time>-<pid>")
    p.add_argument("--viewer", action="store_true", help="also stream to a spawned rerun viewer")
    p.add_argument("--no-recording", action="store_true")
    p.add_argument("--timeout", type=float, default=900.0, help="wall s for the whole run")
    p.add_argument("--progress", type=float, help="the autopilot logs the model time every this many s")
    return p


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def forward(args: argparse.Namespace, names: tuple[str, ...]) -> list[str]:
    out: list[str] = []
    for name in names:
        value = getattr(args, name)
        if value is not None:
            out += [f"--{name.replace('_', '-')}", str(value)]
    return out


def commands(args: argparse.Namespace, run_dir: Path, port: int) -> tuple[list[str], list[str]]:
    # Lockstep: the vehicle's time is the run's, so it stops at the same duration. Real time:
    # the autopilot's run starts when it first controls, later than the vehicle's; the vehicle
    # runs until the autopilot disarms it at the end, as a launcher's vehicle should.
    until = ["--duration", str(args.duration)] if args.mode == "lockstep" else ["--until-disarmed"]
    sim = [sys.executable, "-m", "plant_sim", "--connect", f"udpout:127.0.0.1:{port}",
           *until, "--tlog", str(run_dir / "vehicle.tlog"),
           "--trace", str(run_dir / "vehicle_trace.npz"), "--summary", str(run_dir / "vehicle_summary.json"),
           *forward(args, SIM_FLAGS)]
    if args.drag:
        sim.append("--drag")
    if args.rudders == "realistic" and args.full_scale == 1000.0:
        args.full_scale = 0.4  # the realistic rudders' range is their wire full scale
    sim += ["--full-scale", str(args.full_scale)]
    ap = [sys.executable, "-m", "autopilot", "--connect", f"udpin:127.0.0.1:{port}",
          "--run-dir", str(run_dir), *forward(args, AUTOPILOT_FLAGS)]
    if args.viewer:
        ap.append("--viewer")
    if args.no_recording:
        ap.append("--no-recording")
    if settings_from(args).needs_accelerations:  # an adaptive law, named by flag or --config
        ap += ["--truth", str(run_dir / "truth.json")]
    return sim, ap


def write_truth(args: argparse.Namespace, run_dir: Path) -> None:
    """The plant's true p_1..p_8 over time (drift included), for the recording only."""
    from autopilot.controllers.adaptive import nominal_parameters
    from link.coefficients import PAPER
    from plant_sim.params import Drift

    drift = Drift(delta=args.drift or 0.0, ramp_time=args.drift_time or 10.0)
    times = [0.1 * k for k in range(int(args.duration * 10) + 1)]
    rows = [nominal_parameters(PAPER.scaled(drift.factor(t)) if drift.delta else PAPER) for t in times]
    truth = {"t": times, **{f"p_true/{i + 1}": [r[i] for r in rows] for i in range(len(rows[0]))}}
    (run_dir / "truth.json").write_text(json.dumps(truth))


class Pair:
    """Two children; when one ends badly, the other is stopped; both always reaped."""

    def __init__(self, sim: list[str], ap: list[str], run_dir: Path) -> None:
        self.out = open(run_dir / "autopilot.out", "w")  # noqa: SIM115  (closed in stop())
        # The autopilot binds its port first, so the vehicle's first heartbeat finds it.
        self.ap = subprocess.Popen(ap, stdout=self.out)
        self.sim = subprocess.Popen(sim)
        self.procs = {"autopilot": self.ap, "auv-sim": self.sim}

    def wait(self, timeout: float) -> dict[str, int]:
        deadline = WALL.now() + timeout
        while WALL.now() < deadline:
            for name, p in self.procs.items():
                rc = p.poll()
                if rc is not None and rc != 0:
                    print(f"auv-hil: {name} exited with code {rc}; stopping the other", file=sys.stderr)
                    self.stop()
                    return self.codes()
            if all(p.poll() is not None for p in self.procs.values()):
                return self.codes()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.ap.wait(timeout=0.05)  # a bounded wait, woken early when the autopilot ends
        print(f"auv-hil: run exceeded --timeout {timeout:g} s; stopping", file=sys.stderr)
        self.stop()
        return self.codes()

    def codes(self) -> dict[str, int]:
        return {name: p.returncode for name, p in self.procs.items()}

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(timeout=STOP_GRACE_S)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.out.close()


def check_configuration(sim: list[str], args: argparse.Namespace) -> None:
    """Refuse a bad configuration before any process starts, in one line."""
    from autopilot.cli import build_core

    build_core(args)
    proc = subprocess.run([*sim, "--check"], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        line = (proc.stderr.strip().splitlines() or ["bad vehicle configuration"])[-1]
        raise ValueError(line.removeprefix("auv-sim: error: "))


def add_vehicle_truth(run_dir: Path) -> dict:
    """Actual rudder peaks from the vehicle's own trace, merged into summary.json."""
    path = run_dir / "summary.json"
    summary = json.loads(path.read_text())
    trace_path = run_dir / "vehicle_trace.npz"
    if trace_path.exists():
        with np.load(trace_path) as tr:
            summary["peak_alpha_s_actual"] = float(np.max(np.abs(tr["alpha_s"]))) if tr["t"].size else 0.0
            summary["peak_alpha_b_actual"] = float(np.max(np.abs(tr["alpha_b"]))) if tr["t"].size else 0.0
            summary["vehicle_steps"] = int(tr["t"].size)
    vehicle_path = run_dir / "vehicle_summary.json"
    if vehicle_path.exists():
        summary["vehicle"] = json.loads(vehicle_path.read_text())
    write_summary(path, summary)
    return summary


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> int:
        run_dir = args.run_dir or Path("logs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
        sim, ap = commands(args, run_dir, free_udp_port())
        check_configuration(sim, args)
        run_dir.mkdir(parents=True, exist_ok=True)
        if args.signing:
            key = run_dir / "signing.key"
            key.unlink(missing_ok=True)  # a fresh key for every run
            write_key(key)
            sim += ["--signing-key", str(key)]
            ap += ["--signing-key", str(key)]
        if "--truth" in ap:
            write_truth(args, run_dir)
        pair = Pair(sim, ap, run_dir)
        try:
            codes = pair.wait(args.timeout)
        except Interrupted:
            pair.stop()
            raise
        if any(codes.values()) or not (run_dir / "summary.json").exists():
            print(f"auv-hil: run failed ({codes}); outputs in {run_dir}", file=sys.stderr)
            return EXIT_LINK
        summary = add_vehicle_truth(run_dir)
        print(format_summary(summary))
        print(f"outputs           {run_dir}")
        return EXIT_OK

    return run_main("auv-hil", body)


if __name__ == "__main__":
    sys.exit(main())
