"""link.wire.lean against pymavlink, bit for bit, and the codec with its lean path against the codec
without it (`PymavlinkCodec(lean=False)`), which is pymavlink's only.

Encode: the same values, the same MAVLink object state (seq, ids, signing key, link id,
timestamp) give the same frame from both, and the same state after (the signing timestamp
advances by one per signed frame), or the same exception. Decode: frames pymavlink packed come
out of link.wire.lean with pymavlink's field values; any datagram (well-formed or not, signed with
our key, another or none, replayed) leaves both codecs with the same messages, counters and
logged frames. Hypothesis examples are bounded and derandomized.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Callable, Sequence
from typing import Any

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from link.program.clock import SimClock
from link.wire import lean
from link.wire import messages as m
from link.wire.codec import _ENCODERS, PymavlinkCodec
from link.wire.signing import SigningConfig

PROPERTY = settings(max_examples=200, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
LEAN = list(lean.LEAN_CLASSES)
# Other classes, each made lean in the test only: the layout code is generic (extension fields,
# no arrays, one long array, signed integers), not written for the ones it is used for.
OTHERS = [mavlink2.MAVLink_heartbeat_message, mavlink2.MAVLink_sys_status_message,
          mavlink2.MAVLink_command_long_message, mavlink2.MAVLink_command_ack_message]
LAYOUTS = {cls: lean.BY_CLASS.get(cls) or lean.Lean(cls) for cls in LEAN + OTHERS}

FLT_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
FLT_TRUE_MIN = struct.unpack("<f", b"\x01\x00\x00\x00")[0]  # the smallest subnormal
INT_RANGES = {"uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1), "uint16_t": (0, 2**16 - 1),
              "int16_t": (-(2**15), 2**15 - 1), "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
              "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1)}


# --- strategies -----------------------------------------------------------------------------
def wire_floats() -> st.SearchStrategy[float]:
    """Every float32 (NaN, infinities, subnormals included) and the edges of the range."""
    return st.one_of(st.floats(width=32), st.sampled_from(
        [math.nan, -math.nan, math.inf, -math.inf, FLT_MAX, -FLT_MAX, FLT_TRUE_MIN, -FLT_TRUE_MIN,
         1.1754942e-38, 0.0, -0.0, 1.0]))


def scalar(fieldtype: str) -> st.SearchStrategy[Any]:
    if fieldtype in INT_RANGES:
        lo, hi = INT_RANGES[fieldtype]
        return st.one_of(st.integers(lo, hi), st.sampled_from([lo, hi, 0]))
    if fieldtype == "float":
        return wire_floats()
    if fieldtype == "double":
        return st.floats()
    raise AssertionError(f"no strategy for {fieldtype}")


def field_values(cls: type[Any]) -> st.SearchStrategy[tuple[Any, ...]]:
    """All of a message's field values, in `fieldnames` order, over each field's full range."""
    parts = []
    for i, fieldtype in enumerate(cls.fieldtypes):
        n = cls.array_lengths[cls.orders[i]]
        if n:
            parts.append(st.lists(scalar(fieldtype), min_size=n, max_size=n))
        else:
            parts.append(scalar(fieldtype))
    return st.tuples(*parts)


def zero_values(cls: type[Any]) -> tuple[Any, ...]:
    """Values whose payload is all zeros: MAVLink 2 truncates it to one byte."""
    out: list[Any] = []
    for i, fieldtype in enumerate(cls.fieldtypes):
        n = cls.array_lengths[cls.orders[i]]
        zero = 0.0 if fieldtype in ("float", "double") else 0
        out.append([zero] * n if n else zero)
    return tuple(out)


@st.composite
def mav_states(draw: st.DrawFn) -> dict[str, Any]:
    """A MAVLink object's packing state: ids, seq, and signing on or off."""
    state = {"system": draw(st.integers(0, 255)), "component": draw(st.integers(0, 255)),
             "seq": draw(st.integers(0, 255)), "signed": draw(st.booleans())}
    if state["signed"]:
        state["key"] = draw(st.sampled_from([KEY, OTHER_KEY]))
        state["link_id"] = draw(st.integers(0, 255))
        state["timestamp"] = draw(st.one_of(st.integers(0, 2**48 - 2), st.sampled_from([0, 2**48 - 1])))
    return state


