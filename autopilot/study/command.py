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
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.config import OPTIONS as AUTOPILOT
from autopilot.config import ControllerSettings
from autopilot.control.core import AutopilotCore
from autopilot.controllers.adaptive import AdaptiveComputedTorque, b_inv_det, nominal_parameters
from autopilot.recording import metrics
from autopilot.study import batched as batch
from autopilot.study import claims, cosim, findings, montecarlo, tasks, tuning
from link import signals as sig
from link.config.options import Options, Table, merge
from link.description.rudders import RUDDERS
from link.description.scenarios import SCENARIOS, Scenario
from link.program.clock import WALL
from link.program.process import EXIT_OK, OneLineParser, Stop, run_main
from plant_sim.config import PLANT, plant_params

BAND_Y = 0.05  # m, error band for "time to enter"
BAND_PSI = 0.05  # rad
STEADY_FRACTION = 0.5  # the steady window is the second half of a run (10-20 s of the paper's 20 s)
VEHICLE = Options(PLANT, RUDDERS)  # the vehicle options a study takes, over every scenario's own
SCORING = batch.Scoring(STEADY_FRACTION, BAND_Y, BAND_PSI)  # the batched runs score as metrics_of


@dataclass(frozen=True, slots=True)
class Case:
    """A controller of the study: its `control` table (keys of ControllerSettings)."""

    label: str
    control: Table

    @property
    def settings(self) -> ControllerSettings:
        return ControllerSettings(**self.control)


CASES = (
    Case("FL l=5", {"controller": "feedback_linearization", "lambda1": 5.0}),
    Case("FL l=10/15", {"controller": "feedback_linearization", "lambda1": 10.0, "lambda2": 15.0}),
    Case("adaptive", {"controller": "adaptive"}),
    Case("fuzzy (paper rules)", {"controller": "fuzzy_adaptive", "rule_base": "paper"}),
    Case("fuzzy (magnitude)", {"controller": "fuzzy_adaptive", "rule_base": "magnitude"}),
    # the adaptive laws at FL's gain (issue 13): each law beside FL at equal lambda
    Case("adaptive l=5", {"controller": "adaptive", "lambda1": 5.0, "lambda2": 5.0}),
    Case("fuzzy (paper rules) l=5", {"controller": "fuzzy_adaptive", "rule_base": "paper",
                                     "lambda1": 5.0, "lambda2": 5.0}),
    Case("fuzzy (magnitude) l=5", {"controller": "fuzzy_adaptive", "rule_base": "magnitude",
                                   "lambda1": 5.0, "lambda2": 5.0}),
)


def case_tables(scenario: Scenario, case: Case, dt: float, vehicle: Table | None = None) -> dict[str, Table]:
    """What both sides read for one run: the scenario, the case's controller, the study's
    vehicle options over them, one control period."""
    return merge(cosim.tables_for(scenario.name, dt, control=case.control), vehicle)


def metrics_of(rec: cosim.Record, dt: float, limit: float,
               p_true: tuple[float, ...] | None) -> dict[str, Any]:
    t = np.array(rec.t)
    steady = metrics.steady_window(t, STEADY_FRACTION * (t[-1] + dt))
    out: dict[str, Any] = {}
    for name, band in ((sig.E_Y, BAND_Y), (sig.E_PSI, BAND_PSI)):
        e = np.array(getattr(rec, name))
        out[name] = {"all": metrics.window(t, e, dt), "steady": metrics.window(t[steady], e[steady], dt),
                     "t_band": metrics.band_entry(t, e, band), "peak_steady": metrics.peak(e[steady]),
                     "overshoot": metrics.overshoot(e)}
    for name, commanded in ((sig.ALPHA_S, sig.ALPHA_S_CMD), (sig.ALPHA_B, sig.ALPHA_B_CMD)):
        a = np.array(getattr(rec, name))
        out[name] = {"peak": metrics.peak(a), "peak_startup": metrics.peak(a[~steady]),
                     "peak_steady": metrics.peak(a[steady]),
                     "total_variation": float(np.sum(np.abs(np.diff(a)))),
                     "integral_sq": float(np.sum(a * a) * dt)}
        out[commanded] = {"peak": metrics.peak(np.array(getattr(rec, commanded)))}
    # Commands reach the limit only when scaled to it (base.saturate); 1e-9 absorbs rounding.
    peak = np.maximum(np.abs(np.array(rec.alpha_s_cmd)), np.abs(np.array(rec.alpha_b_cmd)))
    out["saturated_percent"] = float(100.0 * np.mean(peak >= limit * (1 - 1e-9)))
    series = [getattr(rec, name) for name in (sig.E_Y, sig.E_PSI, sig.ALPHA_S_CMD, sig.ALPHA_B_CMD,
                                              sig.ALPHA_S, sig.ALPHA_B)]
    out["finite"] = bool(all(np.all(np.isfinite(np.array(x, dtype=float))) for x in series))
    if rec.p_hat and p_true is not None:
        p_hat, p = np.array(rec.p_hat[-1]), np.array(p_true)
        out["param_error_final"] = float(np.linalg.norm(p_hat - p) / np.linalg.norm(p))
    if rec.regressor:
        out["excitation"] = excitation(rec, steady)
    return out


