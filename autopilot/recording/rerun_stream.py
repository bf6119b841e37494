"""Batched rerun telemetry: every named signal becomes a rerun entity on the ``model_time`` timeline.

One ``rr.log`` of a scalar costs about 40 us, far too much for a control loop running at
thousands of steps per second, so samples are buffered per signal in float64 arrays and sent
with ``send_columns`` when a signal's buffer reaches ``batch_size``, when ``flush()`` is
called, and at ``close()``. With a live viewer attached, everything buffered is also sent
every ``LIVE_FLUSH_INTERVAL_S`` of wall-clock time so the plots keep moving.

A send costs about 100 us a signal whatever its length (rerun's column conversion and call),
so a batch of every signal at once stalled the loop for 3-15 ms (measured): at 1 kHz, a dozen
missed steps. So a full buffer is cut off into a send queue, and each later call that logs a
sample sends one queued signal: the loop pays one send a step at most. Signals cut at the same
moment (those logged together every step) share one time column. `flush()` and `close()` send
everything at once.

Conventions:

* entity path = signal name: the names of ``link.signals`` (``e_y``, ``y_d``, ``alpha_s_cmd``,
  ``alpha_s`` the actual stern rudder, ...) and the controllers' and link's own (``p_hat/3``, ...);
* timeline ``model_time``: a duration, the simulation time in seconds (stored as integer ns);
* path map: entities ``map/<name>`` (``map/actual``, ``map/desired``) hold 2D line segments with
  x = east and y = -north. Rerun's 2D views always draw +y downwards (view coordinates are
  ignored in 2D, rerun issue #1387), so negating north puts north up and east right, as on a
  chart. Each sample adds one two-point segment (previous point -> this point) at its own time;
  the map view shows all segments up to the time cursor, so the path grows as one scrubs without
  ever re-sending old points;
* events (arming, failsafes) are ``TextLog`` rows on entity ``events``, sent at once (they are rare).

Killed (kill -9, power loss) a process cannot write the footer rerun puts at the end of a file,
and ``rerun rrd verify`` refuses a file without one. So, beside the one file finished at
``close()``, the same recording also goes to crash segments: ``<stem>.segments/NNNN-<id>.rrd``
next to the file, a new one every ``segment_s`` (``SEGMENT_S``) of wall time (plus the few
calls that send what was buffered into it first, a signal a call), and the segment finished
(footer written) when the next one opens. After a kill every segment but the newest is a
complete file that verifies and opens in the viewer (together: they share one recording
id); what is at risk is the newest segment, at most ``segment_s`` of wall time plus what
rerun had not yet written. A clean ``close()`` deletes the segments: the main file is complete then.

With no file and no viewer the recorder is a no-op that still counts samples, so tests and
benchmarks can switch logging off without changing the loop.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import shutil
import sys
import threading
import uuid
from array import array
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import Chunk

from autopilot.recording import metrics
from autopilot.recording.layout import (
    ADAPTIVE_TERMS,
    EVENTS_ENTITY,
    LIMIT_LOWER,
    LIMIT_UPPER,
    MAP_ROOT,
    N_PARAMS,
    SATURATED,
    TIMELINE,
    Extent,
    Layout,
    MapFrame,
    blueprint,
    layout_property,
    properties,
)
from link import signals as sig
from link.program.clock import WALL, Clock

logger = logging.getLogger(__name__)

__all__ = ["EVENTS_ENTITY", "MAP_ROOT", "N_PARAMS", "TIMELINE", "Layout", "Telemetry", "TelemetryError",
           "blueprint"]
DEFAULT_VIEWER_PORT = 9876
LIVE_FLUSH_INTERVAL_S = 0.5  # wall-clock latency a live viewer may lag behind the loop
SEGMENT_S = 2.0  # wall s of recording a kill -9 may lose (the crash segments' length)
CLOSE_TIMEOUT_S = 5.0  # how long close() waits for an unreachable viewer before giving up on it

# Role colours, so "desired vs actual" reads the same in every plot.
_DESIRED_RGB = (255, 140, 0)
_ACTUAL_RGB = (30, 120, 255)
_TRUTH_RGB = (150, 150, 150)
_LIMIT_RGB = (220, 40, 40)
_ROUTE_RGB = (170, 170, 170)
_ACTIVE_RGB = (40, 200, 90)
_PLAN_RGB = (190, 110, 255)
_ROLE_COLORS = {  # by a part of the entity path (map/desired, map/actual, p_hat/3, ...)
    "desired": _DESIRED_RGB,
    "planned": _DESIRED_RGB,
    "actual": _ACTUAL_RGB,
    "p_hat": _ACTUAL_RGB,
    "p_true": _TRUTH_RGB,
    "limit": _LIMIT_RGB,
    "route": _ROUTE_RGB,
    "active": _ACTIVE_RGB,
    "plan": _PLAN_RGB,
}
# Signals of link.signals by role: the reference and the commands as desired, the rest as actual.
_SIGNAL_COLORS = {
    **dict.fromkeys((sig.Y_D, sig.PSI_D, sig.ALPHA_S_CMD, sig.ALPHA_B_CMD), _DESIRED_RGB),
    **dict.fromkeys((sig.Y, sig.PSI, sig.ALPHA_S, sig.ALPHA_B), _ACTUAL_RGB),
    "Y/y": _ACTUAL_RGB, "Y/psi": _DESIRED_RGB,  # two channels, two colours far apart
    "gamma/y": _ACTUAL_RGB, "gamma/psi": _DESIRED_RGB,
    "link/gap_max_ms": _LIMIT_RGB, "link/gap_p99_ms": _ACTUAL_RGB,
}
_STEP_SERIES = (SATURATED, "adapting")  # 0/1 flags: drawn as steps
# Map lines: (half-width in UI points, independent of zoom; draw order, higher on top). The
# desired path is wider and beneath the actual one, so that it shows on both sides of it.
_PATH_STYLE = {"map/actual": (1.2, 30.0), "map/desired": (3.0, 20.0), "map/planned": (3.0, 20.0),
               "map/active": (2.5, 15.0), "map/plan": (1.0, 12.0), "map/route": (1.0, 10.0)}
_GRID_RGB, _GRID_RADIUS_UI = (90, 90, 90), 0.4
_MARKER_RADIUS_UI = 5.0
# The live viewer's first layout, before anything is logged: every entity a law may log.
_EXPECTED = frozenset({*sig.SIGNALS, *ADAPTIVE_TERMS, "link/rate_hz", "link/gap_max_ms", "link/gap_p99_ms",
                       "link/lost", "link/refused"})


class TelemetryError(OSError):
    """The rerun recording cannot be written or the recorder is used after close()."""


class _Series:
    """Buffered samples of one scalar signal, as float64 arrays: numpy reads them without a
    copy, and rerun converts a numpy column in 30 us where a list of 1000 floats took 100 us.
    Each buffer sent adds to the signal's extent (the plots' axes): the whole run's and the
    steady window's (t >= steady_from) lowest and highest values, and the samples before the
    window, kept in case the run ends before it (its steady window is then its second half).
    Done as each queued buffer is sent (20-40 us for 5000 samples), not as all are cut at once."""

    __slots__ = ("early", "extent", "sent", "steady", "t", "v")

    def __init__(self) -> None:
        self.t = array("d")
        self.v = array("d")
        self.sent = 0
        self.extent = (math.inf, -math.inf)
        self.steady = (math.inf, -math.inf)
        self.early: list[npt.NDArray[np.float64]] = []  # (n, 2) t, v before steady_from

    def widen(self, t_buffer: array, v_buffer: array, steady_from: float) -> None:
        """A buffer of this signal's samples into its extents."""
        t, v = np.frombuffer(t_buffer), np.frombuffer(v_buffer)
        ok = np.isfinite(v)
        t, v = t[ok], v[ok]
        if not v.size:
            return
        self.extent = _union(self.extent, v)
        late = t >= steady_from
        if late.any():
            self.steady = _union(self.steady, v[late])
        if not late.all():
            self.early.append(np.column_stack((t[~late], v[~late])))

    def final(self, steady_from: float, planned: float) -> Extent | None:
        """The extent, with the steady window from `steady_from` (<= `planned`, the window the
        samples were sorted by)."""
        if not math.isfinite(self.extent[0]):
            return None
        steady = self.steady
        if steady_from < planned:
            for block in self.early:
                late = block[:, 0] >= steady_from
                if late.any():
                    steady = _union(steady, block[late, 1])
        return Extent(*self.extent, steady if math.isfinite(steady[0]) else None)


