"""Bad input on both sides: malformed, truncated, oversize and unknown datagrams, and well-formed
frames whose fields are NaN, infinite or out of range. Never a crash, never a NaN in the
plant or the controller; everything refused is counted.

Two parts: hypothesis drives the codec, the vehicle's handler and the autopilot's dispatcher
in process (bounded, derandomized); then a lockstep run with a real autopilot while two fuzzer
processes spray a seeded mix of hostile datagrams at the vehicle's and the autopilot's ports,
after which the run must still equal the undisturbed in-process loop step for step.
"""

from __future__ import annotations

import json
import math
import random
import socket
import struct
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.control.core import AutopilotCore
from autopilot.controllers.feedback_linearization import FeedbackLinearization
from autopilot.guidance.reference import PAPER_REFERENCE
from autopilot.recording.rerun_stream import Telemetry
from autopilot.runtime.actuation import Actuation
from autopilot.runtime.loop import ControlLoop, LoopConfig
from autopilot.study import cosim
from link.description.coefficients import PAPER
from link.wire import messages as m
from link.wire.codec import PymavlinkCodec
from link.wire.endpoint import Endpoint
from plant_sim.firmware.vehicle import Vehicle
from tests.inprocess import offline_vehicle
from tests.procs import REPO, free_port, reap

