"""A MAVLink 2 endpoint: transport + codec + telemetry log, typed messages in and out."""

from __future__ import annotations

import select
import time
from pathlib import Path
from typing import Any

from link import cli
from link.codec import PymavlinkCodec
from link.faults import FaultSpec, FaultyTransport
from link.messages import Message, Received
from link.signing import SigningConfig
from link.tlog import TlogWriter
from link.transport import open_transport

MAX_DATAGRAMS_PER_POLL = 4096  # bounds one poll even under a flood
MAX_DATAGRAM_BYTES = 4096  # MAVLink 2 frames are at most 280 bytes; a bigger datagram is dropped unparsed


class Endpoint:
    """Own system and component ids; non-blocking receive of whole datagrams.

    Every packet sent and every well-formed frame received goes to the tlog when one is
    given, as MAVProxy logs both directions (frames refused for their signature included,
    so the log shows what was tried; bytes that are not MAVLink are counted, not logged).
    Signing and fault injection are off unless configured, and cost nothing then.
    """

    def __init__(self, url: str, system: int, component: int, tlog: Path | str | None = None,
                 signing: SigningConfig | None = None, faults: FaultSpec | None = None) -> None:
        if not (1 <= system <= 255 and 0 <= component <= 255):
            raise ValueError(f"system id must be 1-255 and component id 0-255, got {system}, {component}")
        self.url = url
        self.raw = open_transport(url)
        self.faulty = FaultyTransport(self.raw, faults, f"{system}/{component}") if faults else None
        self.transport: Any = self.faulty or self.raw
        self.datagram = bool(getattr(self.raw, "datagram", False))
        self.codec = PymavlinkCodec(system, component, signing)
        self.tlog = TlogWriter(tlog) if tlog is not None else None
        if self.tlog is not None:
            self.codec.frames = []
        self.signing = signing is not None
        self.sent = 0
        self.received_datagrams = 0
        self.oversize = 0

    @property
    def stats(self) -> dict[str, Any]:
        s = self.codec.stats
        out: dict[str, Any] = {
            "sent": self.sent, "received": s.decoded, "datagrams": self.received_datagrams,
            "bad": s.bad, "unknown": s.unknown, "lost": s.lost,
            "rejected": {"truncated": s.truncated, "oversize": self.oversize, "malformed": s.malformed,
                         "unsigned": s.unsigned, "bad_signature": s.bad_signature, "replay": s.replay},
            "signing": self.signing,
        }
        if self.faulty is not None:
            out["faults"] = self.faulty.summary()
        return out

    def describe(self) -> str:
        local = getattr(self.raw, "local_address", None)
        return f"{self.url} (local {local[0]}:{local[1]})" if local else self.url

    def send(self, msg: Message) -> None:
        data = self.codec.encode(msg)
        self.transport.write(data)
        self.sent += 1
        if self.tlog is not None:
            self.tlog.write(data)

    def poll(self) -> list[Received]:
        """Everything that has arrived, without blocking."""
        if cli._stopped is not None:
            cli.raise_if_stopped()
        if self.faulty is not None:
            self.faulty.pump()
        out: list[Received] = []
        transport, codec, datagram = self.raw, self.codec, self.datagram
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            data = transport.recv()
            if not data:
                break
            self.received_datagrams += 1
            if datagram and len(data) > MAX_DATAGRAM_BYTES:
                self.oversize += 1
                continue
            got = codec.decode(data, datagram)
            frames = codec.frames
            if frames:
                for frame in frames:
                    self.tlog.write(frame)  # type: ignore[union-attr]
                frames.clear()
            if datagram and codec.well_formed:
                transport.heard()  # a MAVLink peer (udpin): telemetry goes to it too
            out.extend(got)
        return out

    def wait(self, timeout: float) -> bool:
        """Block until something is readable or `timeout` seconds pass (or a delayed send is due)."""
        if self.faulty is not None:
            due = self.faulty.next_due()
            if due is not None:
                timeout = min(timeout, due - time.monotonic())
        readable, _, _ = select.select([self.raw.fileno()], [], [], max(timeout, 0.0))
        return bool(readable)

    def receive(self, timeout: float) -> list[Received]:
        """poll(), waiting up to `timeout` seconds for the first datagram."""
        out = self.poll()
        if not out and self.wait(timeout):
            out = self.poll()
        return out

    def close(self) -> None:
        if self.faulty is not None:
            self.faulty.pump(float("inf"))  # what was in flight goes out now rather than never
        self.transport.close()
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> Endpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
