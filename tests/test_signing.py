"""MAVLink 2 signing: keys, the verifier against pymavlink's, and a signed run under attack.

The run: auv-sim (real time) and auv-autopilot, both signing with one key; a third process
sends the vehicle 25 unsigned, 25 wrongly signed and 26 replayed commands (the controller's
own signed frames, read back from the vehicle's tlog). Every one of them is counted in its
class (so accepted = injected - refused = 0), none shows in the vehicle's behaviour, and
the controller's run completes with its usual tracking error.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from link.program.clock import SimClock
from link.wire import messages as m
from link.wire.codec import PymavlinkCodec
from link.wire.signing import (
    NEW_STREAM_WINDOW,
    SigningConfig,
    SigningError,
    key_from_passphrase,
    now_timestamp,
    read_key,
    write_key,
)
from tests.harness import applied_only_from, intrude
from tests.procs import free_port, one_line_error, run, start
from tests.recordings import tlog_messages

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
TARGET = m.ActuatorTarget(0.5, (0.25, -0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1, 1, 500_000)


# --- keys ----------------------------------------------------------------------------------
def test_passphrase_is_derived_as_mavproxy_does():
    # MAVProxy's signing module: hashlib.sha256(passphrase.encode('utf-8')).digest()
    assert key_from_passphrase("test").hex() == \
        "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08"
    assert key_from_passphrase("test") == hashlib.sha256(b"test").digest()
    with pytest.raises(SigningError, match="empty"):
        key_from_passphrase("")


def test_key_file_is_created_0600_and_read_back(tmp_path):
    old = os.umask(0)  # even with a permissive umask
    try:
        key = write_key(tmp_path / "k")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "k").st_mode) == 0o600
    assert read_key(tmp_path / "k") == key and len(key) == 32
    with pytest.raises(SigningError, match="cannot create"):
        write_key(tmp_path / "k")  # never overwrites a key
    (tmp_path / "raw").write_bytes(KEY)
    os.chmod(tmp_path / "raw", 0o600)
    assert read_key(tmp_path / "raw") == KEY


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660])
def test_key_file_readable_by_others_is_refused(tmp_path, mode):
    path = tmp_path / "k"
    write_key(path)
    os.chmod(path, mode)
    with pytest.raises(SigningError, match=f"accessible by others \\(mode {mode:04o}\\); run: chmod 600"):
        read_key(path)


@pytest.mark.slow
def test_bad_key_files_refused_with_one_line(tmp_path):
    path = tmp_path / "k"
    write_key(path)
    os.chmod(path, 0o644)
    proc = run("plant_sim", "--signing-key", str(path), "--check", timeout=60)
    assert proc.returncode == 2
    assert "accessible by others (mode 0644)" in one_line_error(proc.stderr, "auv-sim")
    short = tmp_path / "short"
    short.write_text("abcd\n")
    os.chmod(short, 0o600)
    proc = run("autopilot", "--signing-key", str(short), "--wait-timeout", "0.1", timeout=60)
    assert "must hold 64 hex digits or 32 bytes, got 5 bytes" in one_line_error(proc.stderr, "auv-autopilot")
    proc = run("plant_sim", "--signing-key", str(tmp_path / "missing"), "--check", timeout=60)
    assert "cannot read signing key" in one_line_error(proc.stderr, "auv-sim")
    proc = run("plant_sim", "--signing-key", str(short), "--signing-passphrase", "x", "--check", timeout=60)
    assert "not both" in one_line_error(proc.stderr, "auv-sim")


# --- the verifier --------------------------------------------------------------------------
def codecs(tx_key=KEY, rx_key=KEY):
    tx = PymavlinkCodec(1, 191, SigningConfig(tx_key) if tx_key else None)
    rx = PymavlinkCodec(1, 1, SigningConfig(rx_key) if rx_key else None)
    return tx, rx


def test_signed_frames_pass_and_each_rejection_is_counted_apart():
    tx, rx = codecs()
    frame = tx.encode(TARGET)
    assert frame[2] & 1 and len(frame) > 13  # MAVLINK_IFLAG_SIGNED, 13-byte signature block
    assert [r.msg for r in rx.decode(frame, True)] == [TARGET]
    assert rx.decode(frame, True) == []  # the same frame again: a replay
    assert rx.stats.replay == 1
    unsigned, _ = codecs(tx_key=None)
    assert rx.decode(unsigned.encode(TARGET), True) == [] and rx.stats.unsigned == 1
    forger, _ = codecs(tx_key=OTHER_KEY)
    assert rx.decode(forger.encode(TARGET), True) == [] and rx.stats.bad_signature == 1
    assert rx.stats.last_rejected_from == (1, 191)
    assert [r.msg for r in rx.decode(tx.encode(TARGET), True)] == [TARGET]  # genuine traffic still flows
    assert (rx.stats.decoded, rx.stats.signing_rejected) == (2, 3)


def test_tampered_payload_or_timestamp_fails_the_signature():
    tx, rx = codecs()
    frame = bytearray(tx.encode(TARGET))
    for index in (12, len(frame) - 10):  # a payload byte; a timestamp byte of the signature block
        bad = bytearray(frame)
        bad[index] ^= 0x01
        assert rx.decode(bytes(bad), True) == []
    # the payload flip breaks the CRC first (bad frame); the timestamp flip breaks the signature
    assert rx.stats.bad == 1 and rx.stats.bad_signature == 1


def test_a_forged_future_timestamp_cannot_lock_out_the_real_sender():
    """pymavlink's check_signature stores the stream's timestamp before checking the signature;
    ours does not. Forge a frame in the controller's stream, far in the future, wrong key."""
    forged = mavlink2.MAVLink(None, 1, 191)
    forged.signing.secret_key, forged.signing.sign_outgoing = OTHER_KEY, True
    forged.signing.timestamp = now_timestamp() + 10**9
    bad = mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(forged)
    tx, rx = codecs()
    assert rx.decode(bad, True) == [] and rx.stats.bad_signature == 1
    assert len(rx.decode(tx.encode(TARGET), True)) == 1  # not locked out

    # pymavlink's own verifier, for contrast: the genuine frame after the forged one is refused.
    theirs = mavlink2.MAVLink(None, 1, 1)
    theirs.robust_parsing = True
    theirs.signing.secret_key = KEY
    assert [x.get_type() for x in theirs.parse_buffer(bad)] == ["BAD_DATA"]
    genuine = PymavlinkCodec(1, 191, SigningConfig(KEY)).encode(TARGET)
    assert [x.get_type() for x in theirs.parse_buffer(genuine)] == ["BAD_DATA"]


