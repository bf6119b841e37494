"""The timing logic of both programs on a simulated clock: exact to the step, no sleeps, no sockets.

The vehicle (plant_sim.firmware.vehicle) and the autopilot's loop (autopilot.runtime.loop) read time only
from an injected clock and wait only in `endpoint.receive`; given a SimEndpoint, every wait
jumps the SimClock to the next delivery, so each deadline below is a known answer. The other
end of each link is a scripted peer (the helper classes at the top).

Tolerances: 1e-9 s where only float rounding separates the answer from the arithmetic; the
loop's own granularity where it has one (stated at the assertion).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.core import AutopilotCore
from autopilot.controllers.feedback_linearization import FeedbackLinearization
from autopilot.guidance.reference import PAPER_REFERENCE
from autopilot.recording.rerun_stream import Telemetry
from autopilot.runtime.actuation import Actuation
from autopilot.runtime.intake import RESTART_STATES
from autopilot.runtime.loop import ControlLoop, LoopConfig
from autopilot.runtime.session import ARM_RETRY_S, KEEPALIVE_S
from autopilot.runtime.supervisor import DISARM_SETTLE_S, NEUTRAL_PERIOD_S
from link.description.coefficients import PAPER
from link.program.clock import SimClock
from link.program.process import ControlLostError, PeerLostError
from link.wire import messages as m
from link.wire.simlink import SimEndpoint
from link.wire.watch import Periodic
from plant_sim.firmware.vehicle import Vehicle, VehicleConfig
from plant_sim.model.params import PlantParams
from plant_sim.model.plant import Plant

EPS = 1e-9  # s: float rounding of sums of clock times
DT = 1e-3  # s: the plant's step and the autopilot's nominal period
CONTROLS = (2.0**-10, -(2.0**-9))  # normalized rudders, exact in float32 (0.977 rad, -1.95 rad)
WAKE_PAD_S = 1e-4  # autopilot.runtime.loop.run waits min(0.1, supervisor.wake(now) + 1e-4): a deadline is met
# at most this late (the loop's wait granularity)
ARM = 400
CONTROLLER_BEAT = m.Heartbeat(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID)


def stamp_of(msg: m.Odometry) -> int:
    return round(msg.time_s * 1e6)


def times(sent: list[tuple[float, object]]) -> np.ndarray:
    return np.array([t for t, _ in sent])


# --- scripted peers ---------------------------------------------------------------------------
class ScriptedController:
    """The controller (1/191) a vehicle under test talks to: arms it at once, then answers each
    ODOMETRY with a heartbeat and CONTROLS stamped with the state's time_usec, except while
    silent (clock time in [silent_from, silent_until)), for stamps at or after `quit_at_us`,
    and the first time it sees a stamp in `drop_once`. A state stamped `disarm_at_us` is answered
    with a disarm, as the autopilot ends its run."""

    def __init__(self, clock: SimClock, *, silent_from: float = math.inf, silent_until: float = math.inf,
                 quit_at_us: float = math.inf, drop_once: tuple[int, ...] = (),
                 disarm_at_us: int | None = None) -> None:
        self.disarm_at_us = disarm_at_us
        self.link = SimEndpoint(clock, (1, 1), (1, 191), on_send=self.on_send)
        self.silent_from, self.silent_until, self.quit_at_us = silent_from, silent_until, quit_at_us
        self.drop_once = set(drop_once)
        self.answered: list[tuple[float, int]] = []  # (clock time, stamp)
        self.link.deliver(m.CommandLong(ARM, (1.0, 0, 0, 0, 0, 0, 0), 1, 1), at=clock.now())

    def on_send(self, msg: m.Message, now: float) -> None:
        if type(msg) is not m.Odometry:
            return
        stamp = stamp_of(msg)
        if self.silent_from <= now < self.silent_until or stamp >= self.quit_at_us:
            return
        if stamp in self.drop_once:
            self.drop_once.discard(stamp)
            return
        self.link.deliver(CONTROLLER_BEAT)
        if stamp == self.disarm_at_us:
            self.link.deliver(m.CommandLong(ARM, (0.0, 0, 0, 0, 0, 0, 0), 1, 1))
        else:
            self.link.deliver(m.ActuatorTarget(stamp * 1e-6, CONTROLS, 1, 1, stamp))
        self.answered.append((now, stamp))


class ScriptedVehicle:
    """The vehicle an autopilot under test talks to (ids `ids`): a 1 Hz HEARTBEAT (submarine,
    armed flag as it stands), COMMAND_ACK ACCEPTED to every arm/disarm, ODOMETRY as `stream`
    schedules it. At each time in `disarm_at` someone else disarms it; with `stale_beat` a
    disarmed heartbeat sent before the arm arrives 0.5 ms after the arm's ACK."""

    def __init__(self, clock: SimClock, *, ids: tuple[int, int] = (1, 1), disarm_at: tuple[float, ...] = (),
                 stale_beat: bool = False) -> None:
        self.link = SimEndpoint(clock, (1, 191), ids, on_send=self.on_send)
        self.armed = False
        self.arms: list[float] = []  # clock times of the arm commands (param1 = 1) received
        self.beats: list[tuple[float, bool]] = []  # (clock time, armed) of each heartbeat said
        self._disarms = sorted(disarm_at)
        self._stale = stale_beat
        self._beat = Periodic(1.0)
        self.on_send(None, clock.now())

    def heartbeat(self, at: float, armed: bool) -> None:
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        self.link.deliver(m.Heartbeat(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_GENERIC, base), at)
        self.beats.append((at, armed))

    def stream(self, t0: float, t1: float, stamp0: float, period: float = DT) -> None:
        """ODOMETRY delivered at t0 + k period (k < (t1 - t0) / period), stamped stamp0 + k period."""
        s0, p_us = round(stamp0 * 1e6), round(period * 1e6)
        for k in range(round((t1 - t0) / period)):
            us = s0 + k * p_us
            self.link.deliver(m.Odometry(us * 1e-6, 0.0, 0.0, 5.0, 0.0, 1.0, 0.0, 0.0, 0.0), t0 + k * period)

    def on_send(self, msg: m.Message | None, now: float) -> None:
        while self._disarms and now >= self._disarms[0]:
            self._disarms.pop(0)
            self.armed = False
        if type(msg) is m.CommandLong and msg.command == ARM:
            self.armed = msg.params[0] == 1.0
            if self.armed:
                self.arms.append(now)
            self.link.deliver(m.CommandAck(ARM, m.MAV_RESULT_ACCEPTED, 1, 191), now)
            if self.armed and self._stale:
                self._stale = False
                self.heartbeat(now + 5e-4, False)
        if self._beat.due(now):
            self.heartbeat(now, self.armed)