def excitation(rec: cosim.Record, steady: np.ndarray) -> dict[str, float]:
    """metrics.excitation of the alpha_s row of W, (w1, v, r, -psidd), over the steady window's
    updates (the alpha_b row is the same up to signs: same eigenvalues)."""
    rows = np.array([w[:4] for w, s in zip(rec.regressor, steady, strict=True) if s and w is not None])
    rows = rows.reshape(-1, 4)
    return metrics.excitation(rows.T @ rows, len(rows))


def param_error_trajectory(rec: cosim.Record, plant: Any, dt: float, every_s: float = 1.0) -> dict[str, list]:
    """|p_hat - p_true| / |p_true| every `every_s` of model time, p_true the plant's own at that
    time (drift moves it): whether the estimates converge, not only where they end."""
    stride = max(1, round(every_s / dt))
    times, errors = [], []
    for k in range(0, len(rec.p_hat), stride):
        p = np.array(nominal_parameters(plant.true_coefficients(rec.t[k])))
        times.append(float(rec.t[k]))
        errors.append(float(np.linalg.norm(np.array(rec.p_hat[k]) - p) / np.linalg.norm(p)))
    return {"t": times, "relative": errors}


def adaptive_checks(rec: cosim.Record, core: AutopilotCore) -> dict[str, Any]:
    """Estimates inside the projection box and det(H_hat) away from zero at every step."""
    ctrl = core.controller
    if not isinstance(ctrl, AdaptiveComputedTorque):
        return {}
    p = np.array(rec.p_hat)
    lo, hi = np.array(ctrl.box.lower), np.array(ctrl.box.upper)
    dets = np.array([abs(b_inv_det(row)) for row in rec.p_hat])
    return {"inside_box": bool(np.all((p >= lo) & (p <= hi))), "min_abs_det": float(dets.min()),
            "finite_estimates": bool(np.all(np.isfinite(p)))}


def _limit(tables: dict[str, Table]) -> float:
    return batch.command_limit(plant_params(tables).rudders)


def evaluate(scenario: Scenario, case: Case, duration: float, dt: float,
             vehicle: Table | None = None) -> dict[str, Any]:
    tables = case_tables(scenario, case, dt, vehicle)
    rec, core, plant = cosim.run(tables, duration)
    p_true = nominal_parameters(plant.true_coefficients(plant.t))
    out = {"scenario": scenario.name, "case": case.label,
           "metrics": metrics_of(rec, dt, _limit(tables), p_true), **adaptive_checks(rec, core)}
    if rec.p_hat:
        out["metrics"]["param_error"] = param_error_trajectory(rec, plant, dt)
    stride = max(1, round(0.01 / dt))  # plots at 100 Hz of model time
    plotted = (sig.T, sig.E_Y, sig.E_PSI, sig.ALPHA_S, sig.ALPHA_B)
    out["series"] = {k: getattr(rec, k)[::stride] for k in plotted}
    return out


def evaluate_udp(scenario: Scenario, case: Case, duration: float, dt: float,
                 vehicle: Table | None = None) -> dict[str, Any]:
    """The same case through auv-hil: two processes over UDP loopback, lockstep."""
    flags = AUTOPILOT.argv({"control": case.control, "loop": {"duration": duration}, "run": {"dt": dt}})
    flags += VEHICLE.argv(vehicle or {})
    with tempfile.TemporaryDirectory() as d:
        proc = subprocess.run([sys.executable, "-m", "autopilot.launch.hil", "--scenario", scenario.name,
                               *flags, "--no-recording", "--run-dir", d],
                              capture_output=True, text=True, timeout=1800)
        if proc.returncode != 0:
            tail = proc.stderr.strip()[-300:]
            raise RuntimeError(f"auv-hil failed for {scenario.name}/{case.label}: {tail}")
        with np.load(Path(d) / "autopilot_trace.npz") as ap, np.load(Path(d) / "vehicle_trace.npz") as veh:
            rec = cosim.Record(**{name: list(ap[name]) for name in cosim.RECORDED},
                               alpha_s=list(veh[sig.ALPHA_S][1:]), alpha_b=list(veh[sig.ALPHA_B][1:]))
    limit = _limit(case_tables(scenario, case, dt, vehicle))
    return {"scenario": scenario.name, "case": case.label, "metrics": metrics_of(rec, dt, limit, None)}


