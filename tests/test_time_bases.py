"""The time issue's observations, end to end: two OS processes over loopback UDP.

Each of these failed before run time, the measured period, the vehicle's own ids and the
disarm policy existed (shown against the previous commit with these files copied in):
an already-running vehicle got no control, a 50 Hz vehicle caused false gaps, a vehicle
with another system id refused every command, and a vehicle disarmed by someone else left
the autopilot commanding into the void and exiting 0.

The real-time runs use a 100 Hz vehicle (dt = 10 ms): the scheduler's delays on a busy
machine stay inside one period, so what is asserted holds under load. Exact timing is
tests/test_timing.py's, on the simulated clock.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.harness import intrude, states_answered
from tests.recordings import tlog_messages

RT = ["--mode", "realtime", "--dt", "0.01"]
AP = ["--dt", "0.01", "--transient", "2"]


@pytest.mark.slow
@pytest.mark.parametrize(("order", "boot"), [("autopilot first", 0.0), ("vehicle first", 0.0),
                                             ("vehicle first", 25.0), ("vehicle first", 36000.0)])
def test_an_already_running_vehicle_is_controlled_for_exactly_duration(pair, order, boot):
    """Whatever the vehicle's boot time (0, 25 s, 10 h) and whoever started first."""
    p = pair([*RT, "--boot-time", str(boot)], AP, duration=4.0, vehicle_first=order == "vehicle first")
    p.wait_ok()
    s, tr = p.summary(), p.autopilot_trace()
    start = s["time"]["vehicle_time_at_run_start_s"]
    print(f"\n{order}, boot {boot:g} s: run started at vehicle time {start:.3f} s; {s['steps']} steps; "
          f"RMS e_y {s['e_y']['steady']['rms']:.3g} m, e_psi {s['e_psi']['steady']['rms']:.3g} rad after 2 s")
    assert start >= boot
    # Exactly --duration of run time, counted from the first controlled state: the states at
    # 0, 0.01, ..., 3.99 (a few may be skipped as a backlog after a stall), and not the one at 4.
    assert states_answered(s) == 400 and s["steps"] >= 360 and tr["t"][0] == 0.0
    assert 3.9 < tr["t"][-1] < 3.99 + 1e-9 and 4.0 - 1e-9 < s["time"]["run_time_s"] < 4.05
    # The reference's phase counts in run time: y_d(0) = 2 sin 0 = 0 at the first controlled state.
    assert tr["y_d"][0] == 0.0
    # Tracking after the transient, as when the autopilot starts first (measured there:
    # 2.4e-3 m, 4.0e-3 rad at 100 Hz); the vehicle's drift before control decays as e^(-5t).
    assert s["e_y"]["steady"]["rms"] < 4e-3 and s["e_psi"]["steady"]["rms"] < 6e-3, s


@pytest.mark.slow
@pytest.mark.parametrize(("period", "states"), [(0.02, 200), (0.1, 40)])
def test_a_slow_vehicle_is_no_string_of_telemetry_gaps(pair, period, states):
    """The autopilot's --dt left at its 1 ms default: the period is measured (50 Hz, 10 Hz).

    Before, the gap threshold was 25 x --dt = 25 ms: the 10 Hz vehicle's every state was a
    "gap" (27 resyncs in 27 steps, measured on the previous commit)."""
    p = pair(["--mode", "realtime", "--dt", str(period)], ["--transient", "2"], duration=4.0)
    p.wait_ok()
    s = p.summary()
    assert "telemetry gap" not in p.ap_err.rest()
    assert s["safety"]["resyncs"] == 0 and s["time"]["period_s"] == pytest.approx(period, abs=1e-12)
    assert states_answered(s) == states and math.isfinite(s["e_y"]["steady"]["rms"]), s
    if period == 0.02:
        assert s["e_y"]["steady"]["rms"] < 0.02, s


