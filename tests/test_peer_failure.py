"""One side dies mid-run: failsafe in real time, a clear error in lockstep, recordings readable."""

import json
import signal

import numpy as np
import pytest

from tests.harness import wait_until
from tests.recordings import rrd_row_counts, tlog_messages

FAILSAFE_S = 0.3


def started(pair, sim_args, ap_args):
    p = pair(sim_args, ap_args, duration=30.0)
    for _ in range(2):  # controlling for at least half a second of run time
        p.ap_err.wait_for("run time", timeout=30)
    return p


def outputs_after_failsafe(tlog):
    msgs = tlog_messages(tlog)
    fs = next((m._timestamp for m in msgs if m.get_type() == "STATUSTEXT" and "failsafe" in m.text), None)
    return [] if fs is None else [m for m in msgs if m.get_type() == "ACTUATOR_OUTPUT_STATUS"
                                  and m._timestamp > fs]


@pytest.mark.slow
def test_realtime_failsafe_puts_rudders_neutral(tmp_path, pair):
    p = started(pair, ["--mode", "realtime", "--failsafe-timeout", str(FAILSAFE_S)], [])
    p.ap.send_signal(signal.SIGTERM)
    assert p.ap.wait(timeout=20) == 130
    p.sim_err.wait_for("failsafe: controller link lost", timeout=30)
    wait_until(lambda: len(outputs_after_failsafe(tmp_path / "vehicle.tlog")) >= 3, timeout=30)
    p.sim.send_signal(signal.SIGTERM)  # a real-time vehicle runs until stopped
    assert p.sim.wait(timeout=30) == 130, p.sim_err.rest()

    msgs = tlog_messages(tmp_path / "vehicle.tlog")
    commands = [m for m in msgs if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    failsafe = [m for m in msgs if m.get_type() == "STATUSTEXT" and "failsafe" in m.text]
    assert commands and failsafe
    # The vehicle's own figure, on its clock: the failsafe check runs every step, so neutral
    # comes after the timeout and within one more step of the vehicle's schedule. (The exact
    # bound, independent of load, is tests/test_timing.py's; the tlog's wall stamps here
    # carry the scheduler's delays of a busy machine.)
    v = json.loads((tmp_path / "vehicle.json").read_text())
    (latency,) = v["failsafe_latency_s"]
    assert latency > FAILSAFE_S, latency
    assert failsafe[0]._timestamp - commands[-1]._timestamp > FAILSAFE_S
    after = outputs_after_failsafe(tmp_path / "vehicle.tlog")
    assert after and all(m.actuator[0] == 0.0 and m.actuator[1] == 0.0 for m in after)
    # The autopilot was stopped by SIGTERM: its recording and summary are complete.
    assert rrd_row_counts(p.ap_dir / "autopilot.rrd")["e_y"] > 0
    assert p.summary()["steps"] == rrd_row_counts(p.ap_dir / "autopilot.rrd")["e_y"]


@pytest.mark.slow
def test_lockstep_vehicle_exits_with_clear_error_when_autopilot_killed(tmp_path, pair):
    p = started(pair, ["--lockstep-timeout", "1"], [])
    p.ap.send_signal(signal.SIGKILL)
    p.ap.wait(timeout=10)
    assert p.sim.wait(timeout=30) == 3
    err = p.sim_err.rest()
    assert "auv-sim: error: lockstep: no rudder command for step" in err and "Traceback" not in err
    assert len(tlog_messages(tmp_path / "vehicle.tlog")) > 0
    with np.load(tmp_path / "vehicle_trace.npz") as tr:
        assert tr["t"].size > 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_autopilot_reports_a_silent_vehicle(tmp_path, sig, pair):
    p = started(pair, ["--lockstep-timeout", "5"], ["--telemetry-timeout", "1"])
    p.sim.send_signal(sig)
    p.sim.wait(timeout=10)
    assert p.ap.wait(timeout=30) == 3
    assert "auv-autopilot: error: no telemetry from the vehicle for 1 s" in p.ap_err.rest()
    assert rrd_row_counts(p.ap_dir / "autopilot.rrd")["e_y"] > 0
    assert p.summary()["steps"] > 0
    assert len(tlog_messages(tmp_path / "vehicle.tlog")) > 0
