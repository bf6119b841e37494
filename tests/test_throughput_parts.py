"""The pieces the throughput issue added, each with a known answer: the bounded busy wait, the
real-time priority and its refusal, the vehicle's step timing, the tlog written once per wait,
and the recording's send queue (at most one send a call, nothing lost)."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from autopilot.cli import PATIENCE
from autopilot.recording.rerun_stream import Telemetry
from link.program.clock import SimClock
from link.wire import messages as m
from link.wire.endpoint import BUSY_WAIT_MAX_LOOKS, PROBE_EVERY, Endpoint, WaitConfig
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


class _CueClock(SimClock):
    """A SimClock that tells a waiting thread when it is first read after `cue()`: the moment a
    receive begins its wait, so that the answer can be made to come `lag` s of this clock later."""

    __slots__ = ("_armed", "read")

    def __init__(self) -> None:
        super().__init__()
        self._armed = False
        self.read = threading.Event()

    def cue(self) -> None:
        self.read.clear()
        self._armed = True

    def now(self) -> float:
        if self._armed:
            self._armed = False
            self.read.set()
        return self.t


def _waits_polled(patience: tuple[float, float] | None, lags: list[float]) -> list[bool]:
    """For each lag, one command sent and its answer waited for, the answer sent `lag` s (of a
    simulated clock) after the wait began: whether that wait polled before it slept."""
    clock, port = _CueClock(), free_port()
    extra = {} if patience is None else {"patience": patience}
    polled: list[bool] = []
    with Endpoint(f"udpin:127.0.0.1:{port}", 1, 191, clock=clock, **extra) as ap, \
            Endpoint(f"udpout:127.0.0.1:{port}", 1, 1) as vehicle:
        vehicle.send(m.Heartbeat(12, 3))
        assert ap.receive(5.0)  # the peer known (udpin answers where it heard from)
        busy_poll = ap.busy_poll

        def counted(until: float) -> list[m.Received]:
            polled[-1] = True
            return busy_poll(until)

        ap.busy_poll = counted  # type: ignore[method-assign]
        for lag in lags:
            def answer(lag: float = lag) -> None:
                assert clock.read.wait(5.0), "the receive never began its wait"
                clock.advance(lag)
                vehicle.send(m.Heartbeat(12, 3))

            ap.send(m.Heartbeat(6, 8))
            polled.append(False)
            clock.cue()
            peer = threading.Thread(target=answer)
            peer.start()
            got = ap.receive(5.0)
            peer.join(10.0)
            assert [type(r.msg) for r in got] == [m.Heartbeat]
    return polled


def test_a_wait_sleeps_through_a_peer_that_answers_late_and_polls_again_when_it_is_quick():
    """With the autopilot's patience (2 busy waits: 0.4 ms), a peer whose answers come 0.9 ms
    after each command (a 1 kHz real-time vehicle) is waited for asleep once most of the recent
    waits were that long, but for a probe one wait in PROBE_EVERY; answers back within the busy
    wait (a lockstep vehicle) bring the polling back."""
    slow, quick = 0.9e-3, 0.0
    polled = _waits_polled(PATIENCE, [slow] * 60 + [quick] * 20)
    assert all(polled[:8])  # a peer not yet known to be slow: polled for, as before
    settled = polled[30:60]
    assert 1 <= sum(settled) <= len(settled) // PROBE_EVERY + 1  # the probes only
    assert all(polled[64:])  # quick again: polled for again within a few answers
    assert all(_waits_polled(PATIENCE, [0.1e-3] * 40))  # within the busy wait: always polled
    assert all(_waits_polled(None, [slow] * 40))  # by default every wait polls, as before