FUZZ = settings(max_examples=300, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
HANDLED = [331, 139, 76, 0, 30, 32, 33, 1, 253, 36, 375, 77]  # the ids this system decodes
ODOMETRY, TARGET, COMMAND_LONG = 331, 139, 76


def frame(msgid: int, payload: bytes, system: int = 1, component: int = 1, seq: int = 0) -> bytes:
    """A MAVLink 2 frame with a correct CRC around any payload: a well-formed carrier of any field bits."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, seq, system, component,
                         msgid & 0xFFFF, msgid >> 16)
    entry = mavlink2.mavlink_map.get(msgid)
    crc = mavlink2.x25crc(header[1:] + payload)
    crc.accumulate(struct.pack("B", entry.crc_extra if entry else 0))
    return header + payload + struct.pack("<H", crc.crc)


def payload_size(msgid: int) -> int:
    return mavlink2.mavlink_map[msgid].unpacker.size


def hostile_floats() -> st.SearchStrategy[float]:
    return st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                     st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 0.0, -0.0, 1.0]))


# --- in process -----------------------------------------------------------------------------
def make_vehicle(mode: str) -> tuple[Vehicle, Endpoint]:
    v, link = offline_vehicle(mode)
    v.armed = True
    v.awaited = 0
    return v, link


class SpyCore(AutopilotCore):
    """Asserts that every measurement reaching the controller is finite."""

    def step(self, meas):
        values = (meas.t, meas.y, meas.psi, meas.v, meas.r, meas.ydot)
        assert all(math.isfinite(x) for x in values), meas
        return super().step(meas)


def make_loop() -> tuple[ControlLoop, Endpoint]:
    link = Endpoint(f"udpout:127.0.0.1:{free_port()}", 1, 191)
    core = SpyCore(FeedbackLinearization(PAPER, 5.0), PAPER_REFERENCE, 1e-3)
    loop = ControlLoop(LoopConfig(duration=1e6), core, Actuation(), link, Telemetry(None))
    loop.vehicle = (1, 1)
    return loop, link


@FUZZ
@given(st.binary(max_size=600))
def test_codec_survives_any_bytes(data):
    codec = PymavlinkCodec(1, 1)
    out = codec.decode(data, datagram=True)
    assert isinstance(out, list)
    assert not codec._parser.buf  # a datagram never leaves a partial frame behind
    stats = codec.stats
    assert stats.decoded == len(out)


@FUZZ
@given(st.sampled_from(HANDLED), st.data(), st.integers(0, 255), st.integers(0, 255))
def test_any_field_bits_in_a_well_formed_frame_never_reach_plant_or_controller(msgid, data, system, comp):
    raw = data.draw(st.binary(min_size=payload_size(msgid), max_size=payload_size(msgid)))
    datagram = frame(msgid, raw, system, comp)
    for mode in ("lockstep", "realtime"):
        v, link = make_vehicle(mode)
        with link:
            for rx in link.codec.decode(datagram, True):
                v.handle(rx, 0.0)
            assert all(math.isfinite(a) for a in v.command)
            if v.arrived is not None:
                assert all(math.isfinite(a) for a in v.arrived)
            v.plant.step(v.command)
            assert all(math.isfinite(x) for x in v.plant.x)
    loop, link = make_loop()
    with link:
        loop._dispatch(link.codec.decode(datagram, True))  # SpyCore asserts finiteness


@FUZZ
@given(hostile_floats(), hostile_floats(), st.integers(0, 2**64 - 1), st.integers(0, 255))
def test_rudder_commands_with_hostile_values_are_clamped_or_refused(c_s, c_b, stamp, group):
    v, link = make_vehicle("realtime")
    with link:
        tgt = m.ActuatorTarget(0.0, (c_s, c_b, 0, 0, 0, 0, 0, 0), 1, 1, stamp, group)
        for rx in link.codec.decode(PymavlinkCodec(1, 191).encode(tgt), True):
            v.handle(rx, 0.0)
        fs = v.full_scale
        assert all(math.isfinite(a) and abs(a) <= fs for a in v.command)
        finite = math.isfinite(np.float32(c_s)) and math.isfinite(np.float32(c_b))
        if group != 0:
            assert v.refused["unsupported_group"] == 1 and v.command == (0.0, 0.0)
        elif not finite:
            assert v.refused["nonfinite_controls"] == 1 and v.command == (0.0, 0.0)
        elif not v.in_window(stamp):  # a stamp no state of this vehicle's run carries (issue 9)
            assert v.refused["out_of_window"] == 1 and v.command == (0.0, 0.0)
        else:
            assert v.accepted["targets"] == 1


@FUZZ
@given(hostile_floats(), hostile_floats(), st.integers(0, 500))
def test_arm_commands_with_odd_parameters_are_denied(p1, p2, command):
    v, link = make_vehicle("realtime")
    v.armed = False
    with link:
        cmd = m.CommandLong(command, (p1, p2, 0, 0, 0, 0, 0), 1, 1)
        for rx in link.codec.decode(PymavlinkCodec(1, 191).encode(cmd), True):
            v.handle(rx, 0.0)
    p1, p2 = float(np.float32(p1)), float(np.float32(p2))
    valid = command == 400 and p1 in (0.0, 1.0) and (p2 in (0.0, 21196.0) or math.isnan(p2))
    assert v.armed == (valid and p1 == 1.0)
    if command == 400 and not valid:
        assert v.refused["bad_arm_params"] == 1
    # Any other command: UNSUPPORTED unless the vehicle has a handler for it (the ground-station
    # services of issue 11 answer some, e.g. 410 GET_HOME_POSITION; a rudder command is UNSUPPORTED
    # by a flavor without its path); either way it does not arm (asserted above).
    if command not in set(v.commands.handlers) | set(v.station.commands):
        assert v.refused["unsupported_command"] == 1


@FUZZ
@given(st.lists(hostile_floats(), min_size=9, max_size=9), st.integers(0, 2**40))
def test_hostile_odometry_never_reaches_the_controller(values, stamp):
    loop, link = make_loop()
    with link:
        od = m.Odometry(stamp * 1e-6, *values)
        loop._dispatch(link.codec.decode(PymavlinkCodec(1, 1).encode(od), True))
        plausible = all(math.isfinite(x) for x in values)
        if not plausible:
            assert loop.refused["implausible"] == 1 and loop.core.steps == 0


def test_truncated_datagram_does_not_swallow_the_next():
    tx, rx = PymavlinkCodec(1, 191), PymavlinkCodec(1, 1)
    good = tx.encode(m.Heartbeat(18, 8))
    assert rx.decode(good[:7], True) == [] and rx.stats.truncated == 1
    assert len(rx.decode(good, True)) == 1  # before: both became BAD_DATA


def test_oversize_datagram_is_dropped_unparsed():
    port = free_port()
    with Endpoint(f"udpin:127.0.0.1:{port}", 1, 1) as ep, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(bytes(5000), ("127.0.0.1", port))
        s.sendto(PymavlinkCodec(1, 191).encode(m.Heartbeat(18, 8)), ("127.0.0.1", port))
        got = ep.receive(2.0)
        for _ in range(20):
            if got:
                break
            got = ep.receive(0.1)
        assert len(got) == 1 and ep.oversize == 1
        assert [p[1] for p in ep.raw.peers] == [s.getsockname()[1]]  # a MAVLink sender is a peer


# --- a real run under a hail of datagrams ---------------------------------------------------
def hostile_datagrams(rng: random.Random, n: int, to_vehicle: bool) -> list[bytes]:
    """A seeded mix: random bytes, mutated/truncated/extended/spliced frames, oversize, unknown
    ids, MAVLink 1, and well-formed frames with hostile values from the real peers' own ids."""
    foreign = mavlink2.MAVLink(None, 9, 191 if to_vehicle else 1)
    base = [mavlink2.MAVLink_set_actuator_control_target_message(rng.getrandbits(40), 0, 1, 1,
                                                                   [rng.uniform(-1, 1)] * 8).pack(foreign),
            mavlink2.MAVLink_odometry_message(rng.getrandbits(40), 1, 12, 1, 2, 3, [1, 0, 0, 0], 1, 0, 0, 0,
                                              0, 0, [math.nan] * 21, [math.nan] * 21, 0, 0, 0).pack(foreign),
            mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(foreign)]
    nan, inf = math.nan, math.inf
    if to_vehicle:  # the controller's own ids (this run is unsigned), values no plant may see
        own = mavlink2.MAVLink(None, 1, 191)
        hostile = [mavlink2.MAVLink_set_actuator_control_target_message(
                       rng.getrandbits(40), 0, 1, 1, [rng.choice([nan, inf, -inf])] * 8).pack(own),
                   mavlink2.MAVLink_set_actuator_control_target_message(
                       rng.getrandbits(40), 3, 1, 1, [0.1] * 8).pack(own),  # another control group
                   mavlink2.MAVLink_command_long_message(1, 1, 400, 0, rng.choice([0.5, nan, inf, -1, 2]),
                                                         0, 0, 0, 0, 0, 0).pack(own),
                   mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 3, 0, 0, 0, 0, 0).pack(own)]
    else:  # the vehicle's own ids: non-finite or absurd states
        own = mavlink2.MAVLink(None, 1, 1)
        hostile = [mavlink2.MAVLink_odometry_message(
                       rng.getrandbits(20), 1, 12, rng.choice([nan, inf, 1e30]), 0, 5, [1, 0, 0, 0], 1, 0, 0,
                       0, 0, 0, [nan] * 21, [nan] * 21, 0, 0, 0).pack(own),
                   mavlink2.MAVLink_odometry_message(
                       rng.getrandbits(20), 1, 12, 0, 0, 5, [nan, 0, 0, 0], 1, 0, 0, 0, 0, 0,
                       [nan] * 21, [nan] * 21, 0, 0, 0).pack(own),
                   mavlink2.MAVLink_attitude_message(0, nan, 0, inf, 0, 0, nan).pack(own)]
    out = []
    for _ in range(n):
        kind = rng.randrange(10)
        b = bytearray(rng.choice(base))
        if kind == 0:
            out.append(rng.randbytes(rng.randrange(0, 300)))
        elif kind == 1:  # bit flips
            for _ in range(rng.randrange(1, 4)):
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            out.append(bytes(b))
        elif kind == 2:  # truncated
            out.append(bytes(b[:rng.randrange(1, len(b))]))
        elif kind == 3:  # junk after, or two frames with junk between
            out.append(bytes(b) + rng.randbytes(rng.randrange(1, 40)) + rng.choice([b"", rng.choice(base)]))
        elif kind == 4:
            out.append(rng.randbytes(rng.randrange(4097, 9000)))  # oversize
        elif kind == 5:  # an unknown message id, well formed
            out.append(frame(rng.randrange(20000, 2**24), rng.randbytes(rng.randrange(1, 60)), 9, 9))
        elif kind == 6:  # MAVLink 1 framing
            out.append(bytes([0xFE, 9, 0, 9, 9, 0]) + rng.randbytes(11))
        elif kind == 7:  # random payload for a message we handle, from a stranger
            msgid = rng.choice(HANDLED)
            out.append(frame(msgid, rng.randbytes(payload_size(msgid)), 9, 9))
        else:
            out.append(rng.choice(hostile))
    return out