def make_mav(state: dict[str, Any]) -> Any:
    mav = mavlink2.MAVLink(None, srcSystem=state["system"], srcComponent=state["component"])
    mav.seq = state["seq"]
    if state["signed"]:
        mav.signing.secret_key = state["key"]
        mav.signing.link_id = state["link_id"]
        mav.signing.timestamp = state["timestamp"]
        mav.signing.sign_outgoing = True
    return mav


def outcome(fn: Callable[[], Any]) -> Any:
    """What fn returns, or the type of what it raises."""
    try:
        return fn()
    except Exception as e:
        return type(e)


def same(a: Any, b: Any) -> bool:
    """Equality with NaN equal to NaN and -0.0 apart from 0.0; through lists, tuples, dataclasses."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and same(dataclasses.astuple(a), dataclasses.astuple(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def pymavlink_parse(frame: bytes) -> Any:
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    return parser.parse_char(frame)


# --- layouts ------------------------------------------------------------------------------
def test_layouts_come_from_pymavlink_classes():
    # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, SERVO_OUTPUT_RAW, SET_ACTUATOR_CONTROL_TARGET,
    # ODOMETRY, ACTUATOR_OUTPUT_STATUS
    assert sorted(lean.BY_ID) == [30, 32, 33, 36, 139, 331, 375]
    for cls, layout in lean.BY_CLASS.items():
        assert lean.BY_ID[cls.id] is layout
        assert (layout.name, layout.size, layout.crc_extra) == (cls.msgname, cls.unpacker.size,
                                                                bytes([cls.crc_extra]))
        assert layout.fields._fields == tuple(cls.fieldnames) and layout.fields._type == cls.msgname
    assert lean.BY_CLASS[mavlink2.MAVLink_odometry_message].size == 233  # extensions included


def test_a_message_with_a_char_field_is_refused():
    # pymavlink's constructor decodes a char field to str: a lean layout would not give its value
    with pytest.raises(ValueError, match="STATUSTEXT has a char field"):
        lean.Lean(mavlink2.MAVLink_statustext_message)


def test_without_fastcrc_the_crc_is_pymavlinks_pure_python_one(monkeypatch):
    monkeypatch.setattr(mavlink2, "x25crc", mavlink2._x25crc_slow)  # what pymavlink uses then
    assert lean._x25(b"123456789", 0xFFFF) == 0x6F91  # the catalogue's check value of CRC-16/MCRF4XX
    data = bytes(range(256)) * 2
    assert lean._x25(data, 0xFFFF) == mavlink2.mcrf4xx(data, 0xFFFF)
    assert lean._x25(b"\x5b", 0x1234) == mavlink2.mcrf4xx(b"\x5b", 0x1234)
    monkeypatch.setattr(lean, "crc16", lean._x25)
    for signed in (False, True):
        state = {"system": 1, "component": 1, "seq": 0, "signed": signed, "key": KEY, "link_id": 7,
                 "timestamp": 123}
        values = _ENCODERS[m.Odometry][1](m.Odometry(1.0, 1, 2, 3, 0.5, 1, 0.1, 0, 0.01))
        both_ways(mavlink2.MAVLink_odometry_message, values, state)


def test_lean_path_is_taken_and_can_be_turned_off(monkeypatch):
    calls: list[str] = []
    pack = lean.Lean.pack
    monkeypatch.setattr(lean.Lean, "pack", lambda self, v, mav: calls.append(self.name) or pack(self, v, mav))
    msg = m.Attitude(1.0, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    on, off = PymavlinkCodec(1, 1), PymavlinkCodec(1, 1, lean=False)
    assert on.encode(msg) == off.encode(msg) and calls == ["ATTITUDE"]
    frame = off.encode(msg)
    # the receivers have other ids: a frame with a codec's own ids is refused (a reflection)
    on, off = PymavlinkCodec(1, 191), PymavlinkCodec(1, 191, lean=False)
    assert on.decode(frame, True)[0].msg == off.decode(frame, True)[0].msg
    # only the pymavlink path goes through pymavlink's parser
    assert (on._parser.total_packets_received, off._parser.total_packets_received) == (0, 1)


# --- encode: link.wire.lean against MAVLink_message.pack -------------------------------------------
def pack_both(cls: type[Any], values: Sequence[Any], state: dict[str, Any], frames: int = 1) -> None:
    """`frames` packs of `values` by each, from one state: the same bytes (or exception), the same state."""
    mav_lean, mav_pym = make_mav(state), make_mav(state)
    for _ in range(frames):
        got = outcome(lambda: LAYOUTS[cls].pack(values, mav_lean))
        want = outcome(lambda: cls(*values).pack(mav_pym))
        assert got == want, (cls.msgname, values)
        assert mav_lean.signing.timestamp == mav_pym.signing.timestamp and mav_lean.seq == mav_pym.seq
        if state["signed"] and isinstance(want, bytes):
            assert want[2] == 1 and mav_pym.signing.timestamp == state["timestamp"] + 1
            state = {**state, "timestamp": mav_pym.signing.timestamp}  # the next frame's
        elif state["signed"]:
            assert mav_pym.signing.timestamp == state["timestamp"]  # a frame not packed is not counted


@pytest.mark.parametrize("cls", LEAN + OTHERS, ids=lambda c: c.msgname)
def test_all_zero_payload_is_truncated_to_one_byte(cls):
    for signed in (False, True):
        state = {"system": 1, "component": 1, "seq": 0, "signed": signed, "key": KEY, "link_id": 7,
                 "timestamp": 123}
        frame = LAYOUTS[cls].pack(zero_values(cls), make_mav(state))
        assert frame[1] == 1 and frame[10] == 0 and len(frame) == 10 + 1 + 2 + 13 * signed
        both_ways(cls, zero_values(cls), state)


def test_truncation_keeps_up_to_the_last_nonzero_byte():
    cls = mavlink2.MAVLink_set_actuator_control_target_message  # <Q8fBBB: 43 bytes
    state = {"system": 1, "component": 1, "seq": 5, "signed": False}
    cases = [((1, 0, 0, 0, [0.0] * 8), 1), ((256, 0, 0, 0, [0.0] * 8), 2),
             ((0, 0, 0, 0, [0.0] * 7 + [1.0]), 40), ((0, 0, 0, 1, [0.0] * 8), 43),
             ((0, 1, 0, 0, [-0.0] + [0.0] * 7), 41)]  # -0.0 is 00 00 00 80: its last byte stays
    for values, length in cases:
        assert LAYOUTS[cls].pack(values, make_mav(state))[1] == length
        both_ways(cls, values, state)


def parse_both(cls: type[Any], frame: bytes) -> None:
    """link.wire.lean's fields of a frame pymavlink packed are the values pymavlink's parser gives."""
    pm = pymavlink_parse(frame)
    fields = LAYOUTS[cls].fields_of(frame[10 : 10 + frame[1]])
    assert fields._type == pm._type == cls.msgname
    for name in cls.fieldnames:
        assert same(getattr(fields, name), getattr(pm, name)), name
    if cls in lean.BY_CLASS:
        assert same(lean.parse(frame), fields)
        header = pm._header
        assert (frame[4], frame[5], frame[6]) == (header.seq, header.srcSystem, header.srcComponent)


def both_ways(cls: type[Any], values: Sequence[Any], state: dict[str, Any]) -> None:
    pack_both(cls, values, state, frames=2)
    parse_both(cls, cls(*values).pack(make_mav(state)))


@pytest.mark.parametrize("cls", LEAN, ids=lambda c: c.msgname)
@PROPERTY
@given(data=st.data())
def test_lean_messages_are_pymavlinks_both_ways(cls, data):
    both_ways(cls, data.draw(field_values(cls)), data.draw(mav_states()))


@pytest.mark.parametrize("cls", OTHERS, ids=lambda c: c.msgname)
@settings(PROPERTY, max_examples=25)
@given(data=st.data())
def test_any_message_without_char_fields_could_be_lean(cls, data):
    both_ways(cls, data.draw(field_values(cls)), data.draw(mav_states()))


@pytest.mark.parametrize("cls", LEAN, ids=lambda c: c.msgname)
@settings(PROPERTY, max_examples=50)
@given(data=st.data())
def test_out_of_range_values_fail_as_pymavlinks(cls, data):
    # a float beyond float32, an integer beyond its field: both raise alike, neither moves a counter
    values = list(data.draw(field_values(cls)))
    i = data.draw(st.integers(0, len(values) - 1))
    fieldtype, n = cls.fieldtypes[i], cls.array_lengths[cls.orders[i]]
    if fieldtype == "float":
        bad: Any = data.draw(st.one_of(st.floats(min_value=3.5e38, allow_infinity=False),
                                       st.floats(max_value=-3.5e38, allow_infinity=False)))
    else:
        lo, hi = INT_RANGES[fieldtype]
        bad = data.draw(st.sampled_from([lo - 1, hi + 1, 2**64, -(2**63) - 1]))
    if n:
        values[i] = [*values[i][:-1], bad]
    else:
        values[i] = bad
    state = data.draw(mav_states())
    pack_both(cls, values, state)
    assert isinstance(outcome(lambda: cls(*values).pack(make_mav(state))), type)


@pytest.mark.parametrize("cls", LEAN, ids=lambda c: c.msgname)
def test_a_seq_beyond_a_byte_fails_as_pymavlinks(cls):
    state = {"system": 1, "component": 1, "seq": 256, "signed": True, "key": KEY, "link_id": 0,
             "timestamp": 9}
    pack_both(cls, zero_values(cls), state)
    assert outcome(lambda: cls(*zero_values(cls)).pack(make_mav(state))) is struct.error


# --- encode: the codec with and without link.wire.lean --------------------------------------------
def codec_pair(signing: bool, system: int = 1, component: int = 1, key: bytes = KEY,
               link_id: int = 3) -> tuple[PymavlinkCodec, PymavlinkCodec]:
    """(lean, pymavlink-only) codecs whose signing timestamps follow one simulated clock."""
    def one(lean_on: bool) -> PymavlinkCodec:
        cfg = SigningConfig(key, link_id) if signing else None
        return PymavlinkCodec(system, component, cfg, SimClock(10.0), lean=lean_on)
    return one(True), one(False)


def hostile_floats() -> st.SearchStrategy[float]:
    return st.one_of(wire_floats(), st.floats(), st.sampled_from([1e39, -1e300, 5e-324]))


def messages() -> st.SearchStrategy[Any]:
    f, i = hostile_floats(), st.one_of(st.integers(-(2**70), 2**70), st.sampled_from([0, 255, 2**64 - 1]))
    return st.one_of(
        st.builds(m.Odometry, f, f, f, f, f, f, f, f, f, f, f, f, f),
        st.builds(m.ActuatorTarget, f, st.lists(f, max_size=10).map(tuple), i, i,
                  st.one_of(st.none(), i), i),
        st.builds(m.Attitude, f, f, f, f, f, f, f),
        st.builds(m.LocalPositionNed, f, f, f, f, f, f, f),
        st.builds(m.GlobalPosition, f, f, f, f, f, f, f, f, f),
        st.builds(m.ServoOutputRaw, f, st.lists(i, max_size=8).map(tuple)),
        st.builds(m.ActuatorOutputs, f, st.lists(f, max_size=32).map(tuple)),
        st.builds(m.Heartbeat, st.integers(0, 255), st.integers(0, 255)))  # a pymavlink-path one between


@PROPERTY
@given(st.lists(messages(), min_size=1, max_size=4), st.booleans())
@example([m.Odometry(1.0, 1e39, 0, 0, 0, 0, 0, 0, 0), m.Odometry(2.0, 1, 0, 0, 0, 0, 0, 0, 0)], True)
def test_codec_encode_is_the_same_with_and_without_lean(msgs, signing):
    # same bytes or the same exception, and after either the same seq and signing timestamp
    on, off = codec_pair(signing)
    for msg in msgs:
        assert outcome(lambda msg=msg: on.encode(msg)) == outcome(lambda msg=msg: off.encode(msg))
        assert on.mav.seq == off.mav.seq and on.mav.signing.timestamp == off.mav.signing.timestamp


def test_encoders_give_every_field_of_a_lean_message():
    # the lean packer has no defaults: a missing extension field would be an IndexError
    samples = [m.Odometry(1.0, 1, 2, 3, 0.5, 1, 0, 0, 0), m.ActuatorTarget(1.0, (0.5,)),
               m.Attitude(1.0, 0, 0, 0, 0, 0, 0), m.LocalPositionNed(1.0, 0, 0, 0, 0, 0, 0)]
    for msg in samples:
        cls, values_of = _ENCODERS[type(msg)]
        assert cls in lean.BY_CLASS and len(values_of(msg)) == len(cls.fieldnames)


# --- decode: link.wire.lean against pymavlink's parser ---------------------------------------------
def handmade(cls: type[Any], payload: bytes, flags: int = 0) -> bytes:
    """A frame with a correct CRC around any payload (as test_fuzz builds them); `flags` 1 adds a
    signature block of zeros."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), flags, 0, 9, 1, 1, cls.id & 0xFFFF, cls.id >> 16)
    crc = mavlink2.mcrf4xx(bytes([cls.crc_extra]), mavlink2.mcrf4xx(header[1:] + payload, 0xFFFF))
    return header + payload + struct.pack("<H", crc) + bytes(13 if flags & 1 else 0)