@pytest.mark.slow
def test_commands_go_to_the_vehicle_found(tmp_path, pair):
    """A vehicle with system id 7: every command is addressed to 7/1 and obeyed (lockstep)."""
    p = pair(["--system", "7"], [], duration=1.0)
    p.wait_ok()
    v = p.vehicle_summary()
    assert v["refused"]["not_addressed"] == 0 and v["accepted"] == {"commands": 2, "targets": 1000}
    targets = [x for x in tlog_messages(tmp_path / "autopilot.tlog")
               if x.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    assert len(targets) == 1000 and {(x.target_system, x.target_component) for x in targets} == {(7, 1)}


def _spoofed_disarm() -> bytes:
    """COMMAND_LONG disarm with the controller's ids, unsigned: obeyed by a vehicle without signing."""
    mav = mavlink2.MAVLink(None, 1, 191)
    return mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)


@pytest.mark.slow
def test_a_vehicle_disarmed_by_another_ends_the_run_with_an_error(tmp_path, pair):
    p = pair(RT, AP, duration=30.0, vehicle_until=["--duration", "60"])  # a vehicle that goes on
    p.ap_err.wait_for("run time 1.000", timeout=30)
    intrude(tmp_path, p.vehicle_port(), [_spoofed_disarm()])
    assert p.ap.wait(timeout=30) == 3
    err = p.ap_err.rest()
    line = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(line) == 1 and "Traceback" not in err, err
    assert line[0].startswith("auv-autopilot: error: the vehicle was disarmed at run time")
    assert "not by this autopilot" in line[0] and "--rearm" in line[0]
    s = p.summary()  # written however the run ended
    assert 100 < s["steps"] < 3000 and s["safety"]["rearms"] == 0
    # Noticed within one heartbeat (1 s) and the settling time: at most 1.2 s of run time after
    # the last state the vehicle applied while armed (its trace: rudders go neutral on disarm).
    p.sim.terminate()
    assert p.sim.wait(timeout=30) == 130
    tr = p.vehicle_trace()
    moving = tr["t"][(tr["alpha_s"] != 0.0) | (tr["alpha_b"] != 0.0)]
    disarmed_at = moving[-1] - s["time"]["vehicle_time_at_run_start_s"]  # in run time (boot 0)
    assert s["t_end_s"] - disarmed_at < 1.2, (s["t_end_s"], disarmed_at)


@pytest.mark.slow
def test_rearm_allows_one_re_arm_after_a_disarm_by_another(tmp_path, pair):
    p = pair(RT, [*AP, "--rearm"], duration=3.0, vehicle_until=["--duration", "60"])
    p.ap_err.wait_for("run time 1.000", timeout=30)
    intrude(tmp_path, p.vehicle_port(), [_spoofed_disarm()])
    assert p.ap.wait(timeout=30) == 0, p.ap_err.rest()
    s = p.summary()
    assert s["safety"]["rearms"] == 1 and 2.9 < s["t_end_s"] < 2.99 + 1e-9
    arms = [x for x in tlog_messages(tmp_path / "autopilot.tlog")
            if x.get_type() == "COMMAND_LONG" and x.command == 400 and x.param1 == 1.0]
    assert len({round(x._timestamp, 1) for x in arms}) == 2  # the first arm, and one re-arm
    p.sim.terminate()
    assert p.sim.wait(timeout=30) == 130


def test_a_run_that_controlled_nothing_is_an_error():
    from autopilot.control.core import AutopilotCore
    from autopilot.controllers.feedback_linearization import FeedbackLinearization
    from autopilot.guidance.reference import PAPER_REFERENCE
    from autopilot.recording.rerun_stream import Telemetry
    from autopilot.runtime.actuation import Actuation
    from autopilot.runtime.loop import ControlLoop, LoopConfig
    from link.description.coefficients import PAPER
    from link.program.clock import SimClock
    from link.program.process import ControlLostError
    from link.wire.simlink import SimEndpoint

    clock = SimClock()
    core = AutopilotCore(FeedbackLinearization(PAPER, 5.0), PAPER_REFERENCE, 1e-3)
    loop = ControlLoop(LoopConfig(), core, Actuation(), SimEndpoint(clock, (1, 191), (1, 1)), Telemetry(None),
                       clock)
    with pytest.raises(ControlLostError, match="no state of the vehicle was controlled in this run"):
        loop.check_controlled()
