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
import math
import os
import select
import socket
from collections import OrderedDict
from typing import Protocol

import link  # noqa: F401  (MAVLINK20 before pymavlink)
from link.program.process import LinkError

MAX_DATAGRAM = 65535
MAX_PEERS = 8  # udpin: peers that get our telemetry
PEER_TIMEOUT_S = 5.0  # udpin: a peer not heard for this long (the endpoint's clock) is forgotten
PEER_CHECK_EVERY = 16  # udpout: datagrams from others read between two looks at the target's socket


def free_port(host: str = "127.0.0.1", kind: socket.SocketKind = socket.SOCK_DGRAM) -> int:
    """A port free on `host` now (the OS's choice; UDP unless `kind` says TCP), for a launcher
    to hand to both sides."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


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


def _route_to(target: tuple[str, int]) -> str:
    """The local address the kernel would send from to reach `target` (a connected probe
    socket sends nothing); loopback for a loopback target."""
    if target[0].startswith("127."):
        return "127.0.0.1"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.connect((target[0], target[1] or 9))
        return str(probe.getsockname()[0])


def _connected_socket(local: str, target: tuple[str, int]) -> socket.socket | None:
    """A UDP socket on an ephemeral port of `local`, connected to `target`, that a second
    (unconnected) socket may share (SO_REUSEPORT); None where the system cannot."""
    if not hasattr(socket, "SO_REUSEPORT") or not hasattr(select, "epoll"):
        return None
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        s.bind((local, 0))
        s.connect(target)
    except OSError:
        s.close()
        return None
    s.setblocking(False)
    return s


class UdpTransport:
    """One UDP socket. udpout sends to its one target; udpin replies to the peers it hears.

    A udpin peer is remembered once a datagram from it held a frame the codec accepted
    (well-formed, and signed with our key when signing is on: the endpoint calls `heard()`),
    and, with signing on, only on a frame signed later than every frame this link had
    accepted (`fresh`): a frame recorded earlier, even one inside the new-stream minute,
    makes no peer once the link has heard a newer one. At most MAX_PEERS peers; one is alive
    while heard within PEER_TIMEOUT_S (MAVLink's heartbeat guide: disconnected after four or
    five missed 1 Hz heartbeats). A live peer is never pushed out: a new sender finding every
    place taken by live peers gets nothing (counted, `peers_refused`), and a dead peer is
    forgotten, so one spoofed frame earns its source address at most PEER_TIMEOUT_S of replies.
    `pin(system, component)` (the autopilot, once it has found its vehicle) makes the link the
    vehicle's alone: from then on it sends to the one address that sends with those ids, and
    moves to another only once that one has been silent for the pin's `silence` (a restarted
    vehicle on a new port: the autopilot gives its hold timeout, the silence after which it
    already stops steering); nobody else is answered.
    """

    datagram = True

    def __init__(self, url: str, host: str, port: int, listen: bool) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # udpout: a second socket on the same port, connected to the target, gets the target's
        # datagrams in a queue of their own (the kernel gives a connected socket its peer's),
        # read first: a flood from elsewhere can neither delay nor overflow them.
        self.peer_sock: socket.socket | None = None
        self._poller: select.epoll | None = None  # both sockets behind one fd, for select()
        self.from_peer = False  # the last datagram came from the target (or, udpin, a heard peer)
        self._peer_skip = 0
        self.target: tuple[str, int] | None = None
        self.heard_peers: OrderedDict[tuple[str, int], tuple[int, int] | None] = OrderedDict()  # -> ids
        self.pinned: tuple[str, int] | None = None  # the only peer once pinned (pin())
        self._pin_ids: tuple[int, int] | None = None
        self._pin_silence = PEER_TIMEOUT_S
        self._heard_at: dict[tuple[str, int], float] = {}  # peer -> when last heard
        self._next_expiry = 0.0
        self.peers_refused = 0  # accepted datagrams from a new sender that did not become a peer
        self.last_addr: tuple[str, int] | None = None
        self._latest: tuple[str, int] | None = None  # the most recently heard peer, already at the end
        try:
            if listen:
                self.sock.bind((host, port))
            else:
                self.target = (socket.gethostbyname(host), port)
                # The interface that routes to the target, not every interface: a datagram to
                # our port from another network is not even delivered to this socket.
                local = _route_to(self.target)
                self.peer_sock = _connected_socket(local, self.target)
                if self.peer_sock is not None:  # SO_REUSEPORT: only sockets of our own user may share
                    self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
                self.sock.bind((local, self.peer_sock.getsockname()[1] if self.peer_sock else 0))
        except OSError as e:
            self.sock.close()
            if self.peer_sock is not None:
                self.peer_sock.close()
            if e.errno == errno.EADDRINUSE:
                raise LinkError(f"cannot listen on {url!r}: UDP port {port} is already in use") from None
            raise LinkError(f"cannot open {url!r}: {e.strerror or e}") from None
        self.sock.setblocking(False)
        if self.peer_sock is not None:
            self._poller = select.epoll()
            self._poller.register(self.sock.fileno(), select.EPOLLIN)
            self._poller.register(self.peer_sock.fileno(), select.EPOLLIN)
        self.listen = listen
        self._recvfrom = self.sock.recvfrom

    @property
    def peers(self) -> list[tuple[str, int]]:
        return ([self.target] if self.target else []) + list(self.heard_peers)

    @property
    def local_address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def recv(self) -> bytes | None:
        """The next datagram, the target's first (udpout); `from_peer` says whose it was."""
        peer = self.peer_sock
        if peer is not None:
            if not self._poller.poll(0):  # type: ignore[union-attr]
                # nothing on either socket: one system call, where two failing receives cost
                # twice as much (each raises BlockingIOError)
                self._peer_skip = 0
                return None
            if self._peer_skip <= 0:
                try:
                    data = peer.recv(MAX_DATAGRAM)
                except (BlockingIOError, ConnectionRefusedError, InterruptedError):
                    self._peer_skip = PEER_CHECK_EVERY  # empty: look again after a few others
                else:
                    self.last_addr, self.from_peer = self.target, True
                    return data
            self._peer_skip -= 1
        try:
            data, self.last_addr = self._recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, ConnectionRefusedError, InterruptedError):
            self._peer_skip = 0  # nothing else waiting: the next recv looks at the target's first
            return None
        self.from_peer = self.last_addr in self.heard_peers or self.last_addr == self.target
        return data

    def heard(self, ids: tuple[int, int] | None = None, fresh: bool = True, now: float = 0.0) -> None:
        """The last datagram held an accepted frame (from system/component `ids`; `fresh`: one
        signed later than any this link accepted, always so unsigned), at `now`: its sender is alive,
        and becomes a peer if it may (udpin only)."""
        addr = self.last_addr
        if not self.listen or addr is None:
            return
        if now >= self._next_expiry:
            self._expire(now)
        peers = self.heard_peers
        if addr in peers:
            self._heard_at[addr] = now
            if addr != self._latest:
                self._latest = addr
                peers.move_to_end(addr)
                peers[addr] = ids
            return
        if not (fresh and self._admit(addr, ids, now)):
            self.peers_refused += 1
            return
        peers[addr] = ids
        self._heard_at[addr] = now
        self._latest = addr

    def _admit(self, addr: tuple[str, int], ids: tuple[int, int] | None, now: float) -> bool:
        """Whether a new sender becomes a peer: a free place, or (pinned) the vehicle's new address."""
        if self._pin_ids is None:
            return len(self.heard_peers) < MAX_PEERS  # the dead ones are already forgotten
        if ids != self._pin_ids or self._alive(self.pinned, now, self._pin_silence):
            return False
        if self.pinned is not None:
            self._forget(self.pinned)
        self.pinned = addr
        return True

    def _alive(self, addr: tuple[str, int] | None, now: float, timeout: float = PEER_TIMEOUT_S) -> bool:
        return addr is not None and now - self._heard_at.get(addr, -math.inf) < timeout

    def _expire(self, now: float) -> None:
        """Forget the peers silent for PEER_TIMEOUT_S (looked at once a second at most)."""
        self._next_expiry = now + 1.0
        for addr in [a for a in self.heard_peers if a != self.pinned and not self._alive(a, now)]:
            self._forget(addr)

    def _forget(self, addr: tuple[str, int]) -> None:
        self.heard_peers.pop(addr, None)
        self._heard_at.pop(addr, None)
        if self._latest == addr:
            self._latest = None

    def pin(self, system: int, component: int, silence: float = PEER_TIMEOUT_S) -> None:
        """Make this link the vehicle's (system/component) alone: the peer most recently heard
        with those ids, or else the first heard with them from now on; every other peer is
        forgotten and none is taken again, but the vehicle's ids from another address once the
        pinned one has been silent for `silence` s (udpin only)."""
        self._pin_ids, self._pin_silence = (system, component), silence
        self.pinned = next((a for a, ids in reversed(self.heard_peers.items()) if ids == self._pin_ids), None)
        for addr in [a for a in self.heard_peers if a != self.pinned]:
            self._forget(addr)

    def write(self, data: bytes) -> None:
        # A peer gone or a full buffer loses this datagram, as UDP may. (try/except rather
        # than contextlib.suppress: this runs for every datagram, and try costs nothing.)
        sendto = self.sock.sendto
        if self.peer_sock is not None:  # udpout: the connected socket (same port), no address to resolve
            try:  # noqa: SIM105
                self.peer_sock.send(data)
            except (BlockingIOError, ConnectionRefusedError):
                pass
        elif self.target is not None:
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
        """What select() waits on: the socket, or (udpout) an epoll of both, readable when either is."""
        return self._poller.fileno() if self._poller is not None else self.sock.fileno()

    def close(self) -> None:
        if self._poller is not None:
            self._poller.close()
        if self.peer_sock is not None:
            self.peer_sock.close()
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
