"""Run summary: tracking errors and commanded rudders over the run and after a transient, link statistics.

Keys are the names of link.signals: summary["e_y"] = {"all": {...}, "steady": {...}}, each with
rms, iae, itae, peak (autopilot.recording.metrics), for e_y, e_psi, alpha_s_cmd and alpha_b_cmd.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from autopilot.recording import metrics
from link import signals as sig
from link.program.files import write_json

SIGNALS = (sig.E_Y, sig.E_PSI, sig.ALPHA_S_CMD, sig.ALPHA_B_CMD)


def tracking_summary(trace: dict[str, np.ndarray], transient: float) -> dict[str, Any]:
    """Per signal, the figures over the whole run ("all") and for t >= transient ("steady";
    the second half for a run not longer than the transient): e_y (m), e_psi (rad), rudders (rad)."""
    t = trace[sig.T]
    transient = metrics.steady_start(t, transient)
    steady = metrics.steady_window(t, transient)
    dt = metrics.step_lengths(t)
    out: dict[str, Any] = {"steps": int(t.size), "transient_s": transient,
                           "t_end_s": float(t[-1]) if t.size else 0.0}
    for name in SIGNALS:
        out[name] = metrics.series_windows(t, trace[name], steady, dt)
    return out


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    write_json(path, summary)  # atomic: a reader never sees half a summary


def format_summary(s: dict[str, Any]) -> str:
    e_y, e_psi = s[sig.E_Y]["steady"], s[sig.E_PSI]["steady"]
    stern, bow = s[sig.ALPHA_S_CMD], s[sig.ALPHA_B_CMD]
    lines = [
        f"controller        {s.get('controller', '?')}",
        f"steps             {s['steps']}  (model time {s['t_end_s']:.3f} s, wall {s.get('wall_s', 0):.2f} s,"
        f" {s.get('steps_per_s', 0):.0f} steps/s)",
        f"e_y   after {s['transient_s']:g} s  RMS {e_y['rms']:.4g} m    peak {e_y['peak']:.4g} m",
        f"e_psi after {s['transient_s']:g} s  RMS {e_psi['rms']:.4g} rad  peak {e_psi['peak']:.4g} rad",
        f"rudder peaks      stern {stern['all']['peak']:.4g} rad, "
        f"bow {bow['all']['peak']:.4g} rad (after the transient: "
        f"{stern['steady']['peak']:.4g}, {bow['steady']['peak']:.4g})",
    ]
    units = s.get("units")
    if units and (units["length_m"] != 1.0 or units["time_s"] != 1.0):
        lines.append(f"units             the model's: a length is L = {units['length_m']:g} m, a time L/U = "
                     f"{units['time_s']:.4g} s (so e_y is in L, times in L/U)")
    link = s.get("link")
    if link:
        lines.append("link              " + ", ".join(f"{k} {v}" for k, v in link.items()))
    return "\n".join(lines)
