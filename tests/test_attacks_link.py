"""Issue 21, holes 4 (the vehicle's side), 7 and 8: attacks on the link itself, end to end.

Two OS processes (auv-sim real time at 100 Hz, auv-autopilot) and an attacker that is a third
process (tests/intruder.py), its frames built with pymavlink, nothing of the project's codec:

- 4: SET_MESSAGE_INTERVAL on the controller's link from anyone but the controller would stop
  the state the autopilot steers by: DENIED and counted, the run goes on;
- 7: one of a side's own signed frames sent back to it is refused (its own ids), and a signed
  frame recorded earlier, of a stream new to the receiver, is accepted but makes no peer;
- 8: a spoofed HEARTBEAT earns nothing from the autopilot; PARAM_REQUEST_LIST floods are
  paced (bytes out against bytes in); 16 ports cannot evict a live 1 Hz ground station.
Every wait has a deadline; none sleeps on the clock.
"""

from __future__ import annotations

import select
import socket
import struct
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from link.wire.signing import now_timestamp, write_key
from plant_sim.firmware.param_protocol import PARAM_BURST, PARAM_RATE_HZ
from tests.harness import intrude, states_answered

RT = ["--mode", "realtime", "--dt", "0.01"]
AP = ["--dt", "0.01", "--transient", "2"]
MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, MAV_STATE_ACTIVE = 6, 8, 4
SET_MESSAGE_INTERVAL, MAV_RESULT_DENIED = 511, 2
ODOMETRY, ATTITUDE, PARAM_VALUE = 331, 30, 22


def _heartbeat(mav: mavlink2.MAVLink) -> bytes:
    return mavlink2.MAVLink_heartbeat_message(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE,
                                              3).pack(mav)


def tlog_frames(path: Path) -> list[tuple[int, bytes]]:
    """(wall us, raw frame) of every MAVLink 2 record of a tlog (MAVProxy's format), signature
    included: the bytes a side put on the wire."""
    data = path.read_bytes()
    out, i = [], 0
    while i + 8 + 12 <= len(data) and len(out) < 10_000_000:
        stamp = struct.unpack_from(">Q", data, i)[0]
        frame_at = i + 8
        if data[frame_at] != 0xFD:
            break  # this project writes only MAVLink 2
        size = 12 + data[frame_at + 1] + (13 if data[frame_at + 2] & 1 else 0)
        out.append((stamp, data[frame_at:frame_at + size]))
        i = frame_at + size
    return out


def _from(frame: bytes, ids: tuple[int, int], msg_id: int | None = None) -> bool:
    return (frame[5], frame[6]) == ids and (msg_id is None or int.from_bytes(frame[7:10], "little") == msg_id)


# --- 4: the controller's rates are the controller's --------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("vehicle_listens", [False, True], ids=["autopilot listens", "vehicle listens"])
def test_a_rate_change_on_the_controllers_link_from_anyone_else_is_denied(tmp_path, pair, vehicle_listens):
    p = pair(RT, AP, duration=3.0, vehicle_listens=vehicle_listens)
    vport = p.port if vehicle_listens else p.vehicle_port()
    p.ap_err.wait_for("run time 0.5", timeout=30)
    gcs, other = mavlink2.MAVLink(None, 255, 190), mavlink2.MAVLink(None, 77, 1)
    asks = [(gcs, ODOMETRY, -1), (other, ODOMETRY, 1e6), (gcs, ATTITUDE, -1), (other, ODOMETRY, 0)]
    frames = [mavlink2.MAVLink_command_long_message(1, 1, SET_MESSAGE_INTERVAL, 0, msg, us, 0, 0, 0, 0, 0)
              .pack(mav) for mav, msg, us in asks]
    report = intrude(tmp_path, vport, frames, interval=0.05, listen=0.3)
    p.wait_ok()
    vehicle, s = p.vehicle_summary(), p.summary()
    acks = [f for _, f in tlog_frames(tmp_path / "vehicle.tlog") if _from(f, (1, 1), 77)]  # COMMAND_ACK
    denied = sum(1 for f in acks if f[1] >= 3 and int.from_bytes(f[10:12], "little") == SET_MESSAGE_INTERVAL
                 and f[12] == MAV_RESULT_DENIED)  # f[1]: the payload's length (MAVLink 2 trims zeros)
    refused = vehicle["refused"].get("interval_not_controller", 0)
    print(f"\nrate changes on the controller's link: {report['sent']} sent, {refused} refused, "
          f"{report['sent'] - refused} accepted, {denied} DENIED acks; states answered "
          f"{states_answered(s)} of 300; autopilot exit 0, 1 run of 1 completed")
    assert report["sent"] == 4 and refused == 4 and denied == 4
    assert vehicle["sys_status"]["errors_count"][1] == 4  # slot 2: commands from others
    assert states_answered(s) == 300  # not one ODOMETRY stopped
    assert s["t_end_s"] > 2.95 and s["e_y"]["steady"]["rms"] < 0.03, s