def vehicle(clock: SimClock, link: SimEndpoint, **cfg: object) -> Vehicle:
    return Vehicle(VehicleConfig(**cfg), Plant(PlantParams()), link, clock)


def control_loop(clock: SimClock, link: SimEndpoint, **cfg: object) -> ControlLoop:
    """The autopilot's loop, arming at the vehicle's first heartbeat: the pre-flight check (its
    own tests: tests/test_preflight.py) is off, so that each answer here is the logic's alone."""
    core = AutopilotCore(FeedbackLinearization(PAPER, 5.0), PAPER_REFERENCE, DT)
    return ControlLoop(LoopConfig(**{"preflight": False, **cfg}), core, Actuation(), link, Telemetry(None),
                       clock)


def texts(link: SimEndpoint, start: str) -> list[float]:
    return [t for t, s in link.sent_of(m.StatusText) if s.text.startswith(start)]


def targets(link: SimEndpoint) -> list[tuple[float, m.ActuatorTarget]]:
    return link.sent_of(m.ActuatorTarget)


def is_neutral(tgt: m.ActuatorTarget) -> bool:
    return tgt.controls[:2] == (0.0, 0.0)


# --- the vehicle ------------------------------------------------------------------------------
def test_vehicle_realtime_failsafe_latency_neutral_and_recovery():
    clock = SimClock()
    ctl = ScriptedController(clock, silent_from=1.0005, silent_until=2.0005)
    v = vehicle(clock, ctl.link, mode="realtime", duration=3.0, failsafe_timeout=0.5)
    v.run()

    last_word = max(t for t, _ in ctl.answered if t < 1.0005)  # the step at 1.000
    (t_lost,) = texts(ctl.link, "failsafe: controller link lost")
    (t_clear,) = texts(ctl.link, "failsafe cleared")
    (latency,) = v.failsafe_latencies
    assert 0.5 < latency <= 0.5 + DT + EPS  # within the timeout plus one step, never before
    assert t_lost - last_word == pytest.approx(latency, abs=EPS)
    resumed = min(t for t, _ in ctl.answered if t >= 2.0005)
    assert t_clear - resumed == pytest.approx(DT, abs=EPS)  # the first step after it is heard again

    # Rudders applied at step j (trace row j, applied at clock time j DT): neutral from the
    # failsafe's step to the clearing step, the controller's command otherwise.
    data = v.trace.array()
    j_lost, j_clear = round(t_lost / DT), round(t_clear / DT)
    applied = data[1:, 6:8] / v.full_scale  # alpha_s, alpha_b
    rows = np.arange(1, len(data))
    held = (rows >= j_lost) & (rows < j_clear)
    assert np.all(applied[held] == 0.0) and held.sum() == j_clear - j_lost
    assert np.all(applied[~held] == CONTROLS)
    outputs = [(t, o.outputs) for t, o in ctl.link.sent_of(m.ActuatorOutputs) if t > 0]
    assert all(out == ((0.0, 0.0) if t_lost - EPS <= t < t_clear - EPS else CONTROLS) for t, out in outputs)
    assert sum(out == (0.0, 0.0) for _, out in outputs) == 25  # ACTUATOR_OUTPUT_STATUS every 20 steps


