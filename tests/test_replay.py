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

import os

import numpy as np
import pytest

from tests.procs import one_line_error, run
from tests.recordings import rrd_series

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
    frames = [mavlink2.MAVLink_heartbeat_message(12, 3, 81, 19, 3, 3).pack(mav)]
    truth = []
    for k in range(50):
        ms, y, yaw = 1000 + 100 * k, 0.1 * k, 0.02 * k
        frames.append(mavlink2.MAVLink_attitude_message(ms, 0, 0, yaw, 0, 0, 0.2).pack(mav))
        frames.append(mavlink2.MAVLink_local_position_ned_message(ms, 2.0 * k, y, 5.0, 1, 0, 0).pack(mav))
        truth.append((y, yaw))
    with open(path, "wb") as f:
        for i, frame in enumerate(frames):
            f.write((1_700_000_000_000_000 + 1000 * i).to_bytes(8, "big") + frame)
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
