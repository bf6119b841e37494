"""Benchmark: a signed real-time run (dt 10 ms) with a flood of unsigned HEARTBEATs at the vehicle.

    python tests/benchmarks/bench_flood.py [--runs 3] [--rate 100000]

Each run is one signed vehicle/autopilot pair (two processes, UDP loopback) for 14 s of run
time; a third process floods the vehicle's port with --rate unsigned HEARTBEATs/s (pymavlink
frames with the controller's ids) from run time 6 s for 6 s of wall time. Measured in the same
run: the clean window (run time 2-6 s) and the flood window (7-12 s; the first second of the
flood left out), each with the step interval p99 (wall ms between the vehicle's states as the
autopilot received them, from the autopilot's tlog) and the RMS of e_y (autopilot trace);
plus the vehicle's failsafes and what it parsed and dropped. Prints each run and the medians
over the runs, and flood/clean as ratios.

    python tests/benchmarks/bench_flood.py --elsewhere

is the control: the same flood sent to a port nobody listens on, so the flooder's own CPU
(one core at 100k/s) loads the machine but nothing reaches the vehicle.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from tests.harness import PairStarter  # noqa: E402
from tests.procs import free_port  # noqa: E402
from tests.recordings import tlog_messages  # noqa: E402
from tests.test_flood import flood_report, signed_pair, start_flood  # noqa: E402

DURATION = 14.0
CLEAN = (2.0, 6.0)  # run time s
FLOOD_AT, FLOOD_S = 6.0, 6.0
FLOODED = (7.0, 12.0)


def window_figures(d: Path, vehicle_start_s: float) -> dict[str, tuple[float, float]]:
    """(step p99 ms, RMS e_y m) per window."""
    odo = [x for x in tlog_messages(d / "autopilot.tlog") if x.get_type() == "ODOMETRY"
           and x.get_srcComponent() == 1]
    arrived = np.array([x._timestamp for x in odo])
    t_run = np.array([x.time_usec * 1e-6 for x in odo]) - vehicle_start_s
    with np.load(d / "ap" / "autopilot_trace.npz") as tr:
        t, e_y = tr["t"], tr["e_y"]
    out = {}
    for name, (a, b) in (("clean", CLEAN), ("flood", FLOODED)):
        sel = (t_run[1:] >= a) & (t_run[1:] < b)
        intervals = np.diff(arrived)[sel]
        w = (t >= a) & (t < b)
        out[name] = (1e3 * float(np.percentile(intervals, 99)), float(np.sqrt(np.mean(e_y[w] ** 2))))
    return out


def one_run(base: Path, i: int, rate: int, elsewhere: bool = False) -> dict:
    starter = PairStarter(base)
    try:
        p = signed_pair(base, starter, DURATION, name=f"run{i}")
        vport = p.vehicle_port()
        p.ap_err.wait_for(f"run time {FLOOD_AT:.0f}.", timeout=120)
        report = flood_report(start_flood(free_port() if elsewhere else vport, rate, FLOOD_S), timeout=120)
        p.wait_ok(timeout=120)
        summary, vehicle = p.summary(), p.vehicle_summary()
        fig = window_figures(p.dir, summary["time"]["vehicle_time_at_run_start_s"])
        return {"fig": fig, "sent_rate": report["rate"], "failsafes": vehicle["failsafes"],
                "parsed": vehicle["refused"]["unsigned"],
                "dropped": vehicle["link"]["rejected"].get("flood", 0),  # 0: a version without the budget
                "steps": summary["steps"]}
    finally:
        starter.reap()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rate", type=int, default=100_000, help="flood datagrams/s")
    ap.add_argument("--elsewhere", action="store_true", help="control: flood a port nobody listens on")
    args = ap.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            r = one_run(Path(tmp), i, args.rate, args.elsewhere)
            runs.append(r)
            (cp, ce), (fp, fe) = r["fig"]["clean"], r["fig"]["flood"]
            print(f"run {i + 1}: flood {r['sent_rate']}/s; step p99 clean {cp:.2f} ms, flood {fp:.2f} ms; "
                  f"RMS e_y clean {ce:.4g} m, flood {fe:.4g} m; failsafes {r['failsafes']}; vehicle parsed "
                  f"{r['parsed']}, dropped {r['dropped']} of the flood; {r['steps']} steps", flush=True)

    def med(key: str, k: int) -> float:
        return statistics.median(r["fig"][key][k] for r in runs)

    def ratio(k: int) -> float:
        return statistics.median(r["fig"]["flood"][k] / r["fig"]["clean"][k] for r in runs)

    print(f"\nmedians over {len(runs)} runs (flood {statistics.median(r['sent_rate'] for r in runs)}/s):")
    print(f"  step p99   clean {med('clean', 0):.2f} ms   flood {med('flood', 0):.2f} ms   "
          f"flood/clean {ratio(0):.2f}")
    print(f"  RMS e_y    clean {med('clean', 1):.4g} m   flood {med('flood', 1):.4g} m   "
          f"flood/clean {ratio(1):.2f}")
    print(f"  failsafes  {sum(r['failsafes'] for r in runs)} in all runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