def test_our_signatures_verify_in_pymavlink_and_its_in_ours():
    theirs = mavlink2.MAVLink(None, 1, 1)
    theirs.robust_parsing = True
    theirs.signing.secret_key = KEY
    frame = PymavlinkCodec(1, 191, SigningConfig(KEY, link_id=7)).encode(TARGET)
    (msg,) = theirs.parse_buffer(frame)
    assert msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET" and msg._signed and msg._link_id == 7
    _, rx = codecs()
    sender = mavlink2.MAVLink(None, 1, 191)
    sender.signing.secret_key, sender.signing.sign_outgoing = KEY, True
    sender.signing.timestamp = now_timestamp()
    assert len(rx.decode(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(sender), True)) == 1


def test_a_frame_signed_before_the_receiver_started_is_a_replay():
    """Issue 21, hole 2: a frame captured in one run replays into the next however recent
    it is, so whatever was signed before this side's signer existed is refused, in any
    stream, passphrase keys included; the same sender's next frame passes."""
    clock = SimClock(epoch=1.8e9)
    sender = mavlink2.MAVLink(None, 1, 191)
    sender.signing.secret_key, sender.signing.sign_outgoing = KEY, True
    sender.signing.timestamp = now_timestamp(clock.unix())
    captured = mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(sender)
    clock.advance(0.002)  # the receiver starts 2 ms later
    rx = PymavlinkCodec(1, 1, SigningConfig(KEY), clock)
    assert rx.decode(captured, True) == [] and rx.stats.replay == 1
    sender.signing.timestamp = now_timestamp(clock.unix())  # signed at the receiver's start: new
    assert len(rx.decode(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(sender), True)) == 1


