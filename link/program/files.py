"""Output files both programs write."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any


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
