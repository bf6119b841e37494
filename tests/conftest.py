"""Fixtures shared by the tests; helpers live in tests/harness.py and tests/procs.py."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.harness import PairStarter


@pytest.fixture
def pair(tmp_path) -> Iterator[PairStarter]:
    """Start vehicle/autopilot pairs (two OS processes over loopback UDP); all reaped after the test."""
    starter = PairStarter(tmp_path)
    try:
        yield starter
    finally:
        starter.reap()
