"""A Stop's state belongs to that object: one program's signal does not stop another endpoint."""

from __future__ import annotations

import signal

import pytest

from link.program.process import Interrupted, Stop
from link.wire.endpoint import Endpoint


def test_a_signal_stops_only_its_own_stop() -> None:
    a, b = Stop(), Stop()
    with pytest.raises(Interrupted, match="SIGTERM"):
        a.handle(signal.SIGTERM)  # not at safe points (no endpoint yet): raised at once
    assert a.stopped == "SIGTERM" and b.stopped is None
    with pytest.raises(Interrupted, match="SIGTERM"):
        a.raise_if_stopped()
    b.raise_if_stopped()
    a.handle(signal.SIGINT)  # a second signal is only remembered: the first one's name stays
    assert a.stopped == "SIGTERM"


def test_deferred_signal_is_remembered_not_raised() -> None:
    s = Stop()
    s.defer()
    s.handle(signal.SIGINT)
    assert s.stopped == "SIGINT"
    s.raise_if_stopped()


def test_endpoint_stops_only_with_its_stop() -> None:
    stopped = Stop()
    stopped.safe_points = True  # as if at_safe_points had run, without touching the process's wakeup fd
    stopped.handle(signal.SIGTERM)  # at safe points: only noted
    with Endpoint("udpin:127.0.0.1:0", 1, 1) as free:
        assert free.poll() == []  # no Stop: never stopped, whatever another Stop has seen
        assert free.wait(0.0) is False
    with Endpoint("udpin:127.0.0.1:0", 1, 1, stop=stopped) as link:
        with pytest.raises(Interrupted, match="SIGTERM"):
            link.poll()
        with pytest.raises(Interrupted, match="SIGTERM"):
            link.wait(0.0)
        stopped.defer()
        assert link.poll() == []  # finishing its records: no longer interrupted
