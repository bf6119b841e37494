"""auv-autopilot: the trajectory-tracking controller as a MAVLink 2 offboard process."""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from autopilot.config import OPTIONS, VEHICLE_MISSION, Settings
from autopilot.control.core import AutopilotCore
from autopilot.controllers.trial import TrialLaw
from autopilot.guidance.trials import format_figures
from autopilot.recording.summary import (
    capture_summary,
    format_summary,
    replay_inputs,
    route_summary,
    tracking_summary,
    write_summary,
)
from autopilot.runtime import preflight
from autopilot.runtime.loop import ControlLoop
from link import signals as sig
from link.description.scenarios import VEHICLE_ONLY, add_preset_arguments, layered
from link.program.clock import WALL
from link.program.files import MAX_INPUT_BYTES, check_output, read_json
from link.program.process import EXIT_OK, ControlLostError, OneLineParser, Stop, run_main, settle_heap
from link.wire.endpoint import Endpoint, own_id
from link.wire.signing import add_signing_args, signing_from

if TYPE_CHECKING:
    from autopilot.recording.layout import Layout
    from autopilot.recording.rerun_stream import Telemetry


def default_run_dir() -> Path:
    """One per process (the pid): two runs started in the same second are not refused as one."""
    return Path("logs") / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"


def parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="auv-autopilot", description=__doc__)
    g = p.add_argument_group("process")
    g.add_argument("--connect", default="udpin:0.0.0.0:14540",
                   help="pymavlink connection string (default: udpin:0.0.0.0:14540)")
    g.add_argument("--system", type=own_id, default=1, help="our system id (default: 1)")
    g.add_argument("--component", type=own_id, default=191,
                   help="our component id (default: 191, MAV_COMP_ID_ONBOARD_COMPUTER)")
    g.add_argument("--run-dir", type=Path, default=None,
                   help="default: logs/<date-time>-<pid>; refused if it holds anything, unless --overwrite")
    g.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run's files in --run-dir, and an existing --tlog")
    g.add_argument("--no-recording", action="store_true", help="no .rrd (summary and trace still written)")
    g.add_argument("--viewer", action="store_true", help="also stream to a spawned rerun viewer")
    g.add_argument("--viewer-url", default=None, help="also stream to a running viewer (gRPC URL)")
    g.add_argument("--truth", type=Path, default=None,
                   help="JSON of true parameter series from a launcher, for the recording only "
                        "(the controller never sees it)")
    g.add_argument("--tlog", type=Path, default=None, help="also write this side's MAVProxy-format tlog here")
    g.add_argument("--dry-run", action="store_true",
                   help="connect, say what the vehicle is (ids, autopilot, version, telemetry rates, the "
                        "actuator profile) and exit without arming")
    add_preset_arguments(p)
    OPTIONS.add_to(p)
    add_signing_args(p)
    return p


def settings_from(args: argparse.Namespace) -> Settings:
    return Settings.from_tables(layered(OPTIONS, args, VEHICLE_ONLY))


def log_truth(tel: Telemetry, path: Path) -> None:
    """{"t": [...], "p_true/1": [...], ...}: drawn beside the estimates, nothing else."""
    data = read_json(path, "--truth", MAX_INPUT_BYTES)  # a launcher's file, read as any user-given one
    try:
        times = [float(t) for t in data.pop("t")]
        series = {name: [float(x) for x in values] for name, values in data.items()}
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise ValueError(f"cannot read --truth {path}: {e}") from None
    for i, t in enumerate(times):
        tel.scalars(t, {name: values[i] for name, values in series.items()})


def link_summary(loop: ControlLoop, wall: float) -> dict[str, Any]:
    h = loop.health
    intervals = np.array(h.step_intervals) if h.step_intervals else np.zeros(1)
    return {**loop.link.stats,
            "mean_step_ms": round(1e3 * float(intervals.mean()), 4),
            # the control phase's rate: what a run's steps cost, without start-up and arming
            "control_steps_per_s": round(1.0 / float(intervals.mean()), 1) if intervals.mean() > 0 else 0.0,
            "p99_step_ms": round(1e3 * float(np.percentile(intervals, 99)), 4),
            "mean_compute_us": round(1e6 * h.compute_s / max(h.steps, 1), 2),
            "wall_s": round(wall, 3)}


