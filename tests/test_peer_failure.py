"""One side dies mid-run: failsafe in real time, a clear error in lockstep, recordings readable."""

import json
import signal

import numpy as np
import pytest

from tests.procs import LineWatcher, free_port, start
from tests.recordings import rrd_row_counts, tlog_messages

FAILSAFE_S = 0.3


def start_pair(tmp_path, sim_args, ap_args):
    port = free_port()
    ap = start("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--run-dir", str(tmp_path / "ap"),
               "--duration", "30", "--progress", "0.5", *ap_args)
    sim = start("plant_sim", "--connect", f"udpout:127.0.0.1:{port}", "--tlog",
                str(tmp_path / "vehicle.tlog"), "--trace", str(tmp_path / "vehicle_trace.npz"), *sim_args)
    ap_err, sim_err = LineWatcher(ap), LineWatcher(sim)
    for _ in range(2):  # controlling for at least half a second of model time
        ap_err.wait_for("model time", timeout=30)
    return ap, sim, ap_err, sim_err


def test_realtime_failsafe_puts_rudders_neutral(tmp_path):
    ap, sim, _, sim_err = start_pair(
        tmp_path, ["--mode", "realtime", "--duration", "2.5", "--failsafe-timeout", str(FAILSAFE_S)], [])
    ap.send_signal(signal.SIGTERM)
    assert ap.wait(timeout=20) == 130
    assert sim.wait(timeout=30) == 0, sim_err.rest()
    assert "failsafe: controller link lost" in sim_err.rest()

    msgs = tlog_messages(tmp_path / "vehicle.tlog")
    commands = [m for m in msgs if m.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    failsafe = [m for m in msgs if m.get_type() == "STATUSTEXT" and "failsafe" in m.text]
    assert commands and failsafe
    latency = failsafe[0]._timestamp - commands[-1]._timestamp
    # One step of real time is 1 ms; 50 ms allows for the scheduler of a loaded 2-core machine.
    assert FAILSAFE_S <= latency <= FAILSAFE_S + 0.05, latency
    after = [m for m in msgs if m.get_type() == "ACTUATOR_OUTPUT_STATUS"
             and m._timestamp > failsafe[0]._timestamp]
    assert after and all(m.actuator[0] == 0.0 and m.actuator[1] == 0.0 for m in after)
    # The autopilot was stopped by SIGTERM: its recording and summary are complete.
    assert rrd_row_counts(tmp_path / "ap" / "autopilot.rrd")["error/y"] > 0
    summary = json.loads((tmp_path / "ap" / "summary.json").read_text())
    assert summary["steps"] == rrd_row_counts(tmp_path / "ap" / "autopilot.rrd")["error/y"]


def test_lockstep_vehicle_exits_with_clear_error_when_autopilot_killed(tmp_path):
    ap, sim, _, sim_err = start_pair(tmp_path, ["--lockstep-timeout", "1"], [])
    ap.send_signal(signal.SIGKILL)
    ap.wait(timeout=10)
    assert sim.wait(timeout=30) == 3
    err = sim_err.rest()
    assert "auv-sim: error: lockstep: no rudder command for step" in err and "Traceback" not in err
    assert len(tlog_messages(tmp_path / "vehicle.tlog")) > 0
    with np.load(tmp_path / "vehicle_trace.npz") as tr:
        assert tr["t"].size > 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_autopilot_reports_a_silent_vehicle(tmp_path, sig):
    ap, sim, ap_err, _ = start_pair(tmp_path, ["--lockstep-timeout", "5"], ["--telemetry-timeout", "1"])
    sim.send_signal(sig)
    sim.wait(timeout=10)
    assert ap.wait(timeout=30) == 3
    assert "auv-autopilot: error: no telemetry from the vehicle for 1 s" in ap_err.rest()
    assert rrd_row_counts(tmp_path / "ap" / "autopilot.rrd")["error/y"] > 0
    assert json.loads((tmp_path / "ap" / "summary.json").read_text())["steps"] > 0
    assert len(tlog_messages(tmp_path / "vehicle.tlog")) > 0
