"""The pieces the throughput issue added, each with a known answer: the bounded busy wait, the
real-time priority and its refusal, the vehicle's step timing, the tlog written once per wait,
and the recording's send queue (at most one send a call, nothing lost)."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot.recording.rerun_stream import Telemetry
from link.program.clock import SimClock
from link.wire import messages as m
from link.wire.endpoint import BUSY_WAIT_MAX_LOOKS, Endpoint, WaitConfig
from plant_sim.firmware.timing import StepTiming
from tests.procs import free_port
from tests.recordings import tlog_messages
from tests.test_telemetry import read_temporal, scalar_values


def test_a_busy_wait_ends_on_a_clock_that_does_not_move():
    """A SimClock never reaches the busy wait's end: the look count bounds it instead."""
    clock = SimClock()
    with Endpoint(f"udpin:127.0.0.1:{free_port()}", 1, 1, clock=clock, wait=WaitConfig(busy_wait=1e4)) as ep:
        assert ep.busy_poll(clock.now() + 1.0) == []
    assert BUSY_WAIT_MAX_LOOKS <= 100_000  # about a microsecond a look: well under a second


def test_a_datagram_is_taken_by_the_busy_wait_and_the_tlog_written_while_waiting(tmp_path):
    port = free_port()
    with Endpoint(f"udpin:127.0.0.1:{port}", 1, 191, tlog=tmp_path / "a.tlog") as ap, \
            Endpoint(f"udpout:127.0.0.1:{port}", 1, 1) as vehicle:
        vehicle.send(m.Odometry(1.0, 1.0, 2.0, 3.0, 0.1, 1.0, 0.0, 0.0, 0.0))
        got = ap.receive(5.0)  # a deadline, not a sleep: returns at the datagram
        assert [type(r.msg) for r in got] == [m.Odometry]
        assert tlog_messages(tmp_path / "a.tlog") == []  # kept: the step's work comes first
        assert ap.receive(0.0) == []  # nothing more: the endpoint waits, and writes meanwhile
        assert [x.get_type() for x in tlog_messages(tmp_path / "a.tlog")] == ["ODOMETRY"]


def test_wait_config_is_checked():
    with pytest.raises(ValueError, match="--busy-wait must be between 0 and 10000 us"):
        WaitConfig(busy_wait=-1.0)
    with pytest.raises(ValueError, match=r"--rt-priority must be 0 \(off\) or 1-99"):
        WaitConfig(rt_priority=100)


def _sim(*args: str, prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    cmd = [*prefix, sys.executable, "-m", "plant_sim", "--connect", f"udpout:127.0.0.1:{free_port()}",
           "--wait-timeout", "0.2", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)


@pytest.mark.slow
@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("setpriv") is None,
                    reason="needs root (CAP_SYS_NICE) and setpriv to drop it")
def test_rt_priority_is_applied_or_refused_in_one_line():
    probe = "import os; print(os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority)"
    ok = subprocess.run([sys.executable, "-c", f"from link.wire.endpoint import WaitConfig; "
                         f"WaitConfig(rt_priority=7).apply(); {probe}"], capture_output=True, text=True,
                        timeout=60, check=True)
    assert ok.stdout.split() == ["True", "7"]
    refused = _sim("--rt-priority", "7", prefix=("setpriv", "--bounding-set", "-sys_nice",
                                                 "--inh-caps", "-sys_nice"))
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        "auv-sim: error: cannot run at --rt-priority 7: Operation not permitted "
        "(SCHED_FIFO needs CAP_SYS_NICE, e.g. root)"]


def test_step_timing_known_answers():
    lockstep = StepTiming(lockstep=True)
    lockstep.published(1000, 10.0)
    lockstep.obeyed(999, 10.1)  # an older stamp: not this state's answer
    lockstep.obeyed(1000, 10.25)
    lockstep.obeyed(1000, 10.3)  # a duplicate: the first counts
    lockstep.published(2000, 10.35)
    s = lockstep.summary()
    assert s["latency"]["count"] == 1 and math.isclose(s["latency"]["p50_us"], 250_000.0)
    assert s["work"]["count"] == 1 and math.isclose(s["work"]["p50_us"], 100_000.0, rel_tol=1e-9)
    realtime = StepTiming(lockstep=False)
    realtime.published(1000, 0.0)
    realtime.started(0.0002, controlled=True)  # armed, but no command obeyed yet: none was due
    realtime.published(2000, 0.001)
    realtime.obeyed(2000, 0.0015)
    realtime.started(0.0001, controlled=True)
    realtime.published(3000, 0.002)
    realtime.started(0.0, controlled=True)  # no answer: missed
    realtime.published(4000, 0.003)
    realtime.started(0.0, controlled=False)  # disarmed: nothing was due
    realtime.published(5000, 0.004)
    realtime.started(0.0, controlled=True)  # armed again, no command obeyed since: none was due
    r = realtime.summary()
    assert r["missed_steps"] == 1 and "work" not in r
    assert r["lateness"]["count"] == 5 and math.isclose(r["lateness"]["max_us"], 200.0)
    unstamped = StepTiming(lockstep=False)  # DO_SET_SERVO, RC override: the first command answers
    unstamped.published(1000, 0.0)
    unstamped.obeyed_unstamped(0.0003)  # taken as the answer to state 1000
    unstamped.obeyed_unstamped(0.0004)  # the second rudder's: the state was answered already
    unstamped.started(0.0, controlled=True)
    unstamped.published(2000, 0.001)
    unstamped.started(0.0, controlled=True)  # nothing came: missed
    u = unstamped.summary()
    assert u["missed_steps"] == 1 and u["latency"]["count"] == 1
    assert math.isclose(u["latency"]["p50_us"], 300.0, rel_tol=1e-9)


def test_the_send_queue_sends_at_most_one_signal_a_call_and_loses_nothing(tmp_path: Path):
    path = tmp_path / "q.rrd"
    tel = Telemetry(path, batch_size=10, segment_s=None)
    sends: list[str] = []
    real_send = tel._send
    tel._send = lambda entity, idx, cols: (sends.append(entity), real_send(entity, idx, cols))  # type: ignore[method-assign]
    names = [f"s{i}" for i in range(6)]
    per_call = []
    for k in range(95):
        before = len(sends)
        tel.scalars(k * 1e-3, {n: float(k + i) for i, n in enumerate(names)})
        per_call.append(len(sends) - before)
    assert max(per_call) == 1 and sum(per_call) > 0
    assert tel.counts() == dict.fromkeys(names, 95)
    tel.close()
    tables = read_temporal(path)
    for i, n in enumerate(names):
        assert scalar_values(tables[f"/{n}"]) == [float(k + i) for k in range(95)]
