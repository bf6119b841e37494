"""Issue 21, hole 6: the autopilot notices when the vehicle is no longer doing what it says.

End to end (two OS processes, the vehicle and the autopilot, over loopback; the attacker a
third, tests/intruder.py, every frame built with pymavlink):
- a spoofed ground station's DO_SET_MODE takes a PX4 vehicle out of OFFBOARD: the autopilot
  says so in one line and in the recording, and exits 3; with --rearm it asks for OFFBOARD
  again once and completes the run;
- a profile the vehicle does not take (`--actuator do-set-servo` or `target` on PX4): its
  refusals (ACKs, or rudders that do not follow) are counted in summary.json and end the run
  with exit 3;
- auv-hil drives each flavor with the profile it takes unless told, and refuses a mismatch.
In process, exact: the HEARTBEAT custom_mode encodings, the refusal windows and the rudder twin.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.launch import hil
from autopilot.runtime import authority_watch as aw
from autopilot.runtime.actuation import Actuation, ActuatorConfig, Profile
from link.config.options import OptionError
from link.description.rudders import Rudders
from link.wire import messages as m
from tests.harness import intrude
from tests.procs import REPO

PX4 = ["--mode", "realtime", "--dt", "0.01", "--flavor", "px4", "--full-scale", "200"]
AP_PX4 = ["--dt", "0.01", "--full-scale", "200", "--transient", "2"]
MANUAL_PX4 = 1  # px4_custom_mode.h: PX4_CUSTOM_MAIN_MODE_MANUAL


def _spoofed_gcs_mode(main_mode: int) -> bytes:
    """MAV_CMD_DO_SET_MODE (base mode CUSTOM_MODE_ENABLED, PX4 main mode) from a ground
    station's ids (255/190), unsigned: the vehicle takes modes from its GCS."""
    return mavlink2.MAVLink_command_long_message(1, 1, 176, 0, 1, main_mode, 0, 0, 0, 0, 0).pack(
        mavlink2.MAVLink(None, 255, 190))


def _mode_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if "left mode" in line]


# --- a mode not asked for ----------------------------------------------------------------------
@pytest.mark.slow
def test_a_spoofed_mode_change_ends_the_run_with_exit_3(tmp_path, pair):
    from tests.test_telemetry import read_temporal

    p = pair(PX4, [*AP_PX4, "--actuator", "do-set-actuator"], duration=8.0,
             vehicle_until=["--duration", "60"])
    vport = p.vehicle_port()
    p.ap_err.wait_for("run time 1.000", timeout=30)
    report = intrude(tmp_path, vport, [_spoofed_gcs_mode(MANUAL_PX4)], listen=0.3)
    code, noticed_after, err = p.autopilot_ends(since=time.monotonic())
    control = p.summary()["safety"].get("control", {})
    print(f"\nspoofed DO_SET_MODE MANUAL ({report['sent']} datagram): autopilot exit {code} "
          f"{noticed_after:.2f} s after; rudder commands sent {control.get('sent', 0)}, accepted "
          f"{control.get('accepted', 0)}, refused {control.get('refused', 0)}; {_mode_lines(err)}")
    assert p.vehicle_summary()["mode"] == "MANUAL"  # the vehicle took the spoofed mode
    assert code == 3, err
    lines = _mode_lines(err)
    assert len(lines) == 1 and lines[0].startswith("auv-autopilot: error: at run time "), err
    assert "left mode OFFBOARD (custom_mode 393216) for MANUAL (custom_mode 65536)" in lines[0]
    assert noticed_after < 2.5  # a heartbeat (1 s), the settling time, the process's exit
    assert control["mode_changes"] == 1 and control["mode"] == "OFFBOARD"
    assert control["accepted"] >= 90  # about 1 s at 100 Hz before the change
    # refused while the change was not yet seen: at 100 Hz for at most about a heartbeat
    assert 0 < control["refused"] == control["refused/TEMPORARILY_REJECTED"] < 200
    assert control["accepted"] + control["refused"] <= control["sent"]
    events = read_temporal(p.ap_dir / "autopilot.rrd")["/events"].to_pydict()["TextLog:text"]
    assert sum("left mode OFFBOARD" in e[0] for e in events) == 1, events


