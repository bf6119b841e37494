"""Start the project's programs as real OS processes, with deadlines on every wait."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def program(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", module, *args]


def run(module: str, *args: str, timeout: float = 120.0,
        cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(program(module, *args), capture_output=True, text=True, timeout=timeout,
                          cwd=cwd or REPO)


def start(module: str, *args: str, cwd: Path | None = None) -> subprocess.Popen:
    return subprocess.Popen(program(module, *args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=cwd or REPO)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def one_line_error(stderr: str, prog: str) -> str:
    """The stderr of a refused run: exactly one line `prog: error: ...`, no traceback."""
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"{prog}: error: "), stderr
    return lines[0]
