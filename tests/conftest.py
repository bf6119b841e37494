"""Fixtures shared by the tests; helpers live in tests/harness.py and tests/procs.py."""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.harness import PairStarter
from tests.procs import run

HIL_DURATION, HIL_DT, HIL_TRANSIENT = 2.0, 1e-3, 1.0
HIL_STEPS = round(HIL_DURATION / HIL_DT)
PROCESS_FIXTURES = {"pair", "hil_run"}  # a test that uses one is in the slow tier, marked here


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if PROCESS_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def hil_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """One default lockstep auv-hil run (two OS processes over UDP), shared by every test that
    reads what a run leaves: its directory and the finished process."""
    run_dir = tmp_path_factory.mktemp("hil")
    proc = run("autopilot.launch.hil", "--duration", str(HIL_DURATION), "--transient", str(HIL_TRANSIENT),
               "--run-dir", str(run_dir), timeout=120)
    assert proc.returncode == 0, proc.stderr
    return run_dir, proc


@pytest.fixture
def pair(tmp_path) -> Iterator[PairStarter]:
    """Start vehicle/autopilot pairs (two OS processes over loopback UDP); all reaped after the test."""
    starter = PairStarter(tmp_path)
    try:
        yield starter
    finally:
        starter.reap()


class StartsProcessError(AssertionError):
    """A test outside the `slow` tier started an OS process."""


@pytest.fixture(autouse=True)
def _quick_tests_start_no_process(request, monkeypatch) -> None:
    """The quick tier (-m "not slow") holds no test that starts a process: one that does fails
    here, naming the mark it needs, so the tier stays what it says."""
    if request.node.get_closest_marker("slow") is not None:
        return
    import multiprocessing.process
    import os
    import subprocess

    def refuse(*args, **kwargs):
        raise StartsProcessError(f"{request.node.nodeid} starts a process: mark it @pytest.mark.slow")

    monkeypatch.setattr(subprocess.Popen, "_execute_child", refuse)
    monkeypatch.setattr(os, "fork", refuse)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse)