def test_a_new_stream_older_than_a_minute_is_a_replay():
    old = mavlink2.MAVLink(None, 1, 191)
    old.signing.secret_key, old.signing.sign_outgoing = KEY, True
    old.signing.timestamp = now_timestamp() - NEW_STREAM_WINDOW - 100_000  # 61 s ago
    _, rx = codecs()
    assert rx.decode(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(old), True) == []
    assert rx.stats.replay == 1


def test_outgoing_timestamps_follow_the_clock_and_increase():
    tx, _ = codecs()
    stamps = [int.from_bytes(tx.encode(TARGET)[-12:-6], "little") for _ in range(100)]
    assert stamps == sorted(set(stamps))
    assert abs(stamps[0] - now_timestamp()) < 100_000  # within a second of the wall clock


# --- a signed run under attack ------------------------------------------------------------
def _frames(mav, n_targets, n_disarms):
    out = []
    for i in range(n_targets):  # 500 rad of rudder, stamped so it would never be stale
        out.append(mavlink2.MAVLink_set_actuator_control_target_message(
            10**12 + i, 0, 1, 1, [0.5, -0.5, 0, 0, 0, 0, 0, 0]).pack(mav))
    for _ in range(n_disarms):
        out.append(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))
    return out


@pytest.mark.slow
def test_signed_run_refuses_unsigned_forged_and_replayed_commands(tmp_path, pair):
    key = tmp_path / "signing.key"
    write_key(key)
    duration = 4.0
    p = pair(["--mode", "realtime", "--dt", "0.01", "--signing-key", str(key)],
             ["--dt", "0.01", "--signing-key", str(key)], duration=duration)
    vport = p.vehicle_port()
    p.ap_err.wait_for("run time", timeout=30)
    captured = [x for x in tlog_messages(tmp_path / "vehicle.tlog") if x.get_srcComponent() == 191
                and x.get_type() in ("SET_ACTUATOR_CONTROL_TARGET", "COMMAND_LONG")]
    replays = [bytes(x.get_msgbuf()) for x in captured[-20:]] + [bytes(captured[-1].get_msgbuf())] * 5
    assert any(x.get_type() == "COMMAND_LONG" for x in captured)  # the arm command is among them
    replays.append(next(bytes(x.get_msgbuf()) for x in captured if x.get_type() == "COMMAND_LONG"))
    plain = mavlink2.MAVLink(None, 1, 191)  # the controller's ids, no key
    forger = mavlink2.MAVLink(None, 1, 191)
    forger.signing.secret_key, forger.signing.sign_outgoing = OTHER_KEY, True
    forger.signing.timestamp = now_timestamp()
    unsigned, forged = _frames(plain, 20, 5), _frames(forger, 20, 5)
    attack = [x for trio in zip(unsigned, forged, replays, strict=False) for x in trio] + replays[25:]
    report = intrude(tmp_path, vport, attack)
    assert report["sent"] == 76
    p.wait_ok()
    vehicle = json.loads((tmp_path / "vehicle.json").read_text())
    refused = vehicle["refused"]
    summary = json.loads((tmp_path / "ap" / "summary.json").read_text())
    e_y = summary["e_y"]["steady"]
    print(f"\nsigning: injected 25 unsigned, 25 wrongly signed, 26 replayed; refused {refused['unsigned']}, "
          f"{refused['bad_signature']}, {refused['replay']}; accepted "
          f"{76 - refused['unsigned'] - refused['bad_signature'] - refused['replay']}; controller run: "
          f"{summary['steps']} steps, RMS e_y {e_y['rms']:.4g} m, peak {e_y['peak']:.4g} m")
    # Every injected frame is counted in its class: accepted = injected - refused = 0.
    assert (refused["unsigned"], refused["bad_signature"], refused["replay"]) == (25, 25, 26)
    assert vehicle["sys_status"]["errors_count"][0] == 76
    assert vehicle["accepted"]["commands"] == 2  # the controller's arm and disarm, nothing else
    assert refused["not_controller"] == refused["disarmed"] == 0
    tr, ap_tr = p.vehicle_trace(), p.autopilot_trace()
    for actual, commanded in (("alpha_s", "alpha_s_cmd"), ("alpha_b", "alpha_b_cmd")):
        # only the controller's own commands were applied
        assert applied_only_from(tr[actual], ap_tr[commanded]), actual
    assert np.all(np.isfinite(tr["psi"]))
    assert "refused" in p.sim_err.rest()
    msgs = tlog_messages(tmp_path / "vehicle.tlog")
    texts = [x.text for x in msgs if x.get_type() == "STATUSTEXT"]
    assert any(t.startswith("refused") and "unsigned" in t for t in texts), texts
    assert any("wrongly signed" in t for t in texts) and any("replayed" in t for t in texts)
    # The signed controller's run: complete, and its usual real-time error at 100 Hz.
    assert summary["steps"] > 350 and summary["t_end_s"] > duration - 0.025
    assert e_y["rms"] < 0.03 and e_y["peak"] < 0.1, summary
    assert summary["link"]["signing"] and summary["link"]["rejected"]["unsigned"] == 0
    status = [x for x in msgs if x.get_type() == "SYS_STATUS"]
    assert status[-1].errors_count1 == 76  # the counter in the vehicle's telemetry
    assert summary["safety"]["vehicle_reported"]["signing"] == 76  # and the autopilot heard it
    assert all(x.get_msgbuf()[2] & 1 for x in msgs if x.get_srcComponent() == 1)  # the vehicle signs all