def test_vehicle_lockstep_says_the_state_again_after_lockstep_resend():
    clock = SimClock()
    dropped = 100_000  # the answer to the state at 0.1 s is lost
    ctl = ScriptedController(clock, drop_once=(dropped,))
    v = vehicle(clock, ctl.link, duration=0.3, lockstep_resend=0.25)
    v.run()

    odo = ctl.link.sent_of(m.Odometry)
    said = [t for t, o in odo if stamp_of(o) == dropped]
    assert said == [0.0, 0.25]  # once, then exactly lockstep_resend later (clock stood still until then)
    stamps = [stamp_of(o) for _, o in odo if stamp_of(o) != 300_000]  # the last state: see below
    assert len(stamps) == len(set(stamps)) + 1  # no other state said twice
    assert v.plant.k == 300 and v.accepted_targets == 300
    # This controller never disarms: the last state is said every 0.25 s through the 2 s linger.
    last = [t for t, o in odo if stamp_of(o) == 300_000]
    assert last == [0.25 * j for j in range(1, 9)]  # first said at 0.25; the linger ends at 2.25


def test_vehicle_lockstep_says_its_last_state_again_until_the_controller_disarms():
    """The last state lost on the way: said again after lockstep_resend, then the disarm ends it."""
    clock = SimClock()
    ctl = ScriptedController(clock, drop_once=(300_000,), disarm_at_us=300_000)
    v = vehicle(clock, ctl.link, duration=0.3, lockstep_resend=0.25)
    v.run()
    said = [t for t, o in ctl.link.sent_of(m.Odometry) if stamp_of(o) == 300_000]
    assert said == [0.0, 0.25] and not v.armed and clock.now() == 0.25  # ended by the disarm


def test_vehicle_lockstep_timeout_raises_after_exactly_lockstep_timeout():
    clock = SimClock()
    ctl = ScriptedController(clock, quit_at_us=50_000)  # answers the states before 0.05 s only
    v = vehicle(clock, ctl.link, duration=1.0, lockstep_timeout=5.0, lockstep_resend=0.25)
    with pytest.raises(PeerLostError, match="lockstep: no rudder command"):
        v.run()
    said = [t for t, o in ctl.link.sent_of(m.Odometry) if stamp_of(o) == 50_000]
    assert said == [0.25 * j for j in range(20)]  # the state, then resent every 0.25 s (exact binary)
    assert clock.now() - said[0] == 5.0  # lockstep_timeout after the state was first said
    assert clock.now() - said[-1] == 0.25  # and before a 21st saying was due
    assert v.plant.k == 50