@pytest.mark.parametrize("cls", LEAN, ids=lambda c: c.msgname)
def test_short_and_long_payloads_decode_as_pymavlinks(cls):
    # an empty payload (all zeros), a cut one, and one longer than ours (fields from a newer dialect)
    size = cls.unpacker.size
    for payload in (b"", bytes(range(1, 8)), bytes(range(1, size + 1)), bytes(range(1, size + 21))):
        for flags in (0, 1):
            frame = handmade(cls, payload, flags)
            fields, pm = lean.parse(frame), pymavlink_parse(frame)
            assert fields is not None and pm._type == cls.msgname
            assert all(same(getattr(fields, name), getattr(pm, name)) for name in cls.fieldnames)


# --- decode: the codec with and without link.wire.lean --------------------------------------------
def summary(codec: PymavlinkCodec, datagrams: Sequence[bytes], datagram: bool = True) -> list[Any]:
    """Everything decode() leaves behind, datagram by datagram."""
    codec.frames = []
    out: list[Any] = []
    for data in datagrams:
        got = codec.decode(data, datagram)
        out.append((got, codec.well_formed, codec.accepted, codec.accepted_from,
                    [bytes(f) for f in codec.frames], bytes(codec._parser.buf)))
        codec.frames.clear()
    out.append(dataclasses.asdict(codec.stats))
    out.append(dict(codec._last_seq))
    return out


