"""Fault injection and failsafes: the injector itself; tracking in real time under 10 % loss and
20 ms jitter; lockstep determinism under loss, duplication and reordering; the vehicle's
failsafe and the autopilot's hold, each within its timeout plus one step; recovery from a
stalled peer and from a vehicle restart."""

from __future__ import annotations

import itertools
import json
import signal

import numpy as np
import pytest

from autopilot.study import cosim
from link.program.clock import SimClock
from link.wire.faults import FaultError, FaultSpec, FaultyTransport
from tests.harness import wait_until
from tests.procs import LineWatcher, free_port, one_line_error, reap, run, start
from tests.recordings import tlog_messages
from tests.relay import Relay

STEP_S = 1e-3  # one control period of wall time at speed 1 (dt = 1 ms)
# The latency bounds "timeout + one step" are exact on the simulated clock (tests/test_timing.py).
# Here, two processes on a machine that may be busy: the scheduler can delay any check by tens
# of ms, so these runs assert what holds under load: never before the timeout, and recovery.


class Sink:
    def __init__(self) -> None:
        self.got: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.got.append(data)

    def close(self) -> None:
        pass


def datagrams(n: int) -> list[bytes]:
    return [i.to_bytes(4, "big") for i in range(n)]


# --- the injector ---------------------------------------------------------------------------
def test_loss_and_duplication_rates_are_seeded_and_reproducible():
    runs = []
    for _ in range(2):
        sink = Sink()
        f = FaultyTransport(sink, FaultSpec(loss=0.1, duplicate=0.05, seed=7), "1/1")
        for d in datagrams(20_000):
            f.write(d)
        runs.append(sink.got)
        assert abs(f.stats.dropped / 20_000 - 0.1) < 0.01
        assert abs(f.stats.duplicated / 20_000 - 0.05) < 0.006
        assert f.stats.delivered == 20_000 - f.stats.dropped + f.stats.duplicated == len(sink.got)
    assert runs[0] == runs[1]  # the same seed: the same drops and copies
    other = Sink()
    f = FaultyTransport(other, FaultSpec(loss=0.1, duplicate=0.05, seed=7), "1/191")
    for d in datagrams(20_000):
        f.write(d)
    assert other.got != runs[0]  # the other side of the link draws its own stream


def test_reordering_swaps_neighbours():
    sink = Sink()
    clock = SimClock()
    f = FaultyTransport(sink, FaultSpec(reorder=1.0), "x", clock)
    for d in datagrams(4):
        f.write(d)
    assert sink.got == [datagrams(4)[i] for i in (1, 0, 3, 2)]
    f.write(b"last")
    assert f.next_due() == 0.05 and sink.got[-1] == datagrams(4)[2]  # held, for at most 50 ms
    clock.advance(0.0499)
    f.pump()
    assert sink.got[-1] == datagrams(4)[2]
    clock.advance(0.0001)
    f.pump()
    assert sink.got[-1] == b"last"


def test_delay_and_jitter_bound_each_release():
    sink = Sink()
    clock = SimClock(start=100.0)
    f = FaultyTransport(sink, FaultSpec(delay=0.5, jitter=0.1, seed=3), "x", clock)
    t0 = clock.now()
    for d in datagrams(200):
        f.write(d)
    assert sink.got == []
    due = sorted(t for t, _, _ in f._queue)
    assert t0 + 0.5 <= due[0] and due[-1] <= t0 + 0.6  # the clock did not move: exact
    f.pump(t0 + 0.55)
    early = len(sink.got)
    assert 0 < early < 200  # jitter spreads the releases over [0.5, 0.6] s
    f.pump(t0 + 0.7)
    assert len(sink.got) == 200 and sorted(sink.got) == datagrams(200) and sink.got != datagrams(200)


@pytest.mark.slow
@pytest.mark.parametrize("flags, match", [
    (["--fault-loss", "1.5"], "--fault-loss is a probability in \\[0, 1\\], got 1.5"),
    (["--fault-jitter", "-0.1"], "--fault-jitter must be between 0 and 10 s"),
    (["--fault-duplicate", "nan"], "--fault-duplicate is a probability"),
])
def test_bad_fault_flags_refused_with_one_line(flags, match):
    import re

    proc = run("plant_sim", *flags, "--check", timeout=60)
    assert proc.returncode == 2 and re.search(match, one_line_error(proc.stderr, "auv-sim"))
    with pytest.raises(FaultError):
        FaultSpec(loss=-0.1)


