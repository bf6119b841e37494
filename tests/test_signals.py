"""One vocabulary: the traces, the recording and the summary use the names of link.signals;
autopilot.recording.metrics gives known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autopilot.control.core import TRACE_FIELDS
from autopilot.recording import metrics
from link import signals as sig
from link.wire import messages as m
from plant_sim.firmware.publisher import Trace
from plant_sim.firmware.vehicle import rudders_from_controls
from tests.conftest import HIL_STEPS as STEPS
from tests.conftest import HIL_TRANSIENT
from tests.recordings import rrd_row_counts

# Recording entities that are not signals: the controllers', the link's, the map and the events.
OTHER_ROOTS = {"p_hat", "p_true", "gamma", "Y", "link", "map", "vehicle", "events"}
OTHER_NAMES = {"V", "mu", "nu", "saturated", "adapting"}
OLD_NAMES = {"error", "rudder", "state", "reference", "x_n", "y_e"}


@pytest.fixture
def run_dir(hil_run):
    return hil_run[0]


def test_the_table_gives_every_name_a_unit_and_a_meaning():
    assert set(sig.SIGNALS) == {"t", "x", "y", "psi", "v", "r", "y_d", "psi_d", "e_y", "e_psi",
                                "alpha_s_cmd", "alpha_b_cmd", "alpha_s", "alpha_b", "vc_n", "vc_e"}
    for name, s in sig.SIGNALS.items():
        assert s.name == name and s.unit and s.meaning, s
    assert sig.SIGNALS["alpha_s"].unit == "rad" and "actual" in sig.SIGNALS["alpha_s"].meaning
    assert "commanded" in sig.SIGNALS["alpha_s_cmd"].meaning


def test_trace_columns_are_signal_names():
    assert TRACE_FIELDS == ("t", "y", "psi", "y_d", "psi_d", "e_y", "e_psi", "alpha_s_cmd", "alpha_b_cmd")
    assert Trace.FIELDS == ("t", "x", "y", "psi", "v", "r", "alpha_s", "alpha_b", "vc_n", "vc_e")
    assert set(TRACE_FIELDS) <= set(sig.SIGNALS) and set(Trace.FIELDS) <= set(sig.SIGNALS)


def test_saved_traces_use_the_vocabulary(run_dir):
    with np.load(run_dir / "autopilot_trace.npz") as ap, np.load(run_dir / "vehicle_trace.npz") as veh:
        assert tuple(ap.files) == TRACE_FIELDS and tuple(veh.files) == Trace.FIELDS
        assert ap["t"].size == STEPS and veh["t"].size == STEPS + 1


def test_recording_entity_paths_are_signal_names(run_dir):
    counts = rrd_row_counts(run_dir / "autopilot.rrd")
    signals = {e for e in counts if e.split("/")[0] not in OTHER_ROOTS and e not in OTHER_NAMES}
    assert signals <= set(sig.SIGNALS), signals - set(sig.SIGNALS)
    per_step = {"y", "psi", "y_d", "psi_d", "e_y", "e_psi", "alpha_s_cmd", "alpha_b_cmd"}
    assert per_step | {"alpha_s", "alpha_b"} <= signals
    for name in per_step:
        assert counts[name] == STEPS, name
    assert counts["alpha_s"] == counts["alpha_b"] > 0  # the actual rudders (ACTUATOR_OUTPUT_STATUS)
    assert not {e.split("/")[0] for e in counts} & OLD_NAMES


def test_summary_keys_are_signal_names(run_dir):
    s = json.loads((run_dir / "summary.json").read_text())
    for name in ("e_y", "e_psi", "alpha_s_cmd", "alpha_b_cmd"):
        assert set(s[name]) == {"all", "steady"}, name
        for window in ("all", "steady"):
            assert set(s[name][window]) == set(metrics.FIGURES), (name, window)
        assert s[name]["all"]["peak"] >= s[name]["steady"]["peak"]
    assert s["alpha_s_cmd"]["all"]["peak"] == pytest.approx(86.61, abs=0.01)  # the t = 0 command
    assert s["alpha_s"]["all"]["peak"] > 0 and s["alpha_b"]["all"]["peak"] > 0  # the actual rudders
    assert s["transient_s"] == HIL_TRANSIENT and s["steps"] == STEPS
    assert not any(k.startswith(("rms_", "peak_")) for k in s)


# --- metrics -----------------------------------------------------------------------------------


def test_window_of_a_constant():
    t = np.arange(100) * 0.01
    x = np.full(100, -2.0)
    assert metrics.window(t, x, 0.01) == pytest.approx({"rms": 2.0, "iae": 2.0, "itae": 0.99})
    assert metrics.peak(x) == 2.0


def test_window_of_a_sine_over_whole_periods():
    n, amplitude = 1000, 3.0
    t = np.arange(n) / n  # one period, sampled evenly
    w = metrics.window(t, amplitude * np.sin(2 * np.pi * 5 * t), 1.0 / n)  # five whole periods
    assert abs(w["rms"] - amplitude / math.sqrt(2)) < 1e-12
    assert w["iae"] == pytest.approx(2 * amplitude / math.pi, rel=1e-4)  # mean |sin| = 2/pi


def test_window_is_the_studys_formula_bit_for_bit():
    rng = np.random.default_rng(3)
    t, e, dt = np.arange(500) * 1e-3, rng.normal(size=500), 1e-3
    expected = {"rms": float(np.sqrt(np.mean(e * e))), "iae": float(np.sum(np.abs(e)) * dt),
                "itae": float(np.sum(t * np.abs(e)) * dt)}
    assert metrics.window(t, e, dt) == expected


def test_band_entry_of_a_step():
    t = np.arange(10) * 0.1
    e = np.array([1.0, 0.5, 0.2, 0.04, 0.06, 0.03, 0.01, 0.0, -0.02, 0.01])
    assert metrics.band_entry(t, e, 0.05) == t[5]  # last outside at t[4]: inside from t[5] on
    assert metrics.band_entry(t, np.zeros(10), 0.05) == 0.0  # always inside
    assert math.isnan(metrics.band_entry(t, np.append(np.zeros(9), 1.0), 0.05))  # never settles


def test_steady_window_and_empty_series():
    t = np.arange(11) * 0.1
    assert metrics.steady_window(t, 0.5).tolist() == (t >= 0.5).tolist()
    assert metrics.steady_window(t, 5.0).tolist() == (t >= 0.5).tolist()  # shorter run: its second half
    assert metrics.steady_start(t, 5.0) == 0.5
    empty = np.zeros(0)
    assert metrics.steady_window(empty, 1.0).size == 0
    for value in (*metrics.window(empty, empty, 0.01).values(), metrics.peak(empty),
                  metrics.band_entry(empty, empty, 0.05)):
        assert math.isnan(value)
    w = metrics.series_windows(empty, empty, metrics.steady_window(empty, 1.0), metrics.step_lengths(empty))
    assert all(math.isnan(v) for window in w.values() for v in window.values())


def test_series_windows_with_measured_steps():
    t = np.array([0.0, 0.1, 0.2, 0.4])  # a longer last interval
    x = np.array([1.0, -1.0, 2.0, 2.0])
    w = metrics.series_windows(t, x, metrics.steady_window(t, 0.2), metrics.step_lengths(t))
    assert w["all"]["iae"] == pytest.approx(0.1 + 0.1 + 0.4 + 0.4)
    assert w["steady"] == pytest.approx({"rms": 2.0, "iae": 0.8, "itae": 0.2 * 2 * 0.2 + 0.4 * 2 * 0.2,
                                         "peak": 2.0})


# --- rudder normalization --------------------------------------------------------------------


def test_normalization_round_trip_clip_and_refusal():
    fs = 0.4
    assert m.to_normalized(0.3, fs) == 0.3 / fs
    assert m.from_normalized(m.to_normalized(0.3, fs), fs) == (0.3 / fs) * fs
    assert m.from_normalized(1.5, fs) == fs and m.from_normalized(-7.0, fs) == -fs
    assert m.from_normalized(math.nan, fs) is None and m.from_normalized(math.inf, fs) is None
    assert rudders_from_controls((0.5, -2.0, 0.0), fs) == (0.5 * fs, -fs)
    assert rudders_from_controls((0.5, math.nan), fs) is None
