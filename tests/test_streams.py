"""What the autopilot does not read, asked of the vehicle at 1 Hz (autopilot.runtime.streams):
the requests on a simulated clock, and two OS processes over UDP in each telemetry kind."""

import json

import numpy as np
import pytest

from autopilot.runtime import streams as st
from link.wire import messages as m
from tests.procs import run
from tests.recordings import tlog_messages

VEHICLE = (1, 1)


def ack(result: int = m.MAV_RESULT_ACCEPTED, command: int = m.MAV_CMD_SET_MESSAGE_INTERVAL) -> m.CommandAck:
    return m.CommandAck(command, result)


def settled(trim: st.StreamTrim, odometry: bool = True, outputs: bool = True) -> None:
    trim.judge(1_000_000, odometry, outputs)
    trim.judge(1_000_000 + st.SETTLE_US - 1, odometry, outputs)
    assert trim.due(0.0, VEHICLE) is None  # not before SETTLE_US of vehicle time
    trim.judge(1_000_000 + st.SETTLE_US, odometry, outputs)


def test_what_is_unread_follows_what_the_vehicle_sends():
    assert st.unread(odometry=True, status_outputs=True) == [33, 36, 30, 32]
    assert st.unread(odometry=False, status_outputs=True) == [33, 36]  # ATTITUDE + LPN are the state
    assert st.unread(odometry=True, status_outputs=False) == [33, 30, 32]  # SERVO_OUTPUT_RAW is read
    assert st.unread(odometry=False, status_outputs=False) == [33]


def test_requests_go_one_at_a_time_each_after_the_last_answer():
    trim = st.StreamTrim(ack_timeout=3.0)
    settled(trim)
    asked = []
    t = 10.0
    while trim.active:
        cmd = trim.due(t, VEHICLE)
        assert cmd is not None and cmd.command == m.MAV_CMD_SET_MESSAGE_INTERVAL
        assert (cmd.target_system, cmd.target_component) == VEHICLE
        assert cmd.params[1] == 1e6  # us: 1 Hz
        assert trim.due(t + 0.01, VEHICLE) is None  # the answer is awaited (ACKs name no message)
        asked.append(int(cmd.params[0]))
        result = m.MAV_RESULT_DENIED if cmd.params[0] == 36 else m.MAV_RESULT_ACCEPTED
        assert trim.acked(ack(m.MAV_RESULT_ACCEPTED, m.MAV_CMD_COMPONENT_ARM_DISARM), t) is None  # not ours
        assert trim.acked(ack(m.MAV_RESULT_IN_PROGRESS), t) is None  # not the answer yet
        said = trim.acked(ack(result), t)
        assert said is not None and st.NAMES[asked[-1]] in said
        t += 0.02
    assert asked == [33, 36, 30, 32]
    assert trim.results == {"GLOBAL_POSITION_INT": "accepted", "SERVO_OUTPUT_RAW": "denied",
                            "ATTITUDE": "accepted", "LOCAL_POSITION_NED": "accepted"}
    assert trim.acked(ack(), t) is None  # a late duplicate changes nothing
    # at the end: the accepted ones given back their defaults, the answers taken in order
    back = trim.restore(VEHICLE)
    assert [(c.params[0], c.params[1]) for c in back] == [(30, 0), (32, 0), (33, 0)]
    assert trim.acked(ack(), 20.0) is None and trim.acked(ack(m.MAV_RESULT_DENIED), 20.0) is None
    assert trim.restored == {"ATTITUDE": "accepted", "LOCAL_POSITION_NED": "denied",
                             "GLOBAL_POSITION_INT": "no answer"}  # its answer lost


def test_an_unanswered_request_is_retried_then_the_rest_given_up():
    trim = st.StreamTrim(ack_timeout=2.0)
    settled(trim)
    sends = [t for t in np.arange(0.0, 5.0, 0.01) if trim.due(float(t), VEHICLE) is not None]
    assert np.allclose(sends, [0.0, 0.5, 1.0, 1.5], atol=0.011)  # every RETRY_S, within ack_timeout
    assert not trim.active and trim.results == {"GLOBAL_POSITION_INT": "no answer"}


def test_the_second_answer_to_a_request_sent_twice_is_not_taken_for_the_next():
    """COMMAND_ACK names no message: a request answered after its retry went out has a second
    answer coming, which the next request, sent at once, would take for its own."""
    trim = st.StreamTrim(ack_timeout=3.0)
    settled(trim, odometry=False)
    assert trim.due(0.0, VEHICLE).params[0] == 33 and trim.due(0.5, VEHICLE).params[0] == 33  # retried
    assert trim.acked(ack(), 0.6) is not None  # the first send's answer, slow
    assert trim.due(0.61, VEHICLE) is None  # the next waits for the retry's answer ...
    assert trim.acked(ack(), 1.05) is None  # ... which is not taken for anything
    cmd = trim.due(1.11, VEHICLE)
    assert cmd is not None and cmd.params[0] == 36
    assert trim.acked(ack(m.MAV_RESULT_DENIED), 1.12) is not None  # its own answer, sent once ...
    assert trim.results == {"GLOBAL_POSITION_INT": "accepted", "SERVO_OUTPUT_RAW": "denied"}
    assert not trim.active  # ... and nothing held after it


