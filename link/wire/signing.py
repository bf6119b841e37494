"""MAVLink 2 message signing: keys, signatures on what we send, checks on what comes in.

A key is 32 bytes, from either
- a key file (`--signing-key FILE`): 64 hex digits (what `write_key` writes) or 32 raw
  bytes; refused when its mode lets anyone but the owner read or write it, as ssh does;
- a passphrase (`--signing-passphrase TEXT`), derived as MAVProxy's `signing setup`
  derives it: SHA-256 of the passphrase's UTF-8 bytes.

pymavlink signs what we send (`MAVLink.signing`: secret_key, link_id, timestamp,
sign_outgoing). What comes in is checked here, not by pymavlink's `check_signature`,
for two reasons found in pymavlink 2.4.50's source:
- it stores a stream's timestamp *before* comparing the signature, so a single forged
  packet with a far-future timestamp and a wrong signature would make every later genuine
  packet of that stream look like a replay (a lock-out by anyone, keyless);
- every failure becomes the same BAD_DATA "Invalid signature", and the vehicle must count
  unsigned, wrongly signed and replayed packets apart.

Timestamps are in units of 10 us since 2015-01-01 00:00 UTC (MAVLink signing spec). A
stream is (link id, system id, component id); its timestamps must increase. A stream
never seen before is accepted if it is at most one minute behind our own clock (the
spec's rule, and pymavlink's).

That minute alone lets a frame recorded in one run be replayed into the next one (two runs
with the same key, seconds apart). So every incoming frame signed before this Signer was
made (this process's start: the endpoint makes it before it opens its socket) is a replay,
whatever its stream, with any key. A frame captured from an earlier run, however recent,
was signed before this run began; a genuine peer signs every frame after it, with its own
clock. A peer whose clock runs behind ours is refused until its clock passes our start
(on one machine, never); the receiver that ArduPilot and PX4 run accepts such a peer at
once, and replays into a restart with it.

A process killed with -9 writes nothing at exit, so the rule above, not the stored value,
is what stops the frames of its last second. As the signing guide also asks ("Timestamp Handling":
keep the timestamp in persistent storage, start from the greater of the clock and the stored
value), a key *file* has a timestamp file beside it, `<key>.timestamp` (mode 0600, replaced
atomically, under an flock on the key file so that the two sides of a run, which share the
file, never move it backwards): the highest timestamp this key has sent or accepted. On
start our outgoing timestamp begins above it, and an incoming frame at or below it is a
replay, in every stream, new ones included. It is rewritten at most once a second of the
injected clock, and at close (`Signer.close`, or when the Signer is collected, or at exit).
A passphrase key has no file to keep it beside: it keeps the one-minute rule only.

A key file, and the timestamp file, are opened without blocking (O_NONBLOCK: a FIFO does
not hang) and checked on the open descriptor before a byte is read: a regular file, owner
only, at most MAX_KEY_FILE_BYTES (a key is 65 bytes; /dev/zero or a huge file is refused
without reading it). A symlink is followed: the checks are on its target, and the
timestamp file is kept beside the target, so two names for one key share one history.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import hmac
import logging
import os
import secrets
import threading
import weakref
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from link.program.clock import WALL, Clock
from link.program.files import InputFileError, open_private, read_regular

KEY_LEN = 32
SIGNATURE_BLOCK_LEN = 13  # link id (1), timestamp (6), signature (6)
MAVLINK_IFLAG_SIGNED = 0x01
EPOCH_2015_UNIX_S = 1_420_070_400
NEW_STREAM_WINDOW = 60 * 100_000  # 1 minute in 10 us units
MAX_KEY_FILE_BYTES = 1024  # a key file is 64 hex digits (+ whitespace) or 32 bytes
TIMESTAMP_SUFFIX = ".timestamp"  # the timestamp file: beside the key file, this appended
STORE_INTERVAL_S = 1.0  # the timestamp file is rewritten at most this often (injected clock)
TIMESTAMP_LIMIT = 1 << 48  # the signature block's timestamp is 6 bytes: every stamp is below
# A stored value must leave this much room (a year of 10 us units) below the limit, or it is
# refused at start: else the run's own stamps would reach a value the store cannot hold.
TIMESTAMP_HEADROOM = 365 * 86400 * 100_000

UNSIGNED, BAD_SIGNATURE, REPLAY = "unsigned", "bad_signature", "replay"
VERDICTS = (UNSIGNED, BAD_SIGNATURE, REPLAY)


class SigningError(ValueError):
    """A key that cannot be used: missing, malformed, or readable by others."""


def now_timestamp(unix_s: float | None = None) -> int:
    """The signing clock: 10 us units since 2015-01-01 00:00 UTC."""
    return int(((WALL.unix() if unix_s is None else unix_s) - EPOCH_2015_UNIX_S) * 100_000)


def key_from_passphrase(passphrase: str) -> bytes:
    """MAVProxy's derivation (`signing setup PASSPHRASE`): SHA-256 of the passphrase."""
    if not passphrase:
        raise SigningError("signing passphrase is empty")
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def _read_private(path: Path, what: str) -> bytes:
    """A small owner-only regular file, checked on the open descriptor before it is read
    (link.program.files.read_regular: O_NONBLOCK, so opening a FIFO returns at once)."""
    try:
        return read_regular(path, what, MAX_KEY_FILE_BYTES, private=True)
    except InputFileError as e:
        raise SigningError(str(e)) from None


