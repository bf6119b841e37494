"""The study's findings tables (docs/study.md), generated from `study.json` (never typed by hand).

    auv-compare --findings logs/study-<date-time>/study.json

prints the Markdown table of every run (steady RMS of both errors, the rudders' peaks, the
time saturated), and, when the study holds a Monte Carlo, its intervals and paired differences.
"""

from __future__ import annotations

from typing import Any

from autopilot.study import montecarlo


def _g(x: float) -> str:
    return f"{x:.2g}"


def runs_table(doc: dict[str, Any]) -> str:
    steady_from = doc["steady_from_s"]
    lines = [f"Steady = RMS over {steady_from:g}-{doc['duration_s']:g} s of model time, "
             f"dt = {doc['dt_s']:g} s.", "",
             "| scenario | case | steady RMS e_y (m) | steady RMS e_psi (rad) | peak stern / bow (rad) "
             "| saturated |", "|---|---|---|---|---|---|"]
    for r in doc["results"]:
        m = r["metrics"]
        peaks = f"{m['alpha_s']['peak']:.4g} / {m['alpha_b']['peak']:.4g}"
        lines.append(f"| {r['scenario']} | {r['case']} | {_g(m['e_y']['steady']['rms'])} | "
                     f"{_g(m['e_psi']['steady']['rms'])} | {peaks} | {m['saturated_percent']:.1f} % |")
    return "\n".join(lines)


def monte_carlo_table(mc: dict[str, Any]) -> str:
    lines = [f"{mc['draws']} paired draws (seed {mc['seed']}, model coefficients 1 +/- {mc['spread']:g}); "
             f"mean [95 % interval]; paired against {mc['baseline']}.", "",
             "| scenario | case | steady RMS e_y (m) | steady RMS e_psi (rad) | difference in e_y "
             "| win rate | draws lost |", "|---|---|---|---|---|---|---|"]
    paired = {(p["scenario"], p["case"]): p for p in mc["paired"] if p["against"] == mc["baseline"]}
    for row in mc["cases"]:
        cells = []
        for key in ("e_y_steady_rms", "e_psi_steady_rms"):
            c = row[key]
            cells.append(f"{_g(c['mean'])} [{_g(c['ci95'][0])}, {_g(c['ci95'][1])}]")
        p = paired.get((row["scenario"], row["case"]))
        if p is None:
            diff = win = "(baseline)"
        else:
            d = p["e_y_steady_rms"]
            diff = f"{_g(d['mean'])} [{_g(d['ci95'][0])}, {_g(d['ci95'][1])}]"
            win = f"{100 * d['win_rate']:.0f} %"
        lines.append(f"| {row['scenario']} | {row['case']} | {cells[0]} | {cells[1]} | {diff} | {win} "
                     f"| {row.get('lost', '')} |")
    return "\n".join(lines)


METRIC_NAMES = {"e_y_steady_rms": "steady RMS e_y (m)", "e_psi_steady_rms": "steady RMS e_psi (rad)"}


def verdicts_table(mc: dict[str, Any]) -> str:
    """Each claim's verdict per scenario and metric, with the settings tried and their intervals;
    the verdicts are computed here from the stored intervals (montecarlo.verdicts: one rule)."""
    claims = mc.get("claims", {})
    pairs = {k: [tuple(p) for p in v["pairs"]] for k, v in claims.items()}
    lines = [f"A claim (the case is better) is supported where some setting's paired difference "
             f"(case - against, 95 % interval) lies below -delta, refuted where every setting's lies "
             f"above -delta; delta = {100 * montecarlo.EFFECT:g} % of the comparator's mean. A setting "
             f"where either law left the task on some draw (steady RMS e_y over "
             f"{montecarlo.LOST_M:g} m, or not finite) is excluded.", "",
             "| claim | scenario | metric | verdict | settings | supporting (or, if none, the best): "
             "case - against, difference [95 % interval], win rate |", "|---|---|---|---|---|---|"]
    for v in montecarlo.verdicts(mc, pairs):
        counted = [s for s in v["settings"] if s["verdict"] != "excluded"]
        shown = [s for s in counted if s["verdict"] == "supported"] or sorted(
            counted, key=lambda s: s["ci95"][1] / max(s["delta"], 1e-300))[:1]
        cell = "; ".join(f"{s['case']} - {s['against']}: {_g(s['mean'])} [{_g(s['ci95'][0])}, "
                         f"{_g(s['ci95'][1])}], {100 * s['win_rate']:.0f} %" for s in shown)
        excluded = len(v["settings"]) - len(counted)
        tried = f"{len(v['settings'])}" + (f" ({excluded} excluded)" if excluded else "")
        metric = METRIC_NAMES.get(v["metric"], v["metric"])
        lines.append(f"| {v['claim']} | {v['scenario']} | {metric} | **{v['verdict']}** | {tried} | {cell} |")
    return "\n".join(lines)


def claims_legend(mc: dict[str, Any]) -> str:
    return "\n".join(f"- Claim {k}: {v['text']}." for k, v in mc.get("claims", {}).items())


def markdown(doc: dict[str, Any]) -> str:
    if "monte_carlo" in doc:
        mc = doc["monte_carlo"]
        # the summary again from the runs, once, by today's rules (the draws lost, the verdicts)
        mc = {**mc, **montecarlo.summarize(doc["results"], [(p["case"], p["against"]) for p in mc["paired"]])}
        table = claims_legend(mc) + "\n\n" + verdicts_table(mc) if mc.get("claims") else ""
        return monte_carlo_table(mc) + ("\n\n" + table if table else "")
    return runs_table(doc)
