"""Soak benchmark: an hour of model time in real-time mode, memory over time, loop-rate drift.

    python tests/benchmarks/soak.py [--model-hours 1] [--speed 10] [--dt 0.01] [--sample 15]

Runs `auv-hil --mode realtime` (the paper's scenario, feedback linearization) for
--model-hours of model time at --speed model seconds per wall second, and every --sample
wall seconds prints the resident memory (VmRSS) of the vehicle and the autopilot processes
and the model time reached, from which the loop rate (model s per wall s, which should
equal --speed) follows. Not part of the test run: at the defaults it takes six minutes.

Bounds it checks (exit 1 if one fails), stated for this machine kind (2 cores):
- memory: after the first tenth of the run, each process grows by no more than its
  per-step records (the vehicle's trace, 80 B a step; the autopilot's trace rows and step
  intervals, TRACE_BYTES_PER_STEP) plus MEMORY_SLACK_MB; nothing else accumulates;
- loop rate: every window after the first within RATE_TOLERANCE of --speed (no drift),
  and the vehicle never had to restart its clock (no stall of more than 0.25 s);
- the run completes: both processes exit 0, no failsafe, no telemetry hold.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TRACE_BYTES_PER_STEP = 80 + 80  # vehicle: 10 doubles; autopilot: 9 doubles of trace + 8 B of step interval
MEMORY_SLACK_MB = 40.0
RATE_TOLERANCE = 0.02


def rss_mb(pid: int) -> float:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return float("nan")
    m = re.search(r"VmRSS:\s+(\d+) kB", text)
    return int(m.group(1)) / 1024 if m else float("nan")


def children(pid: int) -> dict[str, int]:
    """The launcher's two children, by program (from /proc: their parent and command line)."""
    out: dict[str, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) != pid:
            continue
        if b"plant_sim" in cmd:
            out["vehicle"] = int(entry.name)
        elif b"autopilot" in cmd:
            out["autopilot"] = int(entry.name)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model-hours", type=float, default=1.0)
    ap.add_argument("--speed", type=float, default=10.0, help="model s per wall s")
    ap.add_argument("--dt", type=float, default=0.01, help="control period, model s")
    ap.add_argument("--sample", type=float, default=15.0, help="wall s between samples")
    ap.add_argument("--run-dir", type=Path, default=None)
    ap.add_argument("--no-recording", action="store_true")
    args = ap.parse_args()
    duration = args.model_hours * 3600.0
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="soak-"))
    cmd = [sys.executable, "-m", "autopilot.launch.hil", "--mode", "realtime", "--speed", str(args.speed),
           "--dt", str(args.dt), "--duration", str(duration), "--progress", str(args.speed),
           "--run-dir", str(run_dir), "--timeout", str(duration / args.speed * 2 + 120)]
    if args.no_recording:
        cmd.append("--no-recording")
    print(f"soak: {duration:g} s of model time at speed {args.speed:g} (dt {args.dt:g} s, "
          f"{args.speed / args.dt:.0f} steps/s), expected {duration / args.speed:.0f} s of wall time; "
          f"outputs in {run_dir}", flush=True)
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    model = {"t": 0.0}

    def read_progress() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            found = re.search(r"run time ([\d.]+) s", line)
            if found:
                model["t"] = float(found.group(1))
            elif "run time" not in line:
                sys.stderr.write("  " + line)

    threading.Thread(target=read_progress, daemon=True).start()
    start = time.monotonic()
    samples: list[dict[str, float]] = []
    pids: dict[str, int] = {}
    print(f"{'wall s':>8} {'model s':>9} {'rate':>7} {'vehicle MB':>11} {'autopilot MB':>13}", flush=True)
    while proc.poll() is None:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=args.sample)  # the sampling period: woken early when the run ends
        if len(pids) < 2:
            pids = children(proc.pid)
        now = time.monotonic() - start
        s = {"wall_s": now, "model_s": model["t"], "vehicle_mb": rss_mb(pids.get("vehicle", -1)),
             "autopilot_mb": rss_mb(pids.get("autopilot", -1))}
        if samples and now > samples[-1]["wall_s"]:
            s["rate"] = (s["model_s"] - samples[-1]["model_s"]) / (now - samples[-1]["wall_s"])
        samples.append(s)
        print(f"{now:8.1f} {s['model_s']:9.1f} {s.get('rate', float('nan')):7.3f} {s['vehicle_mb']:11.1f} "
              f"{s['autopilot_mb']:13.1f}", flush=True)
    rc = proc.wait()
    wall = time.monotonic() - start
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    vehicle = summary.get("vehicle", {})
    steps = vehicle.get("steps", 0)

    problems: list[str] = []
    if rc != 0:
        problems.append(f"auv-hil exited {rc}")
    live = [s for s in samples if not (math.isnan(s["vehicle_mb"]) or math.isnan(s["autopilot_mb"]))
            and s["model_s"] < duration - 1]
    growth = {}
    if len(live) >= 3:
        first = next(s for s in live if s["model_s"] >= 0.1 * live[-1]["model_s"])
        last = live[-1]
        steps_between = (last["model_s"] - first["model_s"]) / args.dt
        for side, per_step in (("vehicle", 80), ("autopilot", TRACE_BYTES_PER_STEP - 80)):
            grown = last[f"{side}_mb"] - first[f"{side}_mb"]
            bound = per_step * steps_between / 2**20 + MEMORY_SLACK_MB
            growth[side] = {"grown_mb": round(grown, 1), "bound_mb": round(bound, 1),
                            "bytes_per_step": round(grown * 2**20 / max(steps_between, 1), 1)}
            if grown > bound:
                problems.append(f"{side} grew {grown:.1f} MB, bound {bound:.1f} MB")
    rates = [s["rate"] for s in samples[2:-1] if "rate" in s]
    drift = max((abs(r / args.speed - 1) for r in rates), default=0.0)
    if drift > RATE_TOLERANCE:
        problems.append(f"loop rate off by {100 * drift:.1f} % (bound {100 * RATE_TOLERANCE:g} %)")
    overall = (summary.get("t_end_s", 0.0)) / wall if wall else 0.0
    if vehicle.get("clock_reanchors", 0):
        problems.append(f"the vehicle restarted its clock {vehicle['clock_reanchors']} times (stalls)")
    if vehicle.get("failsafes", 0) or summary.get("safety", {}).get("holds", 0):
        problems.append("a failsafe or a telemetry hold happened")
    steady_rms = summary.get("e_y", {}).get("steady", {}).get("rms")
    report = {"model_s": summary.get("t_end_s"), "wall_s": round(wall, 1), "speed": args.speed, "dt": args.dt,
              "vehicle_steps": steps, "overall_rate": round(overall, 4), "max_window_drift": round(drift, 4),
              "memory": growth, "samples": samples, "e_y_steady_rms": steady_rms,
              "p99_step_ms": summary.get("link", {}).get("p99_step_ms"),
              "clock_reanchors": vehicle.get("clock_reanchors"), "problems": problems}
    (run_dir / "soak.json").write_text(json.dumps(report, indent=2))
    print(f"soak: {report['model_s']} s of model time in {wall:.0f} s of wall time: overall rate "
          f"{overall:.3f} (asked {args.speed:g}), worst window off by {100 * drift:.2f} % "
          f"(bound {100 * RATE_TOLERANCE:g} %); memory growth {growth}; "
          f"steady RMS e_y {steady_rms}; "
          f"p99 step interval {report['p99_step_ms']} ms; clock restarts {vehicle.get('clock_reanchors')}")
    print("soak: " + ("bounds hold" if not problems else "BOUNDS FAILED: " + "; ".join(problems)))
    return 0 if not problems else 1


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