def read_key(path: Path | str) -> bytes:
    path = Path(path)
    data = _read_private(path, "signing key")
    if len(data) == KEY_LEN:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningError(f"signing key {path} must hold {2 * KEY_LEN} hex digits or {KEY_LEN} bytes, "
                       f"got {len(data)} bytes")


def write_key(path: Path | str, key: bytes | None = None) -> bytes:
    """A new key file, mode 0600 from the moment it exists; never overwrites one."""
    key = secrets.token_bytes(KEY_LEN) if key is None else key
    if len(key) != KEY_LEN:
        raise SigningError(f"a signing key is {KEY_LEN} bytes, got {len(key)}")
    try:
        fd = open_private(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
    except OSError as e:
        raise SigningError(f"cannot create signing key {path}: {e.strerror or e}") from None
    try:
        os.write(fd, key.hex().encode("ascii") + b"\n")
    finally:
        os.close(fd)
    return key


def timestamp_path(key_path: Path | str) -> Path:
    """Where a key file's timestamp is kept: beside the key (a symlink's target), `.timestamp` appended."""
    real = Path(os.path.realpath(key_path))
    return real.with_name(real.name + TIMESTAMP_SUFFIX)


class TimestampStore:
    """The highest signing timestamp a key file has sent or accepted, in `<key>.timestamp`.

    One decimal number; mode 0600; written to a temporary file (O_EXCL, 0600), fsynced and
    renamed over the old one, so that a reader sees the old value or the new one, never a
    torn one. Each write holds an exclusive flock on the key file and stores the greater of
    its value and the file's, so that two processes sharing the key (the two sides of a run)
    never move it backwards.
    """

    def __init__(self, key_path: Path | str) -> None:
        self.key_path = Path(os.path.realpath(key_path))
        self.path = timestamp_path(key_path)
        self.stored = self.read()
        if self.stored >= TIMESTAMP_LIMIT - TIMESTAMP_HEADROOM:
            raise SigningError(f"signing timestamp file {self.path} holds {self.stored}, less than a year of "
                               f"timestamps below the 48-bit limit; use a new key file")

    def read(self) -> int:
        """The stored value; 0 when there is no timestamp file yet."""
        if not os.path.lexists(self.path):
            return 0
        data = _read_private(self.path, "signing timestamp file")
        try:
            value = int(data.decode("ascii").strip())
        except (UnicodeDecodeError, ValueError):
            value = -1
        if not 0 <= value < TIMESTAMP_LIMIT:
            raise SigningError(f"signing timestamp file {self.path} does not hold a timestamp "
                               f"({len(data)} bytes); it is written only by this program")
        return value

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        fd = os.open(self.key_path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the lock

    def save(self, value: int) -> int:
        """Store `value` unless the file already holds as much; the value now stored. A value
        the reader would refuse (at or over the 48-bit limit) is never written."""
        if value <= self.stored:
            return self.stored
        if value >= TIMESTAMP_LIMIT:
            raise SigningError(f"signing timestamp {value} is past the 48-bit limit; not stored")
        with self._locked():
            current = self.read()  # the other side of the run may have moved it on
            if value > current:
                self._replace(value)
                current = value
        self.stored = current
        return current

    def _replace(self, value: int) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")  # one writer at a time: under the lock
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)  # left by a process killed mid-write
        fd = open_private(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
        try:
            os.write(fd, b"%d\n" % value)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, self.path)
        dfd = os.open(self.path.parent, os.O_RDONLY | os.O_CLOEXEC)
        try:
            os.fsync(dfd)  # the rename itself survives a crash
        finally:
            os.close(dfd)


class _Persistence:
    """A Signer's link to its TimestampStore; no reference back to the Signer, so that a
    finalizer can save the last value when the Signer goes (or the interpreter exits).

    The periodic writes (two fsyncs: several ms on a disk) are made by a writer thread, so
    that the loop only hands it a number; the last one, at close, is made in the caller.
    """

    __slots__ = ("_closed", "_thread", "_wake", "due", "failed", "pending", "seen", "signing", "store")

    def __init__(self, store: TimestampStore, signing: Any) -> None:
        self.store, self.signing = store, signing
        self.seen = 0  # the newest timestamp accepted, from any stream
        self.due = 0.0
        self.failed = False
        self.pending = 0
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False

    def value(self) -> int:
        # pymavlink adds 1 after each frame it signs: everything sent is at most timestamp - 1
        return max(self.signing.timestamp - 1, self.seen)

    def save_soon(self) -> None:
        """Hand the current value to the writer thread (started on first use)."""
        if self._closed:
            return
        value = self.value()
        if value > self.pending:
            self.pending = value
        if self._thread is None:
            self._thread = threading.Thread(target=self._write_loop, name="signing-timestamp", daemon=True)
            self._thread.start()
        self._wake.set()

    def _write_loop(self) -> None:
        while not self._closed:
            self._wake.wait()
            self._wake.clear()
            if not self._closed:
                self._save(self.pending)

    def _save(self, value: int) -> None:
        try:
            self.store.save(value)
        except (OSError, SigningError) as e:
            if not self.failed:  # once: the run goes on, but the next one is less protected
                self.failed = True
                logging.getLogger(__name__).warning(
                    "cannot update signing timestamp file %s: %s", self.store.path,
                    getattr(e, "strerror", None) or e)

    def close(self) -> None:
        self._closed = True
        if self._thread is not None:
            self._wake.set()
            self._thread.join(5.0)
        self._save(max(self.value(), self.pending))  # under the flock: safe even beside a stuck writer


@dataclass(frozen=True, slots=True)
class SigningConfig:
    key: bytes
    link_id: int = 0
    # The key file, when the key came from one: its timestamp file is kept beside it. None
    # for a passphrase key (or a key given in code): the one-minute rule for new streams only.
    key_file: Path | None = None

    def __post_init__(self) -> None:
        if len(self.key) != KEY_LEN:
            raise SigningError(f"a signing key is {KEY_LEN} bytes, got {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise SigningError(f"signing link id must be 0-255, got {self.link_id}")

    def __repr__(self) -> str:  # never print the key
        return f"SigningConfig(link_id={self.link_id})"


class Signer:
    """Signs through a pymavlink MAVLink object and checks incoming frames."""

    def __init__(self, cfg: SigningConfig, mav: Any, clock: Clock = WALL) -> None:
        self.key, self.clock = cfg.key, clock
        self.signing = mav.signing
        self.signing.secret_key = cfg.key
        self.signing.link_id = cfg.link_id
        self.signing.sign_outgoing = True
        self.streams: dict[tuple[int, int, int], int] = {}  # only streams with a good signature
        self._keyed = hashlib.sha256(cfg.key)
        self._persist: _Persistence | None = None
        start = now_timestamp(clock.unix())
        self.floor = start - 1  # incoming timestamps at or below: replays (signed before this run)
        if cfg.key_file is None:  # a passphrase key: nothing to keep a timestamp beside
            self.signing.timestamp = start
            self._finalizer = None
            return
        store = TimestampStore(cfg.key_file)
        self.floor = max(self.floor, store.stored)
        self.signing.timestamp = max(start, store.stored + 1)
        self._persist = persist = _Persistence(store, self.signing)
        try:  # at once, so that an unwritable place is refused at start, not found out later
            store.save(persist.value())
        except OSError as e:
            raise SigningError(f"cannot write signing timestamp file {store.path}: "
                               f"{e.strerror or e}") from None
        persist.due = clock.now() + STORE_INTERVAL_S
        self._finalizer = weakref.finalize(self, persist.close)

    @property
    def timestamp_file(self) -> Path | None:
        return None if self._persist is None else self._persist.store.path

    def close(self) -> None:
        """Store the last timestamp now (also done when the Signer is collected, or at exit)."""
        if self._finalizer is not None:
            self._finalizer()

    def _save_if_due(self, persist: _Persistence) -> None:
        now = self.clock.now()
        if now >= persist.due:
            persist.due = now + STORE_INTERVAL_S
            persist.save_soon()

    def before_send(self) -> None:
        """Keep the outgoing timestamp at least the wall clock (pymavlink adds 1 per packet)."""
        now = now_timestamp(self.clock.unix())
        if now > self.signing.timestamp:
            self.signing.timestamp = now
        if self._persist is not None:
            self._save_if_due(self._persist)

    def check(self, frame: bytes | bytearray) -> str | None:
        """None if the frame is signed with our key and new; else UNSIGNED, BAD_SIGNATURE or REPLAY."""
        if len(frame) < 12 + SIGNATURE_BLOCK_LEN or frame[0] != 0xFD or not frame[2] & MAVLINK_IFLAG_SIGNED:
            return UNSIGNED  # MAVLink 1 cannot be signed
        h = self._keyed.copy()  # SHA-256 state after the key: cheaper than hashing it again
        h.update(memoryview(frame)[:-6])
        expected = h.digest()[:6]
        if not hmac.compare_digest(expected, bytes(frame[-6:])):
            return BAD_SIGNATURE  # checked first: a forged packet never moves a stream's clock
        stream = (frame[-13], frame[5], frame[6])
        stamp = int.from_bytes(frame[-12:-6], "little")
        if stamp <= self.floor:
            return REPLAY  # signed before this run began, or at or below what this key file had seen
        last = self.streams.get(stream)
        if last is not None:
            if stamp <= last:
                return REPLAY
        elif stamp + NEW_STREAM_WINDOW < max(self.signing.timestamp, now_timestamp(self.clock.unix())):
            return REPLAY  # a stream new to us but older than a minute: recorded earlier
        self.streams[stream] = stamp
        if stamp > self.signing.timestamp:
            self.signing.timestamp = stamp
        persist = self._persist
        if persist is not None:
            if stamp > persist.seen:
                persist.seen = stamp
            self._save_if_due(persist)
        return None


def add_signing_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("MAVLink 2 signing (off unless a key is given)")
    g.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="32-byte key: 64 hex digits or raw bytes, mode 0600")
    g.add_argument("--signing-passphrase", metavar="TEXT",
                   help="derive the key as MAVProxy does (SHA-256 of TEXT); visible in ps, prefer a file")
    g.add_argument("--signing-link-id", type=int, default=0, help="link id in our signatures (0-255)")


def signing_from(args: argparse.Namespace) -> SigningConfig | None:
    """The signing configuration the flags ask for, None when signing is off."""
    if args.signing_key is not None and args.signing_passphrase is not None:
        raise SigningError("give --signing-key or --signing-passphrase, not both")
    if args.signing_key is not None:
        return SigningConfig(read_key(args.signing_key), args.signing_link_id, key_file=args.signing_key)
    if args.signing_passphrase is not None:  # no key file: no timestamp file (see the module doc)
        return SigningConfig(key_from_passphrase(args.signing_passphrase), args.signing_link_id)
    return None
