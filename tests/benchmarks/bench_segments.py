"""CPU the recording's crash segments cost: Telemetry at a 50 Hz step, segments on and off.

    python tests/benchmarks/bench_segments.py [--runs 5] [--signals 27] [--rate 50] [--baseline TREE]

Each run is a fresh process that feeds `--signals` scalars a step into a real .rrd for
`--seconds` of model time on a simulated clock that moves one step per call (the clock the
rotation reads), so the rotations happen every SEGMENT_S of that clock, as they would in real
time, without waiting for it. The figure is the process's CPU (user + system, every thread:
rerun's batcher and file writer included) per second of model time, in ms: at 50 Hz the
recording of a companion computer costs this much of each wall second, before the CPU's caches
go cold. With --baseline, another checkout (e.g. `git worktree add -f /tmp/seg-base main`) is
run alike, interleaved run by run; ratios are this tree's over the baseline's.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[2]
ONE_RUN = """\
import json, resource, sys, tempfile
from pathlib import Path
from autopilot.recording.rerun_stream import Telemetry
from link.program.clock import SimClock
signals, rate, seconds = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
segments = sys.argv[4] == "on"
names = [f"signal/{i}" for i in range(signals)]
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
with tempfile.TemporaryDirectory() as d:
    clock = SimClock()
    tel = Telemetry(Path(d) / "run.rrd", clock=clock, segment_s=2.0 if segments else None)
    dt, steps = 1.0 / rate, round(seconds * rate)
    c0 = cpu()
    for k in range(steps):
        clock.t += dt
        tel.scalars(k * dt, {n: float(k) for n in names})
    tel.settle()
    c1 = cpu()
    tel.close()
print(json.dumps({"ms_per_s": 1e3 * (c1 - c0) / seconds}))
"""


def one(tree: Path, args: argparse.Namespace, segments: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-c", ONE_RUN, str(args.signals), str(args.rate), str(args.seconds), segments]
    out = subprocess.run(cmd, cwd=tree, env=env, check=True, capture_output=True, text=True, timeout=600)
    return float(json.loads(out.stdout.strip().splitlines()[-1])["ms_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--signals", type=int, default=27, help="scalars a step (default 27: FL's per-step set)")
    ap.add_argument("--rate", type=float, default=50.0, help="steps per model s (default 50)")
    ap.add_argument("--seconds", type=float, default=60.0, help="model s a run (default 60)")
    ap.add_argument("--baseline", type=Path, help="another checkout of the project, run alike")
    args = ap.parse_args()
    trees = {"this": HERE} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    cases = [(name, seg) for name in trees for seg in ("on", "off")]
    figures: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    for _ in range(args.runs):
        for name, seg in cases:
            figures[(name, seg)].append(one(trees[name], args, seg))
    print(f"recording CPU, ms per model s: {args.signals} signals at {args.rate:g} Hz, "
          f"{args.seconds:g} s a run, median (min, max) of {args.runs}")
    for (name, seg), values in figures.items():
        spread = f"{statistics.median(values):7.2f} ({min(values):.2f}, {max(values):.2f})"
        print(f"  {name:9s} segments {seg:3s} {spread}")
    if args.baseline:
        this, base = (statistics.median(figures[(n, "on")]) for n in ("this", "baseline"))
        print(f"  segments on, this / baseline: {this / base:.3f}")


if __name__ == "__main__":
    main()
