"""auv-replay: a run's tlog replayed into rerun holds the live recording's series; any tlog replays.

The live run: a lockstep pair (two OS processes over UDP), each side writing its tlog and the
autopilot its .rrd. Both tlogs are replayed (as separate processes) and read back with rerun's
own reader: e_y, e_psi, y_d at the same run times and bit for bit (the same decoded floats and
the same reference arithmetic); the commanded rudders to float32 (the wire carries
alpha / full_scale as float32: at most 2^-24 relative); the actual rudders at every time the
live recording has them, bit for bit. A tlog written with pymavlink alone, as from an
ArduPilot vehicle (ATTITUDE + LOCAL_POSITION_NED, no commands), replays its own values.
"""

from __future__ import annotations

import json
import os
from collections import Counter

import numpy as np
import pytest

from autopilot.runtime.loop import VEHICLE_COUNTERS
from tests.procs import one_line_error, run
from tests.recordings import rrd_events, rrd_row_counts, rrd_series, tlog_messages

EXACT = ("e_y", "e_psi", "y_d", "psi_d", "y")


def _replay(tlog, out, *args: str) -> str:
    r = run("autopilot.replay", str(tlog), "--out", str(out), *args, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout


@pytest.mark.slow
def test_a_runs_tlogs_replay_the_live_recordings_series(tmp_path, pair):
    p = pair([], [], duration=3.0)
    p.wait_ok()
    live = p.ap_dir / "autopilot.rrd"
    for side in ("vehicle", "autopilot"):
        out = tmp_path / f"{side}.rrd"
        said = _replay(tmp_path / f"{side}.tlog", out)
        assert "3000 states of vehicle 1/1 (3000 stamped commands)" in said, said
        for entity in EXACT:
            t0, v0 = rrd_series(live, entity)
            t1, v1 = rrd_series(out, entity)
            assert len(t0) == 3000 and np.array_equal(t0, t1) and np.array_equal(v0, v1), (side, entity)
        for entity in ("alpha_s_cmd", "alpha_b_cmd"):
            t0, v0 = rrd_series(live, entity)
            t1, v1 = rrd_series(out, entity)
            assert np.array_equal(t0, t1) and np.all(np.abs(v1 - v0) <= 2.0**-24 * np.abs(v0) + 1e-12), entity
        t0, v0 = rrd_series(live, "alpha_s")
        t1, v1 = rrd_series(out, "alpha_s")
        common, i0, i1 = np.intersect1d(t0, t1, return_indices=True)
        assert len(t0) >= 140 and len(common) == len(t0) and np.array_equal(v0[i0], v1[i1])


def _ardupilot_tlog(path) -> list[tuple[float, float]]:
    """A tlog as MAVProxy writes it (pymavlink's own logfile writer), from an ArduPilot-style
    vehicle: HEARTBEAT, then 50 ATTITUDE + LOCAL_POSITION_NED at 10 Hz; returns (y, yaw)."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import common as mavlink2

    mav = mavlink2.MAVLink(None, 1, 1)
    frames = [(0, mavlink2.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3).pack(mav))]
    truth = []
    for k in range(50):
        ms, y, yaw = 1000 + 100 * k, 0.1 * k, 0.02 * k
        frames.append((ms, mavlink2.MAVLink_attitude_message(ms, 0, 0, yaw, 0, 0, 0.2).pack(mav)))
        position = mavlink2.MAVLink_local_position_ned_message(ms, 2.0 * k, y, 5.0, 1, 0, 0)
        frames.append((ms, position.pack(mav)))
        truth.append((y, yaw))
    with open(path, "wb") as f:  # each record stamped as it arrived: in real time
        for ms, frame in frames:
            f.write((1_700_000_000_000_000 + 1000 * ms).to_bytes(8, "big") + frame)
    return truth


@pytest.mark.slow
def test_a_tlog_from_another_vehicle_replays_without_summary_or_commands(tmp_path):
    truth = _ardupilot_tlog(tmp_path / "real.tlog")
    said = _replay(tmp_path / "real.tlog", tmp_path / "real.rrd", "--reference", "none")
    assert "50 states of vehicle 1/1 (0 stamped commands)" in said
    t, y = rrd_series(tmp_path / "real.rrd", "y")
    _, psi = rrd_series(tmp_path / "real.rrd", "psi")
    assert np.array_equal(t, np.arange(50) * 100_000_000)  # run time from the first state
    assert np.allclose(y, [a for a, _ in truth], rtol=0, atol=1e-6)  # float32 on the wire
    assert np.allclose(psi, [b for _, b in truth], rtol=0, atol=1e-6)
    assert len(rrd_series(tmp_path / "real.rrd", "e_y")[0]) == 0  # no reference, no error


@pytest.mark.slow
@pytest.mark.parametrize(("content", "says"), [(b"this is not a tlog at all", "not the start of a MAVLink"),
                                                (None, "No such file")])
def test_a_bad_tlog_is_one_line_and_exit_2(tmp_path, content, says):
    path = tmp_path / "bad.tlog"
    if content is not None:
        path.write_bytes(content)
    r = run("autopilot.replay", str(path), timeout=60)
    assert r.returncode == 2 and says in one_line_error(r.stderr, "auv-replay")


# --- every actuator profile, from a real-time pair -----------------------------------------------
PROFILES = [("generic", "target"), ("px4", "do-set-actuator"), ("ardupilot", "do-set-servo"),
            ("ardupilot", "rc-override")]
NOT_ON_THE_WIRE = {"mu", "nu"}  # feedback linearization's own terms (the module's docstring)
PWM_US = 0.4 / 400  # rad: one PWM microsecond at the realistic rudders' full scale


def _realtime_pair(pair, flavor: str, profile: str):
    """A 3 s real-time run of the pair at 100 Hz: realistic rudders (a PWM us is 1 mrad), the
    flyable reference, no capture (so y_d is the named reference's)."""
    ap = ["--dt", "0.01", "--actuator", profile, "--rudders", "realistic", "--reference", "flyable",
          "--capture", "off"]
    if profile == "rc-override":
        ap += ["--system", "255"]  # the vehicle takes overrides from its GCS id only
    p = pair(["--mode", "realtime", "--dt", "0.01", "--flavor", flavor, "--rudders", "realistic"], ap,
             duration=3.0)
    p.wait_ok(120)
    return p


def _run_start_us(said: str) -> int:
    return round(float(said.split("run time 0 at vehicle time ")[1].split(" s")[0]) * 1e6)


def _vehicle_states_answered_in_time(tlog, profile: str) -> set[int]:
    """From the vehicle's tlog, read by pymavlink: the stamps (us) of the states it sent that a
    command of the controller came back after, before the next state went out."""
    msgs = tlog_messages(tlog)
    odometry = any(msg.get_type() == "ODOMETRY" for msg in msgs)
    kind = {"target": "SET_ACTUATOR_CONTROL_TARGET", "rc-override": "RC_CHANNELS_OVERRIDE"}.get(profile)
    command = {"do-set-actuator": 187, "do-set-servo": 183}.get(profile)
    # Control starts at the vehicle's ACCEPTED for the mode, where the profile needs one (else
    # for the arm): the neutral commands sent before it answer no state (autopilot.replay).
    acks = [msg for msg in msgs if msg.get_type() == "COMMAND_ACK" and msg.get_srcComponent() == 1
            and msg.result == 0]
    engage = 176 if any(a.command == 176 for a in acks) else 400
    in_time, last, started = set(), None, False
    for msg in msgs:
        t = msg.get_type()
        if msg.get_srcComponent() == 1 and t == "COMMAND_ACK" and msg.command == engage and msg.result == 0:
            started = True
        elif msg.get_srcComponent() == 1 and (t == "ODOMETRY" if odometry else t == "LOCAL_POSITION_NED"):
            last = msg.time_usec if odometry else msg.time_boot_ms * 1000
        elif started and msg.get_srcComponent() != 1 and last is not None and \
                (t == kind or (t == "COMMAND_LONG" and msg.command == command)):
            in_time.add(last)
    return in_time


@pytest.mark.slow
@pytest.mark.parametrize(("flavor", "profile"), PROFILES)
def test_each_profiles_tlogs_replay_the_live_recording(tmp_path, pair, flavor, profile):
    """The autopilot's tlog: the live recording, exactly (its order is the order the autopilot
    received and sent). The vehicle's: the same states at the same vehicle times wherever each
    command came back before the vehicle's next state, and the same run times when the first did."""
    p = _realtime_pair(pair, flavor, profile)
    live, summary = p.ap_dir / "autopilot.rrd", p.ap_dir / "summary.json"
    said = {side: _replay(tmp_path / f"{side}.tlog", tmp_path / f"{side}.rrd", "--summary", str(summary))
            for side in ("autopilot", "vehicle")}
    t_live, _ = rrd_series(live, "e_y")
    assert len(t_live) >= 100 and f"{len(t_live)} states of vehicle 1/1" in said["autopilot"], said
    kind = "stamped" if profile == "target" else f"unstamped {profile}"
    assert f"({len(t_live)} {kind} commands)" in said["autopilot"]
    assert _run_start_us(said["autopilot"]) == round(p.summary()["time"]["vehicle_time_at_run_start_s"] * 1e6)
    ap = tmp_path / "autopilot.rrd"
    for entity in EXACT:
        t0, v0 = rrd_series(live, entity)
        t1, v1 = rrd_series(ap, entity)
        assert np.array_equal(t0, t1) and np.array_equal(v0, v1), entity
    resolution = 2.0**-24 if profile in ("target", "do-set-actuator") else None
    for entity in ("alpha_s_cmd", "alpha_b_cmd"):
        t0, v0 = rrd_series(live, entity)
        t1, v1 = rrd_series(ap, entity)
        bound = resolution * np.abs(v0) + 1e-15 if resolution else PWM_US
        assert np.array_equal(t0, t1) and np.all(np.abs(v1 - v0) <= bound), entity
    for entity in ("alpha_s", "alpha_b"):
        t0, v0 = rrd_series(live, entity)
        t1, v1 = rrd_series(ap, entity)
        assert len(t0) >= 50 and np.array_equal(t0, t1) and np.array_equal(v0, v1), entity
    for entity in [f"vehicle/refused/{k}" for k in VEHICLE_COUNTERS]:
        assert all(np.array_equal(a, b) for a, b in zip(rrd_series(live, entity), rrd_series(ap, entity),
                                                        strict=True)), entity
    events, replayed_events = Counter(rrd_events(live)), Counter(rrd_events(ap))
    assert replayed_events <= events and {"armed", "disarmed"} <= {text for _, text in replayed_events}, \
        (events, replayed_events)  # the live loop's own wall-clock events (holds) are not on the wire
    live_paths, replayed = set(rrd_row_counts(live)), set(rrd_row_counts(ap))
    assert replayed == live_paths - NOT_ON_THE_WIRE, (live_paths ^ replayed)

    # The vehicle's tlog, against what it says of when each command came back.
    start = _run_start_us(said["autopilot"])
    in_time = _vehicle_states_answered_in_time(tmp_path / "vehicle.tlog", profile)
    live_us = set((t_live // 1000 + start).tolist())
    expected = live_us if profile == "target" else live_us & in_time  # a stamp names its state
    vehicle_start = _run_start_us(said["vehicle"])
    print(f"\n{profile}: {len(expected)} of {len(live_us)} live states answered before the vehicle's next; "
          f"run start {'the same' if vehicle_start == start else 'later'}")
    for entity in ("y", "psi"):
        t0, v0 = rrd_series(live, entity)
        t1, v1 = rrd_series(tmp_path / "vehicle.rrd", entity)
        live_at = dict(zip(t0 // 1000 + start, v0, strict=True))
        replay_at = dict(zip(t1 // 1000 + vehicle_start, v1, strict=True))
        assert all(replay_at.get(us) == live_at[us] for us in expected), entity
    if profile == "target" or start in in_time:  # the first command in time: the same run times
        assert vehicle_start == start
        for entity in EXACT:
            t0, v0 = rrd_series(live, entity)
            t1, v1 = rrd_series(tmp_path / "vehicle.rrd", entity)
            common, i0, i1 = np.intersect1d(t0, t1, return_indices=True)
            assert set((common // 1000 + start).tolist()) >= expected and np.array_equal(v0[i0], v1[i1])


@pytest.mark.slow
def test_the_summary_beside_the_tlog_is_read_and_a_flag_overrides_it(tmp_path, hil_run):
    """auv-hil's run directory holds summary.json beside vehicle.tlog: the replay reads it (no
    flag), a flag given overrides its value, and a reference a capture replaced is not replayed."""
    run_dir, _ = hil_run
    assert "stamped commands" in _replay(run_dir / "vehicle.tlog", tmp_path / "read.rrd")
    for entity in EXACT:
        assert np.array_equal(rrd_series(run_dir / "autopilot.rrd", entity)[1],
                              rrd_series(tmp_path / "read.rrd", entity)[1]), entity
    read = rrd_series(tmp_path / "read.rrd", "alpha_s_cmd")[1]
    _replay(run_dir / "vehicle.tlog", tmp_path / "twice.rrd", "--full-scale", repr(2 * json.loads(
        (run_dir / "summary.json").read_text())["replay"]["full_scale"]))
    assert len(read) > 100 and np.array_equal(rrd_series(tmp_path / "twice.rrd", "alpha_s_cmd")[1], 2 * read)
    summary = json.loads((run_dir / "summary.json").read_text())
    summary["replay"]["reference"]["replaced_by"] = "capture"
    (tmp_path / "captured.json").write_text(json.dumps(summary))
    said = _replay(run_dir / "vehicle.tlog", tmp_path / "captured.rrd", "--summary",
                   str(tmp_path / "captured.json"))
    assert "no y_d, psi_d, e_y, e_psi: a capture replaced the reference paper" in said
    assert len(rrd_series(tmp_path / "captured.rrd", "y_d")[0]) == 0
    assert len(rrd_series(tmp_path / "captured.rrd", "y")[0]) == len(read)


@pytest.mark.slow
@pytest.mark.parametrize(("replay", "says"), [
    ({"dt": "x"}, "replay.dt must be a number"),
    ({"actuator": {"actuator": "bogus"}}, "unknown actuator 'bogus'"),
    ({"reference": {"name": "paper", "replaced_by": "?"}}, "replay.reference must name a reference")])
def test_a_bad_summary_is_one_line_and_exit_2(tmp_path, replay, says):
    _ardupilot_tlog(tmp_path / "real.tlog")
    (tmp_path / "bad.json").write_text(json.dumps({"replay": replay}))
    r = run("autopilot.replay", str(tmp_path / "real.tlog"), "--summary", str(tmp_path / "bad.json"),
            timeout=60)
    assert r.returncode == 2 and says in one_line_error(r.stderr, "auv-replay")
