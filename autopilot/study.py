"""auv-compare: the comparison study of sections IV-B to IV-D, with numbers.

Every controller case runs on every scenario from the paper's initial condition, seeded and
deterministic. By default each run is an in-process co-simulation that passes every message
through the same MAVLink 2 codec as the wire (so it equals a lockstep run over UDP step for
step); `--udp` runs each case through `auv-hil` as two processes instead.

This module is a launcher: like auv-hil, it knows the simulator's truth (to score the
estimates). The controllers it runs never see it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.cli import REFERENCES
from autopilot.config import ControllerSettings, build_controller
from autopilot.controllers.adaptive import AdaptiveComputedTorque, b_inv_det, nominal_parameters
from autopilot.core import Actuation, AutopilotCore, measurement_from_odometry
from autopilot.estimation import AccelerationEstimator
from link.cli import EXIT_OK, OneLineParser, run_main
from link.clock import WALL
from link.codec import PymavlinkCodec
from plant_sim import cli as sim_cli
from plant_sim.params import PlantParams
from plant_sim.plant import Plant
from plant_sim.vehicle import odometry_of, rudders_from_controls, stamp_us

BAND_Y = 0.05  # m, error band for "time to enter"
BAND_PSI = 0.05  # rad
STEADY_FRACTION = 0.5  # the steady window is the second half of a run (10-20 s of the paper's 20 s)


@dataclass(frozen=True, slots=True)
class Scenario:
    """The plant and reference of one column of the study, as auv-sim flags (one source of truth)."""

    name: str
    description: str
    sim_flags: tuple[str, ...] = ()
    nominal_scale: float = 1.0  # the controller's model, times the paper's coefficients
    reference: str = "paper"

    def plant_params(self, dt: float) -> PlantParams:
        args = sim_cli.parser().parse_args([*self.sim_flags, "--dt", str(dt)])
        return sim_cli.plant_params(args)


SCENARIOS = (
    Scenario("nominal", "the paper's task, exact model"),
    Scenario("model_off", "controller's model 30 % off the plant", nominal_scale=1.3),
    Scenario("current", "ocean current 0.2 m/s east + Gauss-Markov (sigma 0.05)",
             ("--current-speed", "0.2", "--current-sigma", "0.05", "--current-max", "0.4", "--seed", "1")),
    Scenario("drift", "plant coefficients drift +30 % over 10 s", ("--drift", "0.3", "--drift-time", "10")),
    Scenario("drag", "cross-flow drag on (unmodelled)", ("--drag",)),
    Scenario("realistic", "rudders +/-0.4 rad, 2 rad/s, lag 0.1 s; flyable reference, psi0 = 20 deg",
             ("--rudders", "realistic", "--psi0", "20"), reference="flyable"),
)


@dataclass(frozen=True, slots=True)
class Case:
    label: str
    settings: ControllerSettings


CASES = (
    Case("FL l=5", ControllerSettings("feedback_linearization", lambda1=5.0)),
    Case("FL l=10/15", ControllerSettings("feedback_linearization", lambda1=10.0, lambda2=15.0)),
    Case("adaptive", ControllerSettings("adaptive")),
    Case("fuzzy (paper rules)", ControllerSettings("fuzzy_adaptive", rule_base="paper")),
    Case("fuzzy (magnitude)", ControllerSettings("fuzzy_adaptive", rule_base="magnitude")),
)


@dataclass(slots=True)
class RunRecord:
    """Per-step arrays of one run (commanded from the controller, actual from the plant)."""

    t: list[float] = field(default_factory=list)
    e_y: list[float] = field(default_factory=list)
    e_psi: list[float] = field(default_factory=list)
    cmd_s: list[float] = field(default_factory=list)
    cmd_b: list[float] = field(default_factory=list)
    act_s: list[float] = field(default_factory=list)
    act_b: list[float] = field(default_factory=list)
    p_hat: list[tuple[float, ...]] = field(default_factory=list)
    states: list[tuple[float, ...]] = field(default_factory=list)  # (t, x_n, y_e, psi, v, r) after each step


def run_in_process(scenario: Scenario, settings: ControllerSettings, duration: float,
                   dt: float) -> tuple[RunRecord, AutopilotCore, Plant]:
    """The autopilot process's step and the vehicle's step, joined by the wire codec."""
    params = dataclasses.replace(scenario.plant_params(dt))
    settings = dataclasses.replace(settings, nominal_scale=scenario.nominal_scale)
    full_scale = params.rudders.full_scale
    estimator = AccelerationEstimator(settings.accel_tau) if settings.needs_accelerations else None
    core = AutopilotCore(build_controller(settings, rudder_limit=full_scale), REFERENCES[scenario.reference],
                         dt, estimator, rudder_limit=full_scale)
    plant, act = Plant(params), Actuation(full_scale=full_scale)
    vehicle, autopilot = PymavlinkCodec(1, 1), PymavlinkCodec(1, 191)
    rec = RunRecord()
    adaptive = isinstance(core.controller, AdaptiveComputedTorque)
    for _ in range(round(duration / dt)):
        od = autopilot.decode(vehicle.encode(odometry_of(plant.state(), 5.0)))[0].msg
        alpha = core.step(measurement_from_odometry(od))
        cmd = vehicle.decode(autopilot.encode(act.command(stamp_us(plant.k, dt), *alpha)))[0].msg
        applied = rudders_from_controls(cmd.controls, full_scale)
        assert applied is not None  # the controllers never command NaN (tested)
        plant.step(applied)
        row = core.last
        rec.t.append(row[0])
        rec.e_y.append(row[5])
        rec.e_psi.append(row[6])
        rec.cmd_s.append(row[7])
        rec.cmd_b.append(row[8])
        rec.act_s.append(plant.rudders.angles[0])
        rec.act_b.append(plant.rudders.angles[1])
        x = plant.x
        rec.states.append((plant.t, x[0], x[1], x[2], x[3], x[4]))
        if adaptive:
            rec.p_hat.append(tuple(core.controller.p_hat))
    return rec, core, plant


def band_entry(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """First time after which |e| stays within the band; NaN if it never settles."""
    outside = np.nonzero(np.abs(e) > band)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < t.size else math.nan


def _window_metrics(t: np.ndarray, e: np.ndarray, dt: float) -> dict[str, float]:
    return {"rms": float(np.sqrt(np.mean(e * e))), "iae": float(np.sum(np.abs(e)) * dt),
            "itae": float(np.sum(t * np.abs(e)) * dt)}


def metrics(rec: RunRecord, dt: float, limit: float, p_true: tuple[float, ...] | None) -> dict[str, Any]:
    t = np.array(rec.t)
    steady = t >= STEADY_FRACTION * (t[-1] + dt)
    out: dict[str, Any] = {}
    for ch, band in (("e_y", BAND_Y), ("e_psi", BAND_PSI)):
        e = np.array(getattr(rec, ch))
        out[ch] = {"all": _window_metrics(t, e, dt),
                   "steady": _window_metrics(t[steady], e[steady], dt),
                   "t_band": band_entry(t, e, band), "peak_steady": float(np.max(np.abs(e[steady])))}
    for name, a, c in (("stern", rec.act_s, rec.cmd_s), ("bow", rec.act_b, rec.cmd_b)):
        a = np.array(a)
        out[name] = {"peak": float(np.max(np.abs(a))), "peak_steady": float(np.max(np.abs(a[steady]))),
                     "total_variation": float(np.sum(np.abs(np.diff(a)))),
                     "integral_sq": float(np.sum(a * a) * dt),
                     "peak_commanded": float(np.max(np.abs(np.array(c))))}
    # Commands reach the limit only when scaled to it (base.saturate); 1e-9 absorbs rounding.
    peak = np.maximum(np.abs(np.array(rec.cmd_s)), np.abs(np.array(rec.cmd_b)))
    out["saturated_percent"] = float(100.0 * np.mean(peak >= limit * (1 - 1e-9)))
    signals = (rec.e_y, rec.e_psi, rec.cmd_s, rec.cmd_b, rec.act_s, rec.act_b)
    out["finite"] = bool(all(np.all(np.isfinite(np.array(x, dtype=float))) for x in signals))
    if rec.p_hat and p_true is not None:
        p_hat, p = np.array(rec.p_hat[-1]), np.array(p_true)
        out["param_error_final"] = float(np.linalg.norm(p_hat - p) / np.linalg.norm(p))
    return out


def adaptive_checks(rec: RunRecord, core: AutopilotCore) -> dict[str, Any]:
    """Estimates inside the projection box and det(H_hat) away from zero at every step."""
    ctrl = core.controller
    if not isinstance(ctrl, AdaptiveComputedTorque):
        return {}
    p = np.array(rec.p_hat)
    lo, hi = np.array(ctrl.box.lower), np.array(ctrl.box.upper)
    dets = np.array([abs(b_inv_det(row)) for row in rec.p_hat])
    return {"inside_box": bool(np.all((p >= lo) & (p <= hi))), "min_abs_det": float(dets.min()),
            "finite_estimates": bool(np.all(np.isfinite(p)))}


def evaluate(scenario: Scenario, case: Case, duration: float, dt: float) -> dict[str, Any]:
    rec, core, plant = run_in_process(scenario, case.settings, duration, dt)
    limit = plant.params.rudders.limit or plant.params.rudders.full_scale
    p_true = nominal_parameters(plant.true_coefficients(plant.t))
    out = {"scenario": scenario.name, "case": case.label, "metrics": metrics(rec, dt, limit, p_true),
           **adaptive_checks(rec, core)}
    stride = max(1, round(0.01 / dt))  # plots at 100 Hz of model time
    out["series"] = {k: getattr(rec, k)[::stride] for k in ("t", "e_y", "e_psi", "act_s", "act_b")}
    return out


def evaluate_udp(scenario: Scenario, case: Case, duration: float, dt: float) -> dict[str, Any]:
    """The same case through auv-hil: two processes over UDP loopback, lockstep."""
    s = case.settings
    flags = ["--controller", s.controller, "--duration", str(duration), "--dt", str(dt),
             "--nominal-scale", str(scenario.nominal_scale), "--reference", scenario.reference,
             "--rule-base", s.rule_base, "--no-recording"]
    l1, l2 = s.gains
    flags += ["--lambda1", str(l1), "--lambda2", str(l2), "--phi", str(s.phi), "--gamma", str(s.gamma)]
    with tempfile.TemporaryDirectory() as d:
        proc = subprocess.run([sys.executable, "-m", "autopilot.hil", *flags, *scenario.sim_flags,
                               "--run-dir", d], capture_output=True, text=True, timeout=1800)
        if proc.returncode != 0:
            tail = proc.stderr.strip()[-300:]
            raise RuntimeError(f"auv-hil failed for {scenario.name}/{case.label}: {tail}")
        with np.load(Path(d) / "autopilot_trace.npz") as ap, np.load(Path(d) / "vehicle_trace.npz") as veh:
            rec = RunRecord(t=list(ap["t"]), e_y=list(ap["e_y"]), e_psi=list(ap["e_psi"]),
                            cmd_s=list(ap["alpha_s"]), cmd_b=list(ap["alpha_b"]),
                            act_s=list(veh["alpha_s"][1:]), act_b=list(veh["alpha_b"][1:]))
    params = scenario.plant_params(dt)
    limit = params.rudders.limit or params.rudders.full_scale
    return {"scenario": scenario.name, "case": case.label, "metrics": metrics(rec, dt, limit, None)}


# --- output -----------------------------------------------------------------------------------


def progress(done: int, total: int, label: str, start: float) -> None:
    width = 30
    filled = round(width * done / total)
    rate = (WALL.now() - start) / max(done, 1)
    eta = rate * (total - done)
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} "
                     f"{label[:40]:40s} eta {eta:4.0f} s")
    sys.stderr.flush()
    if done == total:
        sys.stderr.write("\n")


def table(results: list[dict[str, Any]]) -> str:
    head = (f"{'scenario':10s} {'case':20s} {'RMS e_y':>9s} {'RMS e_psi':>9s} {'ss e_y':>9s} {'ss e_psi':>9s}"
            f" {'t_band y':>8s} {'t_band psi':>10s} {'peak stern':>10s} {'peak bow':>9s} {'sat %':>6s}"
            f" {'p err':>6s}")
    lines = [head, "-" * len(head)]
    for r in results:
        m = r["metrics"]
        p_err = m.get("param_error_final")
        lines.append(
            f"{r['scenario']:10s} {r['case']:20s} {m['e_y']['all']['rms']:9.3g}"
            f" {m['e_psi']['all']['rms']:9.3g}"
            f" {m['e_y']['steady']['rms']:9.3g} {m['e_psi']['steady']['rms']:9.3g}"
            f" {m['e_y']['t_band']:8.3g} {m['e_psi']['t_band']:10.3g} {m['stern']['peak']:10.4g}"
            f" {m['bow']['peak']:9.4g} {m['saturated_percent']:6.1f}"
            f" {'' if p_err is None else f'{p_err:6.3f}'}")
    return "\n".join(lines)


def plot(results: list[dict[str, Any]], out: Path) -> list[Path]:
    """Per scenario: e_y, e_psi and the stern and bow rudders of every case (Figs 2-10)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for scenario in dict.fromkeys(r["scenario"] for r in results):
        rows = [r for r in results if r["scenario"] == scenario and "series" in r]
        if not rows:
            continue
        fig, axes = plt.subplots(4, 1, figsize=(9, 11), sharex=True)
        for r in rows:
            s = r["series"]
            for ax, key in zip(axes, ("e_y", "e_psi", "act_s", "act_b"), strict=True):
                ax.plot(s["t"], s[key], label=r["case"], linewidth=0.9)
        for ax, label in zip(axes, ("e_y (m)", "e_psi (rad)", "stern rudder (rad)", "bow rudder (rad)"),
                             strict=True):
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8, ncol=2)
        axes[-1].set_xlabel("model time (s)")
        fig.suptitle(f"{scenario}: {next(s.description for s in SCENARIOS if s.name == scenario)}")
        fig.tight_layout()
        path = out / f"{scenario}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