# --- 7: reflection ------------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("side", ["autopilot", "vehicle"])
def test_a_sides_own_signed_frame_sent_back_is_refused(tmp_path, pair, side):
    key = tmp_path / "signing.key"
    write_key(key)
    p = pair([*RT, "--signing-key", str(key)], [*AP, "--signing-key", str(key)], duration=3.0,
             vehicle_listens=side == "vehicle")
    p.ap_err.wait_for("run time 0.5", timeout=30)
    own = (1, 191) if side == "autopilot" else (1, 1)
    tlog = tmp_path / ("autopilot.tlog" if side == "autopilot" else "vehicle.tlog")
    deadline = time.monotonic() + 30
    captured: list[bytes] = []
    while not captured:  # its newest signed frame on disk (each side writes its tlog at every wait)
        assert time.monotonic() < deadline
        captured = [f for _, f in tlog_frames(tlog) if _from(f, own) and f[2] & 1]
    report = intrude(tmp_path, p.port, [captured[-1]], listen=2.0)
    p.wait_ok()
    summary = p.summary()["link"] if side == "autopilot" else p.vehicle_summary()["link"]
    got = sum(report["received"].values())
    print(f"\nreflected signed frame to the {side}: 1 sent, {summary['rejected'].get('own_id', 0)} refused "
          f"(own ids), {1 - summary['rejected'].get('own_id', 0)} accepted; {got} frames "
          f"({report['bytes_in']} bytes) back to the reflector in 2 s; 1 run of 1 completed")
    assert summary["rejected"].get("own_id", 0) == 1
    assert got == 0 and report["bytes_in"] == 0, report


@pytest.mark.slow
def test_a_recorded_signed_frame_of_a_new_stream_makes_no_peer(tmp_path, pair):
    """Signed with the key but 0.5 s old when it arrives (a capture, say, of a ground station's
    frame to another port): the signing rules take it (a new stream, under a minute old), but
    the link has accepted newer frames since (the autopilot's), so its sender is not answered."""
    key = tmp_path / "signing.key"
    secret = write_key(key)
    p = pair([*RT, "--signing-key", str(key)], [*AP, "--signing-key", str(key)], duration=3.0,
             vehicle_listens=True)
    p.ap_err.wait_for("run time 0.5", timeout=30)
    gcs = mavlink2.MAVLink(None, 255, 190)
    gcs.signing.secret_key, gcs.signing.sign_outgoing = secret, True
    gcs.signing.timestamp = now_timestamp()
    recorded = _heartbeat(gcs)
    p.ap_err.wait_for("run time 1.0", timeout=30)  # the autopilot has signed 100 frames a second since
    report = intrude(tmp_path, p.port, [recorded], listen=1.0)
    p.wait_ok()
    link = p.vehicle_summary()["link"]
    got = sum(report["received"].values())
    rejected = sum(link["rejected"].get(k, 0) for k in ("unsigned", "bad_signature", "replay", "own_id"))
    peer_refused = link["rejected"].get("peer_refused", 0)
    print(f"\nrecorded signed frame, new stream: 1 sent, accepted by signing ({rejected} refused), "
          f"{peer_refused} peer refused; {got} frames ({report['bytes_in']} bytes) back in 1 s")
    assert rejected == 0 and peer_refused == 1
    assert got == 0 and report["bytes_in"] == 0, report