def test_vehicle_realtime_reanchors_after_a_stall():
    clock = SimClock()
    stalled = []

    def stall(msg: m.Message, now: float) -> None:
        if type(msg) is m.Odometry and stamp_of(msg) == 500_000 and not stalled:
            stalled.append(now)
            clock.advance(1.0)  # the process stops for 1 s right after sending the state at 0.5 s

    link = SimEndpoint(clock, (1, 1), (1, 191), on_send=stall)
    v = vehicle(clock, link, mode="realtime", duration=1.0)
    v.run()

    assert v.reanchors == 1
    sends = times(link.sent_of(m.Odometry))
    assert len(sends) == 1001  # steps 0..1000, none skipped, none doubled
    gaps = np.diff(sends)
    stall_at = int(np.argmax(gaps))
    assert sends[stall_at] == stalled[0] == pytest.approx(0.5, abs=EPS)
    assert gaps[stall_at] == pytest.approx(1.0, abs=EPS)  # the stall; the next step goes out at once
    assert np.all(np.abs(np.delete(gaps, stall_at) - DT) < EPS)  # one period each, before and after


def test_vehicle_stall_while_the_controller_talks_is_not_a_failsafe():
    clock = SimClock()
    ctl = ScriptedController(clock)

    def stall(msg: m.Message, now: float) -> None:
        ctl.on_send(msg, now)
        if type(msg) is m.Odometry and stamp_of(msg) == 500_000:
            for k in range(1, 10):  # the controller keeps beating while the vehicle is stopped
                ctl.link.deliver(CONTROLLER_BEAT, now + 0.1 * k)
            clock.advance(1.0)

    ctl.link.on_send = stall
    v = vehicle(clock, ctl.link, mode="realtime", duration=1.0, failsafe_timeout=0.5)
    v.run()
    assert v.reanchors == 1
    assert v.failsafe_latencies == [] and texts(ctl.link, "failsafe") == []  # what waited was read first
    assert np.all(v.trace.array()[1:, 6:8] / v.full_scale == CONTROLS)


# --- the autopilot ----------------------------------------------------------------------------
def test_autopilot_holds_neutral_after_hold_timeout_and_resumes():
    clock = SimClock()
    veh = ScriptedVehicle(clock, ids=(7, 1))
    veh.stream(0.001, 1.0, 0.001)  # last state at 0.999
    veh.stream(1.5, 3.5, 1.5)  # back after 0.501 s of silence
    loop = control_loop(clock, veh.link, duration=3.0, hold_timeout=0.3)
    loop.run()

    sent = targets(veh.link)
    neutral = [(t, c) for t, c in sent if is_neutral(c)]
    t_first = neutral[0][0]
    t_last, last = max(((t, c) for t, c in sent if t < t_first), key=lambda x: x[0])
    assert t_last == pytest.approx(0.999, abs=EPS)
    assert 0.3 < t_first - t_last <= 0.3 + WAKE_PAD_S + EPS  # hold_timeout, met within the wait granularity
    assert loop.supervisor.hold_latencies == [pytest.approx(t_first - t_last, abs=EPS)]
    assert neutral[0][1].time_usec == last.time_usec == 999_000  # stamped with the last state's time
    gaps = np.diff([t for t, _ in neutral])
    assert np.all((gaps >= NEUTRAL_PERIOD_S - EPS) & (gaps <= NEUTRAL_PERIOD_S + WAKE_PAD_S + EPS))
    # at 1.299 (or 1.2991), then every NEUTRAL_PERIOD_S + the wake pad: five before 1.5 either way
    assert len(neutral) == loop.supervisor.neutral_sent == 5
    assert all(t < 1.5 for t, _ in neutral)  # none once states return
    after = [(t, c) for t, c in sent if t >= 1.5]
    assert after[0][0] == 1.5 and after[0][1].time_usec == 1_500_000 and not is_neutral(after[0][1])
    commands = [c for _, c in sent] + [c for _, c in veh.link.sent_of(m.CommandLong)]
    assert {(c.target_system, c.target_component) for c in commands} == {(7, 1)}
    assert loop.core.steps == 3000 - 500  # run time 0..2.999 less the 0.5 s without states