# --- command ----------------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-compare", description=__doc__)
    p.add_argument("--duration", type=float, default=20.0, help="model s per run")
    p.add_argument("--dt", type=float, default=1e-3, help="control period, model s")
    p.add_argument("--scenarios", nargs="+", choices=[s.name for s in SCENARIOS], default=None)
    p.add_argument("--cases", nargs="+", type=int, default=None,
                   help="indices of the cases: " + ", ".join(f"{i}={c.label}" for i, c in enumerate(CASES)))
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--udp", action="store_true", help="run every case as two processes over UDP (slower)")
    p.add_argument("--out", type=Path, default=None, help="default: logs/study-<date-time>")
    p.add_argument("--no-plots", action="store_true")
    return p


def selected(args: argparse.Namespace) -> list[tuple[Scenario, Case]]:
    scenarios = [s for s in SCENARIOS if args.scenarios is None or s.name in args.scenarios]
    if args.cases is not None and any(not 0 <= i < len(CASES) for i in args.cases):
        raise ValueError(f"--cases takes indices 0..{len(CASES) - 1}")
    cases = [c for i, c in enumerate(CASES) if args.cases is None or i in args.cases]
    return [(s, c) for s in scenarios for c in cases]


def run_all(runs: list[tuple[Scenario, Case]], args: argparse.Namespace) -> list[dict[str, Any]]:
    fn = evaluate_udp if args.udp else evaluate
    jobs = 1 if args.udp else max(1, args.jobs)  # a UDP run already occupies two processes
    start, results = WALL.now(), []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(fn, s, c, args.duration, args.dt): (s, c) for s, c in runs}
        for i, fut in enumerate(as_completed(futures), start=1):
            results.append(fut.result())
            s, c = futures[fut]
            progress(i, len(runs), f"{s.name} / {c.label}", start)
    order = {(s.name, c.label): i for i, (s, c) in enumerate(runs)}
    return sorted(results, key=lambda r: order[(r["scenario"], r["case"])])


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body() -> int:
        if not (math.isfinite(args.dt) and args.dt > 0 and math.isfinite(args.duration)
                and args.duration >= 10 * args.dt):
            raise ValueError("--dt must be positive and --duration at least ten control periods")
        runs = selected(args)
        out = args.out or Path("logs") / f"study-{time.strftime('%Y%m%d-%H%M%S')}"
        out.mkdir(parents=True, exist_ok=True)
        start = WALL.now()
        results = run_all(runs, args)
        wall = WALL.now() - start
        print(table(results))
        plots = [] if args.no_plots or args.udp else plot(results, out)
        doc = {"duration_s": args.duration, "dt_s": args.dt, "steady_from_s": STEADY_FRACTION * args.duration,
               "bands": {"e_y_m": BAND_Y, "e_psi_rad": BAND_PSI}, "wall_s": wall,
               "transport": "udp" if args.udp else "in-process codec",
               "scenarios": {s.name: s.description for s in SCENARIOS},
               "results": [{k: v for k, v in r.items() if k != "series"} for r in results]}
        (out / "study.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
        print(f"{len(results)} runs in {wall:.1f} s wall; outputs in {out} "
              f"(study.json{', ' + str(len(plots)) + ' PNG plots' if plots else ''})")
        return EXIT_OK

    return run_main("auv-compare", body)


if __name__ == "__main__":
    sys.exit(main())