# --- 8: reflection, amplification, eviction --------------------------------------------------
@pytest.mark.slow
def test_a_spoofed_heartbeat_gets_nothing_from_the_autopilot(tmp_path, pair):
    p = pair(RT, AP, duration=3.0)
    p.ap_err.wait_for("run time 0.5", timeout=30)
    # a ground station's ids, then another vehicle's, from the victim's address (its own, here;
    # on a network the source can be forged). The vehicle's own ids from elsewhere are kept out
    # too (test_attacks_autopilot: the pinned vehicle), but a disarmed heartbeat with them is
    # believed by the supervisor, which would end this run.
    other_vehicle = mavlink2.MAVLink_heartbeat_message(12, 0, 0, 0, MAV_STATE_ACTIVE, 3).pack(  # submarine
        mavlink2.MAVLink(None, 2, 1))
    frames = [_heartbeat(mavlink2.MAVLink(None, 255, 190)), other_vehicle]
    report = intrude(tmp_path, p.port, frames, interval=0.1, listen=1.0)
    p.wait_ok()
    s = p.summary()
    got = sum(report["received"].values())
    print(f"\nspoofed heartbeats to the autopilot: {report['sent']} sent ({sum(map(len, frames))} bytes), "
          f"{got} frames ({report['bytes_in']} bytes) back in 1.1 s; peers refused "
          f"{s['link']['rejected'].get('peer_refused', 0)}; 1 run of 1 completed")
    assert report["sent"] == 2 and got == 0 and report["bytes_in"] == 0, report
    assert s["link"]["rejected"].get("peer_refused", 0) == 2
    assert states_answered(s) == 300 and s["e_y"]["steady"]["rms"] < 0.03, s


@pytest.mark.slow
def test_a_flood_of_param_requests_is_paced(tmp_path, pair):
    """100 PARAM_REQUEST_LIST in 1 s to the vehicle's port: the replies, which go to the
    vehicle's peer (the autopilot), are bounded by the bucket, and the list is still whole."""
    p = pair(RT, AP, duration=3.0)
    vport = p.vehicle_port()
    p.ap_err.wait_for("run time 0.5", timeout=30)
    mav = mavlink2.MAVLink(None, 77, 1)
    frames = [mavlink2.MAVLink_param_request_list_message(1, 1).pack(mav) for _ in range(100)]
    report = intrude(tmp_path, vport, frames, interval=0.01, listen=0.0)
    p.wait_ok()
    values = [(t, f) for t, f in tlog_frames(tmp_path / "vehicle.tlog") if _from(f, (1, 1), PARAM_VALUE)]
    bytes_in, bytes_out = sum(map(len, frames)), sum(len(f) for _, f in values)
    count = int.from_bytes(values[0][1][14:16], "little")  # param_count
    indices = {int.from_bytes(f[16:18], "little") for _, f in values}
    span = (values[-1][0] - values[0][0]) * 1e-6
    print(f"\nPARAM_REQUEST_LIST flood: {report['sent']} sent ({bytes_in} bytes), {len(values)} PARAM_VALUE "
          f"({bytes_out} bytes) over {span:.2f} s: {bytes_out / bytes_in:.2f} bytes out per byte in "
          f"(unpaced: {count} replies a request, {count * len(values[0][1]) / len(frames[0]):.0f}x); "
          f"crashes 0, 1 run of 1 completed")
    assert report["sent"] == 100 and indices == set(range(count))  # the whole list, every index
    assert len(values) <= PARAM_BURST + PARAM_RATE_HZ * span + 1
    assert bytes_out < 2 * bytes_in  # against 30x unpaced
    assert p.summary()["t_end_s"] > 2.95


