"""Benchmark: each control law's per-step cost as the autopilot process pays it.

    .venv/bin/python tests/benchmarks/bench_controllers.py [--runs 7] [--steps 2000] [--warmup 100]
        [--laws fl adaptive fuzzy] [--no-gc] [--profile]

Every step of the autopilot process (autopilot/runtime/loop.py `_on_state`) calls AutopilotCore.step(meas)
and then core.controller.terms() for the recording, so the cost that matters is their sum.

Method, per law:
1. A co-simulation (autopilot.study.cosim, the default scenario with that law) runs --warmup
   + --steps steps, and the Measurement it hands the core at each step is recorded.
2. Each run builds fresh cores from the same Settings and replays the first --warmup
   measurements untimed, so the laws are in a typical state (estimates moving, filters primed);
   then the next --steps measurements are replayed, timed as one loop with perf_counter_ns:
     step         core.step(meas) alone;
     step+terms   core.step(meas); core.controller.terms(), on another fresh core: what the
                  process pays (measured, not the sum of the other two);
     terms        terms() alone, --steps calls in the state after the last step.
   Every timed step is a real one (a new time stamp, dt > 0), and the replay is checked to command
   exactly what the co-simulation's core commanded.
3. The figure is the median over --runs (min in brackets), in us per step. The machine's speed
   drifts (2 shared cores), so a baseline is timed just before and just after each law's block in
   every run: a loop over the same measurements (ten times over) calling a small Python function
   (attribute reads, sin, cos, four products). "x base" is the median over runs of step+terms
   divided by that run's baseline (the mean of the two): steadier across sessions than the
   absolute figures, though not immune (under other processes' load it moved by about 15 %).

Garbage collection stays enabled by default (the process pays its generation-0 passes, which
the laws' per-step allocations trigger); --no-gc disables it in the timed loops, as timeit does.
The trace memory is core._rows (flat float64 rows of core.TRACE_FIELDS): bytes of data per step,
and the array's allocation (sys.getsizeof, which includes over-allocation) per step.
--profile adds, per law, the top functions by own time under cProfile of the step+terms loop.
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import math
import pstats
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from autopilot.config import Settings
from autopilot.control.core import AutopilotCore
from autopilot.controllers.base import Measurement
from autopilot.study.cosim import CoSimulation, tables_for

LAWS = {"fl": "feedback_linearization", "adaptive": "adaptive", "fuzzy": "fuzzy_adaptive"}


@dataclass(frozen=True, slots=True)
class Recording:
    """What the co-simulation's core was given and what it commanded, step by step."""

    settings: Settings
    measurements: list[Measurement]
    commands: list[tuple[float, float]]


def record(law: str, n: int) -> Recording:
    cs = CoSimulation(tables_for(None, control={"controller": law}))
    measurements: list[Measurement] = []
    commands: list[tuple[float, float]] = []
    step = cs.core.step

    def recording_step(meas: Measurement) -> tuple[float, float]:
        measurements.append(meas)
        alpha = step(meas)
        commands.append(alpha)
        return alpha

    cs.core.step = recording_step  # type: ignore[method-assign]  # an instance attribute, this core only
    for _ in range(n):
        cs.step()
    return Recording(cs.settings, measurements, commands)


def primed_core(rec: Recording, warmup: int) -> AutopilotCore:
    core = rec.settings.core()
    for meas in rec.measurements[:warmup]:
        core.step(meas)
    return core


def _timed(loop: Callable[[], None], use_gc: bool) -> float:
    """Seconds the call takes, with the collector as asked and a clean young generation."""
    gc.collect()
    enabled = gc.isenabled()
    if not use_gc:
        gc.disable()
    try:
        start = time.perf_counter_ns()
        loop()
        return (time.perf_counter_ns() - start) * 1e-9
    finally:
        if enabled:
            gc.enable()


def time_step(rec: Recording, warmup: int, use_gc: bool) -> tuple[float, AutopilotCore]:
    core = primed_core(rec, warmup)
    step, timed = core.step, rec.measurements[warmup:]

    def loop() -> None:
        for meas in timed:
            step(meas)

    return _timed(loop, use_gc) / len(timed), core


def time_step_terms(rec: Recording, warmup: int, use_gc: bool) -> tuple[float, AutopilotCore]:
    core = primed_core(rec, warmup)
    step, terms, timed = core.step, core.controller.terms, rec.measurements[warmup:]

    def loop() -> None:
        for meas in timed:
            step(meas)
            terms()

    return _timed(loop, use_gc) / len(timed), core


