"""An operator's first minutes: `auv-autopilot --dry-run`, and the pre-flight check before arming.

Two OS processes over loopback UDP (the pair fixture), or the autopilot against a pymavlink
"vehicle" in this process that sends heartbeats only. Known answers: the dry run names the
vehicle's ids, its autopilot and software version (plant_sim/firmware/station.py: 0.1.0), its state
telemetry at the vehicle's rate (100 Hz, from its own stamps: exact) and the profile its
autopilot takes, and arms nothing; a 2 Hz vehicle, and one that sends no state, are refused
before arming with one line naming why.
"""

from __future__ import annotations

import os
import threading

import pytest

from tests.procs import free_port

RT = ["--mode", "realtime", "--dt", "0.01"]


def _error(stderr: str) -> str:
    """The refusal: the last line, `auv-autopilot: error: ...`, and no traceback (the lines
    before it are the autopilot's log of finding the vehicle)."""
    assert "Traceback" not in stderr, stderr
    line = stderr.strip().splitlines()[-1]
    assert line.startswith("auv-autopilot: error: "), stderr
    return line


@pytest.mark.slow
def test_dry_run_says_what_the_vehicle_is_and_arms_nothing(pair):
    p = pair([*RT, "--flavor", "px4"], ["--dry-run"], duration=2.0, vehicle_until=["--duration", "20"])
    out, _ = p.ap.communicate(timeout=60)
    assert p.ap.returncode == 0, p.ap_err.rest()
    p.sim.terminate()
    p.sim.wait(30)
    said = {line[:18].strip(): line[18:] for line in out.splitlines()}
    assert said["vehicle"].startswith("1/1 on udpin:127.0.0.1")
    assert "autopilot 12 (PX4)" in said["heartbeat"] and "custom_mode 65536" in said["heartbeat"]
    assert said["autopilot version"].startswith("flight software 0.1.0") and "PARAM_ENCODE_BYTEWISE" in \
        said["autopilot version"]
    assert said["state"] == "ODOMETRY at 100 Hz of vehicle time"
    assert said["actuator profile"] == "target; a PX4 vehicle takes --actuator do-set-actuator"
    assert said["pre-flight"] == "ok: would arm"
    v = p.vehicle_summary()
    assert not v["armed"] and v["accepted"]["commands"] == 0 and v["mode"] == "MANUAL"


@pytest.mark.slow
def test_a_vehicle_too_slow_for_the_law_is_not_armed(pair):
    p = pair(["--mode", "realtime", "--dt", "0.5"], [], duration=2.0, vehicle_until=["--duration", "30"])
    assert p.ap.wait(timeout=60) == 3
    line = _error(p.ap_err.rest())
    # a 2 Hz vehicle's next state comes 0.5 s later, past 1.5 periods of 5 Hz
    assert "pre-flight: one ODOMETRY and none newer within 0.3 s: slower than --min-rate 5 Hz" in line, line
    p.sim.terminate()
    p.sim.wait(30)
    v = p.vehicle_summary()
    assert not v["armed"] and v["accepted"]["commands"] == 0


@pytest.mark.slow
def test_a_vehicle_without_state_telemetry_is_not_armed(pair, tmp_path):
    """Heartbeats only (a pymavlink vehicle in this process): the check names the missing state."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    port = free_port()
    proc = pair.start("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--run-dir", str(tmp_path / "ap"),
                      "--preflight-timeout", "1")
    vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    done = threading.Event()

    def beat() -> None:
        for _ in range(600):  # at most 60 s
            vehicle.mav.heartbeat_send(12, 0, 0, 0, 3)
            if done.wait(0.1):
                return

    beater = threading.Thread(target=beat, daemon=True)
    beater.start()
    try:
        assert proc.wait(timeout=60) == 3
    finally:
        done.set()
        beater.join(5)
        vehicle.close()
    line = _error(proc.stderr.read())
    assert "no state from vehicle 1/1 (ODOMETRY, or ATTITUDE with LOCAL_POSITION_NED) within 1 s" in line