class LosesTheFirstDisarm(ScriptedVehicle):
    """A vehicle whose link loses the autopilot's first disarm: it stays armed, unanswered."""

    def __init__(self, clock: SimClock) -> None:
        self.lost: list[float] = []
        super().__init__(clock)

    def on_send(self, msg: m.Message | None, now: float) -> None:
        disarm = type(msg) is m.CommandLong and msg.command == ARM and msg.params[0] == 0.0
        if disarm and not self.lost:
            self.lost.append(now)
            return
        super().on_send(msg, now)


def test_a_lost_disarm_is_covered_by_the_last_command_repeated_until_its_retry():
    """While the run's disarm waits for its answer, the last rudder command goes again every
    KEEPALIVE_S, the same stamp and values (what feeds the vehicle's failsafe: the generic
    flavor's 0.5 s is ARM_RETRY_S); none once the retry is answered."""
    clock = SimClock()
    veh = LosesTheFirstDisarm(clock)
    veh.stream(0.001, 0.6, 0.001)
    loop = control_loop(clock, veh.link, duration=0.5)
    loop.run()
    disarms = [t for t, c in veh.link.sent_of(m.CommandLong) if c.command == ARM and c.params[0] == 0.0]
    assert veh.lost == disarms[:1] and len(disarms) == 2
    assert disarms[1] - disarms[0] == pytest.approx(ARM_RETRY_S, abs=EPS)
    sent = targets(veh.link)
    _, last = max(((t, c) for t, c in sent if t < disarms[0]), key=lambda x: x[0])
    repeats = [(t, c) for t, c in sent if t > disarms[0]]
    gaps = np.diff([disarms[0], *(t for t, _ in repeats)])
    # on the beat's phase from the first send (the wait never sleeps past a beat), the last at the retry
    assert len(repeats) == 5 and np.all(np.abs(gaps - KEEPALIVE_S) <= EPS)
    assert all(c.time_usec == last.time_usec and c.controls == last.controls for _, c in repeats)
    assert not veh.armed


@pytest.mark.parametrize("period, steps", [(0.02, 250), (0.1, 50)])
def test_autopilot_measures_a_slow_vehicle_period_without_resyncs(period, steps):
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    veh.stream(period, 5.0 + 3 * period, period, period)
    loop = control_loop(clock, veh.link, duration=5.0)  # nominal period DT = 1e-3
    loop.run()
    assert loop.interruptions.resyncs == 0
    # 20000 us * 1e-6 is 0.02 exactly; 100000 us * 1e-6 is 0.09999999999999999 (one ulp below 0.1).
    assert loop.timebase.period == pytest.approx(period, abs=EPS)
    assert loop.core.steps == steps  # run time 0 .. 5 - period


def test_autopilot_resyncs_once_after_a_half_second_gap():
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    veh.stream(0.02, 1.0, 0.02, 0.02)  # last at 0.98
    veh.stream(1.5, 5.5, 1.5, 0.02)  # an interval of 0.52 s > GAP_PERIODS * 0.02
    loop = control_loop(clock, veh.link, duration=5.0)
    loop.run()
    assert loop.interruptions.resyncs == 1
    assert loop.timebase.period == 0.02


def test_autopilot_detects_a_vehicle_restart_rearms_and_keeps_run_time():
    clock = SimClock()
    veh = ScriptedVehicle(clock, disarm_at=(1.0,))  # it reboots at 1.0: disarmed, time since boot 0.5 s
    veh.stream(0.001, 1.0, 100.001)  # booted 100 s before
    veh.heartbeat(1.0, False)  # the rebooted vehicle's first word
    veh.stream(1.0, 2.5, 0.5)
    loop = control_loop(clock, veh.link, duration=2.0)
    loop.run()

    assert loop.interruptions.restarts == 1 and loop.interruptions.rearms == 0
    # Armed at the start, and again once the restart is evident: RESTART_STATES states of the
    # new time base in a row (one spoofed frame cannot restart the autopilot).
    taken = 1.0 + (RESTART_STATES - 1) * DT
    assert veh.arms == pytest.approx([0.0, taken], abs=EPS)
    arm_cmds = [t for t, c in veh.link.sent_of(m.CommandLong) if c.params[0] == 1.0]
    assert arm_cmds == pytest.approx([0.0, taken], abs=EPS)
    t = loop.core.trace()["t"]
    assert np.all(np.abs(np.diff(t) - DT) < EPS)  # run time goes on one period a state, across the restart
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.999, abs=EPS) and loop.t >= t[-1]


