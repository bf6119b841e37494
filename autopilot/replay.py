"""auv-replay: any tlog into a rerun recording with the live run's entity paths and blueprint.

    auv-replay run/vehicle.tlog [--out FILE.rrd] [--overwrite] [--viewer] [--summary FILE]
                                [--reference NAME|none] [--rudders PRESET] [--full-scale RAD]
                                [--actuator PROFILE --stern-channel N ...]

A tlog of this project (the vehicle's or the autopilot's) or one MAVProxy recorded from a real
vehicle. What the run was told (the actuator profile, its channels and PWM, the full scale,
the reference, the units) comes from the run's summary.json (its `replay` section, which
auv-autopilot writes: autopilot.recording.summary.replay_inputs), read beside the tlog or from
`--summary`; a flag overrides it; without either, the defaults, and the profile is the kind of
the first rudder command in the log.

The states are the live autopilot's (autopilot.runtime.intake, the same code): the vehicle is
the first sender of a vehicle HEARTBEAT, a state its ODOMETRY, or where it sends none (as
ArduPilot) LOCAL_POSITION_NED with the latest ATTITUDE, each checked for plausibility. The
controlled states and their commands:

- `target` (SET_ACTUATOR_CONTROL_TARGET): a command names the state it answered by its
  time_usec: exact in either side's tlog;
- `do-set-actuator`, `do-set-servo`, `rc-override` carry no stamp: a command answers the newest
  state logged before it, the first command after a state only (a neutral resent in a hold
  answers nothing new). Exact for the autopilot's own tlog, whose order is the order it
  received and sent; in the vehicle's, exact wherever the command came back before the
  vehicle's next state (else it is taken for the next state's, and the state it answered
  counts as skipped). A DO_SET_SERVO step is its stern and bow messages, paired;
- control starts once the controller's ARM (COMMAND_LONG 400, param1 1) is accepted and, where
  the profile needs a mode of the vehicle (autopilot.runtime.actuation.ENGAGE), once that
  DO_SET_MODE is accepted: the neutral setpoints before (PX4's proof of life, the neutral sent
  before asking for the mode) are not control. Run time 0 is the first controlled state, as
  in the live run (autopilot.runtime.timebase). A log with no command replays every state;
- as in the live session, nothing the vehicle sent before its first HEARTBEAT, or with it
  (FOUND_WITH_S), is handled.

Commands decode back to rudder angles (Actuation.controls: normalized values times the full
scale; PWM through the inverse of Actuation.to_pwm, so to one PWM us).

The entity paths written are the live recording's whose source is on the wire or in the log:
y, psi, and against the reference y_d, psi_d, e_y, e_psi and map/desired (not when a capture
plan or a route replaced the named reference: the output line says so); alpha_s_cmd,
alpha_b_cmd; the actual rudders alpha_s, alpha_b (ACTUATOR_OUTPUT_STATUS) from the first
controlled state on; map/actual; vehicle/refused/* (the vehicle's SYS_STATUS counters, when
they change, as the live loop's `_on_sys_status`); events (STATUSTEXT, armed, the mode taken,
disarmed); and once a second of the tlog's record stamps link/lost (gaps in the senders'
sequence numbers, by the project's codec), link/refused (the intake's refusals and the states
skipped), link/rate_hz, link/gap_max_ms and link/gap_p99_ms (from the record stamps: the logging process's
wall clock, the autopilot's for its own tlog, the vehicle's for the vehicle's).

Not written, since no tlog holds them: the controller's own terms (mu, nu, the adaptive laws'
estimates p_hat/*, gamma/*, V, Y/*; the true parameters p_true/*), a route's entities
(map/route, map/plan, map/active, map/planned and its events), and the live loop's
wall-clock judgements (the telemetry holds and their events).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.config import ACTUATOR
from autopilot.control.core import to_model, unwrap_yaw
from autopilot.guidance.reference import REFERENCES, Reference, ReferenceName
from autopilot.recording.layout import SATURATED
from autopilot.runtime.actuation import ENGAGE, Actuation, ActuatorConfig, Profile
from autopilot.runtime.intake import Intake, State
from autopilot.runtime.loop import VEHICLE_COUNTERS, printable, rudder_limits
from autopilot.runtime.loop_config import LoopConfig
from autopilot.runtime.session import VEHICLE_TYPES
from autopilot.runtime.timebase import TimeBase
from link import signals as sig
from link.config.options import OptionError, Options, build, merge
from link.description.rudders import RUDDER_PRESETS, WIRE_FULL_SCALE_RAD, Rudders
from link.description.scale import DT_RANGE_MODEL_S, Scale
from link.program.files import MAX_INPUT_BYTES, check_output, read_json
from link.program.process import EXIT_OK, OneLineParser, Stop, run_main
from link.wire import messages as m
from link.wire import sanity
from link.wire.codec import PymavlinkCodec
from link.wire.tlog import read_tlog

ACTUATOR_OPTIONS = Options(ACTUATOR)
RECENT_STATES = 1024  # states a stamped command may name (a command answers a recent one)
# The live session reads the vehicle's first HEARTBEAT, and the rest of the receive it came in,
# for the heartbeat only (autopilot.runtime.session.Session.find): what the vehicle sent with it
# (its housekeeping: HEARTBEAT, then SYS_STATUS, at once) within this many s of it is not the loop's.
FOUND_WITH_S = 2e-3
REPLACED = ("capture", "route")  # what may stand in for the named reference (summary's replaced_by)


@dataclass(frozen=True, slots=True)
class Setup:
    """What the run was told that the wire does not say: from its summary, the flags, defaults."""

    act: Actuation
    profile_given: bool  # else the profile is the kind of the log's first rudder command
    reference: Reference | None
    reference_name: str | None
    replaced_by: str | None  # "capture" or "route": y_d was not the named reference's
    scale: Scale = field(default_factory=Scale)
    dt: float = 1e-3  # model s: the nominal period, until the stamps have measured it
    map_every: int = LoopConfig().map_every


@dataclass(slots=True)
class Record:
    """One message of the log: its record stamp (wall s), the message, and the sequence gaps so far."""

    wall: float
    rx: m.Received
    lost: int


@dataclass(slots=True)
class Facts:
    """Who is who in the log, and from which record on the controller's commands are control."""

    vehicle: tuple[int, int]
    autopilot: int  # the vehicle's HEARTBEAT.autopilot
    controller: tuple[int, int] | None
    control_from: int  # index of the first record whose commands may control
    profile: Profile
    found_from: int = 0  # index of the first record of the vehicle's the live loop would have handled


