"""Every command the vehicle implements, with NaN, +/-inf and out-of-range values in every
parameter, from every kind of sender, in every flavor: answered, never a crash (issue 21, hole 1).

A MAV_CMD's parameters are floats on the wire; int(inf) raises OverflowError, so a handler that
converts before it validates dies on one datagram. In process: the frames are pymavlink's,
decoded by the vehicle's own link, handled as the vehicle handles them. The separate-process
attack is tests/test_attacks_vehicle.py's.
"""

from __future__ import annotations

import math

import pytest

from link.wire import messages as m
from link.wire.codec import PymavlinkCodec
from link.wire.endpoint import Endpoint
from link.wire.sanity import whole
from plant_sim.firmware.vehicle import Vehicle
from tests.inprocess import offline_vehicle

HOSTILE = (math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 2.0**32, 2.0**24, 256.0, -1.0, 0.5, 1.5)
SENDERS = {"controller": (1, 191), "ground station": (255, 190), "stranger": (77, 1)}


def implemented(v: Vehicle) -> list[int]:
    return sorted(set(v.commands.handlers) | set(v.station.commands))


@pytest.mark.parametrize("flavor", ["generic", "px4", "ardupilot"])
@pytest.mark.parametrize("sender", list(SENDERS))
def test_every_command_with_hostile_parameters_is_answered(flavor, sender):
    v, link = offline_vehicle(flavor=flavor)
    sent = 0
    with link:
        codec = PymavlinkCodec(*SENDERS[sender])
        for command in implemented(v):
            for index in range(7):
                for value in HOSTILE:
                    params = [0.0] * 7
                    params[index] = value
                    frames = [m.CommandLong(command, tuple(params), 1, 1)]  # type: ignore[arg-type]
                    if index < 4:
                        frames.append(m.CommandInt(command, tuple(params[:4])))  # type: ignore[arg-type]
                    for msg in frames:
                        for rx in link.codec.decode(codec.encode(msg), True):
                            v.handle(rx, 0.0)  # raised OverflowError on inf before the fix
                        sent += 1
            for value in HOSTILE:  # every parameter hostile at once
                for rx in link.codec.decode(codec.encode(m.CommandLong(command, (value,) * 7, 1, 1)), True):
                    v.handle(rx, 0.0)
                sent += 1
    assert sent == len(implemented(v)) * (7 * len(HOSTILE) + 4 * len(HOSTILE) + len(HOSTILE))
    assert all(math.isfinite(a) for a in v.command) and all(math.isfinite(x) for x in v.plant.x)


def test_whole_takes_only_finite_integral_values_in_range():
    assert whole(3.0, 0, 10) == 3 and whole(0.0, 0, 10) == 0
    for bad in (math.nan, math.inf, -math.inf, 10.0, -1.0, 0.5, 1e300):
        assert whole(bad, 0, 10) is None, bad


def _param_set(v: Vehicle, link: Endpoint, sender: str, name: str, value: float) -> None:
    codec = PymavlinkCodec(*SENDERS[sender])
    for rx in link.codec.decode(codec.encode(m.ParamSet(name, value, m.MAV_PARAM_TYPE_INT32, 1, 1)), True):
        v.handle(rx, 0.0)


def test_only_the_ground_station_and_the_controller_set_parameters_and_not_the_ids_while_armed():
    # issue 21, hole 3: a PARAM_SET of the controller's id from anyone handed the rudders over.
    v, link = offline_vehicle(flavor="generic")
    name = v.flavor.names["controller_system"]
    with link:
        _param_set(v, link, "stranger", name, 77.0)
        assert v.gate.controller == (1, 191) and v.refused["param_not_authorised"] == 1
        v.armed = True
        _param_set(v, link, "ground station", name, 42.0)
        assert v.gate.controller == (1, 191) and v.params.refused == 1  # kept while armed
        v.armed = False
        _param_set(v, link, "ground station", name, 42.0)
        assert v.gate.controller == (42, 191)
