"""Files both programs read and write: user-given inputs read safely, outputs never clobbered.

An input (a config, a tlog to replay) is opened without blocking (O_NONBLOCK: a FIFO returns at
once instead of waiting for a writer) and checked on the open descriptor before a byte is read:
a regular file (a symlink's target counts), at most a stated size (/dev/zero, a device or a
huge file is refused without reading it). A signing key (link.wire.signing) is read so too,
owner-only besides.

An output (a run directory, a recording, a tlog) that already exists is refused unless the
program was given `--overwrite`: a second run never replaces a first one's files silently.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

MAX_CONFIG_BYTES = 1 << 20  # a config file is a few kB; 1 MiB is far beyond any real one
MAX_INPUT_BYTES = 1 << 31  # 2 GiB: a tlog to replay (read whole into memory)
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


class InputFileError(ValueError):
    """A user-given file that cannot be read as one: missing, not a regular file, too large."""


class OutputExistsError(ValueError):
    """An output that exists already, without --overwrite."""


def read_regular(path: Path | str, what: str, max_bytes: int = MAX_CONFIG_BYTES,
                 private: bool = False) -> bytes:
    """The bytes of a regular file of at most `max_bytes`, checked before it is read; with
    `private`, refused when group or others may read or write it (a signing key, as ssh does)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise InputFileError(f"cannot read {what} {path}: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = next((name for test, name in _KINDS if test(st.st_mode)), "not a regular file")
            raise InputFileError(f"{what} {path} is {kind}, not a regular file")
        if private and st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            mode = stat.S_IMODE(st.st_mode)
            raise InputFileError(f"{what} {path} is accessible by others (mode {mode:04o}); "
                                 f"run: chmod 600 {path}")
        if st.st_size > max_bytes:
            raise InputFileError(f"{what} {path} is too large ({st.st_size} bytes, at most {max_bytes})")
        data = _read_at_most(fd, max_bytes + 1)  # +1: a file that grew since fstat is seen
    except OSError as e:
        raise InputFileError(f"cannot read {what} {path}: {e.strerror or e}") from None
    except MemoryError:
        raise InputFileError(f"{what} {path} is too large to read ({st.st_size} bytes)") from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:
        raise InputFileError(f"{what} {path} is too large (more than {max_bytes} bytes)")
    return data


def _read_at_most(fd: int, limit: int) -> bytes:
    chunks, size = [], 0
    while size < limit:  # bounded: each pass reads at least a byte or ends
        chunk = os.read(fd, min(limit - size, 1 << 24))
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks)


def read_json(path: Path | str, what: str, max_bytes: int = MAX_CONFIG_BYTES) -> Any:
    """A JSON document from a user-given file (read_regular), its errors in one line."""
    text = read_regular(path, what, max_bytes)
    try:
        return json.loads(text)
    except RecursionError:  # json recurses per nesting level
        raise InputFileError(f"{what} {path} is nested too deeply") from None
    except ValueError as e:
        raise InputFileError(f"{what} {path} is not JSON: {e}") from None


def check_output(path: Path | str, overwrite: bool, flag: str = "--overwrite") -> None:
    """Refuse an output file that exists, or an output directory that holds anything, unless
    `overwrite`. Called before anything of the run is written."""
    path = Path(path)
    if overwrite or not os.path.lexists(path):
        return
    if path.is_dir() and not path.is_symlink():
        try:
            held = sum(1 for _ in zip(range(1000), os.scandir(path), strict=False))
        except OSError as e:
            raise OutputExistsError(f"cannot use output directory {path}: {e.strerror or e}") from None
        if held:
            more = "+" if held == 1000 else ""
            raise OutputExistsError(f"output directory {path} already holds {held}{more} entries; give "
                                    f"{flag} to replace them, or another directory")
        return
    raise OutputExistsError(f"output {path} already exists; give {flag} to replace it, or another name")


def write_json(path: Path, doc: Any) -> None:
    """Write `doc` as indented JSON, atomically: a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True, default=float) + "\n")
    tmp.replace(path)


def open_private(path: Path | str, flags: int) -> int:
    """os.open(path, flags) for a file only its owner may read: mode 0600 from the moment it
    exists, and exactly 0600 (fchmod) whatever the umask, or an older file's mode, was."""
    fd = os.open(path, flags | os.O_CLOEXEC, 0o600)
    try:
        os.fchmod(fd, 0o600)
    except OSError:
        os.close(fd)
        raise
    return fd