def records(path: Path) -> list[Record]:
    """Every message of the tlog, decoded by the project's codec, in the log's order."""
    codec, out = PymavlinkCodec(255, 250), []
    for stamp, frame in read_tlog(path):
        for rx in codec.decode(frame, True):
            out.append(Record(stamp * 1e-6, rx, codec.stats.lost))
    return out


PROFILE_OF = {m.MAV_CMD_DO_SET_ACTUATOR: Profile.DO_SET_ACTUATOR,
              m.MAV_CMD_DO_SET_SERVO: Profile.DO_SET_SERVO}


def command_kind(msg: m.Message) -> Profile | None:
    """The profile whose message `msg` is, None for any other message."""
    if isinstance(msg, m.ActuatorTarget):
        return Profile.TARGET
    if isinstance(msg, m.RcOverride):
        return Profile.RC_OVERRIDE
    return PROFILE_OF.get(msg.command) if isinstance(msg, m.CommandLong) else None


def _accepted(msg: m.Message, command: int, to: tuple[int, int]) -> bool:
    return isinstance(msg, m.CommandAck) and msg.command == command \
        and msg.result == m.MAV_RESULT_ACCEPTED and (msg.target_system, msg.target_component) in (to, (0, 0))


def scan(log: list[Record], path: Path, profile: Profile | None) -> Facts:
    """The vehicle, the controller that armed it, the profile, and where control starts."""
    first = next(((i, r) for i, r in enumerate(log) if isinstance(r.rx.msg, m.Heartbeat)
                  and r.rx.msg.type in VEHICLE_TYPES), None)
    if first is None:
        raise ValueError(f"{path}: no vehicle heartbeat in the log")
    vehicle = (first[1].rx.system, first[1].rx.component)
    found = next((i for i in range(first[0] + 1, len(log)) if log[i].wall > first[1].wall + FOUND_WITH_S),
                 len(log))
    autopilot = first[1].rx.msg.autopilot  # type: ignore[attr-defined]
    controller, armed_at, asked = None, None, None
    for i, r in enumerate(log):
        src, msg = (r.rx.system, r.rx.component), r.rx.msg
        arm_command = isinstance(msg, m.CommandLong) and msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM
        if src != vehicle and arm_command:
            asked = src if msg.params[0] == 1.0 else None  # type: ignore[union-attr]
        elif src == vehicle and asked is not None and _accepted(msg, m.MAV_CMD_COMPONENT_ARM_DISARM, asked):
            controller, armed_at = asked, i
            break
    if profile is None:
        kinds = (command_kind(r.rx.msg) for r in log if (r.rx.system, r.rx.component) != vehicle
                 and (controller is None or (r.rx.system, r.rx.component) == controller))
        profile = next((k for k in kinds if k is not None), Profile.TARGET)
    if controller is None:  # a log that began with the vehicle armed: control from the start
        controller = next(((r.rx.system, r.rx.component) for r in log if (r.rx.system, r.rx.component)
                           != vehicle and command_kind(r.rx.msg) is profile), None)
        return Facts(vehicle, autopilot, controller, 0, profile, found)
    start = armed_at + 1  # type: ignore[operator]
    if (autopilot, profile) in ENGAGE:  # control once the mode that applies the commands is taken
        start = next((i + 1 for i in range(start, len(log)) if (log[i].rx.system, log[i].rx.component)
                      == vehicle and _accepted(log[i].rx.msg, m.MAV_CMD_DO_SET_MODE, controller)), start)
    return Facts(vehicle, autopilot, controller, start, profile, found)