def finish(settings: Settings, run_dir: Path, loop: ControlLoop, wall: float) -> dict[str, Any]:
    trace = loop.core.trace()
    np.savez(run_dir / "autopilot_trace.npz", **trace)
    summary = tracking_summary(trace, settings.run.transient)
    authority = loop.core.authority
    summary.update(controller=repr(loop.core.controller), wall_s=wall,
                   steps_per_s=summary["steps"] / wall if wall > 0 else 0.0,
                   link=link_summary(loop, wall),
                   streams={"slowed": loop.streams.results, "restored": loop.streams.restored},
                   recording_counts=loop.recorder.tel.counts(),
                   time=loop.time_bases(),
                   final_terms=loop.core.controller.terms(), safety=loop.safety(),
                   capture=capture_summary(trace, loop.core.captures, authority and authority.limit),
                   route=route_summary(loop.core.navigator),
                   units={"length_m": settings.scale.length, "time_s": settings.scale.time},
                   replay=replay_inputs(settings.actuator, settings.rudders.full_scale,
                                        str(settings.run.reference), _replaced_by(loop.core),
                                        settings.scale, settings.run.dt, settings.loop.map_every,
                                        settings.rudders.limit, settings.rudders.rate_limit))
    if isinstance(loop.core.controller, TrialLaw):
        summary["manoeuvre"] = loop.core.controller.figures()
    write_summary(run_dir / "summary.json", summary)
    describe_run(loop.recorder.tel, summary, loop)
    return summary


def _replaced_by(core: AutopilotCore) -> str | None:
    """What the run flew instead of --reference by name: a route, or a capture plan onto it."""
    if core.navigator is not None:
        return "route"
    return "capture" if core.captures else None


def describe_run(tel: Telemetry, summary: dict[str, Any], loop: ControlLoop) -> None:
    """The summary's figures as the recording's properties."""
    e_y, e_psi = summary[sig.E_Y]["steady"], summary[sig.E_PSI]["steady"]
    link = summary["link"]
    tel.property("summary", {
        "steps": summary["steps"], "t_end": summary["t_end_s"], "steady_from": summary["transient_s"],
        "e_y_rms_steady": e_y["rms"], "e_y_peak_steady": e_y["peak"],
        "e_psi_rms_steady": e_psi["rms"], "e_psi_peak_steady": e_psi["peak"],
        "alpha_s_cmd_peak": summary[sig.ALPHA_S_CMD]["all"]["peak"],
        "alpha_b_cmd_peak": summary[sig.ALPHA_B_CMD]["all"]["peak"],
        "wall_s": summary["wall_s"], "control_steps_per_s": link.get("control_steps_per_s"),
        "p99_step_ms": link.get("p99_step_ms"), "lost": link.get("lost")})
    if loop.vehicle is not None:
        tel.property("vehicle", {"system": loop.vehicle[0], "component": loop.vehicle[1],
                                 "autopilot": loop.session.vehicle_autopilot})


def _fields(obj: object) -> dict[str, object]:
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}  # type: ignore[arg-type]


