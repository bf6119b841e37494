"""Arithmetic over floats or arrays alike: the few operations whose spelling differs.

An equation written once with `ops.cos`, `ops.clip`, ... serves the scalar engines (plain
floats, FLOATS: the fastest per step) and the batched ones (numpy arrays, one element per
vehicle, ARRAYS). +, -, *, / and abs() already mean the same on both.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


def _clip_float(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


def _clip_array(x: Any, lo: Any, hi: Any) -> Any:
    return np.minimum(np.maximum(x, lo), hi)


def _away_float(x: float, floor: float) -> float:
    return math.copysign(floor, x) if abs(x) < floor else x


def _away_array(x: Any, floor: float) -> Any:
    return np.where(np.abs(x) < floor, np.copysign(floor, x), x)


def _unset_or_float(x: float, fresh: float, updated: float) -> float:
    return fresh if math.isnan(x) else updated


def _unset_or_array(x: Any, fresh: Any, updated: Any) -> Any:
    return np.where(np.isnan(x), fresh, updated)


@dataclass(frozen=True, slots=True)
class Arith:
    cos: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    clip: Callable[[Any, Any, Any], Any]  # clip(x, lo, hi); lo, hi may be +/-inf
    away: Callable[[Any, float], Any]  # away(x, floor): x, or +/-floor where |x| < floor
    unset_or: Callable[[Any, Any, Any], Any]  # unset_or(x, fresh, updated): fresh where x is NaN
    asin: Callable[[Any], Any]
    atan: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]


FLOATS = Arith(math.cos, math.sin, _clip_float, _away_float, _unset_or_float, math.asin, math.atan, math.sqrt)
ARRAYS = Arith(np.cos, np.sin, _clip_array, _away_array, _unset_or_array, np.arcsin, np.arctan, np.sqrt)