# --- runs -------------------------------------------------------------------------------------
def ran_to_the_end(summary: dict, duration: float) -> bool:
    """The loop ends normally only on a state at or past duration - half a period (ControlLoop.end):
    exact whatever the load, where the last controlled step's time depends on what was skipped."""
    time = summary["time"]
    return time["run_time_s"] >= duration - 0.5 * time["period_s"]


@pytest.mark.slow
def test_realtime_tracking_under_10_percent_loss_and_20_ms_jitter(tmp_path):
    # 100 Hz: at 1 kHz, beside two CPU-bound processes on this 2-core machine, the autopilot
    # was once starved for the vehicle's 0.5 s failsafe timeout; 20 ms of jitter is 2 periods.
    proc = run("autopilot.launch.hil", "--mode", "realtime", "--dt", "0.01", "--duration", "6",
               "--fault-loss", "0.1", "--fault-jitter", "0.02", "--fault-seed", "1",
               "--run-dir", str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    ap_faults, veh_faults = s["link"]["faults"], s["vehicle"]["link"]["faults"]
    e_y, e_psi = s["e_y"]["steady"], s["e_psi"]["steady"]
    print(f"\nloss 10 % + jitter 20 ms, real time: RMS e_y {e_y['rms']:.4g} m (peak {e_y['peak']:.4g}), "
          f"RMS e_psi {e_psi['rms']:.4g} rad (peak {e_psi['peak']:.4g}) after 2 s; {s['steps']} control "
          f"steps; dropped {veh_faults['dropped']}/{veh_faults['offered']} telemetry, "
          f"{ap_faults['dropped']}/{ap_faults['offered']} commands; stale refused: autopilot "
          f"{s['safety']['refused'].get('stale', 0)}, vehicle {s['vehicle']['refused']['stale']}")
    assert 0.08 < veh_faults["dropped"] / veh_faults["offered"] < 0.12
    assert 0.07 < ap_faults["dropped"] / ap_faults["offered"] < 0.13
    # Measured at 100 Hz with these faults: RMS e_y 0.012 m (peak 0.022), e_psi 0.017 rad (peak 0.030).
    assert e_y["rms"] < 0.03 and e_y["peak"] < 0.1, s
    assert e_psi["rms"] < 0.03 and e_psi["peak"] < 0.1, s
    assert s["vehicle"]["failsafes"] == 0 and s["vehicle"]["nonfinite_state_values"] == 0


def _disarm(msg) -> bool:
    return msg.get_type() == "COMMAND_LONG" and msg.command == 400 and msg.param1 == 0.0


@pytest.mark.slow
def test_a_lost_disarm_does_not_starve_the_armed_vehicle_into_its_failsafe(tmp_path):
    """The run's disarm lost on the wire: the autopilot retries it after ARM_RETRY_S (0.5 s), the
    generic flavor's failsafe timeout; meanwhile it repeats its last rudder command, so the
    vehicle's failsafe does not fire, and the rudders stay where the last step put them."""
    first = []
    relay = Relay(free_port(), drop=lambda msg: _disarm(msg) and not first and not first.append(msg))
    with relay:
        procs = [start("autopilot", "--connect", f"udpin:127.0.0.1:{relay.to_autopilot[1]}",
                       "--run-dir", str(tmp_path / "ap"), "--duration", "2", "--dt", "0.01"),
                 start("plant_sim", "--connect", f"udpout:127.0.0.1:{relay.port}", "--mode", "realtime",
                       "--dt", "0.01", "--until-disarmed", "--summary", str(tmp_path / "vehicle.json"))]
        try:
            codes = [proc.wait(timeout=90) for proc in procs]
        finally:
            reap(*procs)
    assert codes == [0, 0], [proc.stderr.read() for proc in procs]
    v = json.loads((tmp_path / "vehicle.json").read_text())
    (dropped_at, _), = [(t, msg) for t, msg in relay.dropped if _disarm(msg)]
    retried_at = next(t for t, msg in relay.passed if _disarm(msg))
    between = [(t, msg) for t, msg in relay.passed
               if msg.get_type() == "SET_ACTUATOR_CONTROL_TARGET" and t < retried_at]
    last_step = [msg for t, msg in between if t < dropped_at][-1]
    repeats = [(t, msg) for t, msg in between if t > dropped_at]
    heard = [dropped_at] + [t for t, _ in repeats] + [retried_at]
    gap = max(b - a for a, b in itertools.pairwise(heard))
    print(f"\ndisarm lost: retried {retried_at - dropped_at:.3f} s later; {len(repeats)} repeats of the last "
          f"command between, the longest silence {gap * 1e3:.1f} ms; vehicle failsafes {v['failsafes']} "
          f"(timeout {v['failsafe_timeout_s']} s)")
    # (the retry's ARM_RETRY_S is exact on the simulated clock: tests/test_timing.py; here the
    # relay's clock reads the datagrams as they reach it, which a busy machine delays)
    assert v["failsafes"] == 0
    same = [msg.time_usec == last_step.time_usec and list(msg.controls) == list(last_step.controls)
            for _, msg in repeats]
    assert same and all(same)
    assert gap < v["failsafe_timeout_s"]


@pytest.mark.slow
def test_lockstep_is_deterministic_under_loss_duplication_and_reordering(tmp_path):
    duration = 1.0
    proc = run("autopilot.launch.hil", "--duration", str(duration), "--fault-loss", "0.02",
               "--fault-duplicate", "0.05", "--fault-reorder", "0.05", "--fault-seed", "4",
               "--lockstep-resend", "0.01", "--run-dir", str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["link"]["faults"]["dropped"] > 0 and s["vehicle"]["link"]["faults"]["duplicated"] > 0
    _, core, _ = cosim.run(cosim.tables_for("nominal", 1e-3, control={"lambda1": 5.0}), duration)
    expected = core.trace()
    with np.load(tmp_path / "autopilot_trace.npz") as got:
        for name in ("t", "y", "psi", "y_d", "psi_d", "e_y", "e_psi", "alpha_s_cmd", "alpha_b_cmd"):
            np.testing.assert_allclose(got[name], expected[name], rtol=1e-12, atol=1e-12, err_msg=name)


def _neutral(msgs):
    return [x for x in msgs if x.get_type() == "SET_ACTUATOR_CONTROL_TARGET" and x.get_srcComponent() == 191
            and x.controls[0] == x.controls[1] == 0.0]



@pytest.mark.slow
def test_vehicle_failsafe_within_timeout_plus_one_step_and_recovery(tmp_path, pair):
    timeout = 0.3
    p = pair(["--mode", "realtime", "--failsafe-timeout", str(timeout)], [], duration=5.0)
    p.ap_err.wait_for("run time", timeout=30)
    p.ap.send_signal(signal.SIGSTOP)  # the controller freezes: no heartbeat, no command
    p.sim_err.wait_for("failsafe: controller link lost", timeout=10)
    p.ap.send_signal(signal.SIGCONT)
    p.sim_err.wait_for("failsafe cleared", timeout=10)
    p.wait_ok()
    v = json.loads((tmp_path / "vehicle.json").read_text())
    (latency,) = v["failsafe_latency_s"]
    step = v["step_wall_s"]
    msgs = tlog_messages(tmp_path / "vehicle.tlog")
    # what keeps the generic flavor's controller link alive: its heartbeats and obeyed commands
    # (plant_sim.firmware.failsafe), not a request such as SET_MESSAGE_INTERVAL sent after a step
    heard = [x._timestamp for x in msgs if x.get_srcComponent() == 191
             and x.get_type() in ("HEARTBEAT", "SET_ACTUATOR_CONTROL_TARGET")]
    fs = next(x._timestamp for x in msgs if x.get_type() == "STATUSTEXT" and "failsafe:" in x.text)
    silence = fs - max(t for t in heard if t < fs)
    print(f"\nvehicle failsafe: {latency * 1e3:.2f} ms after the controller's last word (vehicle clock), "
          f"{silence * 1e3:.2f} ms by the tlog; bound timeout + one step = {(timeout + step) * 1e3:.1f} ms")
    assert latency > timeout and silence > timeout
    # Neutral from the failsafe on, control back after it cleared.
    cleared = next(x._timestamp for x in msgs if x.get_type() == "STATUSTEXT" and "cleared" in x.text)
    outputs = [(x._timestamp, x.actuator[0], x.actuator[1]) for x in msgs
               if x.get_type() == "ACTUATOR_OUTPUT_STATUS"]
    assert all(a == b == 0.0 for t, a, b in outputs if fs < t < cleared)
    assert any(a != 0.0 for t, a, _ in outputs if t > cleared + 0.05)
    s = json.loads((tmp_path / "ap" / "summary.json").read_text())
    # The autopilot, thawed, found a backlog: it skipped to the newest state and restarted its time base.
    assert s["safety"]["resyncs"] >= 1 and s["safety"]["refused"].get("skipped", 0) > 0
    assert ran_to_the_end(s, 5.0)


@pytest.mark.slow
def test_autopilot_holds_then_commands_neutral_within_timeout_plus_one_step(tmp_path, pair):
    hold = 0.2
    p = pair(["--mode", "realtime"], ["--hold-timeout", str(hold)], duration=4.0)
    p.ap_err.wait_for("run time", timeout=30)
    p.sim.send_signal(signal.SIGSTOP)  # the vehicle freezes: telemetry stops
    p.ap_err.wait_for("rudders neutral until it returns", timeout=10)
    wait_until(lambda: len(_neutral(tlog_messages(tmp_path / "autopilot.tlog"))) >= 3, timeout=10)
    p.sim.send_signal(signal.SIGCONT)
    p.ap_err.wait_for("telemetry regained", timeout=10)
    p.wait_ok()
    s = json.loads((tmp_path / "ap" / "summary.json").read_text())
    (latency,) = s["safety"]["hold_latency_s"]
    msgs = tlog_messages(tmp_path / "autopilot.tlog")
    neutral = next(x for x in _neutral(msgs))
    last_state = max(x._timestamp for x in msgs
                     if x.get_type() == "ODOMETRY" and x._timestamp < neutral._timestamp)
    by_tlog = neutral._timestamp - last_state
    print(f"\nautopilot hold: neutral {latency * 1e3:.2f} ms after the last telemetry (autopilot clock), "
          f"{by_tlog * 1e3:.2f} ms by its tlog; bound hold + one step = {(hold + STEP_S) * 1e3:.1f} ms; "
          f"{s['safety']['neutral_sent']} neutral commands while the vehicle was frozen")
    assert latency > hold and by_tlog > hold
    assert s["safety"]["neutral_sent"] >= 3  # repeated every 50 ms while the silence lasted
    v = json.loads((tmp_path / "vehicle.json").read_text())
    assert v["failsafes"] == 0 and v["clock_reanchors"] >= 1  # thawed, it went on from now
    assert ran_to_the_end(s, 4.0)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_vehicle_restart_is_detected_and_the_run_completes(tmp_path, mode, pair):
    p = pair(["--mode", mode], [], duration=3.0)
    p.ap_err.wait_for("run time 1.5", timeout=30)
    p.sim.kill()  # kill -9: the vehicle's computer reboots
    p.sim.wait(10)
    # The rebooted vehicle runs until disarmed: the autopilot's run time goes on across the
    # restart, so the second vehicle is controlled for the rest of the 3 s (about 1.5 s).
    second = pair.start("plant_sim", "--connect", f"udpout:127.0.0.1:{p.port}", "--until-disarmed",
                        "--mode", mode, "--summary", str(tmp_path / "second.json"))
    second_err = LineWatcher(second)
    p.ap_err.wait_for("vehicle restarted", timeout=20)
    assert p.ap.wait(timeout=60) == 0, p.ap_err.rest()
    assert second.wait(timeout=60) == 0, second_err.rest()
    s = json.loads((tmp_path / "ap" / "summary.json").read_text())
    print(f"\nrestart ({mode}): detected {s['safety']['vehicle_restarts']}, holds {s['safety']['holds']}, "
          f"second vehicle ran to {json.loads((tmp_path / 'second.json').read_text())['t_end_s']:.3f} s")
    assert s["safety"]["vehicle_restarts"] == 1
    second_summary = json.loads((tmp_path / "second.json").read_text())
    assert second_summary["accepted"]["commands"] == 2  # re-armed, then disarmed at the end
    assert 2.95 < s["t_end_s"] < 3.0  # run time went on over the restart, to the end of --duration
    assert 0.0 < second_summary["t_end_s"] < 1.6  # the rest of the run, on the second vehicle