def decode_both(datagrams: Sequence[bytes], signing: bool, datagram: bool = True) -> list[Any]:
    on, off = codec_pair(signing, 2, 2)
    got, want = summary(on, datagrams, datagram), summary(off, datagrams, datagram)
    assert same(got, want)
    return want


def lean_frames(signing: bool, key: bytes = KEY, system: int = 1) -> list[bytes]:
    """One frame of each lean message, then one HEARTBEAT (pymavlink's path), from one sender."""
    tx, _ = codec_pair(signing, system, 1, key)
    msgs = [m.Odometry(1.5, 1, 2, 3, 0.5, 1, 0.1, 0, 0.01),
            m.ActuatorTarget(1.5, (0.25, -0.5), 1, 1, 1_500_000), m.Attitude(1.5, 0.1, 0.2, 0.3, 0, 0, 0),
            m.LocalPositionNed(1.5, 1, 2, 3, 0, 0, 0), m.Heartbeat(12, 0)]
    return [tx.encode(msg) for msg in msgs]


@pytest.mark.parametrize("signing", [False, True])
def test_well_formed_frames_decode_the_same(signing):
    frames = lean_frames(signing)
    assert all(lean.parse(f) is not None for f in frames[:4]) and lean.parse(frames[4]) is None
    stats = decode_both(frames, signing)[-2]
    assert stats["decoded"] == 5 and stats["by_type"]["ODOMETRY"] == 1 and stats["lost"] == 0