def time_terms(core: AutopilotCore, n: int, use_gc: bool) -> float:
    terms, calls = core.controller.terms, range(n)

    def loop() -> None:
        for _ in calls:
            terms()

    return _timed(loop, use_gc) / n


def _baseline_call(meas: Measurement) -> tuple[float, float]:
    """A fixed unit of the kind of work a law does: a call, attribute reads, math, float arithmetic."""
    s, c = math.sin(meas.psi), math.cos(meas.psi)
    return meas.v * c - meas.r * s, meas.v * s + meas.r * c


def time_baseline(measurements: list[Measurement], use_gc: bool) -> float:
    f, calls = _baseline_call, measurements * 10  # long enough to time well (ms)

    def loop() -> None:
        for meas in calls:
            f(meas)

    return _timed(loop, use_gc) / len(calls)


def check_replay(rec: Recording, warmup: int, core: AutopilotCore) -> None:
    """The replayed core commanded what the co-simulation's did: the timed steps were real ones."""
    trace = core.trace()
    replayed = list(zip(trace["alpha_s_cmd"][warmup:].tolist(), trace["alpha_b_cmd"][warmup:].tolist(),
                        strict=True))
    if replayed != rec.commands[warmup:]:
        raise SystemExit("replay diverged from the co-simulation: the benchmark is not timing real steps")


def trace_bytes(core: AutopilotCore) -> tuple[float, float]:
    """(data, allocated) bytes of core._rows per step."""
    rows = core._rows
    return rows.itemsize * len(rows) / core.steps, sys.getsizeof(rows) / core.steps


def profile(rec: Recording, warmup: int, top: int = 14) -> str:
    core = primed_core(rec, warmup)
    step, terms = core.step, core.controller.terms
    prof = cProfile.Profile()
    prof.enable()
    for meas in rec.measurements[warmup:]:
        step(meas)
        terms()
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


def _fmt(samples: list[float]) -> str:
    return f"{statistics.median(samples) * 1e6:6.2f} [{min(samples) * 1e6:5.2f}]"  # us


def main() -> None:
    parser = argparse.ArgumentParser(description="us per control step: core.step + terms(), per law")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per run")
    parser.add_argument("--warmup", type=int, default=100, help="untimed steps before them")
    parser.add_argument("--laws", nargs="+", choices=list(LAWS), default=list(LAWS))
    parser.add_argument("--no-gc", action="store_true", help="disable the collector while timing")
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    use_gc = not args.no_gc
    recs = {law: record(law, args.warmup + args.steps) for law in args.laws}
    samples: dict[str, dict[str, list[float]]] = {
        law: {"step": [], "terms": [], "sum": [], "ratio": []} for law in args.laws}
    base: list[float] = []
    memory: dict[str, tuple[float, float]] = {}
    for _ in range(args.runs):
        for law, rec in recs.items():
            s, timed = samples[law], rec.measurements[args.warmup:]
            before = time_baseline(timed, use_gc)
            cost, core = time_step(rec, args.warmup, use_gc)
            s["step"].append(cost)
            s["terms"].append(time_terms(core, args.steps, use_gc))
            cost, core = time_step_terms(rec, args.warmup, use_gc)
            s["sum"].append(cost)
            after = time_baseline(timed, use_gc)
            base += (before, after)
            s["ratio"].append(cost / (0.5 * (before + after)))
            check_replay(rec, args.warmup, core)
            memory[law] = trace_bytes(core)
    print(f"us per step, median [min] of {args.runs} runs of {args.steps} steps after {args.warmup}, "
          f"gc {'on' if use_gc else 'off'}; baseline {_fmt(base).strip()} us")
    print(f"{'law':24s} {'step':>14s} {'terms':>14s} {'step+terms':>14s} {'x base':>7s} "
          f"{'trace B/step':>13s}")
    for law, s in samples.items():
        data, alloc = memory[law]
        print(f"{LAWS[law]:24s} {_fmt(s['step']):>14s} {_fmt(s['terms']):>14s} {_fmt(s['sum']):>14s} "
              f"{statistics.median(s['ratio']):7.1f} {data:5.0f} ({alloc:4.0f})")
    print("trace B/step: float64 data of core._rows (its allocation, with over-allocation, in brackets)")
    if args.profile:
        for law, rec in recs.items():
            print(f"\n--- {LAWS[law]}: cProfile of {args.steps} steps of step + terms, by own time")
            print(profile(rec, args.warmup))


if __name__ == "__main__":
    main()