def on_draw(case: Case, draw: montecarlo.Draw, vehicle: Table | None) -> tuple[Case, Table]:
    """A case and the vehicle options on one draw: its model error and its current's seed."""
    return Case(case.label, merge(case.control, draw.control())), merge(vehicle, {"plant": draw.plant()})


def batch_task(scenario: Scenario, cases: list[Case], draws: list[montecarlo.Draw], duration: float,
               dt: float, vehicle: Table | None = None) -> list[dict[str, Any]]:
    """Every case on every draw given, as one batched simulation (autopilot.study.batched): the
    results of `evaluate` on the same draws, to rounding (tests/test_batch.py)."""
    plan = [(c, d) for c in cases for d in draws]
    tables = [case_tables(scenario, case, dt, v) for c, d in plan for case, v in [on_draw(c, d, vehicle)]]
    results = batch.BatchRun(tables, SCORING).run(duration)
    return [{"scenario": scenario.name, "case": c.label, "draw": d.index, **r}
            for (c, d), r in zip(plan, results, strict=True)]


# --- output -----------------------------------------------------------------------------------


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
            f" {m['e_y']['t_band']:8.3g} {m['e_psi']['t_band']:10.3g} {m['alpha_s']['peak']:10.4g}"
            f" {m['alpha_b']['peak']:9.4g} {m['saturated_percent']:6.1f}"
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
            for ax, key in zip(axes, (sig.E_Y, sig.E_PSI, sig.ALPHA_S, sig.ALPHA_B), strict=True):
                ax.plot(s["t"], s[key], label=r["case"], linewidth=0.9)
        for ax, label in zip(axes, ("e_y (m)", "e_psi (rad)", "stern rudder (rad)", "bow rudder (rad)"),
                             strict=True):
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8, ncol=2)
        axes[-1].set_xlabel("model time (s)")
        fig.suptitle(f"{scenario}: {SCENARIOS[scenario].description}")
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
    p.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=None)
    p.add_argument("--cases", nargs="+", type=int, default=None,
                   help="indices of the cases: " + ", ".join(f"{i}={c.label}" for i, c in enumerate(CASES)))
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--udp", action="store_true", help="run every case as two processes over UDP (slower)")
    p.add_argument("--out", type=Path, default=None, help="default: logs/study-<date-time>")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--findings", type=Path, metavar="STUDY_JSON",
                   help="print the findings table of an earlier study's study.json (Markdown) and exit")
    p.add_argument("--draws", type=int, default=0,
                   help="Monte Carlo: this many paired draws of model error and current per scenario and "
                        "case (autopilot.study.montecarlo); 0: the named scenarios once (default)")
    p.add_argument("--seed", type=int, default=1, help="the draws' seed (default: 1)")
    p.add_argument("--spread", type=float, default=0.3,
                   help="each model coefficient's factor is uniform in 1 +/- this (default: 0.3)")
    p.add_argument("--engine", choices=("batched", "scalar"), default="batched",
                   help="Monte Carlo runs: batched over arrays of vehicles (default), or each run as "
                        "its own co-simulation (the reference)")
    p.add_argument("--scheduler", default=tasks.LOCAL, metavar="ADDRESS",
                   help="where batched runs go: 'local' (a Dask cluster of --jobs workers, default), "
                        "'none' (this process), or a Dask scheduler's address (tcp://host:8786)")
    p.add_argument("--chunk", type=int, default=50, help="draws per batched task (default: 50)")
    p.add_argument("--tune-rules", action="store_true",
                   help="search the symmetric fuzzy rule bases on the --draws (training), then judge the "
                        "best on --held-out draws (autopilot.study.tuning)")
    p.add_argument("--held-out", type=int, default=100, help="held-out draws of --tune-rules (default: 100)")
    p.add_argument("--sweep", action="append", metavar="KEY=V1,V2",
                   help="run each adaptive case at each value of a control setting (repeatable: a "
                        "grid), e.g. gamma=0.002,0.2,20 or rules=VL,M,S,M,VL/M,S,VS,S,M (rules: / "
                        "between values)")
    VEHICLE.add_to(p)  # over every scenario's own values (--dt is the study's, for both sides)
    return p


