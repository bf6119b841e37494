"""A loopback UDP relay between a vehicle and an autopilot that drops chosen autopilot datagrams:
a lossy wire whose loss is not random, for tests that need one exact message lost.

    relay = Relay(autopilot_port, drop=lambda msg: ...)   # the vehicle sends to relay.port
    with relay: ...                                       # forwarding in a thread until the exit
    relay.passed, relay.dropped                           # (wall time, message) from the autopilot

The vehicle's datagrams go to the autopilot unchanged from the relay's second socket; the
autopilot's answers to that socket are parsed (pymavlink's MAVLink 2 codec), dropped where
`drop(msg)` says so, else forwarded to the vehicle's address.
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

MAX_S = 120.0  # the relay's own deadline, whatever the test does


class Relay:
    def __init__(self, autopilot_port: int, drop: Callable[[Any], bool]) -> None:
        self.drop = drop
        self.to_autopilot = ("127.0.0.1", autopilot_port)
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_side.bind(("127.0.0.1", 0))
        self._autopilot_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._autopilot_side.bind(("127.0.0.1", 0))
        self.port = self._vehicle_side.getsockname()[1]
        self._vehicle: tuple[str, int] | None = None
        self._codec = mavlink2.MAVLink(None)
        self._codec.robust_parsing = True
        self.passed: list[tuple[float, Any]] = []
        self.dropped: list[tuple[float, Any]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Relay:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._vehicle_side.close()
        self._autopilot_side.close()

    def _run(self) -> None:
        deadline = time.monotonic() + MAX_S
        sockets = [self._vehicle_side, self._autopilot_side]
        while not self._stop.is_set() and time.monotonic() < deadline:
            ready, _, _ = select.select(sockets, [], [], 0.05)
            for sock in ready:
                data, addr = sock.recvfrom(65536)
                if sock is self._vehicle_side:
                    self._vehicle = addr
                    self._autopilot_side.sendto(data, self.to_autopilot)
                else:
                    self._from_autopilot(data)

    def _from_autopilot(self, data: bytes) -> None:
        now = time.monotonic()
        msgs = self._codec.parse_buffer(data) or []
        if any(self.drop(msg) for msg in msgs):
            self.dropped.extend((now, msg) for msg in msgs)
            return
        self.passed.extend((now, msg) for msg in msgs)
        if self._vehicle is not None:
            self._vehicle_side.sendto(data, self._vehicle)