def _union(span: tuple[float, float], v: npt.NDArray[np.float64]) -> tuple[float, float]:
    return min(span[0], float(v.min())), max(span[1], float(v.max()))


class _Path:
    """Buffered points of one 2D path; ``last`` joins one batch's segments to the next."""

    __slots__ = ("east", "last", "north", "sent", "t")

    def __init__(self) -> None:
        self.t: list[float] = []
        self.north: list[float] = []
        self.east: list[float] = []
        self.last: tuple[float, float] | None = None  # (x, y) in map coordinates
        self.sent = 0


def _duration_column(t: Sequence[float]) -> rr.TimeColumn:
    # Rounded to integer ns here: rerun truncates float seconds from numpy arrays (0.3 s -> 299999999 ns)
    # and converts plain lists element by element in Python (about 1 us each).
    ns = np.rint(np.asarray(t, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.view("timedelta64[ns]"))


def _viewer_executable() -> str | None:
    # rerun looks only on PATH, which misses the venv's own viewer when the venv is not activated.
    beside_python = Path(sys.executable).with_name("rerun")
    if shutil.which("rerun") is None and beside_python.exists():
        return str(beside_python)
    return None


def _series_color(name: str) -> tuple[int, int, int] | None:
    if name in _SIGNAL_COLORS:
        return _SIGNAL_COLORS[name]
    for part in name.split("/"):
        color = _ROLE_COLORS.get(part)
        if color is not None:
            return color
    return None


def _segments(path: _Path) -> npt.NDArray[np.float64]:
    """Two-point strips (n, 2, 2): each buffered point joined to the one before it."""
    xy = np.column_stack((path.east, np.negative(path.north)))
    first = np.asarray(path.last if path.last is not None else xy[0], dtype=np.float64)
    previous = np.vstack((first[np.newaxis, :], xy[:-1]))
    return np.stack((previous, xy), axis=1)


class Telemetry:
    """Rerun recorder for named signals, batched per signal, on its own ``RecordingStream``.

    ``rrd_path`` saves to a file (its directory is created); ``spawn_viewer`` starts a local
    viewer, ``connect_url`` streams to a running one (``rerun+http://host:9876/proxy``); file and
    viewer can be combined. Use as a context manager, or call ``close()``, so the file is complete.
    Not thread-safe: call it from the control loop's thread only.
    """

    def __init__(
        self,
        rrd_path: Path | None,
        *,
        spawn_viewer: bool = False,
        connect_url: str | None = None,
        application_id: str = "auv_autopilot",
        recording_name: str | None = None,
        batch_size: int = 5000,
        clock: Clock = WALL,
        segment_s: float | None = SEGMENT_S,
        layout: Layout | None = None,
    ) -> None:
        self._clock = clock  # wall time: when a live viewer is flushed to
        self.layout = layout or Layout()  # units, limits, properties: what the blueprint needs
        if batch_size < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        if spawn_viewer and connect_url is not None:
            raise ValueError(f"give spawn_viewer or connect_url ({connect_url!r}), not both")
        self.rrd_path = None if rrd_path is None else Path(rrd_path)
        self._batch_size = batch_size
        self._series: dict[str, _Series] = {}
        self._paths: dict[str, _Path] = {}
        self._n_events = 0
        self._closed = False
        self._live = spawn_viewer or connect_url is not None
        self._next_live_flush = self._clock.now() + LIVE_FLUSH_INTERVAL_S
        self._queue: deque[tuple[str, array, array]] = deque()  # cut-off (name, t, v): one sent a call
        self._times: dict[bytes, rr.TimeColumn] = {}  # time columns of the queued batches, by their times
        self._rotation_due = False  # a crash segment starts once the queue is sent
        self._rec: rr.RecordingStream | None = None
        # Crash segments (see the module's docstring): a second stream of the same recording.
        self._segment_s = segment_s if self.rrd_path is not None and segment_s else None
        self._seg: rr.RecordingStream | None = None
        self._seg_files: list[Path] = []
        self._statics: dict[str, object] = {}  # static archetypes by entity, sent to each new segment
        self._finishing: list[threading.Thread] = []  # rotations under way (_rotate)
        self._next_segment = math.inf
        self._timed = self._live or self._segment_s is not None  # scalars() looks at the clock
        self._app, self._name = application_id, recording_name
        self._span = (math.inf, -math.inf)  # model s of the scalars cut so far (the limit lines' length)
        self._extent = [math.inf, math.inf, -math.inf, -math.inf]  # map x0, y0, x1, y1 drawn so far
        self._map_start: tuple[float, float] | None = None  # map/actual's first point (x, y)
        if self.rrd_path is not None or self._live:
            self._rec = self._open(application_id, recording_name, spawn_viewer, connect_url)
        if self._segment_s is not None and self._rec is not None:
            self._rotate()

    def _open(
        self, application_id: str, recording_name: str | None, spawn_viewer: bool, connect_url: str | None
    ) -> rr.RecordingStream:
        # A fresh recording id per recorder: rerun's default id is shared by the whole process,
        # which would merge two runs into one recording in a live viewer.
        self._recording_id = str(uuid.uuid4())
        rec = rr.RecordingStream(application_id, recording_id=self._recording_id)
        if spawn_viewer:
            self._spawn(rec)
            connect_url = f"rerun+http://127.0.0.1:{DEFAULT_VIEWER_PORT}/proxy"
        self._set_sinks(rec, connect_url)
        if recording_name is not None:
            rec.send_recording_name(recording_name)
        self._rec = rec
        for group, values in properties(self.layout).items():
            self._log_static(f"__properties/{group}", values)
        if self._live:  # the final layout, from what was logged, comes at close()
            rec.send_blueprint(self._first_blueprint())
        return rec

    def _first_blueprint(self) -> rrb.Blueprint:
        return blueprint(self.layout.expected or _EXPECTED, self.layout)

    def _set_sinks(self, rec: rr.RecordingStream, connect_url: str | None) -> None:
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if self.rrd_path is not None:
            try:
                self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise TelemetryError(f"cannot write rerun recording {self.rrd_path}: {err}") from err
            sinks.append(rr.FileSink(self.rrd_path))
        if connect_url is not None:
            try:
                sinks.append(rr.GrpcSink(connect_url))
            except RuntimeError as err:  # rerun reports a malformed URL as RuntimeError
                raise ValueError(f"bad rerun viewer url {connect_url!r}: {err}") from err
        try:
            rec.set_sinks(*sinks)  # opens the file; the gRPC sink connects in the background
        except RuntimeError as err:  # rerun reports file errors as RuntimeError
            raise TelemetryError(f"cannot write rerun recording {self.rrd_path}: {err}") from err

    @staticmethod
    def _spawn(rec: rr.RecordingStream) -> None:
        # Without a display the viewer dies at once, yet rerun waits about 10 s for it to listen.
        if sys.platform.startswith("linux") and not (
            os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        ):
            raise TelemetryError(
                "cannot spawn the rerun viewer: no display (DISPLAY and WAYLAND_DISPLAY unset)"
            )
        try:
            rr.spawn(
                port=DEFAULT_VIEWER_PORT, connect=False, executable_path=_viewer_executable(), recording=rec
            )
        except (OSError, RuntimeError) as err:  # rerun's message runs to many lines; keep the first
            first_line = str(err).strip().splitlines()[0]
            raise TelemetryError(
                f"cannot spawn the rerun viewer on port {DEFAULT_VIEWER_PORT}: {first_line}"
            ) from err

    # --- samples ------------------------------------------------------------------------------

    def scalar(self, t: float, name: str, value: float) -> None:
        """Buffer one sample of signal ``name`` at model time ``t`` (s)."""
        self.scalars(t, {name: value})

    def scalars(self, t: float, values: Mapping[str, float]) -> None:
        """Buffer one sample of each signal in ``values`` at model time ``t`` (s)."""
        self._check_open()
        # Inlined scalar(): this is the per-step hot path, called with a few dozen signals.
        all_series = self._series
        batch_size = self._batch_size
        for name, value in values.items():
            series = all_series.get(name) or self._new_series(name)
            series.t.append(t)
            series.v.append(value)
            if len(series.t) >= batch_size:
                self._cut(name, series)
        if self._queue:
            self._send_queued()
        if self._timed:
            self._flush_if_due()

    def path_point(self, t: float, name: str, north: float, east: float) -> None:
        """Buffer one point (m, NED) of path ``name`` (``map/actual``, ``map/desired``) at time ``t``."""
        self._check_open()
        path = self._paths.get(name) or self._new_path(name)
        path.t.append(t)
        path.north.append(north)
        path.east.append(east)
        if len(path.t) >= self._batch_size:
            self._send_path(name, path)

    def polyline(self, name: str, north: Sequence[float], east: Sequence[float], t: float | None = None,
                 points: bool = False) -> None:
        """A whole line (m, NED) at once: static (t None: a route), or as of time ``t`` (a plan,
        replaced by the next one); ``points`` marks its vertices (waypoints)."""
        self._check_open()
        if self._rec is None or len(north) < 2:
            return
        xy = np.column_stack((np.asarray(east, dtype=np.float64), -np.asarray(north, dtype=np.float64)))
        self._widen(xy)
        if t is None:
            self._log_static(name, rr.LineStrips2D([xy], **self._path_fields(name)))
            if points:
                labels = [f"WP{k}" for k in range(len(xy))]
                self._log_static(f"{name}/waypoints", rr.Points2D(
                    xy, radii=rr.components.Radius.ui_points(4.0), colors=_ROUTE_RGB, labels=labels,
                    show_labels=True, draw_order=31.0))
            return
        if name not in self._statics:
            self._style_path(name)
        self._send(name, [_duration_column([t])], rr.LineStrips2D.columns(strips=xy[np.newaxis]))

    def property(self, group: str, values: Mapping[str, object]) -> None:
        """A group of the recording's properties (rerun's recording properties), e.g. the summary."""
        self._check_open()
        if self._rec is not None:
            for name, archetype in properties(Layout(properties={group: values})).items():
                self._log_static(f"__properties/{name}", archetype)

    def describe(self, **changes: object) -> None:
        """Change the layout's fields (Layout) before close() lays out the final blueprint."""
        self.layout = dataclasses.replace(self.layout, **changes)  # type: ignore[arg-type]

    def event(self, t: float, text: str, level: str = "INFO") -> None:
        """Record an event (arming, failsafe, ...) at model time ``t``; sent at once."""
        self._check_open()
        self._n_events += 1
        if self._rec is not None:
            self._send(EVENTS_ENTITY, [_duration_column([t])], rr.TextLog.columns(text=[text], level=[level]))

    def counts(self) -> dict[str, int]:
        """Samples accepted per name (sent or still buffered); events count under ``events``."""
        counts = {name: s.sent + len(s.t) for name, s in self._series.items()}
        counts.update({name: p.sent + len(p.t) for name, p in self._paths.items()})
        if self._n_events:
            counts[EVENTS_ENTITY] = self._n_events
        return counts

    # --- sending ------------------------------------------------------------------------------

    def flush(self) -> None:
        """Send everything buffered to the recording (does not wait for it to reach the file)."""
        self._cut_all()
        while self._queue:
            self._send_queued()
        self._send_paths()
        self._next_live_flush = self._clock.now() + LIVE_FLUSH_INTERVAL_S

    def close(self) -> None:
        """Flush, then finish the recording so the .rrd is complete; later calls do nothing."""
        if self._closed:
            return
        if self._rec is not None:
            self._draw_limits()
        self.flush()
        if self._rec is not None:
            self._finish_map()
            if math.isfinite(self._span[1]):  # the summary's steady window (a short run: its second half)
                self._describe_extents()
            frame = self._frame()
            self.property("layout", layout_property(self.layout, frame))
            self._rec.send_blueprint(blueprint(self.counts(), self.layout, frame))
        self._closed = True
        if self._rec is None:
            return
        rec, self._rec = self._rec, None
        try:
            rec.flush(timeout_sec=CLOSE_TIMEOUT_S if self._live else math.inf)
        except RuntimeError as err:  # an unreachable viewer; the file sink is still finished below
            logger.warning("rerun viewer did not take all telemetry: %s", err)
        rec.disconnect()
        self._close_segments()

    def __enter__(self) -> Telemetry:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"Telemetry({self.rrd_path}, live={self._live}, closed={self._closed}, "
            f"signals={len(self._series)}, paths={len(self._paths)})"
        )

    # --- internals ----------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise TelemetryError(f"telemetry {self.rrd_path} is closed")

    def _flush_if_due(self) -> None:
        now = self._clock.now()
        if now >= self._next_segment and not self._rotation_due:
            # everything so far into this segment (a send a call), then the next segment
            self._cut_all()
            self._rotation_due = True
            self._rotate_if_sent()
        elif self._live and now >= self._next_live_flush:
            self._cut_all()
            self._next_live_flush = now + LIVE_FLUSH_INTERVAL_S

    def _cut(self, name: str, series: _Series) -> None:
        """Hand a signal's buffer to the send queue; the signal starts a new one."""
        self._queue.append((name, series.t, series.v))
        lo, hi = self._span
        self._span = (min(lo, series.t[0]), max(hi, series.t[-1]))
        series.sent += len(series.t)
        series.t = array("d")
        series.v = array("d")

    def _cut_all(self) -> None:
        for name, series in self._series.items():
            if series.t:
                self._cut(name, series)

    def _send_queued(self) -> None:
        """Send the oldest queued buffer; after the last, a due segment rotation."""
        name, t, v = self._queue.popleft()
        self._series[name].widen(t, v, self.layout.steady_from)
        if self._rec is not None:
            key = t.tobytes()
            column = self._times.get(key)
            if column is None:
                column = self._times[key] = _duration_column(t)
            self._send(name, [column], rr.Scalars.columns(scalars=np.frombuffer(v)))
        if not self._queue:
            self._times.clear()
            self._rotate_if_sent()

    def _rotate_if_sent(self) -> None:
        if self._rotation_due and not self._queue:
            self._send_paths()
            self._rotation_due = False
            self._rotate()

    def _send(self, entity: str, indexes: list[rr.TimeColumn], columns: object) -> None:
        assert self._rec is not None
        if self._seg is None:
            self._rec.send_columns(entity, indexes=indexes, columns=columns)  # type: ignore[arg-type]
            return
        # Converted once for both streams: send_columns converts on every call (77 us a signal
        # of 100 samples, measured), a chunk made once is sent in 5-40 us.
        chunk = Chunk.from_columns(entity, indexes, columns)  # type: ignore[arg-type]
        rr.send_chunks(chunk, recording=self._rec)
        rr.send_chunks(chunk, recording=self._seg)

    def _log_static(self, entity: str, archetype: object) -> None:
        assert self._rec is not None
        self._rec.log(entity, archetype, static=True)  # type: ignore[arg-type]
        if self._segment_s is not None:
            self._statics[entity] = archetype
            if self._seg is not None:
                self._seg.log(entity, archetype, static=True)  # type: ignore[arg-type]

    def _rotate(self) -> None:
        """Start the next crash segment: the segments' stream swaps its file sink, which finishes
        the previous file (its footer written: a complete file from then on). Done on a thread
        of its own: the swap flushes the stream and finishes a file, milliseconds (1-4 ms
        measured, more on a busy machine) that a control loop at 100 Hz must not stall for.
        Every sample goes to the one file that is the sink when it is sent, so the segments
        leave no gap. One stream for all the segments: rerun 0.41 keeps two threads and about
        0.4 MB alive for every RecordingStream ever made, disconnected or not (2 threads and
        430 kB a stream, measured over 200), which a stream a segment grew without bound."""
        assert self.rrd_path is not None and self._segment_s is not None
        directory = self.rrd_path.with_name(self.rrd_path.stem + ".segments")
        path = directory / f"{len(self._seg_files):04d}-{self._recording_id[:8]}.rrd"
        self._seg_files.append(path)
        self._next_segment = self._clock.now() + self._segment_s
        if self._seg is None:  # at the start, before any loop: the first segment is there when it returns
            self._start_segments(path)
            return
        before = [t for t in self._finishing if t.is_alive()]  # rotations take effect in order
        thread = threading.Thread(target=self._open_segment, args=(path, dict(self._statics), before),
                                  name="rrd-segment", daemon=True)
        thread.start()
        self._finishing = [*before, thread]

    def _start_segments(self, path: Path) -> None:
        """The segments' stream, on its first file, with the layout (sent in the first segment
        only: it costs 5 ms, measured; later segments open with rerun's default layout, their
        styles, the statics, still sent)."""
        seg = rr.RecordingStream(self._app, recording_id=self._recording_id)
        if self._sink_segment(seg, path):
            seg.send_blueprint(self._first_blueprint())
            self._describe_segment(seg, self._statics)
            self._seg = seg

    def _open_segment(self, path: Path, statics: dict[str, object], before: list[threading.Thread]) -> None:
        for thread in before:
            thread.join(CLOSE_TIMEOUT_S)
        seg = self._seg
        if seg is not None and self._sink_segment(seg, path):  # None: closed meanwhile (close() joins first)
            self._describe_segment(seg, statics)

    def _sink_segment(self, seg: rr.RecordingStream, path: Path) -> bool:
        """`seg` into the file `path` (the file it wrote finished); False: the segments stop."""
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            seg.set_sinks(rr.FileSink(path))
        except (OSError, RuntimeError) as err:  # the main file goes on; only the crash copy stops
            logger.warning("rerun crash segments stopped: cannot write %s: %s", path, err)
            self._segment_s, self._next_segment = None, math.inf
            self._timed = self._live
            self._seg_files.remove(path)  # never written: not ours to delete at close
            return False
        return True

    def _describe_segment(self, seg: rr.RecordingStream, statics: dict[str, object]) -> None:
        """What each file carries beside its samples: the recording's name and the statics."""
        if self._name is not None:
            seg.send_recording_name(self._name)
        for entity, archetype in statics.items():
            seg.log(entity, archetype, static=True)  # type: ignore[arg-type]

    def settle(self) -> None:
        """Wait for the segment rotations under way (close() does; so may a test)."""
        for thread in self._finishing:
            thread.join(CLOSE_TIMEOUT_S)
        self._finishing = []

    def _close_segments(self) -> None:
        """The main file is complete: the crash segments are not needed any more."""
        self.settle()
        seg, self._seg = self._seg, None
        if seg is not None:
            seg.flush(timeout_sec=CLOSE_TIMEOUT_S)
            seg.disconnect()
        for path in self._seg_files:
            with contextlib.suppress(OSError):  # moved or replaced meanwhile: the main file is what counts
                path.unlink(missing_ok=True)
        if self._seg_files:
            with contextlib.suppress(OSError):  # not ours alone (another run's segments), or gone
                self._seg_files[0].parent.rmdir()
        self._seg_files = []

    def _new_series(self, name: str) -> _Series:
        series = self._series[name] = _Series()
        if self._rec is not None:
            color = _series_color(name)
            fields: dict[str, object] = {"names": self.layout.legend(name)}
            if color is not None:
                fields["colors"] = color
            if name in _STEP_SERIES:
                fields["interpolation_mode"] = "StepAfter"
            self._log_static(name, rr.SeriesLines(**fields))  # type: ignore[arg-type]
        return series

    def _new_path(self, name: str) -> _Path:
        path = self._paths[name] = _Path()
        if self._rec is not None and name not in self._statics:
            self._style_path(name)
        return path

    @staticmethod
    def _path_fields(name: str) -> dict[str, object]:
        width, order = _PATH_STYLE.get(name, (1.2, 25.0))
        return {"colors": _series_color(name) or _ACTUAL_RGB,
                "radii": rr.components.Radius.ui_points(width), "draw_order": order}

    def _style_path(self, name: str) -> None:
        if self._rec is not None:
            self._log_static(name, rr.LineStrips2D.from_fields(**self._path_fields(name)))  # type: ignore[arg-type]

    def _widen(self, xy: npt.NDArray[np.float64]) -> None:
        """Grow the map's extent (map coordinates) by these points."""
        if xy.size:
            lo, hi = xy.min(axis=0), xy.max(axis=0)
            e = self._extent
            self._extent = [min(e[0], lo[0]), min(e[1], lo[1]), max(e[2], hi[0]), max(e[3], hi[1])]

    def _frame(self) -> MapFrame | None:
        x0, y0, x1, y1 = self._extent
        if not (math.isfinite(x0) and math.isfinite(x1)):
            return None
        return MapFrame((float(x0), float(x1)), (float(y0), float(y1)))

    def _draw_limits(self) -> None:
        """The rudders' angle limit as two lines over the run, beside the rudders' plots."""
        limit = self.layout.rudder_limit
        rudders = (sig.ALPHA_S_CMD, sig.ALPHA_B_CMD, sig.ALPHA_S, sig.ALPHA_B)
        if limit is None or not any(name in self._series for name in rudders):
            return
        lo, hi = self._span
        for series in self._series.values():
            if series.t:
                lo, hi = min(lo, series.t[0]), max(hi, series.t[-1])
        for t in (lo, hi):
            self.scalars(t, {LIMIT_UPPER: limit, LIMIT_LOWER: -limit})

    def _describe_extents(self) -> None:
        """The steady window (the summary's) and every signal's extent, for the plots' axes."""
        planned = self.layout.steady_from
        steady = metrics.steady_start(np.array([self._span[1]]), planned)
        extents = {name: e for name, s in self._series.items() if (e := s.final(steady, planned)) is not None}
        self.describe(steady_from=steady, extents=extents, span=self._span)

    def _finish_map(self) -> None:
        """Start and end markers on the vehicle's track, and a grid over the map's extent."""
        track = self._paths.get("map/actual")
        frame = self._frame()
        if track is None or track.last is None or self._map_start is None or frame is None:
            return
        marker = rr.components.Radius.ui_points(_MARKER_RADIUS_UI)
        for entity, xy, label, color in (("map/start", self._map_start, "start", _ACTIVE_RGB),
                                         ("map/end", track.last, "end", _LIMIT_RGB)):
            self._log_static(entity, rr.Points2D([xy], radii=marker, colors=color, labels=label,
                                                 show_labels=True, draw_order=40.0))
        grid = rr.components.Radius.ui_points(_GRID_RADIUS_UI)
        lines = rr.LineStrips2D(frame.grid(), colors=_GRID_RGB, radii=grid, draw_order=0.0)
        self._log_static("map/grid", lines)

    def _send_paths(self) -> None:
        for name, path in self._paths.items():
            if path.t:
                self._send_path(name, path)

    def _send_path(self, name: str, path: _Path) -> None:
        strips = _segments(path)
        if name == "map/actual" and path.last is None:
            self._map_start = (float(strips[0, 0, 0]), float(strips[0, 0, 1]))
        self._widen(strips[:, 1, :])
        if self._rec is not None:
            self._send(name, [_duration_column(path.t)], rr.LineStrips2D.columns(strips=strips))
        path.last = (float(strips[-1, 1, 0]), float(strips[-1, 1, 1]))
        path.sent += len(path.t)
        path.t = []
        path.north = []
        path.east = []
