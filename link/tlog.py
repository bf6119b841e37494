"""Telemetry log in the format MAVProxy writes: per packet, an 8-byte big-endian wall-clock
timestamp in microseconds since the Unix epoch, then the raw MAVLink packet.

Each record goes to the file in one unbuffered write, so a process killed at any moment
leaves a log that is whole up to its last record; pymavlink's mavlogfile reads it.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path

_STAMP = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        self.records = 0

    def write(self, packet: bytes, wall_time: float | None = None) -> None:
        if self._fd is None:
            return
        stamp = int((time.time() if wall_time is None else wall_time) * 1e6)
        os.write(self._fd, _STAMP.pack(stamp) + packet)
        self.records += 1

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