def selected_scenarios(args: argparse.Namespace) -> list[Scenario]:
    return [s for s in SCENARIOS.values() if args.scenarios is None or s.name in args.scenarios]


def selected(args: argparse.Namespace) -> list[tuple[Scenario, Case]]:
    scenarios = selected_scenarios(args)
    if args.cases is not None and any(not 0 <= i < len(CASES) for i in args.cases):
        raise ValueError(f"--cases takes indices 0..{len(CASES) - 1}")
    cases = [c for i, c in enumerate(CASES) if args.cases is None or i in args.cases]
    cases = claims.swept(cases, claims.parse_sweep(args.sweep or []), Case)
    return [(s, c) for s in scenarios for c in cases]


def tune_rules(args: argparse.Namespace) -> tuple[list[tuple[Scenario, Case]], list[montecarlo.Draw],
                                                 dict[str, Any]]:
    """--tune-rules: the search on the training draws (autopilot.study.tuning); returns the
    held-out study's runs and draws, and the search's summary."""
    if args.draws < 2 or args.held_out < 2:
        raise ValueError("--tune-rules needs --draws (training) and --held-out of at least 2 each")
    scenarios = selected_scenarios(args)
    base = tuning.fixed_settings(claims.parse_sweep(args.sweep or []))
    fixed, candidates = tuning.candidates(base, Case)
    train = montecarlo.draws(args.draws, args.seed, args.spread)
    results = run_batched([(s, c) for s in scenarios for c in (fixed, *candidates)], args, train)
    j = tuning.objective(results, fixed.label)
    found = tuning.summary(j, {"draws": args.draws, "seed": args.seed,
                                "scenarios": [s.name for s in scenarios],
                                "vehicle_steps": len(results) * round(args.duration / args.dt)})
    l1, l2 = base["lambda1"], base["lambda2"]
    fuzzy = {**base, "controller": "fuzzy_adaptive"}
    fl = {"controller": "feedback_linearization", "lambda1": l1, "lambda2": l2}
    judged = [Case(f"FL l={l1:g}/{l2:g}", fl),
              Case("fixed gain", base), Case("fuzzy (paper rules)", {**fuzzy, "rule_base": "paper"}),
              Case("fuzzy (magnitude)", {**fuzzy, "rule_base": "magnitude"}),
              Case(f"fuzzy (tuned {found['best']})", {**fuzzy, "rules": found["best"]})]
    print(f"tuned rules {found['best']}: J = {found['J_best']:.4g} on the training draws "
          f"(paper {found['J_paper']:.4g}, magnitude {found['J_magnitude']:.4g}; 1 = the fixed gain)")
    held_out = montecarlo.draws(args.held_out, args.seed + 1, args.spread)
    return [(s, c) for s in scenarios for c in judged], held_out, found


def paired_with(cases: list[Case], claimed: dict[str, list[tuple[str, str]]]) -> list[tuple[str, str]]:
    """Every case against the first, and each claim's pairs (claims.pairs), once each."""
    first = [(c.label, cases[0].label) for c in cases[1:]]
    return list(dict.fromkeys(first + [p for ps in claimed.values() for p in ps]))


def run_batched(runs: list[tuple[Scenario, Case]], args: argparse.Namespace,
                draws: list[montecarlo.Draw]) -> list[dict[str, Any]]:
    """Every case on every draw, batched: a task per scenario and chunk of draws, on the scheduler."""
    if args.chunk < 1:
        raise ValueError(f"--chunk must be at least 1, got {args.chunk}")
    scenarios = list({s.name: s for s, _ in runs}.values())
    cases = list({c.label: c for _, c in runs}.values())
    chunks = [draws[i:i + args.chunk] for i in range(0, len(draws), args.chunk)]
    vehicle, steps = VEHICLE.tables(args), round(args.duration / args.dt)
    plan = [(s, chunk) for s in scenarios for chunk in chunks]
    todo = [(batch_task, (s, cases, chunk, args.duration, args.dt, vehicle)) for s, chunk in plan]
    labels = [f"{s.name} / draws {chunk[0].index}-{chunk[-1].index}" for s, chunk in plan]
    weights = [len(cases) * len(chunk) * steps for _, chunk in plan]
    done = tasks.run(todo, weights, labels, args.scheduler, args.jobs)
    rank = {(s.name, c.label): i for i, (s, c) in enumerate(runs)}
    results = [r for part in done for r in part]
    return sorted(results, key=lambda r: (rank[r["scenario"], r["case"]], r["draw"]))