def test_a_bytearray_datagram_is_logged_as_a_copy():
    frame = lean_frames(False)[0]
    data = bytearray(frame)
    decode_both([data], False)
    codec = PymavlinkCodec(2, 2)
    codec.frames = []
    assert len(codec.decode(data, True)) == 1
    data[:] = bytes(len(data))  # the caller reuses its buffer: the logged frame stays
    assert codec.frames == [frame] and type(codec.frames[0]) is bytes


def mavlink1_frame() -> bytes:
    cls = mavlink2.MAVLink_attitude_message
    return cls(1500, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mavlink2.MAVLink(None, 1, 1), force_mavlink1=True)


def fallback_cases(signing: bool) -> dict[str, list[bytes]]:
    od, tgt, att, pos, hb = lean_frames(signing)
    bad_crc = bytearray(od)
    bad_crc[10 + od[1]] ^= 0xFF
    bad_flags = bytearray(att)
    bad_flags[2] |= 0x02
    return {
        "bad CRC": [bytes(bad_crc), tgt],
        "two frames in one datagram": [od + tgt, att],
        "truncated frame": [od[:-3], tgt[:11], tgt],
        "junk prefix": [b"\x00junk" + od, tgt],
        "trailing junk": [od + b"\x00", tgt],
        "MAVLink 1 frame": [mavlink1_frame(), att],
        "unknown incompat flag": [bytes(bad_flags), pos],
        "not a lean message": [od, hb],
        "replayed": [od, od, tgt, tgt, od],
        "signed with a wrong key": [*lean_frames(True, OTHER_KEY, 7)[:2], od],
        "unsigned": [*lean_frames(False, system=8)[:2], od],
        "lost and late": [od, att, tgt],  # seq 0, 2, 1: one lost, then a late arrival (signed: a replay)
    }