@dataclass(slots=True)
class Heard:
    """A state of the vehicle as it came: its order in the log, record stamp and whether it restarted."""

    index: int
    state: State
    wall: float
    restart: bool


class Replayer:
    """The log in order, as the live loop met it: states, commands, outputs, status, texts."""

    def __init__(self, tel: Any, setup: Setup, facts: Facts) -> None:
        self.tel, self.setup, self.facts = tel, setup, facts
        self.act = dataclasses.replace(setup.act, target_system=facts.vehicle[0],
                                       target_component=facts.vehicle[1])
        self.limits = rudder_limits(self.act, setup.scale)
        self._last_command: tuple[float, float, float] | None = None  # (t, alpha_s, alpha_b) replayed
        self.T = setup.scale.time
        self.tb = TimeBase(setup.dt * self.T)
        self.intake = Intake()
        self.intake.vehicle = facts.vehicle
        self.heard: dict[int, Heard] = {}  # recent states by stamp, for stamped commands
        self.newest: Heard | None = None
        self.count = 0  # states heard
        self.last_index = -1  # of the last controlled state
        self.steps = 0
        self.t = 0.0  # run time of the last controlled state (events and status are logged at it)
        self.psi_prev: float | None = None
        self.pair: tuple[Heard | None, dict[str, float]] | None = None  # a DO_SET_SERVO step so far
        self.counts: dict[str, int] = {}
        self.arming: bool | None = None  # the controller's last ARM_DISARM: arm (True) or disarm
        self.disarmed = False
        self.window_start, self.window_steps = 0.0, 0
        self.intervals: list[float] = []
        self.last_arrival: float | None = None
        self.lost = 0
        self.first_stamp_us: int | None = None

    @property
    def controlling(self) -> bool:
        return self.facts.controller is not None

    def run(self, log: list[Record]) -> int:
        for i, r in enumerate(log):
            self.lost = r.lost
            src = (r.rx.system, r.rx.component)
            if src == self.facts.controller:
                self._from_controller(r, i >= self.facts.control_from)
                continue
            if self.controlling and i < self.facts.found_from:
                continue  # before the live session had found the vehicle
            poll = self.intake.sort([r.rx], r.wall, self.tb.period)
            if poll.newest is not None:
                self._heard(poll.newest, r.wall, poll.restart_from_us is not None)
            for msg in poll.others:
                self._other(msg)
        return self.steps

    # --- the vehicle's --------------------------------------------------------------------
    def _heard(self, s: State, wall: float, restart: bool) -> None:
        if restart:
            self.intake.candidate = None
            self.intake.last_us = -1  # as the live loop's _on_restart
        h = self.newest = Heard(self.count, s, wall, restart)
        self.count += 1
        if self.setup.act.cfg.actuator is Profile.TARGET:
            self.heard[s.stamp_us] = h
            if len(self.heard) > RECENT_STATES:
                del self.heard[next(iter(self.heard))]
        if not self.controlling:
            self._control(h, None, wall)  # no commands in the log: every state

    def _other(self, msg: m.Message) -> None:
        if isinstance(msg, m.ActuatorOutputs):
            if self.tb.started and len(msg.outputs) > m.RUDDER_BOW and \
                    sanity.finite(msg.time_s, *msg.outputs[:2]):
                fs = self.act.full_scale  # the actual rudders, as the live loop's _on_outputs
                self.tel.scalars(self.tb.run_time(round(msg.time_s * 1e6)) / self.T,
                                 {sig.ALPHA_S: m.from_normalized(msg.outputs[m.RUDDER_STERN], fs),
                                  sig.ALPHA_B: m.from_normalized(msg.outputs[m.RUDDER_BOW], fs)})
        elif isinstance(msg, m.StatusText):
            level = "WARN" if msg.severity <= m.MAV_SEVERITY_WARNING else "INFO"
            self.tel.event(self.t, f"vehicle: {printable(msg.text)}", level)  # as the live loop tells them
        elif isinstance(msg, m.SysStatus) and (self.arming or self.steps):
            # the live loop reads SYS_STATUS from its ARM on (ControlLoop._on_sys_status)
            counts = dict(zip(VEHICLE_COUNTERS, (msg.errors_comm, *msg.errors_count), strict=True))
            if counts != self.counts:  # as the live loop's _on_sys_status
                self.counts = counts
                self.tel.scalars(self.t, {f"vehicle/refused/{k}": float(v) for k, v in counts.items()})
        elif isinstance(msg, m.CommandAck) and self.facts.controller is not None:
            if _accepted(msg, m.MAV_CMD_COMPONENT_ARM_DISARM, self.facts.controller) and self.arming:
                self.tel.event(self.t, "armed")
            elif _accepted(msg, m.MAV_CMD_DO_SET_MODE, self.facts.controller):
                mode = ENGAGE.get((self.facts.autopilot, self.setup.act.cfg.actuator))
                if mode is not None:
                    self.tel.event(self.t, f"mode {mode[0]}")

    # --- the controller's -----------------------------------------------------------------
    def _from_controller(self, r: Record, control: bool) -> None:
        msg = r.rx.msg
        if isinstance(msg, m.CommandLong) and msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            self.arming = msg.params[0] == 1.0
            if not self.arming and self.steps and not self.disarmed:
                self.disarmed = True
                if self.newest is not None:  # the state the live loop took and found past the run's end
                    self.t = max(self.t, self.tb.run_time(self.newest.state.stamp_us) / self.T)
                self.tel.event(self.t, "disarmed")
            return
        if not control or getattr(msg, "target_system", None) != self.facts.vehicle[0]:
            return
        controls = self.act.controls(msg)
        if not controls:
            return
        profile = self.act.cfg.actuator
        if profile is Profile.TARGET:
            h = self.heard.get(msg.time_usec)  # type: ignore[union-attr, arg-type]
            if h is not None:
                self._control(h, (controls["stern"], controls["bow"]), r.wall)
        elif profile is Profile.DO_SET_SERVO:  # a step's stern and bow messages, paired
            if self.pair is None or controls.keys() & self.pair[1].keys():
                self.pair = (self.newest, {})
            self.pair[1].update(controls)
            h, both = self.pair
            if len(both) == 2:
                self.pair = None
                if h is not None:
                    self._control(h, (both["stern"], both["bow"]), r.wall)
        elif self.newest is not None:
            self._control(self.newest, (controls["stern"], controls["bow"]), r.wall)

    # --- a controlled state, as the live loop's _on_state and Recorder.step ----------------------
    def _control(self, h: Heard, command: tuple[float, float] | None, now: float) -> None:
        if h.index <= self.last_index:
            return  # answered already: a resent or held command
        if self.last_index >= 0 and h.index > self.last_index + 1:
            self.intake.refused["skipped"] += h.index - self.last_index - 1
        self.last_index = h.index
        s, tb = h.state, self.tb
        self.intake.last_us = s.stamp_us  # as the live loop's: newer states are judged against it
        if h.restart and tb.started:
            tb.restart(s.stamp_us)
        tb.take(s.stamp_us)
        if self.first_stamp_us is None:
            self.first_stamp_us = s.stamp_us
        t = self.t = tb.run_time(s.stamp_us) / self.T
        meas, north = s.measurement(t), s.north
        if not self.setup.scale.unit:
            meas, north = to_model(meas, self.setup.scale), north / self.setup.scale.length
        psi = self.psi_prev = unwrap_yaw(meas.psi, self.psi_prev)
        y = meas.y
        values = {sig.Y: y, sig.PSI: psi}
        ref = self.setup.reference(t) if self.setup.reference is not None else None
        if ref is not None:
            values.update({sig.Y_D: ref.y_d, sig.PSI_D: ref.psi_d, sig.E_Y: y - ref.y_d,
                           sig.E_PSI: psi - ref.psi_d})
        if command is not None:
            fs = self.act.full_scale
            alpha = (command[0] * fs, command[1] * fs)
            values.update({sig.ALPHA_S_CMD: alpha[0], sig.ALPHA_B_CMD: alpha[1]})
            last = self._last_command  # the live Recorder.step's judgement, on the commands replayed
            prev, dt = (None, 0.0) if last is None else ((last[1], last[2]), t - last[0])
            values[SATURATED] = 1.0 if self.limits.saturated(alpha[0], alpha[1], prev, dt) else 0.0
            self._last_command = (t, *alpha)
        self.tel.scalars(t, values)
        self.steps += 1
        if self.steps % self.setup.map_every == 1 or self.setup.map_every == 1:
            self.tel.path_point(t, "map/actual", north, y)
            if ref is not None:
                self.tel.path_point(t, "map/desired", north, ref.y_d)
        self._health(h.wall, now, t)

    def _health(self, arrived: float, now: float, t: float) -> None:
        """Once a second of record stamps, the link's figures, as Recorder._health_window."""
        if self.last_arrival is not None:
            self.intervals.append(arrived - self.last_arrival)
        self.last_arrival = arrived
        self.window_steps += 1
        if now - self.window_start >= 1.0:
            rate = self.window_steps / (now - self.window_start) if self.window_start else 0.0
            recent = self.intervals[-self.window_steps:]
            refused = sum(v for k, v in self.intake.refused.items() if "/" not in k)
            figures = {"link/rate_hz": rate, "link/lost": float(self.lost), "link/refused": float(refused)}
            if recent:  # as the live Recorder._close_window
                figures["link/gap_max_ms"] = 1e3 * max(recent)
                figures["link/gap_p99_ms"] = 1e3 * float(np.percentile(recent, 99))
            self.tel.scalars(t, figures)
            self.window_start, self.window_steps = now, 0
            self.intervals = []