@pytest.mark.slow
def test_a_spoofed_mode_change_is_asked_for_again_once_with_rearm(tmp_path, pair):
    p = pair(PX4, [*AP_PX4, "--actuator", "do-set-actuator", "--rearm"], duration=4.0,
             vehicle_until=["--duration", "60"])
    vport = p.vehicle_port()
    p.ap_err.wait_for("run time 1.000", timeout=30)
    intrude(tmp_path, vport, [_spoofed_gcs_mode(MANUAL_PX4)], listen=0.0)
    code = p.ap.wait(timeout=30)
    err = p.ap_err.rest()
    p.sim.terminate()
    p.sim.wait(timeout=30)
    s = p.summary()
    control = s["safety"].get("control", {})
    print(f"\nwith --rearm: exit {code}, reengages {s['safety'].get('reengages')}, "
          f"sent {control.get('sent', 0)}, accepted {control.get('accepted', 0)}, "
          f"refused {control.get('refused', 0)}")
    assert code == 0, err
    assert s["safety"]["reengages"] == 1 and control["mode_changes"] == 1
    assert sum("left mode OFFBOARD" in line for line in err.splitlines()) == 1
    assert s["t_end_s"] > 3.9


# --- a profile the vehicle does not take ------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("actuator, evidence", [
    (["--actuator", "do-set-servo", "--max-resolution", "1"], "refused/UNSUPPORTED"),
    (["--actuator", "target"], "outputs_not_following"),
], ids=["do-set-servo: acks", "target: outputs"])
def test_a_profile_the_vehicle_does_not_take_ends_the_run_with_exit_3(pair, actuator, evidence):
    p = pair(PX4, [*AP_PX4, *actuator], duration=5.0, vehicle_until=["--duration", "60"])
    code = p.ap.wait(timeout=30)
    err = p.ap_err.rest()
    p.sim.terminate()  # left armed: an autopilot that is not in control does not disarm either
    p.sim.wait(timeout=30)
    control = p.summary()["safety"].get("control", {})
    print(f"\n{actuator[1]} on PX4: exit {code}; {control}")
    assert code == 3, err
    assert sum("is not taking the rudder commands" in line for line in err.splitlines()) == 1, err
    assert control.get("accepted", 0) == 0 and control[evidence] >= aw.ACK_MIN
    assert control["mode_changes"] == 0


# --- auv-hil: the flavor's profile ---------------------------------------------------------------
def _plan(*argv: str) -> hil.Plan:
    return hil.plan(hil.parser().parse_args(list(argv)))


FLOWN = ("--rudders", "realistic", "--reference", "flyable")  # PWM fine enough; a path they can fly


@pytest.mark.parametrize("argv, profile", [
    ((), Profile.TARGET),
    (("--flavor", "px4", "--mode", "realtime"), Profile.DO_SET_ACTUATOR),
    (("--flavor", "ardupilot", "--mode", "realtime", *FLOWN), Profile.DO_SET_SERVO),
    (("--flavor", "ardupilot", "--mode", "realtime", *FLOWN, "--actuator", "rc-override"),
     Profile.RC_OVERRIDE),
])
def test_auv_hil_drives_each_flavor_with_the_profile_it_takes(argv, profile):
    p = _plan(*argv)
    assert p.autopilot.actuator.actuator is profile
    assert hil.AUTOPILOT.argv(p.autopilot_tables).count("--actuator") == 1