def test_autopilot_run_time_starts_at_zero_whatever_the_vehicle_time():
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    veh.stream(0.001, 1.2, 36000.001)  # a vehicle up for 10 h
    loop = control_loop(clock, veh.link, duration=1.0)
    loop.run()

    trace = loop.core.trace()
    assert loop.core.steps == 1000  # duration / dt
    assert trace["t"][0] == 0.0 and trace["t"][-1] == pytest.approx(1.0 - DT, abs=EPS)
    assert np.all(np.abs(trace["t"] - DT * np.arange(1000)) < EPS)
    assert list(trace["y_d"]) == [PAPER_REFERENCE(t).y_d for t in trace["t"]]  # the phase is run time's
    assert loop.time_bases()["vehicle_time_at_run_start_s"] == pytest.approx(36000.001, abs=EPS)


def test_autopilot_ends_the_run_when_disarmed_by_another():
    clock = SimClock()
    veh = ScriptedVehicle(clock, disarm_at=(1.0005,))
    veh.stream(0.001, 4.0, 0.001)
    loop = control_loop(clock, veh.link, duration=3.5)
    with pytest.raises(ControlLostError, match="disarmed"):
        loop.run()
    seen = min(t for t, armed in veh.beats if not armed and t > 0)  # the first heartbeat saying so: 2.0
    assert seen - 1.0005 <= 1.0  # heartbeats come once a second
    # acted on DISARM_SETTLE_S after, at the first state (1 ms apart) from then
    assert DISARM_SETTLE_S - EPS <= clock.now() - seen <= DISARM_SETTLE_S + DT + EPS
    assert clock.now() - 1.0005 <= 1.0 + DISARM_SETTLE_S + DT + EPS
    assert veh.arms == [0.0]


def test_autopilot_rearms_once_then_ends_on_a_second_disarm():
    clock = SimClock()
    veh = ScriptedVehicle(clock, disarm_at=(1.0005, 3.0005))
    veh.stream(0.001, 6.0, 0.001)
    loop = control_loop(clock, veh.link, duration=5.5, rearm=True)
    with pytest.raises(ControlLostError, match="disarmed"):
        loop.run()
    assert loop.interruptions.rearms == 1
    assert len(veh.arms) == 2 and veh.arms[1] == pytest.approx(2.0 + DISARM_SETTLE_S, abs=DT + EPS)
    sent = veh.link.sent_of(m.CommandLong)  # SET_MESSAGE_INTERVAL too (autopilot.runtime.streams)
    arms = [c.params[0] for _, c in sent if c.command == m.MAV_CMD_COMPONENT_ARM_DISARM]
    assert arms == [1.0, 1.0]
    second = min(t for t, armed in veh.beats if not armed and t > 3.0005)  # 4.0
    assert DISARM_SETTLE_S - EPS <= clock.now() - second <= DISARM_SETTLE_S + DT + EPS


def test_autopilot_ignores_a_disarmed_heartbeat_that_predates_its_arm():
    clock = SimClock()
    veh = ScriptedVehicle(clock, stale_beat=True)
    veh.stream(0.001, 2.5, 0.001)
    loop = control_loop(clock, veh.link, duration=2.0)
    loop.run()  # no ControlLostError
    assert (5e-4, False) in veh.beats  # it did arrive, 0.5 ms after the ACK: within HEARTBEAT_GRACE_S
    assert loop.interruptions.rearms == 0 and veh.arms == [0.0]
    assert loop.core.steps == 2000