# --- what the run was told -------------------------------------------------------------------
def read_summary(path: Path) -> dict[str, Any]:
    """The `replay` section of a run's summary.json ({} for a summary without one)."""
    data = read_json(path, "--summary", MAX_INPUT_BYTES)
    section = data.get("replay", {}) if isinstance(data, dict) else None
    if not isinstance(section, dict):
        raise ValueError(f"--summary {path}: not a run summary (its replay section must be a table)")
    return section


def _number(section: dict[str, Any], key: str, default: float, low: float, high: float, where: Path) -> float:
    value = section.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
        raise ValueError(f"--summary {where}: replay.{key} must be a number in [{low:g}, {high:g}], "
                         f"got {value!r}")
    return float(value)


def setup_from(args: argparse.Namespace, summary: dict[str, Any], where: Path) -> Setup:
    """The summary's, each overridden by a flag given."""
    flags = ACTUATOR_OPTIONS.tables(args).get("actuator", {})
    table = merge(summary.get("actuator") if isinstance(summary.get("actuator"), dict) else {}, flags)
    given = "actuator" in table
    table.setdefault("actuator", Profile.TARGET.value)
    cfg = build(ActuatorConfig, table, "the actuation (summary replay.actuator and flags)")
    full_scale = args.full_scale or RUDDER_PRESETS.get(args.rudders or "", {}).get("full_scale") or \
        _number(summary, "full_scale", WIRE_FULL_SCALE_RAD, 1e-9, 1e9, where)
    if not (math.isfinite(full_scale) and full_scale > 0):
        raise ValueError(f"--full-scale must be positive, got {full_scale}")
    ref = summary.get("reference") if isinstance(summary.get("reference"), dict) else {}
    name, replaced = args.reference, None
    if name is None:
        name, replaced = ref.get("name", ReferenceName.PAPER.value), ref.get("replaced_by")
    if replaced not in (None, *REPLACED) or (name != "none" and name not in set(ReferenceName)):
        raise ValueError(f"--summary {where}: replay.reference must name a reference and what replaced "
                         f"it ({', '.join(REPLACED)} or null), got {ref!r}")
    scale_table = merge(summary.get("scale") if isinstance(summary.get("scale"), dict) else {},
                        {k: v for k, v in (("length", args.vehicle_length), ("speed", args.design_speed))
                         if v is not None})
    dt = _number(summary, "dt", 1e-3, *DT_RANGE_MODEL_S, where)
    map_every = int(_number(summary, "map_every", LoopConfig().map_every, 1, 1e9, where))
    reference = None if name == "none" or replaced is not None else REFERENCES[ReferenceName(name)]
    scale = build(Scale, scale_table, "the scale (summary replay.scale and flags)")
    rudders = _rudders(args, summary, full_scale, where)
    return Setup(Actuation(full_scale, cfg=cfg, rudders=rudders), given, reference,
                 None if name == "none" else name, replaced, scale, dt, map_every)


