"""auv-hil and the two programs beyond the default: ArduPilot-style telemetry, Ctrl-C, a child's death."""

import json
import os
import signal
from pathlib import Path

import pytest

from tests.procs import LineWatcher, free_port, start
from tests.recordings import rrd_row_counts, tlog_messages


def test_realtime_with_attitude_and_local_position_only(tmp_path):
    """A vehicle that sends no ODOMETRY (as ArduPilot): ATTITUDE + LOCAL_POSITION_NED each step."""
    port = free_port()
    sim = start("plant_sim", "--connect", f"udpout:127.0.0.1:{port}", "--mode", "realtime",
                "--telemetry", "ardupilot", "--duration", "5", "--tlog", str(tmp_path / "v.tlog"))
    ap = start("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--duration", "4",
               "--transient", "2.5", "--run-dir", str(tmp_path))
    assert ap.wait(timeout=60) == 0, ap.stderr.read()
    assert sim.wait(timeout=60) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    # Real time with a 1 ms step: the command for a state is applied one step late at most;
    # FL at lambda = 5 still settles to the same order as in lockstep (2.5e-4 m there).
    assert summary["steps"] > 1000
    assert summary["rms_e_y"] < 2e-3 and summary["rms_e_psi"] < 2e-3
    kinds = {m.get_type() for m in tlog_messages(tmp_path / "v.tlog") if m.get_srcComponent() == 1}
    assert "ODOMETRY" not in kinds and {"ATTITUDE", "LOCAL_POSITION_NED"} <= kinds


def children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(c) for c in text.split()]


def start_hil(tmp_path):
    hil = start("autopilot.hil", "--duration", "60", "--progress", "0.5", "--run-dir", str(tmp_path),
                new_session=True)
    err = LineWatcher(hil)
    for _ in range(2):
        err.wait_for("model time", timeout=60)
    return hil, err


def check_recordings(run_dir: Path) -> None:
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["steps"] > 0
    assert rrd_row_counts(run_dir / "autopilot.rrd")["error/y"] == summary["steps"]
    assert any(m.get_type() == "ODOMETRY" for m in tlog_messages(run_dir / "vehicle.tlog"))


def test_ctrl_c_stops_both_and_keeps_recordings(tmp_path):
    hil, err = start_hil(tmp_path)
    os.killpg(hil.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    assert hil.wait(timeout=30) == 130
    err.rest()
    check_recordings(tmp_path)


def test_death_of_the_vehicle_stops_the_autopilot(tmp_path):
    hil, err = start_hil(tmp_path)
    sim_pid = max(children(hil.pid))  # started second
    os.kill(sim_pid, signal.SIGKILL)
    assert hil.wait(timeout=30) != 0
    assert "auv-sim exited with code -9; stopping the other" in err.rest()
    check_recordings(tmp_path)


def test_adaptive_run_records_estimates_truth_gains_and_lyapunov(tmp_path):
    from tests.procs import run

    proc = run("autopilot.hil", "--controller", "fuzzy", "--drift", "0.3", "--drift-time", "1",
               "--duration", "1", "--run-dir", str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    counts = rrd_row_counts(tmp_path / "autopilot.rrd")
    steps = json.loads((tmp_path / "summary.json").read_text())["steps"]
    for name in [f"p_hat/{i}" for i in range(1, 9)] + ["gamma/y", "gamma/psi", "V", "Y/y", "Y/psi",
                                                       "saturated"]:
        assert counts[name] == steps, name
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert all(counts[f"p_true/{i}"] == len(truth["t"]) == 11 for i in range(1, 9))
    # The drifted truth at 1 s differs from the nominal at 0 s: the recording shows the drift.
    assert truth["p_true/1"][0] == pytest.approx(2.187832, abs=1e-6)
    assert abs(truth["p_true/1"][-1] - truth["p_true/1"][0]) > 0.1
