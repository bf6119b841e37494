"""What compiling the per-step modules, unchanged, would give: lockstep `auv-hil` from a copy
of the tree whose per-step modules Cython compiled, paired run by run against this tree.

    pip install cython   # not a dependency of the project: this benchmark's only
    python tests/benchmarks/bench_compiled.py [--pairs 8] [--duration 20]

The copy's modules are compiled as they are (`cythonize -3 -X annotation_typing=False`: the
type hints stay hints), so the code is the same Python, run without the interpreter loop. The
runs alternate (compiled, pure, compiled, ...) so that the machine's drift lands on both;
each pair's ratio is printed and their median is the figure. The runs' tracking errors must be
the same bit for bit, or the script says so and exits 1.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_throughput import hil_run  # the benchmarks' one auv-hil launcher (this directory)

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("link", "plant_sim", "autopilot")
# The modules a lockstep step runs through, on either side (the rest run at start-up or never).
PER_STEP = (
    "link/wire/lean.py", "link/wire/codec.py", "link/wire/endpoint.py", "link/wire/transport.py",
    "link/wire/messages.py", "link/wire/tlog.py", "link/wire/sanity.py", "link/wire/watch.py",
    "plant_sim/model/plant.py", "plant_sim/model/dynamics.py", "plant_sim/model/integrator.py",
    "plant_sim/model/actuators.py", "plant_sim/model/current.py", "plant_sim/firmware/publisher.py",
    "plant_sim/firmware/vehicle.py", "plant_sim/firmware/stepping.py", "plant_sim/firmware/rudder_paths.py",
    "plant_sim/firmware/vehicle_state.py", "plant_sim/firmware/gate.py", "plant_sim/firmware/failsafe.py",
    "link/arith.py",
    "plant_sim/firmware/timing.py", "autopilot/runtime/loop.py", "autopilot/runtime/intake.py",
    "autopilot/control/core.py", "autopilot/runtime/timebase.py",
    "autopilot/controllers/feedback_linearization.py", "autopilot/controllers/base.py",
    "autopilot/control/estimation.py", "autopilot/guidance/reference.py",
    "autopilot/recording/recorder.py", "autopilot/runtime/supervisor.py",
    "autopilot/runtime/actuation.py",
)


def compiled_copy(dest: Path) -> None:
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, dest / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.c"))
    cmd = [sys.executable, "-m", "Cython.Build.Cythonize", "-i", "-3", "-j", "2",
           "-X", "annotation_typing=False", *PER_STEP]
    proc = subprocess.run(cmd, cwd=dest, capture_output=True, text=True, check=False)
    built = sum(1 for m in PER_STEP if list((dest / m).parent.glob(Path(m).stem + ".*.so")))
    if proc.returncode != 0 or built != len(PER_STEP):
        raise SystemExit(f"cythonize built {built} of {len(PER_STEP)} modules: {proc.stderr.strip()[-400:]}")


def hil(tree: Path, duration: float) -> dict:
    return hil_run(duration, [], 600.0, cwd=tree)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=8, help="compiled/pure pairs of runs (default: 8)")
    ap.add_argument("--duration", type=float, default=20.0, help="model s of each run (default: 20)")
    args = ap.parse_args()
    try:
        import Cython  # noqa: F401
    except ImportError:
        raise SystemExit("this benchmark needs Cython: pip install cython") from None
    with tempfile.TemporaryDirectory() as d:
        tree = Path(d)
        compiled_copy(tree)
        rates: dict[str, list[float]] = {"compiled": [], "pure": []}
        for i in range(args.pairs):
            runs = {"compiled": hil(tree, args.duration), "pure": hil(ROOT, args.duration)}
            for name, s in runs.items():
                rates[name].append(s["link"]["control_steps_per_s"])
            if any(runs["compiled"][k] != runs["pure"][k] for k in ("e_y", "e_psi", "steps")):
                print(f"pair {i + 1}: the tracking errors differ between the compiled and the pure run")
                sys.exit(1)
            c, p = rates["compiled"][-1], rates["pure"][-1]
            print(f"pair {i + 1}: compiled {c:,.0f}, pure {p:,.0f} steps/s, ratio {c / p:.2f}", flush=True)
    ratios = [c / p for c, p in zip(rates["compiled"], rates["pure"], strict=True)]
    med = {name: statistics.median(v) for name, v in rates.items()}
    print(f"{len(PER_STEP)} per-step modules compiled; lockstep control phase, medians: compiled "
          f"{med['compiled']:,.0f}, pure {med['pure']:,.0f} steps/s; "
          f"median of the pairs' ratios {statistics.median(ratios):.2f} (min {min(ratios):.2f}, "
          f"max {max(ratios):.2f}); tracking errors identical in every pair")


if __name__ == "__main__":
    main()
