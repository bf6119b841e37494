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
spec's rule, and pymavlink's), so a packet recorded in an earlier session is a replay.
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import os
import secrets
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from link.clock import WALL, Clock

KEY_LEN = 32
SIGNATURE_BLOCK_LEN = 13  # link id (1), timestamp (6), signature (6)
MAVLINK_IFLAG_SIGNED = 0x01
EPOCH_2015_UNIX_S = 1_420_070_400
NEW_STREAM_WINDOW = 60 * 100_000  # 1 minute in 10 us units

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


def read_key(path: Path | str) -> bytes:
    path = Path(path)
    try:
        st = os.stat(path)
        data = path.read_bytes()
    except OSError as e:
        raise SigningError(f"cannot read signing key {path}: {e.strerror or e}") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        mode = stat.S_IMODE(st.st_mode)
        raise SigningError(f"signing key {path} is accessible by others (mode {mode:04o}); "
                           f"run: chmod 600 {path}")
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
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as e:
        raise SigningError(f"cannot create signing key {path}: {e.strerror or e}") from None
    try:
        os.fchmod(fd, 0o600)  # the umask can only take bits away; make it exact
        os.write(fd, key.hex().encode("ascii") + b"\n")
    finally:
        os.close(fd)
    return key


@dataclass(frozen=True, slots=True)
class SigningConfig:
    key: bytes
    link_id: int = 0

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
        self.signing.timestamp = now_timestamp(clock.unix())
        self.streams: dict[tuple[int, int, int], int] = {}  # only streams with a good signature
        self._keyed = hashlib.sha256(cfg.key)

    def before_send(self) -> None:
        """Keep the outgoing timestamp at least the wall clock (pymavlink adds 1 per packet)."""
        now = now_timestamp(self.clock.unix())
        if now > self.signing.timestamp:
            self.signing.timestamp = now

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
        last = self.streams.get(stream)
        if last is not None:
            if stamp <= last:
                return REPLAY
        elif stamp + NEW_STREAM_WINDOW < max(self.signing.timestamp, now_timestamp(self.clock.unix())):
            return REPLAY  # a stream new to us but older than a minute: recorded earlier
        self.streams[stream] = stamp
        if stamp > self.signing.timestamp:
            self.signing.timestamp = stamp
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
        return SigningConfig(read_key(args.signing_key), args.signing_link_id)
    if args.signing_passphrase is not None:
        return SigningConfig(key_from_passphrase(args.signing_passphrase), args.signing_link_id)
    return None
