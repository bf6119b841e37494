"""Benchmark: auv-hil lockstep steps per second, and where a step's time goes.

    python tests/benchmarks/bench_hil.py [--runs 3] [--duration 5]

Measures, in one run of this script:
1. auv-hil lockstep end to end (two processes over UDP loopback), median over --runs;
2. per-step costs of each part, in this process, median of 5 repeats of N steps:
   codec (the messages one step puts through pymavlink on both sides), transport (a bare
   UDP ping-pong between two processes with the same datagram sizes: the baseline),
   controller (reference + feedback linearization), plant (RK4 step + state), logging
   (rerun batching to a file + the vehicle's tlog records);
and prints each part's share of the measured end-to-end step.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from autopilot.actuation import Actuation
from autopilot.controllers.feedback_linearization import FeedbackLinearization
from autopilot.core import measurement_from_odometry
from autopilot.reference import PAPER_REFERENCE
from autopilot.telemetry import Telemetry
from link import messages as m
from link.codec import PymavlinkCodec
from link.coefficients import PAPER
from link.tlog import TlogWriter
from plant_sim.params import PlantParams
from plant_sim.plant import Plant
from plant_sim.vehicle import odometry_of

N = 5000
REPEATS = 5


def per_step(fn, n: int = N) -> float:
    """Median over REPEATS of the mean seconds per call of fn(i) over n calls."""
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for i in range(n):
            fn(i)
        times.append((time.perf_counter() - t0) / n)
    return statistics.median(times)


def hil_rate(duration: float, runs: int) -> float:
    rates = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([sys.executable, "-m", "autopilot.launch.hil", "--duration", str(duration),
                            "--run-dir", d], check=True, capture_output=True, timeout=600)
            rates.append(json.loads((Path(d) / "summary.json").read_text())["steps_per_s"])
    return statistics.median(rates)


def _echo(port: int, n: int) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port))
    reply = b"\0" * 55
    for _ in range(n):
        _, addr = s.recvfrom(65535)
        s.sendto(reply, addr)


def transport_cost(n: int = N) -> float:
    """Round trip of a 242-byte 'state' and a 55-byte 'command' between two processes."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    times = []
    for _ in range(REPEATS):
        echo = mp.Process(target=_echo, args=(port, n + 1))
        echo.start()
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setblocking(False)
        payload = b"\0" * 242
        for _ in range(1000):  # until the echo process is bound
            s.sendto(payload, ("127.0.0.1", port))
            if select.select([s], [], [], 0.05)[0]:
                s.recvfrom(65535)
                break
        t0 = time.perf_counter()
        for _ in range(n):
            s.sendto(payload, ("127.0.0.1", port))
            select.select([s], [], [], 1.0)
            s.recvfrom(65535)
        times.append((time.perf_counter() - t0) / n)
        echo.join(5)
        s.close()
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=5.0)
    args = ap.parse_args()

    plant = Plant(PlantParams())
    vehicle, autopilot = PymavlinkCodec(1, 1), PymavlinkCodec(1, 191)
    state = plant.state()
    od_bytes = vehicle.encode(odometry_of(state, 5.0))
    act = Actuation()
    cmd_bytes = autopilot.encode(act.command(1000, 1.0, 2.0))
    secondary = [m.Attitude(0, 0, 0, 0.1, 0, 0, 0), m.LocalPositionNed(0, 1, 2, 5, 1, 0, 0),
                 m.GlobalPosition(0, 47, 8, -5, -5, 1, 0, 0, 0.1), m.ServoOutputRaw(0, (1500, 1500)),
                 m.ActuatorOutputs(0, (0.0, 0.0))]
    sec_bytes = [vehicle.encode(x) for x in secondary]

    def codec_step(i: int) -> None:
        vehicle.encode(odometry_of(state, 5.0))
        autopilot.decode(od_bytes)
        autopilot.encode(act.command(i, 1.0, 2.0))
        vehicle.decode(cmd_bytes)
        if i % 20 == 0:  # the 50 Hz secondary telemetry, amortized
            for x, b in zip(secondary, sec_bytes, strict=True):
                vehicle.encode(x)
                autopilot.decode(b)

    meas = measurement_from_odometry(autopilot.decode(od_bytes)[0].msg)
    ctrl = FeedbackLinearization(PAPER, 5.0)

    def controller_step(i: int) -> None:
        ctrl.update(meas, PAPER_REFERENCE(i * 1e-3), 1e-3)

    def plant_step(i: int) -> None:
        plant.step((0.1, -0.1))
        plant.state()

    with tempfile.TemporaryDirectory() as d:
        tel = Telemetry(Path(d) / "bench.rrd")
        tlog = TlogWriter(Path(d) / "bench.tlog")
        values = {"y": 0.1, "psi": 0.2, "y_d": 0.1, "psi_d": 0.2, "e_y": 0.0, "e_psi": 0.0,
                  "alpha_s_cmd": 1.0, "alpha_b_cmd": 2.0, "mu": 0.0, "nu": 0.0}

        def logging_step(i: int) -> None:
            tel.scalars(i * 1e-3, values)
            if i % 20 == 1:
                tel.path_point(i * 1e-3, "map/actual", i * 1e-3, 0.1)
                tel.path_point(i * 1e-3, "map/desired", i * 1e-3, 0.1)
            tlog.write(od_bytes)
            tlog.write(cmd_bytes)

        parts = {"codec": per_step(codec_step), "controller": per_step(controller_step),
                 "plant": per_step(plant_step), "logging": per_step(logging_step)}
        tel.close()
        tlog.close()
    parts["transport (baseline: bare UDP ping-pong)"] = transport_cost()
    rate = hil_rate(args.duration, args.runs)
    step = 1.0 / rate
    print(f"auv-hil lockstep: {rate:,.0f} steps/s (median of {args.runs} runs of {args.duration:g} s "
          f"model time), {1e6 * step:.1f} us per step")
    baseline = 1.0 / parts["transport (baseline: bare UDP ping-pong)"]
    print(f"bare UDP ping-pong between two processes: {baseline:,.0f} round trips/s "
          f"(auv-hil reaches {rate / baseline:.2f} of it)")
    for name, cost in parts.items():
        print(f"  {name:42s} {1e6 * cost:8.1f} us  {100 * cost / step:5.1f} % of a step")
    rest = step - sum(parts.values())
    label = "rest (loop, select, scheduling, dispatch)"
    print(f"  {label:42s} {1e6 * rest:8.1f} us  {100 * rest / step:5.1f} %")


if __name__ == "__main__":
    main()