def test_a_vehicle_without_the_command_is_asked_once():
    trim = st.StreamTrim(ack_timeout=3.0)
    settled(trim)
    assert trim.due(0.0, VEHICLE) is not None
    assert trim.acked(ack(m.MAV_RESULT_UNSUPPORTED), 0.1) is not None
    assert not trim.active and trim.due(1.0, VEHICLE) is None
    assert trim.results == {"GLOBAL_POSITION_INT": "unsupported"} and trim.restore(VEHICLE) == []


def test_a_restarted_vehicle_is_asked_again_and_off_asks_nothing():
    trim = st.StreamTrim(ack_timeout=3.0)
    settled(trim, odometry=False, outputs=False)
    assert trim.due(0.0, VEHICLE) is not None and trim.acked(ack(), 0.1) is not None
    assert not trim.active
    trim.reset()
    assert trim.active
    settled(trim, odometry=False, outputs=False)
    assert trim.due(1.0, VEHICLE).params[0] == 33
    off = st.StreamTrim(ack_timeout=3.0, enabled=False)
    settled(off)
    assert not off.active and off.due(0.0, VEHICLE) is None


def gaps_ms(run_dir, kind: str) -> np.ndarray:
    ms = [msg.time_boot_ms for msg in tlog_messages(run_dir / "vehicle.tlog")
          if msg.get_type() == kind and msg.get_srcComponent() == 1]
    return np.diff(ms)


@pytest.mark.slow
def test_ardupilot_telemetry_keeps_its_state_and_slows_the_rest(tmp_path):
    """ATTITUDE + LOCAL_POSITION_NED are the state there (in real time: lockstep needs ODOMETRY):
    every 20 ms step, never slowed."""
    proc = run("autopilot.launch.hil", "--telemetry", "ardupilot", "--mode", "realtime", "--dt", "0.02",
               "--duration", "4", "--run-dir", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    both = {"GLOBAL_POSITION_INT": "accepted", "SERVO_OUTPUT_RAW": "accepted"}
    assert summary["streams"] == {"slowed": both, "restored": both}
    for kind in ("ATTITUDE", "LOCAL_POSITION_NED"):
        assert set(gaps_ms(tmp_path, kind)) == {20}, kind
    assert 1000 in gaps_ms(tmp_path, "GLOBAL_POSITION_INT")  # slowed (then back to 50 Hz once disarmed)


@pytest.mark.slow
def test_off_leaves_the_vehicle_rates(tmp_path):
    proc = run("autopilot.launch.hil", "--no-slow-unread", "--duration", "2", "--run-dir", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["streams"] == {"slowed": {}, "restored": {}}
    for kind in ("ATTITUDE", "GLOBAL_POSITION_INT"):
        assert set(gaps_ms(tmp_path, kind)) == {20}, kind  # the vehicle's 50 Hz throughout


def test_an_answer_addressed_to_another_is_not_taken_for_ours():
    """On a routed link (MAVProxy forwards every ACK to every client) the vehicle's answer to a
    ground station's request is not this autopilot's: only one addressed here (or to 0) is."""
    from autopilot.runtime.loop_config import LoopConfig
    from link.program.clock import SimClock
    from tests.test_timing import ScriptedVehicle, control_loop

    class Routed(ScriptedVehicle):
        def on_send(self, msg, now):
            super().on_send(msg, now)
            if type(msg) is m.CommandLong and msg.command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
                self.link.deliver(m.CommandAck(msg.command, m.MAV_RESULT_DENIED, 255, 190), now)  # a GCS's
                self.link.deliver(m.CommandAck(msg.command, m.MAV_RESULT_ACCEPTED, 1, 191), now + 1e-4)

    clock = SimClock()
    veh = Routed(clock)
    veh.stream(0.001, 2.5, 0.001)
    loop = control_loop(clock, veh.link, duration=2.0)
    assert LoopConfig().slow_unread
    loop.run()
    assert loop.streams.results == {"GLOBAL_POSITION_INT": "accepted", "ATTITUDE": "accepted",
                                    "LOCAL_POSITION_NED": "accepted"}  # no ACTUATOR_OUTPUT_STATUS came
    assert loop.refused["ack_not_ours"] == 6  # three requests and three restores, each answered twice


@pytest.mark.slow
def test_an_rc_override_pilot_slows_the_rates_of_the_link_it_steers_on(pair):
    """Steering as the vehicle's ground station (ArduPilot takes overrides from its GCS id only),
    the autopilot is not the vehicle's controller, yet the link's rates are its to set while the
    vehicle it armed is armed, as real ArduPilot lets any GCS set its link's (the vehicle DENIED
    them before)."""
    p = pair(["--mode", "realtime", "--dt", "0.02", "--flavor", "ardupilot", "--rudders", "realistic"],
             ["--dt", "0.02", "--actuator", "rc-override", "--system", "255", "--rudders", "realistic",
              "--reference", "flyable"],
             duration=3.0)
    p.wait_ok(120)
    streams = p.summary()["streams"]
    assert streams["slowed"] and set(streams["slowed"].values()) == {"accepted"}, streams
    assert streams["restored"] == streams["slowed"]
    assert p.vehicle_summary()["refused"].get("interval_not_controller", 0) == 0