def spray(tmp_path, name: str, port: int, datagrams: list[bytes]) -> subprocess.Popen:
    plan = tmp_path / f"{name}.json"
    plan.write_text(json.dumps({"target": ["127.0.0.1", port], "datagrams": [d.hex() for d in datagrams],
                                "interval": 0.0003, "listen": 0.05}))
    return subprocess.Popen([sys.executable, "-m", "tests.intruder", str(plan)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)


@pytest.mark.slow
def test_lockstep_run_under_fuzz_equals_the_undisturbed_loop(tmp_path, pair):
    duration, n = 3.0, 2500
    p = pair(duration=duration)
    fuzzers = []
    try:
        vport = p.vehicle_port()
        p.sim_err.wait_for("armed", timeout=30)
        rng = random.Random(20241213)
        fuzzers = [spray(tmp_path, "at_vehicle", vport, hostile_datagrams(rng, n, True)),
                   spray(tmp_path, "at_autopilot", p.port, hostile_datagrams(rng, n, False))]
        reports = [json.loads(f.communicate(timeout=60)[0]) for f in fuzzers]
        p.wait_ok()
    finally:
        reap(*fuzzers)
    errors = p.ap_err.rest() + p.sim_err.rest()
    assert "Traceback" not in errors, errors  # crashes = 0
    assert [r["sent"] for r in reports] == [n, n]
    vehicle = json.loads((tmp_path / "vehicle.json").read_text())
    summary = json.loads((tmp_path / "ap" / "summary.json").read_text())
    v_refused, ap_link, ap_refused = vehicle["refused"], summary["link"], summary["safety"]["refused"]
    print(f"\nfuzz: {n} datagrams at each side; crashes 0; vehicle NaN in state "
          f"{vehicle['nonfinite_state_values']}; vehicle refused "
          f"{ {k: v for k, v in v_refused.items() if v} }; autopilot link rejected "
          f"{ {k: v for k, v in ap_link['rejected'].items() if v} } bad {ap_link['bad']} unknown "
          f"{ap_link['unknown']}, refused {ap_refused}")
    assert vehicle["nonfinite_state_values"] == 0  # NaN in state = 0
    for kind in ("bad", "truncated", "oversize", "unknown", "nonfinite_controls", "bad_arm_params",
                 "unsupported_group", "not_controller"):
        assert v_refused[kind] > 0, kind  # each kind of hostile input arrived and was counted
    assert ap_refused["implausible"] > 0 and ap_refused["foreign"] > 0
    assert ap_link["rejected"]["truncated"] > 0 and ap_link["rejected"]["oversize"] > 0 and ap_link["bad"] > 0
    # The tracking run: the same, step for step, as the in-process loop with nobody shouting.
    steps = round(duration / 1e-3)
    _, core, _ = cosim.run(cosim.tables_for("nominal", 1e-3, control={"lambda1": 5.0}), duration)
    expected = core.trace()
    with np.load(tmp_path / "ap" / "autopilot_trace.npz") as got:
        for name in ("t", "y", "psi", "y_d", "psi_d", "e_y", "e_psi", "alpha_s_cmd", "alpha_b_cmd"):
            np.testing.assert_allclose(got[name], expected[name], rtol=1e-12, atol=1e-12, err_msg=name)
    assert summary["steps"] == steps and vehicle["accepted"] == {"commands": 2, "targets": steps}
