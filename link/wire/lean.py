"""Lean MAVLink 2 framing for the few per-step messages, without pymavlink's pure-Python
pack and parse.

What pymavlink does per message (build a message object, its header object, a bytearray
frame; on receipt, its byte-at-a-time parser state machine, then a generic decode loop) costs
far more than the wire work itself. Here each message's layout is taken, at import, from
pymavlink's own generated class (`id`, `crc_extra`, `fieldnames`, `ordered_fieldnames`,
`orders`, `lengths`, `array_lengths`, `fieldtypes`, `unpacker`), so the wire format is
pymavlink's by construction, not a second hand-typed copy of it; what is compiled from that
layout is one function per direction (see `_compile`).

`Lean.pack` gives the bytes `MAVLink_message.pack(mav)` gives: the same header, MAVLink 2
trailing-zero truncation, CRC-16/MCRF4XX with crc_extra (the same C CRC pymavlink uses) and,
with `mav.signing.sign_outgoing`, the same signature block, advancing
`mav.signing.timestamp` by one per frame as pymavlink's `sign_packet` does. It does not
advance `mav.seq` (pack() does not either; the caller counts).

`parse` is the fast path for the usual datagram: exactly one whole MAVLink 2 frame of a lean
message, CRC valid. Anything else gives None, and the caller hands the datagram to
pymavlink's parser, unchanged. Signatures are not checked here (link.wire.signing does, on the
frame bytes, on both paths); an unkeyed pymavlink parser does not check them either.

Adding a message is one line in LEAN_CLASSES (one without char fields: see `Lean`).
"""

from __future__ import annotations

import hashlib
import struct
from collections import namedtuple
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

import link  # noqa: F401  (sets MAVLINK20 before pymavlink is imported)

LEAN_CLASSES: tuple[type[Any], ...] = (
    mavlink2.MAVLink_odometry_message,
    mavlink2.MAVLink_set_actuator_control_target_message,
    mavlink2.MAVLink_attitude_message,
    mavlink2.MAVLink_local_position_ned_message,
    # the secondary telemetry (every few steps, at --telemetry-rate): pymavlink's parser took
    # 12 us for each, and a step that brought them decoded them before it controlled
    mavlink2.MAVLink_global_position_int_message,
    mavlink2.MAVLink_servo_output_raw_message,
    mavlink2.MAVLink_actuator_output_status_message,
)

MAGIC = mavlink2.PROTOCOL_MARKER_V2
IFLAG_SIGNED = mavlink2.MAVLINK_IFLAG_SIGNED
HEADER_LEN = mavlink2.HEADER_LEN_V2  # magic included
SIGNATURE_LEN = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN
_MAGIC_BYTE = bytes([MAGIC])
# pymavlink's MAVLink_header.pack format without its first field, the magic (kept out so that
# the CRC, which starts after the magic, runs over the packed header without a slice)
_HEADER = struct.Struct("<BBBBBBHB")
_CRC = struct.Struct("<H")
_SIGN_HEAD = struct.Struct("<BQ")  # sign_packet's: link id, then the timestamp's low 6 bytes
_ZEROS = bytes(256)  # a payload is at most 255 bytes


def _x25(data: bytes, crc: int) -> int:
    """pymavlink's pure-Python CRC, for when fastcrc is missing (pymavlink's fallback too)."""
    acc = mavlink2.x25crc()
    acc.crc = crc
    acc.accumulate(data)
    return acc.crc


# CRC-16/MCRF4XX (data, initial) -> crc: the one pymavlink's x25crc calls
crc16: Callable[[bytes, int], int] = mavlink2.mcrf4xx if mavlink2.mcrf4xx is not None else _x25


def _spans(cls: type[Any]) -> list[tuple[int, int]]:
    """Per field, in `fieldnames` order: its (first item, item count) in the unpacked wire tuple.

    `lengths` counts unpacked items per wire field (in `ordered_fieldnames` order), `orders[i]`
    is field i's place on the wire: pymavlink's decode reads them the same way.
    """
    starts, pos = [], 0
    for n in cls.lengths:
        starts.append(pos)
        pos += n
    return [(starts[o], cls.lengths[o]) for o in cls.orders]


def _compile(source: str, env: dict[str, Any]) -> Callable[..., Any]:
    # One flat expression per message and direction, as dataclasses and namedtuple build
    # theirs: a loop over the layout per call would cost as much as the struct call itself.
    # `source` holds only integers from the class's layout and the names in `env`.
    return eval(source, {"__builtins__": {"list": list}, **env})


def _payload_packer(cls: type[Any]) -> Callable[[Sequence[Any]], bytes]:
    """values (in `fieldnames` order, arrays as sequences) -> the full, untruncated payload."""
    args = []
    for name in cls.ordered_fieldnames:
        i = cls.fieldnames.index(name)
        # an array goes in whole: its length must be the field's (the encoders pad to it)
        args.append(f"*v[{i}]" if cls.array_lengths[cls.orders[i]] else f"v[{i}]")
    return _compile(f"lambda v: pack({', '.join(args)})", {"pack": cls.unpacker.pack})


