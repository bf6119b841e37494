"""Issue 9's smaller holes: the udpout bind, ATTITUDE's yaw range, the vehicle's text on the
operator's terminal, and sequence tracking over frames the codec does not decode."""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun_cli
from pymavlink.dialects.v20 import common as mavlink2
from rerun.chunk import RrdReader

from autopilot.control.core import AutopilotCore, measurement_from_ned
from autopilot.controllers.base import Measurement
from link.program.clock import SimClock
from link.wire import messages as m
from link.wire import sanity
from link.wire.endpoint import Endpoint
from link.wire.transport import open_transport
from plant_sim.firmware.publisher import Publisher
from plant_sim.model.plant import PlantState
from tests.harness import intrude
from tests.procs import free_port
from tests.recordings import rrd_series

# --- (a) udpout binds the interface that routes to the target, not every interface ---------

def test_udpout_to_loopback_binds_loopback_only():
    t = open_transport(f"udpout:127.0.0.1:{free_port()}")
    try:
        assert t.local_address[0] == "127.0.0.1"  # was 0.0.0.0: every interface
    finally:
        t.close()


def _outside_address() -> str | None:
    """A local address not on loopback (the interface that routes off the machine), if any."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("192.0.2.1", 9))  # TEST-NET-1: routed, never sent to (connect sends nothing)
        except OSError:
            return None
        addr = probe.getsockname()[0]
    return None if addr.startswith("127.") else addr


def test_udpout_to_loopback_is_not_reachable_from_another_interface():
    outside = _outside_address()
    if outside is None:
        pytest.skip("no non-loopback interface on this machine")
    t = open_transport(f"udpout:127.0.0.1:{free_port()}")
    try:
        port = t.local_address[1]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
            attacker.sendto(b"\xfd junk", (outside, port))
            attacker.sendto(b"\xfd junk", ("127.0.0.1", port))
        # Loopback delivers synchronously: the second datagram is there once sendto returns.
        assert t.recv() == b"\xfd junk" and t.last_addr[0] == "127.0.0.1"
        assert t.recv() is None  # the one sent to the outside address never reached us
    finally:
        t.close()


# --- (b) ATTITUDE's yaw goes out in (-pi, pi]; the autopilot unwraps it -------------------

class _Capture:
    def __init__(self) -> None:
        self.sent: list[m.Message] = []

    def send(self, msg: m.Message) -> None:
        self.sent.append(msg)


def _state(t: float, psi: float) -> PlantState:
    return PlantState(t=t, x_n=t, y_e=0.0, psi=psi, u_g=1.0, v_g=0.0, r=0.5, v=0.0, vdot=0.0, rdot=0.0,
                      ydd=0.0, alpha_s=0.0, alpha_b=0.0, vc_n=0.0, vc_e=0.0)


TURNS = [0.05 * k for k in range(400)]  # 0 .. 20 rad: over three turns


def test_attitude_yaw_is_sent_in_minus_pi_pi_and_every_sample_passes_the_sanity_bound():
    link = _Capture()
    pub = Publisher(link, telemetry="ardupilot", depth=5.0, datum=(0.0, 0.0, 0.0), secondary_every=10,
                    full_scale=1.0)
    for k, psi in enumerate(TURNS):
        pub.step(_state(0.01 * k, psi), k)
    yaws = [x.yaw for x in link.sent if isinstance(x, m.Attitude)]
    assert len(yaws) == len(TURNS)
    assert all(-math.pi < y <= math.pi for y in yaws)  # was the unwrapped heading, up to 20 rad
    for y, psi in zip(yaws, TURNS, strict=True):
        assert math.isclose(math.cos(y), math.cos(psi), abs_tol=1e-12)
        assert math.isclose(math.sin(y), math.sin(psi), abs_tol=1e-12)
    assert all(sanity.attitude_problem(x) is None for x in link.sent if isinstance(x, m.Attitude))


class _Echo:
    """A controller that records the heading it was given."""

    def __init__(self) -> None:
        self.psi: list[float] = []

    def update(self, meas: Measurement, ref: object, dt: float) -> tuple[float, float]:
        self.psi.append(meas.psi)
        return 0.0, 0.0


def test_autopilot_unwraps_attitude_yaw_so_the_controller_sees_the_continuous_heading():
    ctrl = _Echo()
    core = AutopilotCore(ctrl, lambda t: type("R", (), {"y_d": 0.0, "psi_d": 0.0})(), 0.01)
    for k, psi in enumerate(TURNS):
        wire = math.atan2(math.sin(psi), math.cos(psi))  # what an ArduPilot-style vehicle sends
        att = m.Attitude(0.01 * k, 0.0, 0.0, wire, 0.0, 0.0, 0.5)
        pos = m.LocalPositionNed(0.01 * k, 0.0, 0.0, 5.0, 1.0, 0.0, 0.0)
        core.step(measurement_from_ned(att, pos))
        if k == 200:
            core.resync()  # a gap: the heading stays continuous over it
    assert ctrl.psi == pytest.approx(TURNS, abs=1e-9)
    assert core.trace()["psi"] == pytest.approx(TURNS, abs=1e-9)


# --- (c) the vehicle's STATUSTEXT reaches the terminal as printable text only ---------------

@pytest.mark.slow
def test_vehicle_statustext_control_characters_are_escaped_on_the_terminal(tmp_path, pair):
    p = pair(["--mode", "realtime", "--dt", "0.01"], ["--dt", "0.01"], duration=2.0)
    p.ap_err.wait_for("run time", timeout=30)
    spoof = mavlink2.MAVLink(None, 1, 1)  # the vehicle's ids (unsigned run: the autopilot takes it)
    evil = "ok\x1b[2J\x1b]0;pwned\x07\rgone"
    frames = [mavlink2.MAVLink_statustext_message(6, evil.encode(), 0, 0).pack(spoof)]
    intrude(tmp_path, p.port, frames * 3, interval=0.01, listen=0.05)
    p.wait_ok()
    err = p.ap_err.rest()
    said = [ln for ln in err.splitlines() if "vehicle says: ok" in ln]
    assert said, err
    assert all(ch.isprintable() for ln in said for ch in ln), said
    assert "ok\\x1b[2J\\x1b]0;pwned\\x07\\rgone" in said[0]
    assert "\x1b" not in err and "\x07" not in err


# --- (d) every well-formed frame advances its sender's sequence tracking --------------------

@pytest.mark.slow
def test_frames_not_decoded_still_advance_the_senders_sequence(tmp_path):
    port = free_port()
    with Endpoint(f"udpin:127.0.0.1:{port}", 1, 1) as ep:
        gcs = mavlink2.MAVLink(None, 255, 190)  # heartbeats, and messages we do not decode
        frames = []
        for i in range(60):
            if i % 3 == 0:
                msg = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
            elif i % 3 == 1:
                msg = mavlink2.MAVLink_scaled_pressure_message(i, 1013.0, 0.0, 2000)
            else:
                msg = mavlink2.MAVLink_named_value_float_message(i, b"x", 0.0)
            frames.append(msg.pack(gcs))
            gcs.seq = (gcs.seq + 1) & 0xFF  # pack() does not count; MAVLink.send() would
        report = intrude(tmp_path, port, frames, interval=0.0, listen=0.0)
        assert report["sent"] == 60
        got = ep.receive(1.0)
        while len(got) < 20:
            more = ep.receive(1.0)
            assert more, ep.stats
            got += more
        s = ep.stats
    assert s["received"] == 20 and s["unknown"] == 40
    assert s["lost"] == 0, s  # was 40: two of three sequence numbers "skipped"


# --- item 10: what a killed autopilot leaves is readable by rerun ---------------------------

RERUN_BIN = Path(rerun_cli.__file__).with_name("rerun")


@pytest.mark.slow
@pytest.mark.skipif(not RERUN_BIN.exists(), reason="rerun CLI binary not installed")
def test_kill_9_leaves_complete_rrd_segments_that_rerun_verifies_and_reads(tmp_path, pair):
    p = pair(["--mode", "realtime", "--dt", "0.01"], ["--dt", "0.01"], duration=60.0)
    p.ap_err.wait_for("run time 6.", timeout=60)  # six seconds of run: several 2 s segments finished
    p.ap.send_signal(signal.SIGKILL)
    p.ap.wait(timeout=10)
    p.sim.kill()
    segments = sorted((p.ap_dir / "autopilot.segments").glob("*.rrd"))
    assert len(segments) >= 3, segments
    done = segments[:-1]  # the newest was being written when the process died
    proc = subprocess.run([str(RERUN_BIN), "rrd", "verify", *map(str, done)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    e_y = []
    static = set()
    for path in done:
        for chunk in RrdReader(path).stream():
            name = str(chunk.entity_path).lstrip("/")
            if chunk.is_static:
                static.add(name)
            elif name == "e_y":
                e_y += chunk.to_record_batch().column("model_time").cast(pa.int64()).to_pylist()
    t = np.sort(np.array(e_y)) * 1e-9
    # From the run's start, no step missing, to within a segment (2 s wall) and a bit of the kill.
    assert t[0] == 0.0 and t[-1] > 6.0 - 2.0 - 1.0, t[-5:]
    # (a real-time step may be skipped on a busy machine; no stretch is missing between segments)
    assert np.diff(t).max() < 0.1, "a gap in the completed segments"
    assert {"e_y", "y_d"} <= static  # each segment carries the series' styles
    # The main file has no footer (rerun cannot write one from a killed process); the
    # verifier says so, and rerun's reader still streams what it holds.
    main = p.ap_dir / "autopilot.rrd"
    assert subprocess.run([str(RERUN_BIN), "rrd", "verify", str(main)], capture_output=True,
                          timeout=120).returncode != 0
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer")
        assert sum(c.num_rows for c in RrdReader(main).stream() if str(c.entity_path) == "/e_y") > 0


def _threads() -> int:
    """Threads of this process, rerun's native ones included (threading sees only Python's)."""
    return len(list(Path("/proc/self/task").iterdir()))


def test_segments_rotate_without_growing_threads_and_hold_every_sample_once(tmp_path):
    """60 rotations of the crash segments: the threads do not grow with them (a stream a
    segment left two rerun threads behind each), and the finished segments hold the samples
    sent into them, each once, with none missing between them."""
    from autopilot.recording.rerun_stream import Telemetry

    clock = SimClock()
    with Telemetry(tmp_path / "r.rrd", clock=clock, segment_s=0.5, batch_size=20) as tel:
        for k in range(3000):
            clock.advance(0.01)
            tel.scalars(0.01 * k, {"e_y": float(k)})
            if k % 25 == 0:
                tel.settle()  # each rotation done before the next is due
            if k == 300:
                before = _threads()
        tel.settle()
        assert _threads() <= before + 1, (before, _threads())
        files = sorted((tmp_path / "r.segments").glob("*.rrd"))
        assert len(files) >= 55, len(files)
        values = np.concatenate([rrd_series(f, "e_y")[1] for f in files[:-1]])  # the newest: open
    np.testing.assert_array_equal(values, np.arange(len(values), dtype=float))
    assert len(values) > 2500


def test_clean_close_leaves_no_segments(tmp_path):
    from autopilot.recording.rerun_stream import Telemetry

    clock = SimClock()
    with Telemetry(tmp_path / "r.rrd", clock=clock, segment_s=1.0) as tel:
        for k in range(500):
            clock.advance(0.01)
            tel.scalars(0.01 * k, {"e_y": float(k)})
        tel.settle()  # segments rotate on a thread of their own
        assert len(list((tmp_path / "r.segments").glob("*.rrd"))) >= 5
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.rrd"]


@pytest.mark.parametrize("when", ["at the start", "at a rotation"])
def test_segments_that_cannot_be_written_stop_and_the_main_file_goes_on(tmp_path, caplog, when):
    """A crash copy that cannot be written (here: a file where its directory goes) is said once
    and stops; the main recording keeps every sample and closes complete."""
    from autopilot.recording.rerun_stream import Telemetry

    blocker = tmp_path / "r.segments"
    if when == "at the start":
        blocker.write_text("not a directory")
    clock = SimClock()
    with Telemetry(tmp_path / "r.rrd", clock=clock, segment_s=0.5, batch_size=20) as tel:
        for k in range(300):
            clock.advance(0.01)
            tel.scalars(0.01 * k, {"e_y": float(k)})
            if k == 20 and when == "at a rotation":
                tel.settle()
                blocker.rename(tmp_path / "moved")  # the open segment's file moves with it
                blocker.write_text("not a directory")
            if k % 25 == 0:
                tel.settle()
    stopped = [r for r in caplog.records if "crash segments stopped" in r.getMessage()]
    assert len(stopped) == 1 and "r.segments" in stopped[0].getMessage()
    _, v = rrd_series(tmp_path / "r.rrd", "e_y")
    np.testing.assert_array_equal(v, np.arange(300, dtype=float))
    assert blocker.read_text() == "not a directory"  # left as it was
