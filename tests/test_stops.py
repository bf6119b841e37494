"""Nothing lost: every kind of stop leaves readable records.

SIGINT (Ctrl-C: the whole process group), SIGTERM (to auv-hil), the death of the peer, and
kill -9: each leaves a tlog that is whole up to its last record (walked record by record
here, and read by pymavlink); the first three also leave a complete .rrd (read back with
rerun's RrdReader, one row per summary step) and a summary, on both sides.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.procs import REPO, LineWatcher, program
from tests.recordings import rrd_row_counts, tlog_messages


def tlog_records(path: Path) -> tuple[int, int]:
    """(whole records, bytes after the last whole one), walking MAVProxy's format:
    8-byte stamp, then one MAVLink frame whose length its header gives."""
    data = path.read_bytes()
    i = records = 0
    while len(data) - i >= 10:
        magic, length = data[i + 8], data[i + 9]
        if magic == 0xFD:
            size = 12 + length + (13 if data[i + 10] & 1 else 0)
        elif magic == 0xFE:
            size = 8 + length
        else:
            raise AssertionError(f"{path}: no record starts at byte {i}")
        if i + 8 + size > len(data):
            break
        i += 8 + size
        records += 1
    return records, len(data) - i


def assert_tlog_whole(path: Path) -> int:
    records, tail = tlog_records(path)
    assert records > 0 and tail == 0, (records, tail)
    assert len(tlog_messages(path)) == records  # pymavlink reads every one of them
    return records


def assert_autopilot_outputs_complete(run_dir: Path) -> dict:
    summary = json.loads((run_dir / "summary.json").read_text())
    counts = rrd_row_counts(run_dir / "autopilot.rrd")
    assert summary["steps"] > 0 and counts["e_y"] == summary["steps"] == counts["alpha_b_cmd"]
    with np.load(run_dir / "autopilot_trace.npz") as tr:
        assert tr["t"].size == summary["steps"]
    return summary


def assert_vehicle_outputs_complete(run_dir: Path, tlog: Path, summary: Path) -> None:
    assert_tlog_whole(tlog)
    v = json.loads(summary.read_text())
    with np.load(run_dir / "vehicle_trace.npz") as tr:
        assert tr["t"].size == v["steps"] + 1 > 1


def start_hil(run_dir: Path) -> tuple[subprocess.Popen, LineWatcher]:
    """auv-hil in a session of its own, so a signal to its group reaches its children, not pytest."""
    proc = subprocess.Popen(program("autopilot.launch.hil", "--mode", "realtime", "--duration", "30",
                                    "--progress", "0.5", "--run-dir", str(run_dir)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
                            start_new_session=True)
    err = LineWatcher(proc)
    err.wait_for("run time", timeout=30)
    err.wait_for("run time", timeout=30)
    return proc, err


@pytest.mark.slow
def test_sigint_to_the_process_group_leaves_everything(tmp_path):
    hil, err = start_hil(tmp_path)
    try:
        os.killpg(hil.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        assert hil.wait(timeout=30) == 130, err.rest()
    finally:
        if hil.poll() is None:
            os.killpg(hil.pid, signal.SIGKILL)
    rest = err.rest()
    assert "auv-sim: stopped by SIGINT" in rest and "auv-autopilot: stopped by SIGINT" in rest, rest
    assert "Traceback" not in rest
    s = assert_autopilot_outputs_complete(tmp_path)
    assert_vehicle_outputs_complete(tmp_path, tmp_path / "vehicle.tlog", tmp_path / "vehicle_summary.json")
    print(f"\nSIGINT: {s['steps']} steps in the rrd and the summary; tlog whole "
          f"({tlog_records(tmp_path / 'vehicle.tlog')[0]} records)")


@pytest.mark.slow
def test_sigterm_to_hil_leaves_everything(tmp_path):
    hil, err = start_hil(tmp_path)
    try:
        hil.send_signal(signal.SIGTERM)
        assert hil.wait(timeout=30) == 130, err.rest()
    finally:
        if hil.poll() is None:
            os.killpg(hil.pid, signal.SIGKILL)
    rest = err.rest()
    assert "auv-hil: stopped by SIGTERM" in rest and "Traceback" not in rest, rest
    s = assert_autopilot_outputs_complete(tmp_path)
    assert_vehicle_outputs_complete(tmp_path, tmp_path / "vehicle.tlog", tmp_path / "vehicle_summary.json")
    print(f"\nSIGTERM: {s['steps']} steps in the rrd and the summary; tlog whole")


def _pair(pair, sim_args: list[str], ap_args: list[str]):
    p = pair(sim_args, ap_args, duration=30.0)
    p.ap_err.wait_for("run time", timeout=30)
    p.ap_err.wait_for("run time", timeout=30)
    return p


@pytest.mark.slow
def test_kill_9_of_the_vehicle_and_the_autopilot_outlives_it(tmp_path, pair):
    """kill -9 of the vehicle: its tlog whole; the peer's death: the autopilot's rrd and summary whole."""
    p = _pair(pair, ["--mode", "realtime"], ["--telemetry-timeout", "1"])
    p.sim.send_signal(signal.SIGKILL)
    p.sim.wait(timeout=10)
    assert p.ap.wait(timeout=30) == 3
    assert "auv-autopilot: error: no telemetry from the vehicle for 1 s" in p.ap_err.rest()
    records = assert_tlog_whole(tmp_path / "vehicle.tlog")
    assert_tlog_whole(tmp_path / "autopilot.tlog")
    s = assert_autopilot_outputs_complete(tmp_path / "ap")
    print(f"\nkill -9 vehicle: its tlog whole ({records} records); autopilot (peer died): {s['steps']} steps "
          f"in rrd and summary")


@pytest.mark.slow
def test_kill_9_of_the_autopilot_and_the_vehicle_outlives_it(tmp_path, pair):
    """kill -9 of the autopilot: its tlog whole; the peer's death: the vehicle's records whole."""
    p = _pair(pair, ["--lockstep-timeout", "1"], [])
    p.ap.send_signal(signal.SIGKILL)
    p.ap.wait(timeout=10)
    assert p.sim.wait(timeout=30) == 3
    assert "auv-sim: error: lockstep: no rudder command for step" in p.sim_err.rest()
    records = assert_tlog_whole(tmp_path / "autopilot.tlog")
    assert_vehicle_outputs_complete(tmp_path, tmp_path / "vehicle.tlog", tmp_path / "vehicle.json")
    v = json.loads((tmp_path / "vehicle.json").read_text())
    print(f"\nkill -9 autopilot: its tlog whole ({records} records); vehicle (peer died): "
          f"{v['steps']} steps, summary and trace whole")


def test_a_torn_tlog_is_read_up_to_its_last_whole_record(tmp_path):
    """What a reader does with a record cut short (a disk that filled, a copy in progress)."""
    from link.wire import messages as m
    from link.wire.codec import PymavlinkCodec
    from link.wire.tlog import TlogWriter

    codec = PymavlinkCodec(1, 1)
    with TlogWriter(tmp_path / "t.tlog") as log:
        for i in range(10):
            log.write(codec.encode(m.StatusText(6, f"record {i}")))
    data = (tmp_path / "t.tlog").read_bytes()
    (tmp_path / "torn.tlog").write_bytes(data[:-5])
    assert tlog_records(tmp_path / "torn.tlog") == (9, len(data) // 10 - 5)
    assert [x.text for x in tlog_messages(tmp_path / "torn.tlog")] == [f"record {i}" for i in range(9)]
