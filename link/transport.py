"""Byte transports behind a connection string, in the syntax of pymavlink and MAVProxy.

udpin:HOST:PORT   listen; reply to every MAVLink peer heard from (telemetry reaches each listener)
udpout:HOST:PORT  send to HOST:PORT; replies come back to our ephemeral port
udp:HOST:PORT     the same as udpin (pymavlink's legacy form)
tcp:HOST:PORT     connect; tcpin:HOST:PORT listen for one client
serial:DEVICE[:BAUD], or a bare /dev/... path with ,BAUD (MAVProxy's form)

UDP is a socket of our own rather than pymavlink's mavudp: mavudp sets SO_REUSEADDR on
udpin, so a second process on a port in use binds silently and the two split the traffic;
here a port in use is an error that says so. TCP and serial go through pymavlink's mavutil.
"""

from __future__ import annotations

import errno
import os
import socket
from collections import OrderedDict
from typing import Protocol

import link  # noqa: F401  (MAVLINK20 before pymavlink)

MAX_DATAGRAM = 65535
MAX_PEERS = 8  # udpin: peers that get our telemetry


def free_port(host: str = "127.0.0.1", kind: socket.SocketKind = socket.SOCK_DGRAM) -> int:
    """A port free on `host` now (the OS's choice; UDP unless `kind` says TCP), for a launcher
    to hand to both sides."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class LinkError(OSError):
    """A connection string that cannot be opened, with the reason in one line."""


class Transport(Protocol):
    def recv(self) -> bytes | None: ...
    def write(self, data: bytes) -> None: ...
    def fileno(self) -> int: ...
    def close(self) -> None: ...


def _host_port(url: str, rest: str) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise LinkError(f"bad address in connection string {url!r}: expected HOST:PORT with PORT 0-65535")
    return host, int(port)


class UdpTransport:
    """One UDP socket. udpout sends to its one target; udpin replies to the peers it hears.

    A udpin peer is remembered once a datagram from it held a well-formed MAVLink frame
    (the endpoint calls `heard()`), at most MAX_PEERS of them, the least recently heard
    forgotten first: a sender of junk from many ports gets no telemetry and cannot push
    the real peers out.
    """

    datagram = True

    def __init__(self, url: str, host: str, port: int, listen: bool) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target: tuple[str, int] | None = None
        self.heard_peers: OrderedDict[tuple[str, int], None] = OrderedDict()
        self.last_addr: tuple[str, int] | None = None
        self._latest: tuple[str, int] | None = None  # the most recently heard peer, already at the end
        try:
            if listen:
                self.sock.bind((host, port))
            else:
                self.target = (socket.gethostbyname(host), port)
                self.sock.bind(("", 0))  # the ephemeral port sendto would pick, known from the start
        except OSError as e:
            self.sock.close()
            if e.errno == errno.EADDRINUSE:
                raise LinkError(f"cannot listen on {url!r}: UDP port {port} is already in use") from None
            raise LinkError(f"cannot open {url!r}: {e.strerror or e}") from None
        self.sock.setblocking(False)
        self.listen = listen
        self._recvfrom = self.sock.recvfrom

    @property
    def peers(self) -> list[tuple[str, int]]:
        return ([self.target] if self.target else []) + list(self.heard_peers)

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def recv(self) -> bytes | None:
        try:
            data, self.last_addr = self._recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, ConnectionRefusedError, InterruptedError):
            return None
        return data

    def heard(self) -> None:
        """The last datagram was MAVLink: remember its sender as a peer (udpin only)."""
        addr = self.last_addr
        if not self.listen or addr is None or addr == self._latest:
            return
        self._latest = addr
        peers = self.heard_peers
        if addr in peers:
            peers.move_to_end(addr)
            return
        peers[addr] = None
        if len(peers) > MAX_PEERS:
            peers.popitem(last=False)

    def write(self, data: bytes) -> None:
        # A peer gone or a full buffer loses this datagram, as UDP may. (try/except rather
        # than contextlib.suppress: this runs for every datagram, and try costs nothing.)
        sendto = self.sock.sendto
        if self.target is not None:
            try:  # noqa: SIM105
                sendto(data, self.target)
            except (BlockingIOError, ConnectionRefusedError):
                pass
        for addr in self.heard_peers:
            try:  # noqa: SIM105
                sendto(data, addr)
            except (BlockingIOError, ConnectionRefusedError):
                pass

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


class MavutilTransport:
    """TCP and serial through pymavlink's mavutil (its recv/write, our parser)."""

    datagram = False

    def __init__(self, url: str, device: str, baud: int = 115200) -> None:
        from pymavlink import mavutil

        try:
            self.conn = mavutil.mavlink_connection(device, baud=baud, autoreconnect=False, retries=1)
        except Exception as e:
            raise LinkError(f"cannot open {url!r}: {e}") from None

    def recv(self) -> bytes | None:
        data = self.conn.recv(MAX_DATAGRAM)
        return bytes(data) if data else None

    def write(self, data: bytes) -> None:
        self.conn.write(data)

    def fileno(self) -> int:
        return self.conn.port.fileno() if hasattr(self.conn, "port") else self.conn.fd

    def close(self) -> None:
        self.conn.close()


def open_transport(url: str) -> UdpTransport | MavutilTransport:
    """A transport from a pymavlink-style connection string; LinkError if it cannot be opened."""
    scheme, sep, rest = url.partition(":")
    if url.startswith("/dev/") or scheme == "serial":
        device = rest if scheme == "serial" else url
        device, _, baud = device.replace(",", ":").partition(":")
        if baud and not baud.isdigit():
            raise LinkError(f"bad baud rate in connection string {url!r}")
        if not os.path.exists(device):
            raise LinkError(f"cannot open {url!r}: no serial device {device}")
        return MavutilTransport(url, device, int(baud or 115200))
    if sep and scheme in ("udpin", "udp", "udpout"):
        host, port = _host_port(url, rest)
        return UdpTransport(url, host, port, listen=scheme != "udpout")
    if sep and scheme in ("tcp", "tcpin"):
        _host_port(url, rest)
        return MavutilTransport(url, url)
    raise LinkError(
        f"unknown connection string {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, "
        "tcp:HOST:PORT, tcpin:HOST:PORT or serial:DEVICE[:BAUD]"
    )