@pytest.mark.parametrize("signing", [False, True])
@pytest.mark.parametrize("case", list(fallback_cases(False)))
def test_fallback_cases_count_the_same(case, signing):
    datagrams = fallback_cases(signing)[case]
    stats = decode_both(datagrams, signing)[-2]
    # known answers too, so that "the same" cannot be "the same nothing"
    rejected = ("unsigned", "bad_signature", "replay")
    known = {
        "bad CRC": {"bad": 1, "decoded": 1}, "two frames in one datagram": {"decoded": 3},
        "truncated frame": {"truncated": 2, "decoded": 1}, "junk prefix": {"bad": 1, "decoded": 2},
        "trailing junk": {"bad": 1, "decoded": 2}, "unknown incompat flag": {"bad": 1, "decoded": 1},
        "MAVLink 1 frame": {"unsigned": 1, "decoded": 1} if signing else {"decoded": 2},
        "not a lean message": {"decoded": 2},
        "lost and late": {"decoded": 2, "replay": 1, "lost": 1} if signing else {"decoded": 3, "lost": 0},
        "replayed": {"replay": 3, "decoded": 2} if signing else {"decoded": 5},
        "signed with a wrong key": {"bad_signature": 2, "decoded": 1} if signing else {"decoded": 3},
        "unsigned": {"unsigned": 2, "decoded": 1} if signing else {"decoded": 3},
    }[case]
    assert {k: stats[k] for k in known} == known
    assert all(stats[k] == 0 for k in rejected if k not in known)


def test_a_partial_frame_waiting_keeps_the_stream_on_pymavlinks_parser():
    # a stream chunk (not a datagram) ends inside a frame: the next chunk may continue it, so a
    # whole lean frame after it must not be taken on its own
    od, tgt, att, *_ = lean_frames(False)
    chunks = [od[:20], od[20:], tgt[:5], tgt[5:] + att, att[:3], od]
    results = decode_both(chunks, False, datagram=False)
    assert results[-2]["decoded"] == 3


@st.composite
def hostile_datagrams(draw: st.DrawFn, frames: list[bytes]) -> list[bytes]:
    """Frames of both kinds, some cut, extended, joined, or with one bit flipped."""
    out = []
    for _ in range(draw(st.integers(1, 6))):
        data = bytearray(draw(st.sampled_from(frames)))
        mutation = draw(st.sampled_from(["none", "none", "flip", "cut", "extend", "join", "prefix"]))
        if mutation == "flip":
            data[draw(st.integers(0, len(data) - 1))] ^= 1 << draw(st.integers(0, 7))
        elif mutation == "cut":
            data = data[: draw(st.integers(0, len(data) - 1))]
        elif mutation == "extend":
            data += draw(st.binary(min_size=1, max_size=20))
        elif mutation == "join":
            data += draw(st.sampled_from(frames))
        elif mutation == "prefix":
            data = bytearray(draw(st.binary(min_size=1, max_size=5))) + data
        out.append(bytes(data))
    return out


FRAMES = {signing: lean_frames(signing) + lean_frames(signing, OTHER_KEY, 5)[:2] + [mavlink1_frame()]
          for signing in (False, True)}


@PROPERTY
@given(st.booleans(), st.data())
def test_any_datagrams_leave_the_same_counters(signing, data):
    decode_both(data.draw(hostile_datagrams(FRAMES[signing])), signing)