# --- the clock reaches the link's own timing: faults, tlog stamps, signing -------------------
def test_link_stamps_and_signing_follow_the_injected_clock(tmp_path):
    """Endpoint(clock=...) hands its clock to the fault injector, the tlog and the signer."""
    from link.wire.codec import PymavlinkCodec
    from link.wire.endpoint import Endpoint
    from link.wire.faults import FaultSpec
    from link.wire.signing import NEW_STREAM_WINDOW, SigningConfig, now_timestamp
    from tests.procs import free_port
    from tests.recordings import tlog_messages

    clock = SimClock(start=5.0)
    key = bytes(range(32))
    port = free_port()
    with Endpoint(f"udpout:127.0.0.1:{port}", 1, 191, tlog=tmp_path / "t.tlog", signing=SigningConfig(key),
                  faults=FaultSpec(delay=0.2), clock=clock) as ep:
        ep.send(m.Heartbeat(m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID))
        assert ep.faulty.next_due() == pytest.approx(5.2, abs=1e-12)  # held 0.2 s of this clock
        ep.receive(0.0)  # nothing came: the tlog is written while the endpoint waits
        (msg,) = tlog_messages(tmp_path / "t.tlog")
        assert msg._timestamp == pytest.approx(clock.unix(), abs=1e-6)  # the record's stamp: unix()
        stamp = int.from_bytes(bytes(msg.get_msgbuf())[-12:-6], "little")
        assert stamp == now_timestamp(clock.unix())  # the signing timestamp: the same clock
    # Receivers on this clock, started when the frame was signed, take a new stream up to a
    # minute old (1 ms short of it here), and refuse it 1 ms past the minute.
    rx, rx2 = (PymavlinkCodec(1, 1, SigningConfig(key), clock) for _ in range(2))
    window_s = NEW_STREAM_WINDOW / 100_000
    clock.advance(window_s - 1e-3)
    assert len(rx.decode(bytes(msg.get_msgbuf()), True)) == 1
    clock.advance(2e-3)
    assert rx2.decode(bytes(msg.get_msgbuf()), True) == [] and rx2.stats.replay == 1
    # One started a microsecond after the frame was signed refuses it as signed before its start.
    rx3 = PymavlinkCodec(1, 1, SigningConfig(key), SimClock(start=5.0 + 1e-5, epoch=clock.epoch))
    assert rx3.decode(bytes(msg.get_msgbuf()), True) == [] and rx3.stats.replay == 1


def test_autopilot_counts_as_skipped_only_the_backlog_inside_the_run():
    """A backlog before the first controlled state and one across the run's end, each in one
    poll: `skipped` counts only the states of run time 0 .. duration, so that with the states
    controlled it is every state the run was sent (before, the 40 past the end counted: 99)."""
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    odometry = [m.Odometry((100_001_000 + 1000 * k) * 1e-6, 0.0, 0.0, 5.0, 0.0, 1.0, 0.0, 0.0, 0.0)
                for k in range(1050)]  # stamps 100.001 .. 101.050
    for msg in odometry[:10]:  # 100.001 .. 100.010, all in the first poll after arming
        veh.link.deliver(msg, 0.0005)
    for k, msg in enumerate(odometry[10:950]):  # run time 0.001 .. 0.940, one a period
        veh.link.deliver(msg, 0.011 + k * DT)
    for msg in odometry[950:]:  # run time 0.941 .. 1.040, all at 1.05 s
        veh.link.deliver(msg, 1.05)
    loop = control_loop(clock, veh.link, duration=1.0, hold_timeout=1.0)
    loop.run()

    assert loop.time_bases()["vehicle_time_at_run_start_s"] == pytest.approx(100.010, abs=EPS)
    assert loop.core.steps == 1 + 940  # run time 0, then 0.001 .. 0.940
    assert loop.refused["skipped"] == 59  # 0.941 .. 0.999; not the 9 before 0 nor the 40 of 1.000 .. 1.039
    assert loop.core.steps + loop.refused["skipped"] == 1000  # run time 0 .. 0.999, each once


def test_a_periodic_fires_once_a_period_on_its_phase_and_skips_what_it_missed():
    """Known answer: once at the first call (not twice), on the beat after, and after a stall
    of more than a period once, then a period on."""
    p = Periodic(1.0)
    calls = [100.0, 100.0, 100.5, 101.0, 101.2, 102.0, 105.5, 105.6, 106.4, 106.5]
    assert [t for t in calls if p.due(t)] == [100.0, 101.0, 102.0, 105.5, 106.5]
