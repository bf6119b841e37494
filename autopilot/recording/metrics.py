"""The one place for tracking and rudder figures: RMS, IAE, ITAE, peaks, settling, the steady window.

Used by the run summary (autopilot.recording.summary) and the comparison study. Times are run time (s).
`dt` is the step length: a number (a fixed step, as the study's runs have) or one length per
sample (`step_lengths(t)`, for a run whose period was measured). An empty series gives NaN
figures, never an exception.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Step = float | FloatArray

FIGURES = ("rms", "iae", "itae", "peak")  # what series_windows gives per window


def steady_start(t: FloatArray, start_s: float) -> float:
    """Where the steady window starts: `start_s`, or t[-1] / 2 when the run is not longer than it
    (a run shorter than its transient still keeps a steady window: its second half)."""
    if t.size and start_s >= t[-1]:
        return 0.5 * float(t[-1])
    return start_s


def steady_window(t: FloatArray, start_s: float) -> npt.NDArray[np.bool_]:
    """The samples of the steady window: t >= start_s (t >= t[-1] / 2 if start_s >= t[-1])."""
    return t >= steady_start(t, start_s)


def step_lengths(t: FloatArray) -> FloatArray:
    """Each sample's step: the time to the next sample, the last step repeated (0 for one sample)."""
    if t.size < 2:
        return np.zeros(t.size)
    d = np.diff(t)
    return np.append(d, d[-1])


def rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def peak(x: FloatArray) -> float:
    return float(np.max(np.abs(x))) if x.size else math.nan


def iae(x: FloatArray, dt: Step) -> float:
    """Integral of |x|: sum |x| dt."""
    if not x.size:
        return math.nan
    return float(np.sum(np.abs(x)) * dt) if np.ndim(dt) == 0 else float(np.sum(np.abs(x) * dt))


def itae(t: FloatArray, x: FloatArray, dt: Step) -> float:
    """Time-weighted integral of |x|: sum t |x| dt."""
    if not x.size:
        return math.nan
    return float(np.sum(t * np.abs(x)) * dt) if np.ndim(dt) == 0 else float(np.sum(t * np.abs(x) * dt))


def window(t: FloatArray, x: FloatArray, dt: Step) -> dict[str, float]:
    """RMS, IAE and ITAE of one window: {"rms": sqrt(mean(x x)), "iae": sum|x| dt, "itae": sum t|x| dt}."""
    return {"rms": rms(x), "iae": iae(x, dt), "itae": itae(t, x, dt)}


def band_entry(t: FloatArray, e: FloatArray, band: float) -> float:
    """First time after which |e| stays within the band (settling): 0 if always inside, NaN if it
    never settles (still outside at the last sample) or the series is empty."""
    if not e.size:
        return math.nan
    outside = np.nonzero(np.abs(e) > band)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    return float(t[last + 1]) if last + 1 < t.size else math.nan


def figures(t: FloatArray, x: FloatArray, dt: Step) -> dict[str, float]:
    """rms, iae, itae and peak of one window."""
    return {**window(t, x, dt), "peak": peak(x)}


def series_windows(t: FloatArray, x: FloatArray, steady: npt.NDArray[np.bool_], dt: Step) -> dict[str, dict]:
    """{"all": figures, "steady": figures} of a series; `steady` a mask (steady_window)."""
    dt_steady = dt if np.ndim(dt) == 0 else np.asarray(dt)[steady]
    return {"all": figures(t, x, dt), "steady": figures(t[steady], x[steady], dt_steady)}


START_ZERO = 1e-12  # model units (L, rad): an initial error this small is no step to overshoot


def overshoot(e: FloatArray) -> dict[str, float]:
    """The error's first swing past zero, as for a step response from e[0]: after the first
    sample of the other sign, the largest excursion of that sign ("overshoot", >= 0, in the
    error's unit) and as a fraction of |e[0]| (NaN when e[0] is 0: within START_ZERO, as a
    capture's start is by construction, where the batched engine's rounding leaves 1e-17 and
    the scalar one none); 0 if it never crosses."""
    e = np.asarray(e, dtype=float)
    if len(e) == 0 or not np.isfinite(e[0]) or abs(e[0]) <= START_ZERO:
        return {"overshoot": 0.0, "fraction": math.nan}
    other = -np.sign(e[0]) * e  # positive where e has crossed to the other side
    crossed = np.flatnonzero(other > 0)
    if len(crossed) == 0:
        return {"overshoot": 0.0, "fraction": 0.0}
    worst = float(np.nanmax(other[crossed[0]:]))
    return {"overshoot": worst, "fraction": worst / abs(float(e[0]))}


def excitation(gram: FloatArray, n: int) -> dict[str, float]:
    """How persistently a regressor excites its parameters over a window: the eigenvalues of
    R = (1/n) sum phi phi^T, `gram` the sum over n samples. Estimates converge in the directions
    where R is positive definite, at rates ~ gamma lambda(R); lambda_min near 0 (ratio near 0)
    means some combination of the parameters is not seen at all (Narendra & Annaswamy, ch. 2)."""
    if n == 0:
        return {"lambda_min": math.nan, "lambda_max": math.nan, "ratio": math.nan, "steps": 0}
    ev = np.linalg.eigvalsh(np.asarray(gram) / n)
    return {"lambda_min": float(ev[0]), "lambda_max": float(ev[-1]),
            "ratio": float(ev[0] / ev[-1]) if ev[-1] > 0 else math.nan, "steps": int(n)}
