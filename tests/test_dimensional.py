"""Dimensional vehicles: the laws in the paper's nondimensional units, SI on the wire (eqs 3-4).

The same lockstep run (two OS processes over UDP) as the paper's vehicle (L = U = 1) and as a
dimensional one gives the same errors once scaled: with L and U powers of two the float32
wire rounds the scaled values exactly as the unscaled ones, so the autopilot's traces (in
model units) agree to 1e-9 (they come out bit for bit); on the wire the stamps advance by
dt L/U and positions are L times the model's. The vehicle file link/description/vehicles/remus600.toml
(3.25 m, 1.5 m/s, realistic rudders in SI) tracks its scaled reference.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from link.description.rudders import ParameterError
from plant_sim.config import plant_params
from tests.procs import REPO, one_line_error, run
from tests.recordings import tlog_messages

REMUS = REPO / "link" / "description" / "vehicles" / "remus600.toml"


def _hil(d: Path, *args: str) -> dict:
    r = run("autopilot.launch.hil", "--duration", "4", "--no-recording", "--run-dir", str(d), *args,
            timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads((d / "summary.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize(("length", "speed"), [(2.0, 1.0), (4.0, 8.0)])
def test_a_run_scaled_by_powers_of_two_gives_the_same_errors(tmp_path, length, speed):
    base = _hil(tmp_path / "unit")
    dim = _hil(tmp_path / "dim", "--vehicle-length", str(length), "--design-speed", str(speed))
    a, b = (np.load(tmp_path / n / "autopilot_trace.npz") for n in ("unit", "dim"))
    for name in ("t", "y", "psi", "e_y", "e_psi", "alpha_s_cmd", "alpha_b_cmd"):
        assert np.max(np.abs(a[name] - b[name])) <= 1e-9, name
    assert dim["units"] == {"length_m": length, "time_s": length / speed}
    assert base["steps"] == dim["steps"] == 4000
    # the wire: SI stamps, lengths and rates (the vehicle's trace holds the model's)
    states = [x for x in tlog_messages(tmp_path / "dim" / "vehicle.tlog") if x.get_type() == "ODOMETRY"]
    truth = np.load(tmp_path / "dim" / "vehicle_trace.npz")
    k = 1000
    s = next(x for x in states if x.time_usec == round(k * 1e-3 * length / speed * 1e6))
    assert s.x == np.float32(truth["x"][k] * length) and s.y == np.float32(truth["y"][k] * length)
    assert s.yawspeed == np.float32(truth["r"][k] * speed / length)


@pytest.mark.slow
def test_the_remus600_description_tracks_its_scaled_reference(tmp_path):
    s = _hil(tmp_path / "remus", "--config", str(REMUS), "--scenario", "realistic", "--controller", "fl",
             "--duration", "10")
    L, T = 3.25, 3.25 / 1.5
    assert s["units"] == {"length_m": L, "time_s": pytest.approx(T, rel=1e-15)}
    rms_m = s["e_y"]["steady"]["rms"] * L  # model lengths to m
    e_psi = s["e_psi"]["steady"]["rms"]
    print(f"\nREMUS 600-size vehicle: steady RMS e_y {rms_m:.3g} m, e_psi {e_psi:.3g} rad")
    assert rms_m < 1e-3 and s["e_psi"]["steady"]["rms"] < 1e-3  # measured 1.0e-4 m, 7.0e-5 rad
    v = json.loads((tmp_path / "remus" / "vehicle_summary.json").read_text())
    assert v["step_wall_s"] == pytest.approx(1e-3 * T, rel=1e-12)  # a model step of the wire's s


def test_rudder_rate_and_lag_are_si_and_become_model_units():
    rudders = {"limit": 0.4, "rate_limit": 2.0, "time_constant": 0.1, "full_scale": 0.4}
    p = plant_params({"rudders": rudders, "scale": {"length": 3.0, "speed": 1.5}})  # T = 2 s
    assert (p.rudders.rate_limit, p.rudders.time_constant, p.rudders.limit) == (4.0, 0.05, 0.4)
    with pytest.raises(ParameterError, match="vehicle length must be a positive"):
        plant_params({"scale": {"length": 0.0}})


@pytest.mark.slow
def test_a_bad_scale_is_one_line():
    r = run("autopilot.launch.hil", "--design-speed", "-1", timeout=60)
    assert r.returncode == 2 and "design speed must be a positive" in one_line_error(r.stderr, "auv-hil")
