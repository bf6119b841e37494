"""auv-sim and auv-autopilot as two OS processes over UDP loopback, in lockstep."""

import json

import numpy as np
import pytest

from autopilot.study import cosim
from tests.conftest import HIL_DT as DT
from tests.conftest import HIL_DURATION as DURATION
from tests.conftest import HIL_STEPS as STEPS
from tests.recordings import rrd_row_counts, tlog_counts, tlog_messages


def test_summary_printed_and_written(hil_run):
    run_dir, proc = hil_run
    assert "e_y   after 1 s" in proc.stdout
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["steps"] == STEPS
    assert summary["vehicle_steps"] == STEPS + 1
    assert summary["alpha_s_cmd"]["all"]["peak"] == pytest.approx(86.61, abs=0.01)  # the t = 0 command
    assert summary["link"]["bad"] == 0 and summary["link"]["lost"] == 0


def test_udp_run_equals_in_process_loop_step_for_step(hil_run):
    run_dir, _ = hil_run
    rec, core, _ = cosim.run(cosim.tables_for("nominal", DT, control={"lambda1": 5.0}), DURATION)
    expected = core.trace()
    with np.load(run_dir / "autopilot_trace.npz") as got:
        for name in ("t", "y", "psi", "y_d", "psi_d", "e_y", "e_psi", "alpha_s_cmd", "alpha_b_cmd"):
            # Lockstep is deterministic and both sides use the same codec: bit-identical
            # up to floating-point tolerance (1e-12 relative).
            np.testing.assert_allclose(got[name], expected[name], rtol=1e-12, atol=1e-12, err_msg=name)
    truth = np.array(rec.states)
    with np.load(run_dir / "vehicle_trace.npz") as veh:
        for i, name in enumerate(("t", "x", "y", "psi", "v", "r")):
            # Row 0 is the initial state; row k + 1 the state after step k.
            np.testing.assert_allclose(veh[name][1:], truth[:, i], rtol=1e-12, atol=1e-12, err_msg=name)


def test_recording_holds_expected_entities_and_counts(hil_run):
    run_dir, _ = hil_run
    counts = rrd_row_counts(run_dir / "autopilot.rrd")
    for name in ("e_y", "e_psi", "y", "y_d", "psi", "psi_d", "alpha_s_cmd", "alpha_b_cmd"):
        assert counts[name] == STEPS, name
    # ACTUATOR_OUTPUT_STATUS at 50 Hz of model time: k = 0, 20, ..., 2000 (the last may
    # arrive after the loop has stopped listening).
    assert counts["alpha_s"] in (STEPS // 20, STEPS // 20 + 1) and counts["alpha_b"] == counts["alpha_s"]
    # a path point every map_every (20) steps, from the first: lockstep makes it exact
    assert counts["map/actual"] == counts["map/desired"] == STEPS // 20


def test_tlog_holds_expected_messages(hil_run):
    run_dir, _ = hil_run
    counts = tlog_counts(run_dir / "vehicle.tlog")
    odometry = [m for m in tlog_messages(run_dir / "vehicle.tlog") if m.get_type() == "ODOMETRY"]
    assert len({m.time_usec for m in odometry}) == STEPS + 1  # a resend repeats a stamp
    assert counts[("SET_ACTUATOR_CONTROL_TARGET", 191)] == STEPS
    assert counts[("HEARTBEAT", 1)] >= 1 and counts[("HEARTBEAT", 191)] >= 1
    assert counts[("COMMAND_ACK", 1)] >= 2  # arm and disarm
    # ACTUATOR_OUTPUT_STATUS, read, at the vehicle's 50 Hz: k = 0, 20, ..., 2000
    assert counts[("ACTUATOR_OUTPUT_STATUS", 1)] == STEPS // 20 + 1
    assert counts[("SYS_STATUS", 1)] >= 1
    # What the autopilot does not read, slowed to 1 Hz once 0.5 s of vehicle time showed what
    # comes (autopilot.runtime.streams): every 20 steps up to then, then at k = 1000 and 2000.
    summary = json.loads((run_dir / "summary.json").read_text())
    slowed = ("GLOBAL_POSITION_INT", "SERVO_OUTPUT_RAW", "ATTITUDE", "LOCAL_POSITION_NED")
    # and each given back its default at the end, once disarmed
    assert summary["streams"] == {"slowed": dict.fromkeys(slowed, "accepted"),
                                  "restored": dict.fromkeys(slowed, "accepted")}
    intervals = [(m.param1, m.param2) for m in tlog_messages(run_dir / "vehicle.tlog")
                 if m.get_type() == "COMMAND_LONG" and m.command == 511]
    assert intervals == [(i, 1e6) for i in (33, 36, 30, 32)] + [(i, 0) for i in (30, 32, 33, 36)]
    stamps = {kind: [] for kind in slowed}
    for msg in tlog_messages(run_dir / "vehicle.tlog"):
        if msg.get_type() in stamps and msg.get_srcComponent() == 1:
            ms = msg.time_usec // 1000 if hasattr(msg, "time_usec") else msg.time_boot_ms  # SERVO_...: us
            stamps[msg.get_type()].append(ms)
    for kind, got in stamps.items():
        fast = int(np.argmax(np.diff(got) != 20))  # the 50 Hz ones, from k = 0
        assert 500 <= got[fast] < 700, kind  # the last 50 Hz one: after 0.5 s, before 0.7 s
        assert got[fast + 1:] == [1000, 2000], kind