def _versions() -> dict[str, object]:
    from importlib import metadata

    out: dict[str, object] = {"python": platform.python_version()}
    for dist in ("auv-fuzzy-autopilot", "rerun-sdk", "pymavlink", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def recording_layout(args: argparse.Namespace, settings: Settings, core: AutopilotCore) -> Layout:
    """What the recording's blueprint and properties say of this run (built once, before it)."""
    from autopilot.recording.layout import Layout

    r = settings.rudders
    limit = None if r.limit is None else min(r.limit, r.full_scale)
    props: dict[str, dict[str, object]] = {
        "autopilot": {"law": repr(core.controller), "scenario": getattr(args, "scenario", None),
                      "config": getattr(args, "config", None), "run_dir": args.run_dir},
        "control": _fields(settings.control), "run": _fields(settings.run), "loop": _fields(settings.loop),
        "rudders": _fields(r), "scale": {"length_m": settings.scale.length, "speed_m_s": settings.scale.speed,
                                         "time_s": settings.scale.time},
        "actuator": _fields(settings.actuator), "versions": _versions()}
    link = ("link/rate_hz", "link/gap_max_ms", "link/gap_p99_ms", "link/lost", "link/refused")
    expected = frozenset({*sig.SIGNALS, *core.controller.terms(), "saturated", *link})
    return Layout(rudder_limit=limit, steady_from=settings.run.transient, model_units=not settings.scale.unit,
                  expected=expected, properties=props)


def open_telemetry(args: argparse.Namespace, run_dir: Path, layout: Layout | None = None) -> Telemetry:
    # Imported here, once the link is open: rerun's import takes 0.7 s, and a vehicle's
    # heartbeat sent meanwhile waits in the bound socket instead of being refused.
    from autopilot.recording.rerun_stream import Telemetry

    rrd = None if args.no_recording else run_dir / "autopilot.rrd"
    tel = Telemetry(rrd, spawn_viewer=args.viewer, connect_url=args.viewer_url,
                    recording_name=run_dir.name, layout=layout)
    return tel


# The autopilot polls for datagrams that have been coming within 2 busy waits (0.4 ms), after
# its command and after other datagrams (Endpoint's patience): a lockstep vehicle answers
# within that, and a sleeper's wake-up would cost it the step. A real-time state comes most of
# a period later (0.9 ms at 1 kHz), which a 0.2 ms poll does not reach: sleeping there took the
# 1 kHz run from 30 % to 12 % of a core, its state-to-command latency unchanged within the
# runs' spread (tests/benchmarks/cpu.py; the runs in docs/testing.md, CPU).
PATIENCE = (2.0, 2.0)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)

    def body(stop: Stop) -> int:
        settings = settings_from(args)
        core = settings.core()
        run_dir = args.run_dir or default_run_dir()
        if not args.dry_run:  # a dry run writes nothing
            check_output(run_dir, args.overwrite)
        if args.tlog is not None:
            check_output(args.tlog, args.overwrite)
        settings.wait.apply()  # before the link opens: a refusal leaves nothing behind
        with Endpoint(args.connect, args.system, args.component, tlog=args.tlog, signing=signing_from(args),
                      faults=settings.faults, stop=stop, wait=settings.wait, patience=PATIENCE) as link:
            if args.dry_run:  # nothing recorded, nothing armed
                from autopilot.recording.rerun_stream import (
                    Telemetry as NoRecording,  # (rerun's import: only now)
                )

                dry_run(ControlLoop(settings.loop, core, settings.actuation(), link, NoRecording(None),
                                 scale=settings.scale))
                return EXIT_OK
            # Created once the link is open: a refused start leaves no empty run directory.
            run_dir.mkdir(parents=True, exist_ok=True)
            with open_telemetry(args, run_dir, recording_layout(args, settings, core)) as tel:
                summary = control(args, settings, core, link, tel, run_dir, stop)
        print(format_summary(summary))
        if "manoeuvre" in summary:
            print(format_figures(summary["manoeuvre"], settings.scale.length, settings.scale.time))
        return EXIT_OK

    return run_main("auv-autopilot", body)


def dry_run(loop: ControlLoop) -> None:
    """--dry-run: what the vehicle is, its telemetry and the profile; no arming. Exit 3 if the
    pre-flight check would refuse the run."""
    loop.wait_for_vehicle()
    lines, problem = preflight.survey(loop.session)
    print(preflight.as_text(lines, problem), flush=True)
    if problem is not None:
        raise ControlLostError(problem)


def control(args: argparse.Namespace, settings: Settings, core: AutopilotCore, link: Endpoint,
            tel: Telemetry, run_dir: Path, stop: Stop) -> dict[str, Any]:
    """Run the loop; the summary is written however it ends."""
    if args.truth is not None:
        log_truth(tel, args.truth)
    vehicle_mission = settings.attach_mission if settings.run.mission == VEHICLE_MISSION else None
    geodetic = settings.geodetic_mission()
    loop = ControlLoop(settings.loop, core, settings.actuation(), link, tel, scale=settings.scale,
                       vehicle_mission=vehicle_mission,
                       geodetic=None if geodetic is None else (geodetic, settings.attach_mission))
    start = WALL.now()
    try:
        settle_heap()
        loop.run()
    finally:
        stop.defer()  # a stop from here on must not cut the summary or the recording short
        summary = finish(settings, run_dir, loop, WALL.now() - start)
    loop.check_controlled()
    return summary


if __name__ == "__main__":
    sys.exit(main())
