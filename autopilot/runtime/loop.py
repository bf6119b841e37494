"""The autopilot process's loop: find the vehicle, arm it, control on each new state for
`duration` s of run time, disarm. All waits are bounded and read the injected clock.

The pieces: Intake sorts what the link brings (autopilot.runtime.intake), TimeBase turns the
vehicle's stamps into run time and measures the period (autopilot.runtime.timebase), Supervisor
watches the wall clock and the vehicle's arming (autopilot.runtime.supervisor), Recorder writes the
recording (autopilot.recording.recorder). This module decides what to do:

- commands go to the vehicle found (its system and component id), stamped with the
  vehicle time of the state they answer (lockstep matches on it);
- a gap of more than GAP_PERIODS measured periods restarts the controller's time base, so
  no law integrates across it; a vehicle restart is said, the time base re-anchored, the
  vehicle armed again;
- the vehicle disarmed by someone else: said, and the run ends with ControlLostError
  (exit 3), unless `rearm` allows one re-arm; a run that controlled nothing is an error too;
- no telemetry for `hold_timeout`: neutral commands until it returns; for
  `telemetry_timeout`: PeerLostError;
- a non-finite output of the law is never sent: neutral rudders go instead, the vehicle is
  disarmed and the run ends with ControlLostError (exit 3).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from autopilot.control.core import AutopilotCore, to_model
from autopilot.controllers.base import RudderLimits
from autopilot.recording.recorder import Recorder
from autopilot.runtime import mission_client, preflight
from autopilot.runtime.actuation import Actuation
from autopilot.runtime.authority_watch import AuthorityWatch
from autopilot.runtime.intake import Intake, Poll, State
from autopilot.runtime.loop_config import LoopConfig
from autopilot.runtime.mission_client import ActiveItem
from autopilot.runtime.session import Session
from autopilot.runtime.streams import StreamTrim
from autopilot.runtime.supervisor import Supervisor
from autopilot.runtime.timebase import TimeBase
from link import signals as sig
from link.description.scale import NONDIMENSIONAL, Scale
from link.program.clock import WALL, Clock
from link.program.process import ControlLostError
from link.wire import messages as m
from link.wire import sanity
from link.wire.endpoint import Endpoint

if TYPE_CHECKING:  # rerun is imported only by a process that records (its import takes 0.7 s)
    from autopilot.control.navigator import Navigator
    from autopilot.recording.rerun_stream import Telemetry
    from link.description.mission_files import Mission

    Attach = Callable[[AutopilotCore, Mission], Navigator]  # Settings.attach_mission

log = logging.getLogger(__name__)


def printable(text: str) -> str:
    """`text` with every non-printable character (ESC, CR, BEL, ...) written as an escape,
    so what a vehicle says cannot move the cursor, clear or retitle an operator's terminal."""
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else ascii(ch)[1:-1] for ch in text)
def rudder_limits(actuation: Actuation, scale: Scale) -> RudderLimits:
    """What the recording judges `saturated` against: the tighter of the rudders' angle limit and
    the wire's full scale (rad), their rate limit in rad per model s (link.description.rudders)."""
    r = actuation.rudders
    angle = actuation.full_scale if r is None or r.limit is None else min(r.limit, actuation.full_scale)
    rate = None if r is None or r.rate_limit is None else r.rate_limit * scale.time
    return RudderLimits(angle, rate)


VEHICLE_COUNTERS = ("errors_comm", "signing", "authority", "values", "failsafes")  # its SYS_STATUS


@dataclass(slots=True)
class Interruptions:
    """What broke the run's flow: time bases re-synchronised, vehicle restarts, re-arms."""

    resyncs: int = 0
    restarts: int = 0
    rearms: int = 0
    reengages: int = 0  # modes asked for again (--rearm) after the vehicle left ours
    rearm_reason: str | None = None  # set: arm again at the loop's next turn, for this reason