@pytest.mark.slow
def test_ports_cannot_evict_a_live_ground_station(tmp_path, pair):
    """A ground station heard once a second keeps its place among the vehicle's udpin peers
    while 16 ports send 1000 heartbeats: it gets the telemetry throughout."""
    p = pair(RT, AP, duration=6.0, vehicle_listens=True)
    p.ap_err.wait_for("run time 0.5", timeout=30)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setblocking(False)
    beat = _heartbeat(mavlink2.MAVLink(None, 255, 190))
    arrivals: list[float] = []
    stop, heard = threading.Event(), threading.Event()

    def ground_station() -> None:  # 1 Hz heartbeats, every datagram back timed
        next_beat = time.monotonic()
        for _ in range(1_000_000):
            if stop.is_set():
                return
            now = time.monotonic()
            if now >= next_beat:
                gcs.sendto(beat, ("127.0.0.1", p.port))
                next_beat = now + 1.0
            if select.select([gcs], [], [], min(0.05, max(0.0, next_beat - now)))[0]:
                while True:
                    try:
                        gcs.recvfrom(65535)
                    except BlockingIOError:
                        break
                    arrivals.append(time.monotonic())
                    heard.set()

    thread = threading.Thread(target=ground_station, daemon=True)
    thread.start()
    try:
        assert heard.wait(timeout=10)  # it has its place before the flood starts
        mav = mavlink2.MAVLink(None, 250, 190)
        start = time.monotonic()
        report = intrude(tmp_path, p.port, [_heartbeat(mav) for _ in range(1000)], interval=0.002,
                         listen=0.0, ports=16)
        end = time.monotonic()
    finally:
        stop.set()
        thread.join(5)
        gcs.close()
    p.wait_ok()
    during = [t for t in arrivals if start <= t <= end]
    gaps = [b - a for a, b in zip([start, *during], [*during, end], strict=True)]
    peers_refused = p.vehicle_summary()["link"]["rejected"].get("peer_refused", 0)
    print(f"\n16-port eviction: {report['sent']} heartbeats from 16 ports over {end - start:.2f} s; "
          f"the 1 Hz ground station got {len(during)} datagrams meanwhile, longest gap {max(gaps):.3f} s; "
          f"the ports got {report['bytes_in']} bytes, peers refused {peers_refused}; 1 run of 1 completed")
    assert report["sent"] == 1000
    # 100 Hz telemetry throughout (slack for a loaded machine): never pushed out for the rest of
    # the second between two of its heartbeats
    assert max(gaps) < 0.5
    assert peers_refused > 0  # the places were full: the ports beyond them got nothing


# --- the same rules in process, exact --------------------------------------------------------
def test_param_reads_are_paced_by_the_bucket():
    """The whole list at once; then a request every 10 ms for 2 s gets 20 replies a second."""
    from link.wire import messages as m
    from plant_sim.firmware.param_protocol import Param, ParamServer

    params = [Param(f"P{i}", m.MAV_PARAM_TYPE_REAL32, 0.0, 1.0, lambda: 0.5, lambda v: None)
              for i in range(7)]
    server = ParamServer(params, bytewise=False, say=lambda severity, text: None)
    sent: list[tuple[float, int]] = []
    now = 0.0
    reply = lambda msg: sent.append((now, msg.index))  # noqa: E731
    server.handle(m.ParamRequestList(1, 1), reply, now)
    assert [i for _, i in sent] == list(range(7))  # at once: the list is shorter than the burst
    for k in range(1, 201):
        now = k * 0.01
        server.handle(m.ParamRequestList(1, 1), reply, now)
        server.pump(now)
    after = len(sent) - 7
    # 13 tokens left from the burst, then 20 a second for 2 s (to the float's rounding)
    assert PARAM_BURST - 7 + PARAM_RATE_HZ * 2.0 - 1 <= after <= PARAM_BURST - 7 + PARAM_RATE_HZ * 2.0
    assert server.waiting <= 7  # each parameter waits at most once


def test_own_ids_are_refused_and_only_fresh_signed_frames_make_peers():
    from link.program.clock import SimClock
    from link.wire import messages as m
    from link.wire.codec import PymavlinkCodec
    from link.wire.signing import SigningConfig

    key = bytes(range(32))
    clock = SimClock()
    me = PymavlinkCodec(1, 191, SigningConfig(key), clock)
    other = PymavlinkCodec(1, 1, SigningConfig(key), clock)
    mine = me.encode(m.Heartbeat(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID))
    assert me.decode(mine, True) == [] and me.stats.own_id == 1 and not me.accepted
    third = PymavlinkCodec(255, 190, SigningConfig(key), clock)
    recorded = third.encode(m.Heartbeat(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID))
    clock.advance(0.001)
    assert me.decode(other.encode(m.Heartbeat(m.MAV_TYPE_SUBMARINE, 0)), True) and me.accepted_fresh
    assert me.decode(recorded, True) and me.accepted and not me.accepted_fresh  # taken, but makes no peer
    clock.advance(0.001)
    assert me.decode(third.encode(m.Heartbeat(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID)), True)
    assert me.accepted_fresh
