"""Run summary: tracking error after a transient window, rudder peaks, link statistics."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def _peak(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else math.nan


def tracking_summary(trace: dict[str, np.ndarray], transient: float) -> dict[str, Any]:
    """RMS and peak of e_y (m) and e_psi (rad) for t >= transient; rudder peaks (rad)."""
    t = trace["t"]
    if t.size and transient >= t[-1]:
        transient = 0.5 * float(t[-1])  # a run shorter than the transient keeps a steady window
    steady = t >= transient
    out: dict[str, Any] = {"steps": int(t.size), "transient_s": transient,
                           "t_end_s": float(t[-1]) if t.size else 0.0}
    for ch in ("e_y", "e_psi"):
        out[f"rms_{ch}"] = _rms(trace[ch][steady])
        out[f"peak_{ch}"] = _peak(trace[ch][steady])
        out[f"peak_{ch}_all"] = _peak(trace[ch])
    for ch in ("alpha_s", "alpha_b"):
        out[f"peak_{ch}_commanded"] = _peak(trace[ch])
        out[f"peak_{ch}_commanded_steady"] = _peak(trace[ch][steady])
    return out


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True, default=float) + "\n")
    tmp.replace(path)  # a reader never sees half a summary


def format_summary(s: dict[str, Any]) -> str:
    lines = [
        f"controller        {s.get('controller', '?')}",
        f"steps             {s['steps']}  (model time {s['t_end_s']:.3f} s, wall {s.get('wall_s', 0):.2f} s,"
        f" {s.get('steps_per_s', 0):.0f} steps/s)",
        f"e_y   after {s['transient_s']:g} s  RMS {s['rms_e_y']:.4g} m    peak {s['peak_e_y']:.4g} m",
        f"e_psi after {s['transient_s']:g} s  RMS {s['rms_e_psi']:.4g} rad  peak {s['peak_e_psi']:.4g} rad",
        f"rudder peaks      stern {s['peak_alpha_s_commanded']:.4g} rad, "
        f"bow {s['peak_alpha_b_commanded']:.4g} rad (after the transient: "
        f"{s['peak_alpha_s_commanded_steady']:.4g}, {s['peak_alpha_b_commanded_steady']:.4g})",
    ]
    link = s.get("link")
    if link:
        lines.append("link              " + ", ".join(f"{k} {v}" for k, v in link.items()))
    return "\n".join(lines)