def _rudders(args: argparse.Namespace, summary: dict[str, Any], full_scale: float, where: Path) -> Rudders:
    """The rudders' limits the recording draws and judges `saturated` by: --rudders' preset, else
    the summary's (none for a summary without them: saturation at the full scale only)."""
    table = summary.get("rudders") if args.rudders is None else RUDDER_PRESETS[args.rudders]
    if not isinstance(table, dict):
        table = {}
    try:
        return Rudders(limit=table.get("limit"), rate_limit=table.get("rate_limit"), full_scale=full_scale)
    except (TypeError, ValueError) as e:
        raise ValueError(f"--summary {where}: replay.rudders: {e}") from None


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-replay", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tlog", type=Path, help="a MAVProxy-format telemetry log")
    p.add_argument("--out", type=Path, help="the recording to write (default: the tlog's name, .rrd); "
                                            "refused if it exists, unless --overwrite")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument("--viewer", action="store_true", help="also open it in a spawned rerun viewer")
    p.add_argument("--summary", type=Path, help="the run's summary.json (default: the one beside the tlog, "
                                                "if there is one); the flags below override it")
    p.add_argument("--reference", choices=[*ReferenceName, "none"],
                   help="the desired trajectory the errors are taken against (default: the summary's, "
                        "else paper)")
    p.add_argument("--rudders", choices=list(RUDDER_PRESETS), help="rudder preset: its wire full scale")
    p.add_argument("--vehicle-length", type=float, help="L, m (default: the summary's, else 1, the paper's)")
    p.add_argument("--design-speed", type=float, help="U, m/s (default: the summary's, else 1)")
    p.add_argument("--full-scale", type=float,
                   help=f"rad of a normalized 1.0 (default: the summary's, else {WIRE_FULL_SCALE_RAD:g})")
    ACTUATOR_OPTIONS.add_to(p)
    return p


