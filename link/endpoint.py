"""A MAVLink 2 endpoint: transport + codec + telemetry log, typed messages in and out."""

from __future__ import annotations

import select
from pathlib import Path

from link.codec import PymavlinkCodec
from link.messages import Message, Received
from link.tlog import TlogWriter
from link.transport import open_transport

MAX_DATAGRAMS_PER_POLL = 4096  # bounds one poll even under a flood


class Endpoint:
    """Own system and component ids; non-blocking receive of whole datagrams.

    Every packet sent and every datagram received goes to the tlog when one is given,
    as MAVProxy logs both directions.
    """

    def __init__(self, url: str, system: int, component: int, tlog: Path | str | None = None) -> None:
        if not (1 <= system <= 255 and 0 <= component <= 255):
            raise ValueError(f"system id must be 1-255 and component id 0-255, got {system}, {component}")
        self.url = url
        self.transport = open_transport(url)
        self.codec = PymavlinkCodec(system, component)
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        self.sent = 0
        self.received_datagrams = 0

    @property
    def stats(self) -> dict[str, int]:
        s = self.codec.stats
        return {"sent": self.sent, "received": s.decoded, "datagrams": self.received_datagrams,
                "bad": s.bad, "unknown": s.unknown, "lost": s.lost}

    def send(self, msg: Message) -> None:
        data = self.codec.encode(msg)
        self.transport.write(data)
        self.sent += 1
        if self.tlog is not None:
            self.tlog.write(data)

    def poll(self) -> list[Received]:
        """Everything that has arrived, without blocking."""
        out: list[Received] = []
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            data = self.transport.recv()
            if not data:
                break
            self.received_datagrams += 1
            if self.tlog is not None:
                self.tlog.write(data)
            out.extend(self.codec.decode(data))
        return out

    def wait(self, timeout: float) -> bool:
        """Block until something is readable or `timeout` seconds pass."""
        readable, _, _ = select.select([self.transport.fileno()], [], [], max(timeout, 0.0))
        return bool(readable)

    def receive(self, timeout: float) -> list[Received]:
        """poll(), waiting up to `timeout` seconds for the first datagram."""
        out = self.poll()
        if not out and self.wait(timeout):
            out = self.poll()
        return out

    def close(self) -> None:
        self.transport.close()
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> Endpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
