"""Signing across runs: the timestamp file beside a key, private tlogs, key files checked before read.

Issue 9, items 1 (signing) and 8. The attack on the wire: run A (vehicle and autopilot, one
key file) records its signed frames in its tlog; run B's vehicle, started with the same key,
gets A's arm and rudder commands replayed by a third process (tests/intruder.py, its own
socket) before B's autopilot starts. Without a stored timestamp they are a new stream under
a minute old, and were obeyed; now each is at or below the key's stored timestamp: refused,
counted as replay, and B then runs normally.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import stat
import subprocess
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from link.program.clock import SimClock
from link.wire import messages as m
from link.wire.codec import PymavlinkCodec
from link.wire.signing import (
    MAX_KEY_FILE_BYTES,
    REPLAY,
    SigningConfig,
    SigningError,
    TimestampStore,
    now_timestamp,
    read_key,
    signing_from,
    timestamp_path,
    write_key,
)
from link.wire.tlog import TlogWriter
from tests.harness import intrude
from tests.procs import LineWatcher, free_port, one_line_error, reap, run, start
from tests.recordings import tlog_messages

TARGET = m.ActuatorTarget(0.5, (0.25, -0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1, 1, 500_000)


def stamp_of(frame: bytes | bytearray) -> int:
    return int.from_bytes(frame[-12:-6], "little")


def mode_of(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def stored(key) -> int:
    return int(timestamp_path(key).read_text())


def key_config(key, **kw) -> SigningConfig:
    args = argparse.Namespace(signing_key=key, signing_passphrase=None, signing_link_id=0, **kw)
    return signing_from(args)


# --- (a), (b), (c): replay into a later run, on the wire ------------------------------------
@pytest.mark.slow
def test_frames_of_an_earlier_run_are_replays_in_the_next(tmp_path, pair):
    key = tmp_path / "signing.key"
    write_key(key)
    # Run A: a lockstep pair, both signing with the key file.
    a = pair(["--signing-key", str(key)], ["--signing-key", str(key)], duration=1.5, name="a")
    a.wait_ok()
    stored_a = stored(key)
    assert mode_of(timestamp_path(key)) == 0o600  # (b)
    a_frames = tlog_messages(a.dir / "vehicle.tlog")
    assert max(stamp_of(x.get_msgbuf()) for x in a_frames) <= stored_a  # all A sent or accepted
    for log in (a.dir / "vehicle.tlog", a.dir / "autopilot.tlog"):
        assert mode_of(log) == 0o600, log  # (c) signed frames: a private log
    from_ap = [x for x in a_frames if x.get_srcComponent() == 191]
    arm = next(bytes(x.get_msgbuf()) for x in from_ap
               if x.get_type() == "COMMAND_LONG" and x.command == 400 and x.param1 == 1)
    rudder = [bytes(x.get_msgbuf()) for x in from_ap if x.get_type() == "SET_ACTUATOR_CONTROL_TARGET"][-1]

    # Run B's vehicle, same key, waiting for a controller; the intruder replays A's commands.
    b = tmp_path / "b"
    b.mkdir()
    port = free_port()
    sim = start("plant_sim", "--connect", f"udpout:127.0.0.1:{port}", "--duration", "1.0",
                "--tlog", str(b / "vehicle.tlog"), "--summary", str(b / "vehicle.json"),
                "--signing-key", str(key))
    ap = None
    try:
        sim_err = LineWatcher(sim)
        line = sim_err.wait_for("vehicle ", timeout=30)
        vport = int(re.search(r"local [\d.]+:(\d+)\)", line).group(1))
        now = now_timestamp()
        ages = (now - stamp_of(arm)) / 1e5, (now - stamp_of(rudder)) / 1e5
        assert max(ages) < 60  # young enough for the one-minute rule: only the stored timestamp stops them
        attack = [arm, rudder] * 5
        report = intrude(tmp_path, vport, attack, interval=0.01, listen=0.3)
        assert report["sent"] == len(attack)
        assert "COMMAND_ACK" not in report["received"]
        # Then B's autopilot: B runs normally.
        ap = start("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--run-dir", str(b / "ap"),
                   "--duration", "1.0", "--tlog", str(b / "autopilot.tlog"), "--no-recording",
                   "--signing-key", str(key))
        _, ap_err = ap.communicate(timeout=60)
        assert ap.returncode == 0, ap_err
        assert sim.wait(timeout=60) == 0, sim_err.rest()
    finally:
        reap(sim, *([ap] if ap is not None else []))
    vehicle = json.loads((b / "vehicle.json").read_text())
    refused = vehicle["refused"]
    n_sent = len(attack)
    accepted = n_sent - refused["replay"]
    print(f"\nreplay into a later run: arm {ages[0]:.1f} s old, rudder {ages[1]:.1f} s old; "
          f"accepted {accepted} of {n_sent} sent (refused as replay {refused['replay']})")
    assert refused["replay"] == n_sent and accepted == 0
    assert refused["unsigned"] == refused["bad_signature"] == 0
    assert vehicle["accepted"]["commands"] == 2  # B's own arm and disarm, nothing of A's
    b_frames = tlog_messages(b / "vehicle.tlog")
    replayed = {stamp_of(arm), stamp_of(rudder)}
    first_own = next(i for i, x in enumerate(b_frames)
                     if x.get_srcComponent() == 191 and stamp_of(x.get_msgbuf()) not in replayed)
    before = [x for x in b_frames[:first_own] if x.get_srcComponent() == 1 and x.get_type() == "HEARTBEAT"]
    assert before and not any(x.base_mode & 128 for x in before)  # disarmed until B's controller came
    summary = json.loads((b / "ap" / "summary.json").read_text())
    assert summary["steps"] >= 990 and summary["link"]["rejected"]["replay"] == 0
    # (b) never backwards across runs; B's frames all above A's stored value
    stored_b = stored(key)
    assert stored_b > stored_a and mode_of(timestamp_path(key)) == 0o600
    own = [stamp_of(x.get_msgbuf()) for x in b_frames if stamp_of(x.get_msgbuf()) not in replayed]
    assert min(own) > stored_a and max(own) <= stored_b
    for log in (b / "vehicle.tlog", b / "autopilot.tlog"):
        assert mode_of(log) == 0o600, log


# --- (b) the store, in process -------------------------------------------------------------
def test_outgoing_starts_above_the_stored_timestamp_and_older_frames_are_replays(tmp_path):
    key = tmp_path / "k"
    write_key(key)
    ahead = now_timestamp() + 3600 * 100_000  # an hour ahead of the clock: as after a clock step back
    TimestampStore(key).save(ahead)
    cfg = key_config(key)
    tx = PymavlinkCodec(1, 191, cfg)
    assert stamp_of(tx.encode(TARGET)) > ahead
    # a sender (pymavlink, a stream never seen) just below the stored value: a replay
    sender = mavlink2.MAVLink(None, 1, 191)
    sender.signing.secret_key, sender.signing.sign_outgoing = read_key(key), True
    for stamp in (ahead - 5 * 100_000, ahead):
        sender.signing.timestamp = stamp
        frame = mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(sender)
        assert tx.signer.check(frame) == REPLAY
    sender.signing.timestamp = ahead + 10
    assert tx.signer.check(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3).pack(sender)) is None
    # the passphrase key: no file, the one-minute rule as before
    assert SigningConfig(bytes(32)).key_file is None


def test_the_store_is_rewritten_at_a_bounded_rate_and_never_goes_backwards(tmp_path, monkeypatch):
    key = tmp_path / "k"
    write_key(key)
    writes: list[int] = []
    wrote = threading.Event()
    original = TimestampStore._replace

    def counting(self, value):
        writes.append(value)
        original(self, value)
        wrote.set()

    monkeypatch.setattr(TimestampStore, "_replace", counting)
    clock = SimClock(epoch=time.time() + 10)
    codec = PymavlinkCodec(1, 191, key_config(key), clock)
    assert len(writes) == 1  # at start: the file exists, and is writable, before the first frame
    assert mode_of(timestamp_path(key)) == 0o600
    sent = []
    for _ in range(5):  # 5 s of the injected clock, 1000 frames a second
        for _ in range(1000):
            sent.append(stamp_of(codec.encode(TARGET)))
            clock.advance(0.001)
        wrote.wait(5.0)  # the writer thread's turn (the loop only hands it a number); a
        wrote.clear()    # second without a write due returns at the deadline, still bounded
    codec.signer.close()
    assert 3 <= len(writes) <= 8, writes  # about one a second, not one a frame (5000 frames)
    assert writes == sorted(writes)
    assert stored(key) >= max(sent)  # at close: everything sent
    # Another process holding an older view of the file cannot move it back.
    old_view = TimestampStore(key)
    newer = TimestampStore(key)
    newer.save(stored(key) + 1000)
    old_view.stored = 0
    assert old_view.save(stored(key) - 500) == stored(key) and stored(key) == newer.stored
    # A second run of the same key starts above all of it.
    again = PymavlinkCodec(1, 191, key_config(key), clock)
    assert stamp_of(again.encode(TARGET)) > newer.stored


def test_a_timestamp_file_that_is_not_one_is_refused(tmp_path):
    key = tmp_path / "k"
    write_key(key)
    timestamp_path(key).write_text("garbage\n")
    os.chmod(timestamp_path(key), 0o600)
    with pytest.raises(SigningError, match="does not hold a timestamp"):
        PymavlinkCodec(1, 191, key_config(key))
    timestamp_path(key).write_text("123\n")
    os.chmod(timestamp_path(key), 0o644)
    with pytest.raises(SigningError, match="accessible by others"):
        PymavlinkCodec(1, 191, key_config(key))


# --- (c) private tlogs ---------------------------------------------------------------------
def test_a_tlog_written_with_signing_on_is_0600(tmp_path):
    old = os.umask(0)  # even with a permissive umask
    try:
        (tmp_path / "old.tlog").write_bytes(b"x" * 100)
        os.chmod(tmp_path / "old.tlog", 0o644)  # an older log it truncates
        with TlogWriter(tmp_path / "old.tlog", private=True) as log:
            log.write(b"\xfd" * 20)
        with TlogWriter(tmp_path / "new.tlog", private=True) as log:
            log.write(b"\xfd" * 20)
        with TlogWriter(tmp_path / "plain.tlog") as log:  # signing off: as before
            log.write(b"\xfd" * 20)
    finally:
        os.umask(old)
    assert mode_of(tmp_path / "old.tlog") == mode_of(tmp_path / "new.tlog") == 0o600
    assert (tmp_path / "old.tlog").stat().st_size == 28
    assert mode_of(tmp_path / "plain.tlog") == 0o644


@pytest.mark.slow
def test_hil_signing_run_leaves_private_tlogs_and_a_timestamp_file(tmp_path):
    proc = run("autopilot.launch.hil", "--duration", "0.3", "--signing", "--run-dir", str(tmp_path),
               timeout=120)
    assert proc.returncode == 0, proc.stderr
    tlogs = sorted(tmp_path.glob("*.tlog"))
    assert tlogs and all(mode_of(x) == 0o600 for x in tlogs), [(x, oct(mode_of(x))) for x in tlogs]
    assert mode_of(tmp_path / "signing.key.timestamp") == 0o600
    assert stored(tmp_path / "signing.key") >= max(
        stamp_of(x.get_msgbuf()) for x in tlog_messages(tmp_path / "vehicle.tlog"))


# --- (d) key files checked before they are read --------------------------------------------
def refused_at_once(module: str, prog: str, key: str, *args: str) -> str:
    """The one-line error of a program given this key file; a hang (reading it) fails the test."""
    try:
        proc = run(module, "--signing-key", key, *args, timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{prog} hung on the key file {key}")
    assert proc.returncode == 2
    return one_line_error(proc.stderr, prog)


@pytest.mark.slow
def test_a_fifo_as_key_file_is_refused_at_once(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo, 0o600)
    line = refused_at_once("plant_sim", "auv-sim", str(fifo), "--check")
    assert f"signing key {fifo} is a FIFO, not a regular file" in line


@pytest.mark.slow
def test_dev_zero_and_a_huge_key_file_are_refused_without_reading(tmp_path, monkeypatch):
    line = refused_at_once("autopilot", "auv-autopilot", "/dev/zero", "--wait-timeout", "0.1")
    assert "signing key /dev/zero is a character device, not a regular file" in line
    big = tmp_path / "big"
    with open(big, "wb") as f:
        f.truncate(300 * 2**20)  # sparse: 300 MB that occupy no disk
    os.chmod(big, 0o600)
    line = refused_at_once("plant_sim", "auv-sim", str(big), "--check")
    assert f"signing key {big} is too large (314572800 bytes, at most {MAX_KEY_FILE_BYTES})" in line
    reads: list[int] = []
    real_read = os.read

    def spy(fd, n):
        reads.append(n)
        return real_read(fd, n)

    monkeypatch.setattr(os, "read", spy)
    with pytest.raises(SigningError, match="too large"):
        read_key(big)
    assert reads == []  # refused on fstat, before a byte is read
    good = tmp_path / "good"
    write_key(good)
    read_key(good)
    assert reads and max(reads) <= MAX_KEY_FILE_BYTES + 1  # a good key: read at most the bound


@pytest.mark.slow
def test_a_symlink_to_a_good_key_is_followed_and_checked_on_its_target(tmp_path):
    """Our call: a symlink is fine (ssh follows them too); type, mode and size are checked on
    the target, and the timestamp file is the target's, so two names share one history."""
    target = tmp_path / "real.key"
    key = write_key(target)
    link = tmp_path / "link.key"
    link.symlink_to(target)
    assert read_key(link) == key
    assert timestamp_path(link) == timestamp_path(target) == tmp_path / "real.key.timestamp"
    proc = run("plant_sim", "--signing-key", str(link), "--check", timeout=20)
    assert proc.returncode == 0, proc.stderr
    os.chmod(target, 0o644)
    with pytest.raises(SigningError, match="accessible by others"):
        read_key(link)


