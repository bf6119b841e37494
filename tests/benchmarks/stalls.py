"""How long a real-time run leaves the armed vehicle without a command: the start's plan and
the re-plans are computed inside a control step.

    python tests/benchmarks/stalls.py [--runs 3] [--baseline TREE] [auv-hil options...]

Each run is one `auv-hil --mode realtime` (by default the README's capture from 20 L off,
heading against the line, at 100 Hz for 20 s), from this tree and, with --baseline, from
another checkout (`git worktree add -f /tmp/base REV`), interleaved run by run. From the
vehicle's tlog: the wall ms from its "armed" STATUSTEXT to the first rudder command it heard
(the start's stall), and the longest silence between two commands after it (a re-plan's).
Medians (min, max) over --runs, and the ratio of this tree's medians over the baseline's.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from pymavlink import mavutil

HERE = Path(__file__).resolve().parents[2]
DEFAULT = ["--rudders", "realistic", "--reference", "line", "--y0", "20", "--psi0", "180",
           "--dt", "0.01", "--duration", "20", "--no-recording"]


def stalls(tlog: Path) -> tuple[float, float]:
    """(ms from the arm to the first command, ms of the longest gap between commands after)."""
    f = mavutil.mavlink_connection(str(tlog), dialect="common")
    armed, commands = None, []
    while (msg := f.recv_match()) is not None:
        if msg.get_type() == "STATUSTEXT" and msg.text == "armed" and armed is None:
            armed = msg._timestamp
        elif msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET" and armed is not None:
            commands.append(msg._timestamp)
    if armed is None or len(commands) < 2:
        raise SystemExit(f"stalls.py: error: {tlog} has no arm or too few commands")
    gaps = [b - a for a, b in itertools.pairwise(commands)]
    return 1e3 * (commands[0] - armed), 1e3 * max(gaps)


def one(tree: Path, args: list[str]) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as d:
        proc = subprocess.run([sys.executable, "-m", "autopilot.launch.hil", "--mode", "realtime",
                               "--run-dir", d, *args], cwd=tree, capture_output=True, text=True,
                              timeout=600)
        if proc.returncode != 0:
            raise SystemExit(f"stalls.py: error: the run in {tree} failed: {proc.stderr.strip()[-300:]}")
        return stalls(Path(d) / "vehicle.tlog")


def figures(values: list[float]) -> str:
    return f"{statistics.median(values):.1f} ({min(values):.1f}-{max(values):.1f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--baseline", type=Path)
    opts, rest = ap.parse_known_args()
    args = rest or DEFAULT
    trees = {"this": HERE} | ({"baseline": opts.baseline} if opts.baseline else {})
    found: dict[str, list[tuple[float, float]]] = {name: [] for name in trees}
    for _ in range(opts.runs):
        for name, tree in trees.items():
            found[name].append(one(tree, args))
    for name, rows in found.items():
        start, gap = [r[0] for r in rows], [r[1] for r in rows]
        print(f"{name:8s} arm to first command {figures(start)} ms; longest gap after {figures(gap)} ms")
    if opts.baseline:
        med = {name: [statistics.median(r[i] for r in rows) for i in (0, 1)] for name, rows in found.items()}
        print(f"ratio    start {med['this'][0] / med['baseline'][0]:.2f}, "
              f"longest gap {med['this'][1] / med['baseline'][1]:.2f}")


if __name__ == "__main__":
    main()
