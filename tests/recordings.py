"""Read run outputs back: rerun recordings with rerun's own reader, tlogs with pymavlink's."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2
from rerun.chunk import RrdReader

import link  # noqa: F401  (MAVLINK20 before pymavlink)


def rrd_row_counts(path: Path) -> Counter:
    """Temporal rows per entity path (static chunks, such as series styling, left out)."""
    counts: Counter = Counter()
    for chunk in RrdReader(path).stream():
        if not chunk.is_static:
            counts[str(chunk.entity_path).lstrip("/")] += chunk.num_rows
    return counts


def rrd_static_paths(path: Path) -> set[str]:
    """The entity paths logged static (the route, series styling)."""
    return {str(c.entity_path).lstrip("/") for c in RrdReader(path).stream() if c.is_static}


def tlog_messages(path: Path) -> list:
    """Every message in a MAVProxy-format tlog, in order, as pymavlink decodes them."""
    log = mavutil.mavlink_connection(str(path), dialect="common", robust_parsing=True)
    out = []
    for _ in range(10_000_000):  # bounded: a tlog of this project holds far fewer
        msg = log.recv_msg()
        if msg is None:
            break
        if msg.get_type() != "BAD_DATA":
            out.append(msg)
    log.close()
    return out


def tlog_without(src: Path, dst: Path, names: set[str]) -> int:
    """Copy a tlog leaving out the messages named (their records whole); returns those left out."""
    ids = {getattr(mavlink2, f"MAVLINK_MSG_ID_{n}") for n in names}
    data, out, dropped, k = src.read_bytes(), bytearray(), 0, 0
    view = memoryview(data)  # a slice of bytes copies the rest of the file: a record each, quadratic
    while k + 8 < len(data):  # a record: 8-byte stamp, then one frame (v2 0xFD or v1 0xFE)
        frame = view[k + 8:k + 8 + 10]  # the header, as far as the message id
        v2 = frame[0] == 0xFD
        size = (12 + frame[1] + (13 if frame[2] & 1 else 0)) if v2 else 8 + frame[1]
        msg_id = int.from_bytes(frame[7:10], "little") if v2 else frame[5]
        if msg_id in ids:
            dropped += 1
        else:
            out += data[k:k + 8 + size]
        k += 8 + size
    dst.write_bytes(bytes(out))
    return dropped


def tlog_counts(path: Path) -> Counter:
    return Counter((msg.get_type(), msg.get_srcComponent()) for msg in tlog_messages(path))


def rrd_series(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(model_time in ns, value) of one scalar entity of a recording, in time order."""
    times, values = [], []
    for chunk in RrdReader(path).stream():
        if chunk.is_static or str(chunk.entity_path).lstrip("/") != entity:
            continue
        batch = chunk.to_record_batch()
        times.append(np.asarray(batch.column("model_time").cast("int64")))
        values.append(np.asarray([v[0] for v in batch.column("Scalars:scalars").to_pylist()], dtype=float))
    if not times:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    t, v = np.concatenate(times), np.concatenate(values)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def rrd_events(path: Path, entity: str = "events") -> list[tuple[int, str]]:
    """(model_time in ns, text) of the TextLog rows of `entity`, in time order."""
    rows: list[tuple[int, str]] = []
    for chunk in RrdReader(path).stream():
        if chunk.is_static or str(chunk.entity_path).lstrip("/") != entity:
            continue
        batch = chunk.to_record_batch()
        rows += zip(batch.column("model_time").cast("int64").to_pylist(),
                    [v[0] for v in batch.column("TextLog:text").to_pylist()], strict=True)
    return sorted(rows)


def rrd_blueprint(path: Path) -> dict[str, dict[str, object]]:
    """The recording's (last) blueprint store: each blueprint entity's last value per component."""
    reader = RrdReader(path)
    stores = reader.blueprints()
    assert stores, f"{path}: no blueprint"
    found: dict[str, dict[str, object]] = {}
    for chunk in reader.stream(store=stores[-1]):
        batch = chunk.to_record_batch()
        # component columns only ("Archetype:field"): log_time holds ns pyarrow cannot convert
        found.setdefault(str(chunk.entity_path), {}).update(
            {name: batch.column(name).to_pylist()[-1] for name in batch.schema.names if ":" in name})
    return found


def rrd_views(path: Path) -> dict[str, tuple[str, list[str]]]:
    """Each view of the recording's blueprint by title: (its class, the entity paths it queries)."""
    bp = rrd_blueprint(path)
    views = {}
    for entity, fields in bp.items():
        if "ViewBlueprint:display_name" in fields:
            (title,) = fields["ViewBlueprint:display_name"]
            (kind,) = fields["ViewBlueprint:class_identifier"]
            query = bp.get(f"{entity}/ViewContents", {}).get("ViewContents:query") or []
            views[title] = (kind, [str(q).lstrip("/") for q in query])
    return views


def rrd_axes(path: Path) -> dict[str, dict[str, object]]:
    """Each time-series view's axes and legend by title: "y" its value range (lo, hi), "x" its
    time range (start, end) in ns, None where the viewer fits them; "legend" the legend's
    visibility and "corner" its corner (None: rerun's default)."""
    bp = rrd_blueprint(path)
    out: dict[str, dict[str, object]] = {}
    for entity, fields in bp.items():
        if fields.get("ViewBlueprint:class_identifier") != ["TimeSeries"]:
            continue
        (title,) = fields["ViewBlueprint:display_name"]
        y = bp.get(f"{entity}/ScalarAxis", {}).get("ScalarAxis:range")
        x = bp.get(f"{entity}/TimeAxis", {}).get("TimeAxis:view_range")
        legend = bp.get(f"{entity}/PlotLegend", {})
        out[title] = {"y": None if y is None else tuple(y[0]),
                      "x": None if x is None else (x[0]["start"], x[0]["end"]),
                      "legend": (legend.get("PlotLegend:visible") or [None])[0],
                      "corner": (legend.get("PlotLegend:corner") or [None])[0]}
    return out


def rrd_statics(path: Path) -> dict[str, dict[str, list]]:
    """Static components per entity path (series names and colours, the route, properties)."""
    found: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            entity = str(chunk.entity_path).lstrip("/")
            found.setdefault(entity, {}).update(chunk.to_record_batch().to_pydict())
    return found


def rrd_texts(path: Path, entity: str = "events") -> list[str]:
    """The TextLog rows of `entity`, in time order."""
    return [text for _, text in rrd_events(path, entity)]