# --- issue 21, hole 2: replay after kill -9 ---------------------------------------------------
GCS = (255, 190)


def _signed_arm(key) -> bytes:
    gcs = mavlink2.MAVLink(None, *GCS)
    gcs.signing.secret_key, gcs.signing.sign_outgoing = read_key(key), True
    gcs.signing.timestamp = now_timestamp()
    return mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs)


def _vehicle(key, run_dir, port):
    """A lockstep vehicle listening on `port` (udpin: it answers whoever it last heard)."""
    run_dir.mkdir()
    sim = start("plant_sim", "--connect", f"udpin:127.0.0.1:{port}", "--duration", "1.0",
                "--tlog", str(run_dir / "vehicle.tlog"), "--summary", str(run_dir / "vehicle.json"),
                "--signing-key", str(key))
    err = LineWatcher(sim)
    err.wait_for("vehicle ", timeout=30)
    return sim, err


def _armed_then_killed(tmp_path, key, tries: int = 3) -> bytes:
    """A ground station's signed ARM that vehicle A obeyed, A then killed with -9 before its
    timestamp file covered the ARM (A stores once a second: retried until that holds)."""
    for attempt in range(tries):
        port = free_port()
        sim, _ = _vehicle(key, tmp_path / f"a{attempt}", port)
        try:
            arm = _signed_arm(key)
            report = intrude(tmp_path, port, [arm], listen=0.5)
        finally:
            sim.kill()  # SIGKILL: no exit handler, no last store
            sim.wait(timeout=30)
        assert report["acks"] == [[400, m.MAV_RESULT_ACCEPTED]], report  # A obeyed it
        if stamp_of(arm) > stored(key):
            return arm
    pytest.fail(f"vehicle A stored its timestamp within each of {tries} runs' ARM windows")


