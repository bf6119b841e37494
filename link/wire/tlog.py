"""Telemetry log in the format MAVProxy writes: per packet, an 8-byte big-endian wall-clock
timestamp in microseconds since the Unix epoch, then the raw MAVLink packet.

Records are kept in memory until `flush()` and then go to the file in one unbuffered write
of whole records. The endpoint flushes when it has nothing to do but wait for the peer: one
system call a step instead of one a packet, and off the step's path. So a process killed at
any moment (kill -9 included: the kernel finishes a write it has begun) leaves a log that is
whole up to its last flushed record, losing at most the packets since its last wait;
pymavlink's mavlogfile reads it. A short write (a full disk) is cut back to the last whole
record and ends the log, with a warning, rather than leave a torn one. At most `MAX_PENDING`
records wait in memory, so a writer nobody flushes stays bounded.

With signing on, the log holds signed frames (replayable, within the signing rules' limits,
and material for an offline attack on the key), so it is private: `private=True` makes it
mode 0600 from the moment it exists, whatever the umask, and an older log it truncates too.
"""

from __future__ import annotations

import logging
import os
import struct
from pathlib import Path

from link.program.clock import WALL, Clock
from link.program.files import MAX_INPUT_BYTES, open_private, read_regular

_STAMP = struct.Struct(">Q")
MAX_PENDING = 256  # records kept before a flush is forced
log = logging.getLogger(__name__)


class TlogWriter:
    def __init__(self, path: Path | str, clock: Clock = WALL, private: bool = False) -> None:
        self.path, self.clock = Path(path), clock
        self.path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND | os.O_CLOEXEC
        self._fd: int | None = open_private(self.path, flags) if private else os.open(self.path, flags, 0o644)
        self.records = 0  # records in the file
        self._size = 0
        self._pending: list[bytes] = []  # stamp, packet, stamp, packet, ...

    def write(self, packet: bytes, wall_time: float | None = None) -> None:
        """Keep one record, stamped now (or at `wall_time`, Unix s), for the next flush()."""
        if self._fd is None:
            return
        stamp = int((self.clock.unix() if wall_time is None else wall_time) * 1e6)
        pending = self._pending
        pending.append(_STAMP.pack(stamp))
        pending.append(packet)
        if len(pending) >= 2 * MAX_PENDING:
            self.flush()

    def flush(self) -> None:
        """The records kept so far, to the file in one write."""
        pending = self._pending
        if not pending or self._fd is None:
            return
        data = b"".join(pending)
        count = len(pending) // 2
        pending.clear()
        try:
            written = os.write(self._fd, data)
        except OSError as e:
            self._give_up(e.strerror)
            return
        if written != len(data):
            self._give_up("short write")
            return
        self._size += written
        self.records += count

    def _give_up(self, reason: str | None) -> None:
        log.warning("telemetry log %s stopped after %d records: %s", self.path, self.records, reason)
        assert self._fd is not None
        try:
            os.ftruncate(self._fd, self._size)
        finally:
            os.close(self._fd)
            self._fd = None

    def close(self) -> None:
        self.flush()
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TlogError(ValueError):
    """A file that is not a tlog (a record that is no MAVLink frame)."""


def read_tlog(path: Path | str, max_records: int = 50_000_000) -> list[tuple[int, bytes]]:
    """The records of a tlog (MAVProxy's format: this module's, or a real vehicle's): (wall-clock
    us since the epoch, one MAVLink 1 or 2 frame). A record cut short at the end (a writer
    killed mid-write) ends the list; a record that is not a frame raises TlogError. The file is
    read as every user-given input is (link.program.files.read_regular): a FIFO, a device or a
    file over MAX_INPUT_BYTES is refused before a byte is read."""
    data = read_regular(path, "tlog", MAX_INPUT_BYTES)
    out: list[tuple[int, bytes]] = []
    i, n = 0, len(data)
    while i + _STAMP.size + 3 <= n and len(out) < max_records:
        (stamp,) = _STAMP.unpack_from(data, i)
        j = i + _STAMP.size
        magic, length = data[j], data[j + 1]
        if magic == 0xFD:  # MAVLink 2: 10-byte header, CRC, a 13-byte signature if flagged
            size = 10 + length + 2 + (13 if data[j + 2] & 1 else 0)
        elif magic == 0xFE:  # MAVLink 1: 6-byte header, CRC
            size = 6 + length + 2
        else:
            raise TlogError(f"{path}: byte {j} is 0x{magic:02x}, not the start of a MAVLink frame "
                            f"(not a tlog?)")
        if j + size > n:
            break
        out.append((stamp, data[j:j + size]))
        i = j + size
    return out
