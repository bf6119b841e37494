"""Issue 21, holes 4 (the autopilot's side) and 5: a time base driven from outside.

- 4: a position is never paired with a stale heading. With ArduPilot's telemetry
  (LOCAL_POSITION_NED and ATTITUDE), one SET_MESSAGE_INTERVAL stopping ATTITUDE made the
  autopilot fly a frozen heading; now no state is made without a matching ATTITUDE, so the
  autopilot holds, then gives the vehicle up (exit 3).
- 5: one spoofed ODOMETRY 30 s ahead ended the run at once with exit 0; it is now held for
  evidence, and the run goes on. Stale states kept a dead vehicle "heard": only states that
  advance the time base count now, so a dead vehicle is given up at the telemetry timeout
  whatever a spoofer sends.

In process on the simulated clock (exact), and as OS processes with a third one sending
pymavlink frames (tests/intruder.py).
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from link.program.clock import SimClock
from link.program.process import PeerLostError
from link.wire import messages as m
from tests.harness import intrude, states_answered
from tests.test_timing import DT, ScriptedVehicle, control_loop

RT = ["--mode", "realtime", "--dt", "0.01"]
AP = ["--dt", "0.01", "--transient", "2"]
VEHICLE = (1, 1)


def _odometry(stamp_s: float) -> m.Odometry:
    return m.Odometry(stamp_s, 0.0, 0.0, 5.0, 0.0, 1.0, 0.0, 0.0, 0.0)


# --- in process -------------------------------------------------------------------------------
def test_one_state_far_ahead_is_held_and_the_run_goes_on():
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    veh.stream(0.001, 2.0, 100.001)
    veh.link.deliver(_odometry(130.0), 0.5002)  # 30 s ahead, 0.2 ms after a genuine state
    for k in range(5):  # then five of a consistent base ahead in a burst: the old base is alive
        veh.link.deliver(_odometry(140.0 + k * DT), 0.7002 + k * 1e-5)
    loop = control_loop(clock, veh.link, duration=1.5)
    loop.run()
    assert loop.core.steps == 1500 and loop.t == pytest.approx(1.5, abs=1e-9)  # 0..1.499, then the end
    assert loop.refused["stale/ahead"] == 6 and loop.interruptions.resyncs == 0


def test_a_vehicle_back_from_a_gap_faster_than_real_time_is_taken_at_its_fifth_state():
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    veh.stream(0.001, 1.0, 0.001)  # last at 0.999 (vehicle and wall)
    veh.stream(1.2, 2.0, 3.0)  # 0.2 s of silence, 2 s of vehicle time: faster than ours
    loop = control_loop(clock, veh.link, duration=3.5)
    loop.run()
    assert loop.refused["stale/ahead"] == 4  # the new base's first four
    assert loop.interruptions.resyncs == 1  # a gap: no law integrates across it
    assert loop.core.steps == 999 + (501 - 4)  # stamps 3.000..3.500 (run time to 3.499) less the first four


def test_stale_states_do_not_keep_a_dead_vehicle_alive():
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    veh.stream(0.001, 1.0, 0.001)  # the vehicle dies after 0.999
    for k in range(3000):  # a spoofer (or a frozen clock) says old states every ms for 3 s
        veh.link.deliver(_odometry(0.5 if k % 2 else 0.999), 1.0005 + k * 1e-3)
    loop = control_loop(clock, veh.link, duration=10.0, hold_timeout=0.2, telemetry_timeout=0.5)
    with pytest.raises(PeerLostError):
        loop.run()
    assert clock.now() == pytest.approx(0.999 + 0.5, abs=0.01)  # at the timeout, not after the spoofer
    assert loop.refused["stale"] >= 245 and loop.supervisor.hold_latencies  # half were older; held first


def _ardupilot_state(veh: ScriptedVehicle, t0: float, t1: float, attitude_until: float) -> None:
    """LOCAL_POSITION_NED every DT, stamped as sent, with ATTITUDE until `attitude_until`."""
    for k in range(round((t1 - t0) / DT)):
        t = round(t0 + k * DT, 6)
        if t < attitude_until:
            veh.link.deliver(m.Attitude(t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), t)
        veh.link.deliver(m.LocalPositionNed(t, 0.0, 5.0 * t, 0.0, 1.0, 0.0, 0.0), t)


def test_a_position_is_not_paired_with_a_stale_heading():
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    _ardupilot_state(veh, 0.001, 3.0, attitude_until=1.0)
    loop = control_loop(clock, veh.link, duration=10.0, hold_timeout=0.2, telemetry_timeout=0.5)
    with pytest.raises(PeerLostError):
        loop.run()
    assert loop.core.steps == 1001  # every state to 0.999, and two within a period (+1 ms) of it
    assert loop.refused["unpaired"] >= 500 - 2  # each position since (one period of slack)
    assert math.isclose(clock.now(), 0.999 + 0.5, abs_tol=0.01)


# --- as OS processes --------------------------------------------------------------------------
def _spoofed_odometry(stamps_us: list[int]) -> list[bytes]:
    mav = mavlink2.MAVLink(None, *VEHICLE)  # the vehicle's ids, unsigned
    nan_cov = [math.nan] + [0.0] * 20
    return [mavlink2.MAVLink_odometry_message(us, 1, 12, 0.0, 1.5, 0.0, [1, 0, 0, 0], 1.0, 0.0, 0.0, 0.0, 0.0,
                                              0.0, nan_cov, nan_cov, 0, 0, 0).pack(mav) for us in stamps_us]


@pytest.mark.slow
def test_one_spoofed_state_30_s_ahead_does_not_end_the_run(tmp_path, pair):
    duration = 4.0
    p = pair([*RT, "--boot-time", "100"], AP, duration=duration)
    p.ap_err.wait_for("run time 0.5", timeout=30)
    report = intrude(tmp_path, p.port, _spoofed_odometry([130_000_000 + k for k in range(3)]),
                     interval=0.01, listen=0.0)
    p.wait_ok()
    s = p.summary()
    refused = s["safety"]["refused"]
    print(f"\nspoofed ODOMETRY 30 s ahead: sent {report['sent']}, taken {3 - refused.get('stale/ahead', 0)}, "
          f"run time at the end {s['t_end_s']:.3f} s, states answered {states_answered(s)} of 400")
    assert report["sent"] == 3 and refused["stale/ahead"] == 3
    assert 3.9 < s["t_end_s"] < 4.0 and states_answered(s) == 400


@pytest.mark.slow
def test_a_dead_vehicle_is_given_up_while_a_spoofer_says_stale_states(tmp_path, pair):
    p = pair([*RT, "--boot-time", "100"], [*AP, "--telemetry-timeout", "1.0"], duration=30.0,
             vehicle_until=["--duration", "60"])
    p.ap_err.wait_for("run time 1.0", timeout=30)
    p.sim.kill()  # the vehicle dies
    p.sim.wait(timeout=30)
    stale = _spoofed_odometry([100_500_000 + (k % 2) for k in range(600)])  # 6 s of 100 Hz, never newer
    report = intrude(tmp_path, p.port, stale, interval=0.01, listen=0.0)
    done_before_the_spoofer = p.ap.poll() is not None
    code = p.ap.wait(timeout=30)
    err = p.ap_err.rest()
    print(f"\ndead vehicle and a spoofer: sent {report['sent']}, autopilot exit {code}, "
          f"ended before the spoofer stopped: {done_before_the_spoofer}")
    assert code == 3 and "no telemetry" in err, err
    assert done_before_the_spoofer  # 1 s of silence, not the spoofer's 6 s


@pytest.mark.slow
def test_stopping_attitude_holds_then_ends_the_run(tmp_path, pair):
    p = pair([*RT, "--telemetry", "ardupilot"], [*AP, "--telemetry-timeout", "1.0"], duration=30.0,
             vehicle_until=["--duration", "60"])
    p.ap_err.wait_for("run time 1.0", timeout=30)
    controller = mavlink2.MAVLink(None, 1, 191)  # the controller's ids, unsigned: obeyed
    stop = mavlink2.MAVLink_command_long_message(1, 1, 511, 0, 30, -1, 0, 0, 0, 0, 0).pack(controller)
    report = intrude(tmp_path, p.vehicle_port(), [stop], listen=0.3)
    code = p.ap.wait(timeout=30)
    err = p.ap_err.rest()
    p.sim.terminate()
    p.sim.wait(timeout=30)
    s = p.summary()
    refused = s["safety"]["refused"]
    print(f"\nATTITUDE stopped: sent {report['sent']}, autopilot exit {code}, "
          f"unpaired positions {refused.get('unpaired', 0)}, holds {s['safety']['holds']}")
    assert code == 3 and "no telemetry" in err, err
    assert s["safety"]["holds"] >= 1 and refused["unpaired"] > 50