@pytest.mark.slow
def test_an_arm_captured_before_a_kill_is_a_replay_after_the_restart(tmp_path):
    key = tmp_path / "signing.key"
    write_key(key)
    arm = _armed_then_killed(tmp_path, key)
    b = tmp_path / "b"
    port = free_port()
    sim, sim_err = _vehicle(key, b, port)
    ap = None
    try:
        attack = [arm] * 5
        report = intrude(tmp_path, port, attack, interval=0.01, listen=0.3)
        ap = start("autopilot", "--connect", f"udpout:127.0.0.1:{port}", "--run-dir", str(b / "ap"),
                   "--duration", "1.0", "--tlog", str(b / "autopilot.tlog"), "--no-recording",
                   "--signing-key", str(key))
        _, ap_err = ap.communicate(timeout=60)
        codes = ap.returncode, sim.wait(timeout=60)
    finally:
        reap(sim, *([ap] if ap is not None else []))
    vehicle = json.loads((b / "vehicle.json").read_text())
    accepted = len(attack) - vehicle["refused"]["replay"]
    print(f"\nreplay after kill -9: sent {report['sent']}, accepted {accepted}, "
          f"exit codes {codes}, acks {report['acks']}")
    assert report["sent"] == len(attack) and report["acks"] == []
    assert accepted == 0 and vehicle["refused"]["replay"] == len(attack)
    assert codes == (0, 0), ap_err + sim_err.rest()  # B then ran normally with its own controller
    assert vehicle["accepted"]["commands"] == 2  # B's own arm and disarm