def _fields_maker(cls: type[Any], fields: type[tuple[Any, ...]]) -> Callable[[tuple[Any, ...]], Any]:
    """unpacked wire tuple -> `fields`, each value as pymavlink's decode gives it (arrays as lists)."""
    args = [f"t[{start}]" if n == 1 else f"list(t[{start}:{start + n}])" for start, n in _spans(cls)]
    return _compile(f"lambda t: new(fields, ({', '.join(args)},))", {"new": tuple.__new__, "fields": fields})


class Lean:
    """One message's compiled layout: pack values into a frame, unpack a payload into fields."""

    __slots__ = ("cls", "crc_extra", "fields", "make", "msgid", "name", "pack_payload", "size", "unpack")

    def __init__(self, cls: type[Any]) -> None:
        if "char" in cls.fieldtypes:
            # pymavlink's constructor turns a char field into a str (and keeps the raw bytes
            # aside): a field of a lean message is what is on the wire, nothing more
            raise ValueError(f"{cls.msgname} has a char field: not a lean message")
        self.cls, self.msgid, self.name = cls, cls.id, cls.msgname
        self.crc_extra = bytes([cls.crc_extra])
        self.size = cls.unpacker.size  # the full payload, extensions included
        self.unpack = cls.unpacker.unpack
        # A namedtuple with pymavlink's attribute names, and `_type` as pymavlink's messages have it
        base = namedtuple(cls.msgname, cls.fieldnames)  # the names are known only at import
        self.fields: type[tuple[Any, ...]] = type(cls.msgname, (base,),
                                                  {"__slots__": (), "_type": cls.msgname})
        self.pack_payload = _payload_packer(cls)
        self.make = _fields_maker(cls, self.fields)

    def pack(self, values: Sequence[Any], mav: Any) -> bytes:
        """The frame `self.cls(*values).pack(mav)` gives, bit for bit (see the module doc)."""
        payload = self.pack_payload(values)
        payload = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2: trailing zeros go, 1 byte stays
        signing = mav.signing
        flags = IFLAG_SIGNED if signing.sign_outgoing else 0
        msgid = self.msgid
        body = _HEADER.pack(len(payload), flags, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                            msgid & 0xFFFF, msgid >> 16) + payload
        frame = _MAGIC_BYTE + body + _CRC.pack(crc16(self.crc_extra, crc16(body, 0xFFFF)))
        return _sign(frame, signing) if flags else frame

    def fields_of(self, payload: bytes | bytearray) -> Any:
        """A received payload (truncated, or longer than we know) as pymavlink decodes it."""
        n, size = len(payload), self.size
        if n < size:
            payload = payload + _ZEROS[: size - n]  # the zeros MAVLink 2 truncated (a new object:
            # a bytearray given here is not extended in place)
        elif n > size:
            payload = payload[:size]  # extension fields newer than our dialect: ignored, as pymavlink does
        return self.make(self.unpack(payload))


def _sign(frame: bytes, signing: Any) -> bytes:
    """pymavlink's sign_packet: link id, 48-bit timestamp, first 6 bytes of
    sha256(key + frame so far); then the timestamp moves on by one."""
    assert signing.secret_key is not None
    frame += _SIGN_HEAD.pack(signing.link_id, signing.timestamp)[:7]
    frame += hashlib.sha256(signing.secret_key + frame).digest()[:6]
    signing.timestamp += 1
    return frame


BY_CLASS: dict[type[Any], Lean] = {cls: Lean(cls) for cls in LEAN_CLASSES}
BY_ID: dict[int, Lean] = {lean.msgid: lean for lean in BY_CLASS.values()}


def parse(data: bytes | bytearray) -> Any | None:
    """The fields of the one lean frame `data` is, or None for anything else (see the module doc).

    What the caller needs of the header it reads from `data`: seq data[4], sender data[5], data[6].
    """
    n = len(data)
    if n < HEADER_LEN + 2 or data[0] != MAGIC:
        return None
    end = HEADER_LEN + data[1]  # end of the payload
    flags = data[2]
    if n != end + 2 + (SIGNATURE_LEN if flags == IFLAG_SIGNED else 0) or flags & ~IFLAG_SIGNED:
        return None  # more (or less) than one frame, or incompat flags pymavlink refuses
    lean = BY_ID.get(data[7] | data[8] << 8 | data[9] << 16)
    if lean is None:
        return None
    if data[end] | data[end + 1] << 8 != crc16(lean.crc_extra, crc16(data[1:end], 0xFFFF)):
        return None  # pymavlink decides what a bad CRC is (MAV_IGNORE_CRC included)
    return lean.fields_of(data[HEADER_LEN:end])