@pytest.mark.parametrize("argv, wanted", [
    (("--flavor", "px4", "--mode", "realtime", "--actuator", "target"),
     "--actuator target: a --flavor px4 vehicle does not take it; it takes do-set-actuator"),
    (("--flavor", "ardupilot", "--mode", "realtime", *FLOWN,
      "--actuator", "do-set-actuator"),
     "--actuator do-set-actuator: a --flavor ardupilot vehicle does not take it; it takes do-set-servo or "
     "rc-override"),
    (("--actuator", "do-set-actuator", "--mode", "realtime"),
     "--actuator do-set-actuator: a --flavor generic vehicle does not take it; it takes target"),
])
def test_auv_hil_refuses_a_profile_the_flavor_does_not_take(argv, wanted):
    with pytest.raises(OptionError) as e:
        _plan(*argv)
    assert str(e.value).startswith(wanted) and "\n" not in str(e.value)


@pytest.mark.slow
def test_auv_hil_refuses_a_mismatch_in_one_line_before_starting_anything(tmp_path):
    run_dir = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "autopilot.launch.hil", "--flavor", "px4",
                           "--mode", "realtime", "--actuator", "target", "--run-dir", str(run_dir)],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == ["auv-hil: error: --actuator target: a --flavor px4 vehicle does not "
                                        "take it; it takes do-set-actuator (the default for it: "
                                        "do-set-actuator)"]
    assert not run_dir.exists()


@pytest.mark.slow
def test_auv_hil_on_px4_without_actuator_controls(tmp_path):
    """The issue's command, as a new user would type it: 2.51 m RMS and exit 0 before."""
    run_dir = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "autopilot.launch.hil", "--flavor", "px4",
                           "--mode", "realtime", "--dt", "0.01", "--full-scale", "200", "--duration", "5",
                           "--no-recording", "--run-dir", str(run_dir)],
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((run_dir / "summary.json").read_text())
    control = s["safety"].get("control", {})
    print(f"\nauv-hil --flavor px4: RMS e_y {s['e_y']['steady']['rms']:.3g} m; {control}")
    assert control["profile"] == "do-set-actuator" and control["mode"] == "OFFBOARD"
    assert control.get("refused", 0) == 0 and control.get("outputs_not_following", 0) == 0
    assert control["accepted"] >= 490 and control["outputs_checked"] >= 200
    assert s["e_y"]["steady"]["rms"] < 5e-3


# --- in process, exact -------------------------------------------------------------------------
def test_custom_mode_encodings_follow_px4_and_ardupilot():
    assert aw.custom_mode_of(m.MAV_AUTOPILOT_PX4, Profile.DO_SET_ACTUATOR) == ("OFFBOARD", 6 << 16)
    assert aw.custom_mode_of(m.MAV_AUTOPILOT_ARDUPILOTMEGA, Profile.DO_SET_SERVO) == ("GUIDED", 4)
    assert aw.custom_mode_of(m.MAV_AUTOPILOT_ARDUPILOTMEGA, Profile.RC_OVERRIDE) == ("MANUAL", 19)
    assert aw.custom_mode_of(m.MAV_AUTOPILOT_GENERIC, Profile.TARGET) is None
    assert aw.describe(m.MAV_AUTOPILOT_PX4, (4 << 16) | (3 << 24)) == "AUTO sub mode 3 (custom_mode 50593792)"
    assert aw.describe(m.MAV_AUTOPILOT_ARDUPILOTMEGA, 9) == "SURFACE (custom_mode 9)"


def _watch(profile: Profile = Profile.DO_SET_ACTUATOR, rudders: Rudders | None = None) -> aw.AuthorityWatch:
    act = Actuation(full_scale=1.0, cfg=ActuatorConfig(actuator=profile))
    watch = aw.AuthorityWatch(act, rudders)
    watch.engaged(m.MAV_AUTOPILOT_PX4, 0.0)
    return watch


def _heartbeat(custom_mode: int) -> m.Heartbeat:
    return m.Heartbeat(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_PX4, 129, custom_mode)


