"""A flood of unsigned HEARTBEATs at the vehicle during a signed real-time run (issue 9, item 7).

The vehicle reads its controller's datagrams first (a socket of their own, connected to the
controller: link.wire.transport) and parses at most a budget of the others each poll
(link.wire.endpoint); the rest are dropped unparsed and counted. What holds, whatever the
machine's speed: the run completes, no false failsafe, the flood shows as dropped.

Also the flooder, as its own process:

    python -m tests.test_flood PORT RATE SECONDS      # RATE datagrams/s for SECONDS, to 127.0.0.1:PORT
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

import link  # noqa: F401  (MAVLINK20 before pymavlink)
from link.wire.signing import write_key
from tests.procs import REPO

FLOOD_RATE = 100_000  # datagrams/s


def heartbeat_frames(system: int = 1, component: int = 191) -> list[bytes]:
    """256 unsigned HEARTBEATs (every sequence number) with the controller's ids."""
    mav = mavlink2.MAVLink(None, system, component)
    out = []
    for seq in range(256):
        mav.seq = seq
        out.append(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(mav))
    return out


def start_flood(port: int, rate: int, seconds: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tests.test_flood", str(port), str(rate), str(seconds)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)


def flood_report(proc: subprocess.Popen, timeout: float = 60.0) -> dict:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err
    return json.loads(out)


def flood_main(port: int, rate: int, seconds: float) -> int:
    """Send `rate` datagrams/s in bursts of a millisecond's worth, for `seconds` of wall time."""
    frames = heartbeat_frames()
    target = ("127.0.0.1", port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    sendto = sock.sendto
    sent = refused = 0
    start = time.monotonic()
    end = start + seconds
    burst = max(rate // 1000, 1)
    i = 0
    while (now := time.monotonic()) < end:
        behind = int((now - start) * rate) - sent - refused
        for _ in range(min(behind, 4 * burst)):
            try:
                sendto(frames[i & 0xFF], target)
                sent += 1
            except (BlockingIOError, ConnectionRefusedError):
                refused += 1
            i += 1
        if behind < burst:
            time.sleep(0.0005)  # the flooder's own pacing, not a test's wait
    wall = time.monotonic() - start
    print(json.dumps({"sent": sent, "refused": refused, "seconds": round(wall, 3),
                      "rate": round(sent / wall) if wall else 0}))
    return 0


def signed_pair(tmp_path, pair, duration: float, name: str = ""):
    key = tmp_path / f"{name or 'signing'}.key"
    write_key(key)
    return pair(["--mode", "realtime", "--dt", "0.01", "--signing-key", str(key)],
                ["--dt", "0.01", "--signing-key", str(key)], duration=duration, name=name)


@pytest.mark.slow
def test_signed_realtime_run_under_a_heartbeat_flood_completes_without_false_failsafe(tmp_path, pair):
    p = signed_pair(tmp_path, pair, duration=5.0)
    vport = p.vehicle_port()
    p.ap_err.wait_for("run time 1.", timeout=60)
    flood = start_flood(vport, FLOOD_RATE, 3.0)
    report = flood_report(flood)
    p.wait_ok(timeout=120)
    vehicle = p.vehicle_summary()
    summary = p.summary()
    dropped = vehicle["link"]["rejected"]["flood"]
    print(f"\nflood: {report['sent']} HEARTBEATs in {report['seconds']} s ({report['rate']}/s) at the "
          "vehicle; "
          f"parsed and refused unsigned {vehicle['refused']['unsigned']}, dropped unparsed {dropped}; "
          f"failsafes {vehicle['failsafes']}; controller {summary['steps']} steps, "
          f"p99 step {summary['link']['p99_step_ms']} ms, RMS e_y {summary['e_y']['steady']['rms']:.4g} m")
    assert report["sent"] > 0
    assert vehicle["failsafes"] == 0, vehicle["failsafe_latency_s"]  # no false failsafe
    assert summary["t_end_s"] > 5.0 - 0.025 and vehicle["armed"] is False  # the run completed, disarmed
    assert vehicle["accepted"]["commands"] == 2  # the controller's arm and disarm, nothing of the flood
    # The flood reached the vehicle and was counted: parsed (and refused unsigned) within the
    # budget, the rest dropped unparsed; what the kernel dropped for a full buffer is neither.
    assert vehicle["refused"]["unsigned"] > 0 and dropped > 0
    assert vehicle["refused"]["unsigned"] + dropped <= report["sent"]
    assert summary["link"]["rejected"]["unsigned"] == 0  # the controller's side heard only the vehicle


def test_the_controllers_datagrams_are_read_before_a_queue_of_junk():
    """The udpout transport reads its target's datagrams first, however much else waits."""
    from link.wire.endpoint import MAX_OTHERS_PER_POLL, Endpoint
    from link.wire.messages import Heartbeat
    from tests.procs import free_port

    port = free_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as controller, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as junk:
        controller.bind(("127.0.0.1", port))
        with Endpoint(f"udpout:127.0.0.1:{port}", 1, 1) as ep:
            vport = ep.raw.local_address[1]
            frames = heartbeat_frames(9, 9)
            for i in range(2000):
                junk.sendto(frames[i & 0xFF], ("127.0.0.1", vport))
            good = mavlink2.MAVLink(None, 1, 191)
            controller.sendto(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(good),
                              ("127.0.0.1", vport))
            assert ep.wait(5.0)
            got = ep.poll()  # one poll: the controller's heartbeat, though 2000 datagrams came before it
            assert next((rx.system, rx.component) for rx in got if isinstance(rx.msg, Heartbeat)) == (1, 191)
            s = ep.stats
            assert s["received"] == 1 + MAX_OTHERS_PER_POLL  # the controller's, and the budget of the others
            assert s["rejected"]["flood"] > 0


if __name__ == "__main__":
    sys.exit(flood_main(int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])))
