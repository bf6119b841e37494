"""Where a lockstep step goes, per process: one `auv-hil` run with each side timing its phases.

    python tests/benchmarks/phases.py [--duration 20] [--runs 3] [auv-hil options...]

cProfile inflates every Python call (lockstep ran at 4,800 steps/s under it, against 11,000
without), so it cannot say how a 100 us step divides. Here both children wrap a dozen of
their own methods, the phases of a step, with two perf_counter() reads each (the wrappers
go in through a sitecustomize on PYTHONPATH, so the code under test is the installed one),
and write every call's wall time at exit. Per phase: calls per step, the median call, and
the time per step (all calls' sum / steps); phases nest (a poll includes its decode), so
rows do not add up. The wrappers cost about 0.2 us a call: the run is a few % slower than
an unwrapped one, which the line above the tables shows.

Each process's step is the mean interval between states (summary.json): the two processes
take turns, so the sum of both sides' phases on the critical path, plus the link, is the step.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
from pathlib import Path

from bench_throughput import hil_run  # the benchmarks' one auv-hil launcher (this directory)

SITECUSTOMIZE = r'''
import atexit, json, os, time
from array import array

_cmd = open("/proc/self/cmdline", "rb").read().split(b"\0")
_side = _cmd[_cmd.index(b"-m") + 1].decode() if b"-m" in _cmd else ""
_out = os.environ.get("AUV_PHASES_DIR")
_samples = {}


def _wrap(cls, name, label):
    fn = getattr(cls, name)
    pc, acc = time.perf_counter, array("d")
    _samples[label] = acc

    def timed(*args, **kwargs):
        t0 = pc()
        try:
            return fn(*args, **kwargs)
        finally:
            acc.append(pc() - t0)

    setattr(cls, name, timed)


def _dump():
    with open(os.path.join(_out, _side + ".json"), "w") as f:
        json.dump({k: list(v) for k, v in _samples.items()}, f)


if _out and _side in ("autopilot", "plant_sim"):
    from link.wire.codec import PymavlinkCodec
    from link.wire.endpoint import Endpoint
    from link.wire.tlog import TlogWriter

    _wrap(Endpoint, "poll", "Endpoint.poll (receive, decode, tlog)")
    _wrap(PymavlinkCodec, "decode", "  PymavlinkCodec.decode")
    _wrap(Endpoint, "send", "Endpoint.send (encode, sendto, tlog)")
    _wrap(PymavlinkCodec, "encode", "  PymavlinkCodec.encode")
    _wrap(TlogWriter, "write", "TlogWriter.write")
    if _side == "autopilot":
        from autopilot.control.core import AutopilotCore
        from autopilot.runtime.intake import Intake
        from autopilot.runtime.loop import ControlLoop
        from autopilot.recording.recorder import Recorder

        _wrap(ControlLoop, "_dispatch", "ControlLoop._dispatch (all of a poll's handling)")
        _wrap(Intake, "sort", "  Intake.sort")
        _wrap(ControlLoop, "_on_state", "  ControlLoop._on_state")
        _wrap(AutopilotCore, "step", "    AutopilotCore.step (the law)")
        _wrap(Recorder, "step", "    Recorder.step (after the send)")
    else:
        from plant_sim.model.plant import Plant
        from plant_sim.firmware.publisher import Publisher
        from plant_sim.firmware.stepping import Stepper
        from plant_sim.firmware.vehicle import Vehicle

        _wrap(Vehicle, "_handle_all", "Vehicle._handle_all (all of a poll's handling)")
        _wrap(Vehicle, "handle", "  Vehicle.handle")
        _wrap(Plant, "step", "Plant.step")
        _wrap(Stepper, "_check_plant", "Stepper._check_plant")
        _wrap(Stepper, "_publish", "Stepper._publish")
        _wrap(Publisher, "step", "  Publisher.step (ODOMETRY first, then the trace)")
    atexit.register(_dump)
'''


def run(duration: float, extra: list[str], timeout: float) -> tuple[dict, dict[str, dict[str, list[float]]]]:
    with tempfile.TemporaryDirectory() as d:
        site = Path(d) / "site"
        site.mkdir()
        (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
        env = {**os.environ, "PYTHONPATH": str(site), "AUV_PHASES_DIR": d}
        summary = hil_run(duration, extra, timeout, env=env)
        sides = {side: json.loads((Path(d) / f"{side}.json").read_text())
                 for side in ("autopilot", "plant_sim")}
        return summary, sides


def report(summary: dict, sides: dict[str, dict[str, list[float]]]) -> None:
    steps = summary["steps"]
    rate = summary["link"]["control_steps_per_s"]
    print(f"\n{steps} steps at {rate:,.0f} steps/s in the control phase: a step is {1e6 / rate:.1f} us "
          "(both processes in turn, and the link)")
    for side, samples in sides.items():
        print(f"  {'vehicle (auv-sim)' if side == 'plant_sim' else 'autopilot'}:")
        print(f"    {'phase':52s} {'calls/step':>10s} {'p50 us/call':>12s} {'us/step':>8s}")
        for label, values in samples.items():
            if not values:
                continue
            per_step = sum(values) / steps * 1e6
            print(f"    {label:52s} {len(values) / steps:10.2f} {statistics.median(values) * 1e6:12.2f} "
                  f"{per_step:8.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0, help="model s of lockstep (default: 20)")
    ap.add_argument("--runs", type=int, default=3, help="runs, each reported (default: 3)")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall s per run (default: 300)")
    args, extra = ap.parse_known_args()
    for _ in range(args.runs):
        report(*run(args.duration, extra, args.timeout))


if __name__ == "__main__":
    main()