def test_a_mode_change_counts_once_confirmed_and_settled():
    watch = _watch()
    watch.heartbeat(_heartbeat(1 << 16), 0.5)  # sent before OFFBOARD was taken: inside the grace
    assert watch.due(0.7, False) is None
    watch.heartbeat(_heartbeat(6 << 16), 1.0)
    watch.heartbeat(_heartbeat(1 << 16), 2.0)
    assert watch.due(2.0 + aw.DISARM_SETTLE_S / 2, False) is None  # settling
    assert watch.due(2.0 + aw.DISARM_SETTLE_S, True) is None  # a restart would explain it: later
    loss = watch.due(2.0 + 3 * aw.DISARM_SETTLE_S, False)
    assert loss is not None and loss.mode and "for MANUAL (custom_mode 65536)" in loss.text
    assert watch.due(5.0, False) is None and watch.mode_changes == 1  # said once


def test_refused_acks_end_control_past_the_bound():
    watch = _watch()
    ack = m.CommandAck(m.MAV_CMD_DO_SET_ACTUATOR, m.MAV_RESULT_ACCEPTED)
    no = m.CommandAck(m.MAV_CMD_DO_SET_ACTUATOR, m.MAV_RESULT_TEMPORARILY_REJECTED)
    for k in range(300):  # 3 s at 100 Hz, every other one refused: half, not more than half
        watch.ack(no if k % 2 else ack, 0.01 * k)
        watch.ack(m.CommandAck(m.MAV_CMD_DO_SET_MODE, m.MAV_RESULT_DENIED), 0.01 * k)  # not a rudder's
    assert watch.due(3.0, False) is None
    for k in range(300, 400):
        watch.ack(no, 0.01 * k)
        if watch.due(0.01 * k, False) is not None:
            break
    # at k = 300 the 3 s window holds 301 answers, 151 refused: the first majority
    assert k == 300 and watch.counts["refused"] == 151 and watch.counts["accepted"] == 150


def test_the_twin_follows_a_rate_limited_rudder_and_not_a_still_one():
    twin = aw.Twin(Rudders(limit=0.3, rate_limit=2.0, full_scale=0.4), 0.4)
    angle = 0.0
    for k in range(100):  # a full-scale step at 100 Hz: 2 rad/s of 0.4 rad is 0.05 a step
        stamp = 10_000 * k
        twin.command(stamp, 1.0, -1.0)
        angle = min(angle + 0.05, 0.75)  # up to the limit, 0.3 of 0.4 rad
        assert twin.follows(stamp + 10_000, angle, -angle)
        assert twin.follows(stamp + 10_000, angle - 0.03, -angle + 0.03)  # within the tolerance
        assert not twin.follows(stamp + 10_000, angle + 0.06, -angle)
        if stamp > aw.FOLLOW_LAG_S * 1e6:  # once the first commands are older than the lag allowed
            assert not twin.follows(stamp + 10_000, 0.0, 0.0)  # a still rudder is not ours
    assert twin.follows(10**9, 0.0, 0.0) is None  # no command of ours in the span: no verdict


def test_the_twin_holds_the_last_command_over_a_gap_and_moves_the_next_one_period():
    """A second of neutral setpoints a tenth of a second apart (PX4's proof of life, stamped
    with the last state), then full commands each period (0.01 s): the rudders are still at 0
    when the first full command comes, and move one period's worth at its stamp, as the
    vehicle's do: the lag, 0.1 s, would take it 1 - e^-0.1 = 0.095 of the way, and the rate
    limit, 2 rad/s of 0.4 rad, allows 0.05 of full scale a period. Once the twin took the whole
    gap for the first command's and ran 0.5 of the way, and a capture's first reports 'did not
    follow' (PX4 in real time with --rudders realistic ended such runs)."""
    twin = aw.Twin(Rudders(limit=0.4, rate_limit=2.0, time_constant=0.1, full_scale=0.4), 0.4)
    for k in range(10):
        twin.command(100_000 * k, 0.0, 0.0, 0.01)
    twin.command(1_000_000, 1.0, -1.0, 0.01)
    first = min(1.0 - math.exp(-0.1), 2.0 / 0.4 * 0.01)  # the lag's share, capped by the rate
    assert first == 0.05
    assert twin.history[-1][1:] == pytest.approx((first, -first), abs=1e-12)
    assert twin.follows(1_000_000, first, -first) and not twin.follows(1_000_000, 0.5, -0.5)