class ControlLoop:
    def __init__(self, cfg: LoopConfig, core: AutopilotCore, actuation: Actuation, endpoint: Endpoint,
                 telemetry: Telemetry, clock: Clock = WALL, scale: Scale = NONDIMENSIONAL,
                 vehicle_mission: Attach | None = None,
                 geodetic: tuple[Mission, Attach] | None = None) -> None:
        self.cfg, self.core, self.link, self.clock = cfg, core, endpoint, clock
        # set: the vehicle's mission is downloaded before arming and flown (--mission vehicle)
        self.vehicle_mission = vehicle_mission
        self.geodetic = geodetic  # set: a file's mission, mapped again about the vehicle's home
        self.active_item: ActiveItem | None = None  # the item flown, told to the vehicle
        self.session = Session(cfg, actuation, endpoint, clock, self._pump)
        # The wire is SI, the laws and run time the model's (link.description.scale.Scale): vehicle
        # seconds are model seconds times T = L / U
        self.scale, self.T, self._scaled = scale, scale.time, not scale.unit
        self.intake = Intake()
        self.timebase = TimeBase(core.dt_nominal * self.T)  # on the vehicle's stamps
        self.supervisor = Supervisor(cfg.hold_timeout, cfg.telemetry_timeout, clock.now())
        self.recorder = Recorder(telemetry, cfg.map_every, cfg.progress, rudder_limits(actuation, scale))
        if core.navigator is not None:
            self.recorder.route(core.navigator)
        self._last_command: tuple[m.Message, ...] | None = None  # the last step's, per the profile
        self._rudders_sent: tuple[m.Message, ...] = ()  # the last rudder command, step's or neutral
        self._deferred: tuple[Poll, float] | None = None  # a state received while arming
        self.t = 0.0  # run time of the last state controlled on
        self.interruptions = Interruptions()
        self.authority = AuthorityWatch(actuation, actuation.rudders)  # mode and rudders still ours
        self.streams = StreamTrim(cfg.ack_timeout, cfg.slow_unread)  # what is not read, slowed
        self.vehicle_counts: dict[str, int] = {}
        self._counting = False  # SYS_STATUS is read from the first ARM on (_on_sys_status)
        self.failure: str | None = None  # set: the run ends with ControlLostError at the loop's next turn
        # set: a law that ends the run itself (the manoeuvres, autopilot.controllers.trial)
        self._finite = core.controller if hasattr(core.controller, "finished") else None

    @property
    def health(self) -> Any:
        return self.recorder.health

    @property
    def refused(self) -> Any:
        return self.intake.refused

    @property
    def act(self) -> Actuation:
        return self.session.act

    @property
    def vehicle(self) -> tuple[int, int] | None:
        """(system, component) of the vehicle found: the only one listened to and commanded."""
        return self.session.vehicle

    @vehicle.setter
    def vehicle(self, ids: tuple[int, int]) -> None:
        self.session.target(ids)
        self.intake.vehicle = ids

    @property
    def end(self) -> float:
        """Run time (s) of the run's end: states from here on are past it."""
        return self.cfg.duration - 0.5 * self.timebase.period / self.T

    @property
    def done(self) -> bool:
        """Past --duration, a route file's last waypoint passed (its mission complete), or the
        manoeuvres flown."""
        nav = self.core.navigator
        return self.t >= self.end or (nav is not None and nav.done and not nav.open_end) or \
            (self._finite is not None and self._finite.finished)

    # --- connection and arming (the session) ----------------------------------------------
    def wait_for_vehicle(self) -> tuple[int, int]:
        self.vehicle = self.session.find()
        return self.vehicle

    def _pump(self, received: list[m.Received]) -> None:
        """What arrives while the session waits: handled, states deferred until armed."""
        self._dispatch(received, control=False)

    def set_armed(self, arm: bool) -> bool:
        if not arm:
            self.supervisor.released()
            self.authority.released()
        self._counting = True
        accepted = self.session.arm(arm, keepalive=None if arm else self._repeat_rudders)
        if arm and accepted:
            self.supervisor.armed(self.clock.now())
        return accepted

    def engage(self) -> None:
        name = self.session.engage(self._send_neutral)
        self.authority.engaged(self.session.vehicle_autopilot, self.clock.now())
        if name is not None:
            self.recorder.event(self.t, f"mode {name}")

    def _answer_deferred(self) -> None:
        """A lockstep vehicle publishes its first state as it acknowledges the arming, often in
        the same poll as the ACK: answered now, not after its 0.25 s resend (a vehicle in real
        time may have sent newer ones since: the newest is answered)."""
        if self._deferred is None:
            return
        self._dispatch(self.link.poll(), control=False)  # a newer state meanwhile (real time) replaces it
        deferred, self._deferred = self._deferred, None
        self._control(*deferred)

    # --- messages ----------------------------------------------------------------------
    def _dispatch(self, received: list[m.Received], control: bool = True) -> None:
        now = self.clock.now()
        poll = self.intake.sort(received, now, self.timebase.period)
        for msg in poll.others:
            self._on_other(msg)
        if poll.heard and self.supervisor.state(now):
            log.info("telemetry regained at run time %.3f s; commanding again", self.t)
            self.recorder.event(self.t, "telemetry regained")
        if not control:
            if poll.newest is not None:
                self._deferred = (poll, now)  # came with the arming: answered once armed (set_armed)
            return
        self._deferred = None
        if poll.newest is not None:
            self._control(poll, now)
        elif poll.repeat and self._last_command is not None:
            self._send_all(self._last_command)  # the vehicle said a state again: our answer was lost

    def _control(self, poll: Poll, arrived: float) -> None:
        assert poll.newest is not None
        if poll.restart_from_us is not None:
            self._on_restart(poll)
        self._on_state(poll.newest, arrived)
        if poll.skipped is not None:
            self._count_skipped(poll.skipped)

    def _count_skipped(self, stamps: list[int]) -> None:
        """States a backlog held, overtaken by the newest: `skipped` counts those of the run,
        run time 0 up to its end (with the states controlled, every state the run was sent)."""
        end, run_time = self.end, self.timebase.run_time
        run = sum(1 for us in stamps if 0.0 <= run_time(us) / self.T < end)
        if run:
            self.refused["skipped"] += run

    def _on_other(self, msg: m.Message) -> None:
        if isinstance(msg, m.ActuatorOutputs):
            self._on_outputs(msg)
            self.authority.outputs(msg, self.clock.now())
        elif isinstance(msg, m.ServoOutputRaw):
            self.authority.outputs(msg, self.clock.now())
        elif isinstance(msg, m.CommandAck):
            if not self._addressed_here(msg):
                self.refused["ack_not_ours"] += 1  # another's answer, forwarded: not ours to take
                return
            self.session.acked(msg)
            self.authority.ack(msg, self.clock.now())
            said = self.streams.acked(msg, self.clock.now())
            if said is not None:
                log.info(said)
                self.recorder.event(self.t, said)
        elif isinstance(msg, m.StatusText):
            level = "WARN" if msg.severity <= m.MAV_SEVERITY_WARNING else "INFO"
            text = printable(msg.text)  # the vehicle's bytes never reach a terminal as control codes
            self.recorder.event(self.t, f"vehicle: {text}", level)  # told apart from the autopilot's own
            log.info("vehicle says: %s", text)
        elif isinstance(msg, m.Heartbeat):
            self.supervisor.heartbeat(msg.armed, self.clock.now())
            self.authority.heartbeat(msg, self.clock.now())
        elif isinstance(msg, m.SysStatus):
            self._on_sys_status(msg)

    def _addressed_here(self, ack: m.CommandAck) -> bool:
        """An ACK to this autopilot, or to anyone (0: a vehicle whose ACKs name no target)."""
        codec = self.link.codec
        return ack.target_system in (0, codec.system) and ack.target_component in (0, codec.component)

    def _on_restart(self, poll: Poll) -> None:
        assert poll.newest is not None and poll.restart_from_us is not None
        self.interruptions.restarts += 1
        text = (f"vehicle restarted: its time went from {poll.restart_from_us * 1e-6:.3f} s back to "
                f"{poll.newest.stamp_us * 1e-6:.3f} s")
        log.warning(text)
        self.recorder.event(self.t, text, "WARN")
        self.timebase.restart(poll.newest.stamp_us)
        self.intake.last_us = -1
        self.intake.candidate = None
        self._last_command, self._rudders_sent = None, ()
        self.core.resync(self.timebase.period / self.T)
        self.streams.reset()  # its streams are its defaults again
        self.supervisor.disarmed_at = None  # a rebooted vehicle is disarmed: the restart explains it
        self.authority.released()  # and back in its boot mode: asked for again once re-armed
        self.interruptions.rearm_reason = "the restarted vehicle"

    def _on_outputs(self, msg: m.ActuatorOutputs) -> None:
        if self.timebase.started and len(msg.outputs) > m.RUDDER_BOW and \
                sanity.finite(msg.time_s, *msg.outputs[:2]):
            fs = self.act.full_scale  # the actual rudders, as the vehicle reports them (link.signals)
            self.recorder.scalars(self.timebase.run_time(round(msg.time_s * 1e6)) / self.T,
                                  {sig.ALPHA_S: m.from_normalized(msg.outputs[m.RUDDER_STERN], fs),
                                   sig.ALPHA_B: m.from_normalized(msg.outputs[m.RUDDER_BOW], fs)})

    def _on_sys_status(self, msg: m.SysStatus) -> None:
        """The vehicle's refusal counters, recorded when they change, from the arm command on:
        before, whether the first SYS_STATUS came in the receive that found the vehicle (which
        reads only its HEARTBEAT) or in the next depends on the machine's load, and a replay of
        the tlog could not tell (autopilot.replay reads them from the ARM on too). The counters
        are totals: what changed before the ARM is in the first one read after it."""
        if not self._counting:
            return
        counts = dict(zip(VEHICLE_COUNTERS, (msg.errors_comm, *msg.errors_count), strict=True))
        if counts != self.vehicle_counts:
            self.vehicle_counts = counts
            self.recorder.scalars(self.t, {f"vehicle/refused/{k}": float(v) for k, v in counts.items()})

    def _on_state(self, state: State, arrived: float) -> None:
        if self.timebase.take(state.stamp_us):
            self.interruptions.resyncs += 1
            self.core.resync(self.timebase.period / self.T)  # back after a gap: no law integrates across it
            log.info("telemetry gap of %.3f s of vehicle time; time base re-synchronised",
                     (state.stamp_us - self.intake.last_us) * 1e-6)
        self.intake.last_us = state.stamp_us
        t = self.timebase.run_time(state.stamp_us) / self.T
        self.t = t
        if self.done:
            return
        meas = state.measurement(t)
        north = state.north
        if self._scaled:
            meas, north = to_model(meas, self.scale), north / self.scale.length
        alpha_s, alpha_b = self.core.step(meas)
        if not (math.isfinite(alpha_s) and math.isfinite(alpha_b)):
            # Never sent: neutral instead, and the run ends (_check_controller) with exit 3.
            self.refused["controller_nonfinite"] += 1
            if self.failure is None:
                self.failure = (f"the controller's output was not finite at run time {t:.3f} s "
                                f"(neutral rudders sent instead); ending the run")
                self.recorder.event(t, "non-finite controller output: neutral sent, run ended", "WARN")
            alpha_s = alpha_b = 0.0
        self._last_command = self.act.messages(state.stamp_us, alpha_s, alpha_b)
        self.authority.sent(state.stamp_us, alpha_s, alpha_b, self.timebase.period)
        self._send_all(self._last_command)
        self.recorder.step(meas, north, (alpha_s, alpha_b), self.core.last,
                           self.core.controller.terms(), arrived, self.clock.now(), self._link_figures)
        if self.core.navigator is not None:
            self.recorder.route_step(t, self.core.desired)
            if self.active_item is not None:
                self.active_item.update(self.core.navigator.leg)
        if self.streams.active:
            self._slow_unread(state.stamp_us)

    def _slow_unread(self, stamp_us: int) -> None:
        """After a step's command: what the autopilot does not read, asked for at 1 Hz."""
        assert self.vehicle is not None
        self.streams.judge(stamp_us, self.intake.odometry_seen, self.authority.status_outputs)
        request = self.streams.due(self.clock.now(), self.vehicle)
        if request is not None:
            self.link.send(request)

    def _send_all(self, messages: tuple[m.Message, ...]) -> None:
        self._rudders_sent = messages
        for msg in messages:
            self.link.send(msg)

    def _repeat_rudders(self) -> None:
        """The rudder command last sent, again, while the disarm is awaited: an armed vehicle
        whose disarm was lost otherwise hears nothing for ARM_RETRY_S, the generic flavor's
        failsafe timeout. The same stamp and values: the rudders stay where they are, a
        lockstep vehicle ignores it (an answered step), a real-time one is fed by it."""
        if self._rudders_sent:
            self._send_all(self._rudders_sent)

    def _send_neutral(self) -> None:
        """Neutral rudders, stamped with the last state controlled on (the profile's messages)."""
        self._send_all(self.act.messages(max(self.intake.last_us, 0), 0.0, 0.0))
        self.authority.sent(max(self.intake.last_us, 0), 0.0, 0.0, self.timebase.period)

    def _link_figures(self) -> dict[str, float]:
        """For the recording's once-a-second link health (asked only then)."""
        refused = sum(v for k, v in self.refused.items() if "/" not in k)
        return {"link/lost": float(self.link.codec.stats.lost), "link/refused": float(refused)}

    # --- the wall clock ------------------------------------------------------------------
    def _check_silence(self, now: float) -> None:
        sup = self.supervisor
        holding = sup.holding
        if not sup.silence(now, self.t):
            return
        if not holding:
            log.warning("no telemetry for %.3f s: rudders neutral until it returns", sup.hold_latencies[-1])
            self.recorder.event(self.t, "telemetry lost: commanding neutral rudders", "WARN")
        self._send_neutral()

    def _check_disarm(self, now: float) -> None:
        if not self.supervisor.disarm_due(now):
            return
        if self.intake.candidate is not None:
            # States of a new time base are coming in: if they turn out to be a restart, the
            # restart explains the disarm. Look again in DISARM_SETTLE_S.
            self.supervisor.disarmed_at = now
            return
        self.supervisor.disarmed_at = None
        text = f"the vehicle was disarmed at run time {self.t:.3f} s, not by this autopilot"
        log.warning(text)
        self.recorder.event(self.t, text, "WARN")
        if not self.cfg.rearm or self.interruptions.rearms:
            raise ControlLostError(f"{text}; ending the run"
                                   + ("" if self.cfg.rearm else " (--rearm allows one re-arm)"))
        self.interruptions.rearms += 1
        self.interruptions.rearm_reason = "the vehicle disarmed by another"

    def _check_authority(self, now: float) -> None:
        """A mode not asked for, or rudders not taken: said, and the run ends (exit 3); a mode
        is asked for again once with --rearm."""
        loss = self.authority.due(now, self.intake.candidate is not None)
        if loss is None:
            return
        text = f"at run time {self.t:.3f} s {loss.text}"
        self.recorder.event(self.t, text, "WARN")
        if not (loss.mode and self.cfg.rearm and not self.interruptions.reengages):
            hint = " (--rearm asks for the mode again once)" if loss.mode and not self.cfg.rearm else ""
            raise ControlLostError(f"{text}; ending the run{hint}")  # its one line: the error's
        log.warning(text)
        self.interruptions.reengages += 1
        self.engage()
        self._answer_deferred()
        self.recorder.event(self.t, "mode asked for again")

    def _rearm(self) -> None:
        reason, self.interruptions.rearm_reason = self.interruptions.rearm_reason, None
        if not self.set_armed(True):
            raise ControlLostError(f"{reason} did not accept the arm command")
        self.engage()  # a rebooted vehicle is back in its boot mode
        self._answer_deferred()
        self.recorder.event(self.t, f"armed again ({reason})")

    # --- the run ------------------------------------------------------------------------
    def run(self) -> None:
        self.wait_for_vehicle()
        if self.vehicle_mission is not None:
            self._download_mission(self.vehicle_mission)
        elif self.geodetic is not None:
            self._remap_mission(*self.geodetic)
        if self.cfg.preflight:
            preflight.check(self.session)  # a state, fast enough: else no arming
        if self.core.navigator is not None:
            self.core.navigator.prepare()  # disarmed: no step waits on it
        if not self.set_armed(True):
            raise ControlLostError("the vehicle did not accept the arm command")
        self.recorder.event(self.t, "armed")
        self.engage()
        self._answer_deferred()  # the state that came with the arming (or the mode): the run's first
        self._check_controller()
        self.supervisor.state(self.clock.now())
        while not self.done:
            wait = min(0.1, self.supervisor.wake(self.clock.now()) + 1e-4)
            self._dispatch(self.link.receive(wait))
            self._check_controller()
            now = self.clock.now()
            self._check_silence(now)
            self._check_disarm(now)
            self._check_authority(now)
            if self.interruptions.rearm_reason is not None:
                self._rearm()
            self.session.send_heartbeat(now)
        self.recorder.end(self.clock.now(), self.t, self._link_figures)
        self._check_controller()
        self._restore_streams()
        self.set_armed(False)
        self.recorder.event(self.t, "disarmed")

    def _restore_streams(self) -> None:
        """The rates slowed (autopilot.runtime.streams) back to the vehicle's defaults, sent
        just before the disarm, whose wait hears their answers: waiting for each would leave an
        armed vehicle without commands past its failsafe timeout wherever one is lost, and a
        lockstep vehicle ends its run at the disarm."""
        assert self.vehicle is not None
        for request in self.streams.restore(self.vehicle):
            self.link.send(request)

    def _download_mission(self, attach: Attach) -> None:
        """The vehicle's mission, flown from here on; ArduPilot's item 0 is its home."""
        assert self.vehicle is not None
        ardupilot = self.session.vehicle_autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA
        mission = mission_client.download(self._mission_link(), item0_home=ardupilot)
        nav = attach(self.core, mission)
        self.recorder.route(nav)
        self.recorder.event(self.t, f"mission of {len(mission.items)} items downloaded from the vehicle")
        assert nav.route.items is not None  # a mission's route says which item each leg flies
        self.active_item = ActiveItem(self.link.send, self.vehicle, 1 if ardupilot else 0, nav.route.items)

    def _mission_link(self) -> mission_client.Download:
        """The mission protocol's side of this link; what else comes meanwhile is dispatched."""
        assert self.vehicle is not None
        return mission_client.Download(self.link.send, self.link.receive, self._pump, self.clock.now,
                                       self.vehicle)

    def _remap_mission(self, mission: Mission, attach: Attach) -> None:
        """A file's latitudes and longitudes about the vehicle's home (HOME_POSITION), where
        its local positions are from, rather than about the file's."""
        assert self.vehicle is not None
        home = self._mission_link().home()
        nav = attach(self.core, dataclasses.replace(mission, home=home))
        self.recorder.route(nav)
        text = f"mission mapped about the vehicle's home ({home[0]:.7f}, {home[1]:.7f})"
        if mission.home is not None:
            apart = math.hypot(*mission_client.offset(mission.home, home))
            text += f", {apart:.1f} m from the file's"
        log.info(text)
        self.recorder.event(self.t, text)

    def _check_controller(self) -> None:
        """A controller that said something non-finite is not flown on: disarm, and end the run."""
        if self.failure is None:
            return
        self.set_armed(False)
        self.recorder.event(self.t, "disarmed")
        raise ControlLostError(self.failure)

    def check_controlled(self) -> None:
        """A run that controlled nothing is an error, however it ended."""
        if self.core.steps == 0:
            raise ControlLostError("no state of the vehicle was controlled in this run")

    def time_bases(self) -> dict[str, Any]:
        tb = self.timebase
        return {"run_time_s": self.t, "vehicle_time_at_run_start_s": tb.vehicle_start_s,
                "vehicle_time_last_s": tb.last_us * 1e-6 if tb.started else None,
                "period_s": tb.period, "period_nominal_s": tb.nominal_period}

    def safety(self) -> dict[str, Any]:
        """What was refused, held and re-synchronised: for the summary."""
        sup = self.supervisor
        return {"refused": dict(sorted(self.refused.items())), "holds": len(sup.hold_latencies),
                "neutral_sent": sup.neutral_sent,
                "hold_latency_s": [round(x, 6) for x in sup.hold_latencies],
                "hold_timeout_s": self.cfg.hold_timeout, "resyncs": self.interruptions.resyncs,
                "vehicle_restarts": self.interruptions.restarts, "rearms": self.interruptions.rearms,
                "reengages": self.interruptions.reengages, "control": self.authority.summary(),
                "vehicle_reported": self.vehicle_counts}