def run_all(runs: list[tuple[Scenario, Case]], args: argparse.Namespace,
            draws: list[montecarlo.Draw] | None = None) -> list[dict[str, Any]]:
    """Every run, in the order given (per draw, when draws are given: each case on each draw)."""
    if draws is not None and args.engine == "batched" and not args.udp:
        return run_batched(runs, args, draws)
    fn = evaluate_udp if args.udp else evaluate
    jobs = 1 if args.udp else max(1, args.jobs)  # a UDP run already occupies two processes
    vehicle = VEHICLE.tables(args)
    plan = [(s, c, None, vehicle) for s, c in runs]
    if draws is not None:
        plan = [(s, case, d.index, v) for s, c in runs for d in draws for case, v in [on_draw(c, d, vehicle)]]
    progress, results = tasks.Progress(len(plan)), []
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(fn, s, c, args.duration, args.dt, v): (i, s, c, d)
                   for i, (s, c, d, v) in enumerate(plan)}
        for fut in as_completed(futures):
            i, s, c, d = futures[fut]
            result = fut.result()
            if d is not None:
                result = {**{k: v for k, v in result.items() if k != "series"}, "draw": d, "order": i}
            else:
                result["order"] = i
            results.append(result)
            progress.advance(1, f"{s.name} / {c.label}" + ("" if d is None else f" / draw {d}"))
    results.sort(key=lambda r: r.pop("order"))
    return results


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body(_stop: Stop) -> int:
        if args.findings is not None:
            try:
                doc = json.loads(args.findings.read_text())
            except json.JSONDecodeError as e:
                raise ValueError(f"{args.findings} is not JSON: {e}") from None
            print(findings.markdown(doc))
            return EXIT_OK
        if not (math.isfinite(args.dt) and args.dt > 0 and math.isfinite(args.duration)
                and args.duration >= 10 * args.dt):
            raise ValueError("--dt must be positive and --duration at least ten control periods")
        runs = selected(args)
        out = args.out or Path("logs") / f"study-{time.strftime('%Y%m%d-%H%M%S')}"
        out.mkdir(parents=True, exist_ok=True)
        start = WALL.now()
        draws = montecarlo.draws(args.draws, args.seed, args.spread) if args.draws else None
        tuned = None
        if args.tune_rules:
            runs, draws, tuned = tune_rules(args)
        results = run_all(runs, args, draws)
        wall = WALL.now() - start
        cases = list({c.label: c for _, c in runs}.values())
        claimed = claims.pairs(cases)
        mc = montecarlo.summarize(results, paired_with(cases, claimed)) if draws else None
        if mc is not None:
            mc["claims"] = {k: {"text": claims.CLAIMS[k], "pairs": v} for k, v in claimed.items()}
            mc["verdicts"] = montecarlo.verdicts(mc, claimed)
        print(montecarlo.table(mc) if mc else table(results))
        plots = [] if args.no_plots or args.udp or draws else plot(results, out)
        doc = {"duration_s": args.duration, "dt_s": args.dt, "steady_from_s": STEADY_FRACTION * args.duration,
               "bands": {"e_y_m": BAND_Y, "e_psi_rad": BAND_PSI}, "wall_s": wall,
               "transport": "udp" if args.udp else "in-process codec",
               "engine": "batched" if draws and args.engine == "batched" and not args.udp else "scalar",
               "vehicle_steps": len(results) * round(args.duration / args.dt),
               "scenarios": {s.name: s.description for s in SCENARIOS.values()},
               "results": [{k: v for k, v in r.items() if k != "series"} for r in results]}
        if mc is not None:
            factors = [{"draw": d.index, "current_seed": d.current_seed, **d.factors} for d in draws or ()]
            seed = args.seed + 1 if tuned else args.seed
            doc["monte_carlo"] = {"draws": len(draws or ()), "seed": seed, "spread": args.spread,
                                  "draw_factors": factors, **mc}
        if tuned is not None:
            doc["tuning"] = tuned
            doc["vehicle_steps"] += tuned["training"]["vehicle_steps"]
        (out / "study.json").write_text(json.dumps(doc, indent=1, default=float) + "\n")
        print(f"{len(results)} runs in {wall:.1f} s wall "
              f"({doc['vehicle_steps'] / wall:,.0f} vehicle-steps/s, {doc['engine']}); outputs in {out} "
              f"(study.json{', ' + str(len(plots)) + ' PNG plots' if plots else ''})")
        return EXIT_OK

    return run_main("auv-compare", body)


if __name__ == "__main__":
    sys.exit(main())