def said(setup: Setup, facts: Facts, replayer: Replayer) -> str:
    """What the output line tells beside the count: the commands, run time 0, the reference."""
    profile = facts.profile
    kind = "stamped" if profile.stamped else f"unstamped {profile}"
    text = f"({replayer.steps if facts.controller else 0} {kind} commands)"
    if not profile.stamped and facts.controller is not None:
        text += ", each taken to answer the newest state logged before it"
    if replayer.first_stamp_us is not None:
        text += f"; run time 0 at vehicle time {replayer.first_stamp_us * 1e-6:.6f} s"
    if setup.replaced_by is not None:
        text += (f"; no y_d, psi_d, e_y, e_psi: a {setup.replaced_by} replaced the reference "
                 f"{setup.reference_name} in the run, which its tlogs do not hold")
    return text


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body(stop: Stop) -> int:
        # rerun's import takes 0.7 s: not for --help
        from autopilot.recording.rerun_stream import Layout, Telemetry

        beside = args.tlog.parent / "summary.json"
        where = args.summary or (beside if beside.is_file() else None)
        setup = setup_from(args, {} if where is None else read_summary(where), where or beside)
        out = args.out or args.tlog.with_suffix(".rrd")
        check_output(out, args.overwrite)
        log = records(args.tlog)
        facts = scan(log, args.tlog, setup.act.cfg.actuator if setup.profile_given else None)
        if not setup.profile_given and facts.profile is not setup.act.cfg.actuator:
            try:
                cfg = dataclasses.replace(setup.act.cfg, actuator=facts.profile)
            except OptionError as e:
                raise OptionError(f"the log's commands are {facts.profile}'s: {e}") from None
            setup = dataclasses.replace(setup, act=Actuation(setup.act.full_scale, cfg=cfg),
                                        profile_given=True)
        # The blueprint is built at close from what was logged, as the live run's (recording.layout).
        layout = Layout(rudder_limit=setup.act.rudders.limit if setup.act.rudders else None,
                        model_units=not setup.scale.unit)
        with Telemetry(out, spawn_viewer=args.viewer, recording_name=args.tlog.stem, segment_s=None,
                       layout=layout) as tel:
            replayer = Replayer(tel, setup, facts)
            n = replayer.run(log)
        v = facts.vehicle
        print(f"auv-replay: {n} states of vehicle {v[0]}/{v[1]} {said(setup, facts, replayer)} -> {out}")
        return EXIT_OK

    return run_main("auv-replay", body)


if __name__ == "__main__":
    sys.exit(main())