@pytest.mark.slow
def test_hil_signing_flag_signs_both_sides_with_a_fresh_key(tmp_path):
    proc = run("autopilot.launch.hil", "--duration", "0.5", "--signing", "--run-dir", str(tmp_path),
               timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert stat.S_IMODE(os.stat(tmp_path / "signing.key").st_mode) == 0o600
    key = read_key(tmp_path / "signing.key")
    msgs = tlog_messages(tmp_path / "vehicle.tlog")
    assert {x.get_srcComponent() for x in msgs} == {1, 191}
    assert all(x.get_msgbuf()[2] & 1 for x in msgs)  # every frame, both directions, signed
    check = PymavlinkCodec(9, 9, SigningConfig(key))
    for x in msgs[:50]:
        assert check.signer.check(x.get_msgbuf()) in (None, "replay")  # our key's signature
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == 500 and summary["vehicle"]["refused"]["unsigned"] == 0


@pytest.mark.slow
def test_passphrase_on_both_sides_runs_and_a_wrong_one_is_a_clear_error(tmp_path):
    port = free_port()
    ap = start("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--run-dir", str(tmp_path / "ok"),
               "--duration", "0.3", "--signing-passphrase", "correct horse", "--no-recording")
    sim = start("plant_sim", "--connect", f"udpout:127.0.0.1:{port}", "--duration", "0.3",
                "--signing-passphrase", "correct horse")
    assert ap.wait(timeout=60) == 0 and sim.wait(timeout=60) == 0
    assert json.loads((tmp_path / "ok" / "summary.json").read_text())["steps"] == 300

    # Different passphrases: neither side hears the other; each ends with its own clear error.
    port = free_port()
    ap = start("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--run-dir", str(tmp_path / "bad"),
               "--wait-timeout", "1.5", "--signing-passphrase", "correct horse", "--no-recording")
    sim = start("plant_sim", "--connect", f"udpout:127.0.0.1:{port}", "--wait-timeout", "2",
                "--signing-passphrase", "battery staple", "--summary", str(tmp_path / "vehicle.json"))
    _, ap_err = ap.communicate(timeout=60)
    _, sim_err = sim.communicate(timeout=60)
    assert ap.returncode == 3 and "auv-autopilot: error: no vehicle heartbeat" in ap_err, ap_err
    assert sim.returncode == 3 and "auv-sim: error: no controller armed the vehicle" in sim_err, sim_err
    assert "Traceback" not in ap_err + sim_err
    # The vehicle's frames fail the autopilot's check, so it never becomes a peer the autopilot
    # answers (issue 9: peers only from accepted frames): the vehicle is sent nothing at all.
    assert json.loads((tmp_path / "vehicle.json").read_text())["refused"]["bad_signature"] == 0
