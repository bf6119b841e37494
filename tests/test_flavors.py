"""Each flavor's conventions and failsafe on the simulated clock: exact to the step, no sockets.

The vehicle runs in real time on a SimClock (tests/test_timing.py explains the method); a
ground station (255/190) and a controller (1/191) are scripted deliveries on its link. The
rudders the vehicle applied are read back from its trace (row j: after step j, at clock
time j DT, with the paper's rudders: no lag, so the angle is the command). Tolerance: EPS
where only float rounding separates the answer from the arithmetic, one step DT where the
failsafe is checked once per step.
"""

from __future__ import annotations

import numpy as np
import pytest

from link.description.rudders import Rudders
from link.program.clock import SimClock
from link.wire import messages as m
from link.wire.codec import PymavlinkCodec
from link.wire.simlink import SimEndpoint
from plant_sim.firmware.flavor import ARDUPILOT, FLAVORS, PX4
from plant_sim.firmware.param_protocol import decode, encode
from plant_sim.firmware.vehicle import Vehicle, VehicleConfig
from plant_sim.model.params import ParameterError, PlantParams
from plant_sim.model.plant import Plant

DT = 0.01  # s, the plant's step (and the real-time step, speed 1)
EPS = 1e-9
GCS = (255, 190)
SET_MODE, SET_ACTUATOR, SET_SERVO, ARM = (m.MAV_CMD_DO_SET_MODE, m.MAV_CMD_DO_SET_ACTUATOR,
                                           m.MAV_CMD_DO_SET_SERVO, m.MAV_CMD_COMPONENT_ARM_DISARM)
NAN = float("nan")


class Scene:
    """A vehicle of one flavor on a SimEndpoint whose peer is the controller (1/191)."""

    def __init__(self, flavor: str, duration: float) -> None:
        self.clock = SimClock()
        self.link = SimEndpoint(self.clock, (1, 1), (1, 191))
        self.gcs = PymavlinkCodec(*GCS)
        params = PlantParams(dt=DT, rudders=Rudders(full_scale=0.5))  # exact in binary; no lag
        self.vehicle = Vehicle(VehicleConfig(mode="realtime", duration=duration, flavor=flavor),
                               Plant(params), self.link, self.clock)

    def from_gcs(self, msg: m.Message, at: float) -> None:
        self.link.deliver(msg, at, codec=self.gcs)

    def command(self, command: int, params: tuple[float, ...], at: float, gcs: bool = False) -> None:
        cmd = m.CommandLong(command, (*params, *(0.0,) * (7 - len(params))))  # type: ignore[arg-type]
        self.from_gcs(cmd, at) if gcs else self.link.deliver(cmd, at)

    def beats(self, t0: float, t1: float, period: float, gcs: bool) -> None:
        kind = m.MAV_TYPE_GCS if gcs else m.MAV_TYPE_ONBOARD_CONTROLLER
        for k in range(round((t1 - t0) / period) + 1):
            beat = m.Heartbeat(kind, m.MAV_AUTOPILOT_INVALID)
            self.from_gcs(beat, t0 + k * period) if gcs else self.link.deliver(beat, t0 + k * period)

    def acks(self, command: int) -> list[tuple[float, int]]:
        return [(t, a.result) for t, a in self.link.sent_of(m.CommandAck) if a.command == command]

    def texts(self, start: str) -> list[float]:
        return [t for t, s in self.link.sent_of(m.StatusText) if s.text.startswith(start)]

    def applied(self) -> np.ndarray:
        """(time, normalized stern, normalized bow) per step."""
        data = self.vehicle.trace.array()
        return np.column_stack([np.arange(len(data)) * DT, data[:, 6:8] / self.vehicle.full_scale])

    def modes(self) -> list[tuple[float, int]]:
        return [(t, h.custom_mode) for t, h in self.link.sent_of(m.Heartbeat)]


def test_px4_offboard_needs_setpoints_flowing_and_their_loss_leaves_offboard_for_good():
    """PX4: OFFBOARD refused until setpoints flow (TEMPORARILY_REJECTED), then taken; the
    controller's heartbeats do not keep it (they go on to the end); the setpoints' silence
    for COM_OF_LOSS_T (1 s) switches to MANUAL, and setpoints coming back do not return it."""
    s = Scene("px4", duration=6.0)
    s.command(ARM, (1.0,), 0.0, gcs=True)  # the ground station arms
    s.command(SET_MODE, (1.0, 6.0, 0.0), 0.1, gcs=True)  # OFFBOARD without setpoints: refused
    for k in range(36):  # DO_SET_ACTUATOR at 20 Hz, 0.2 .. 1.95 s
        s.command(SET_ACTUATOR, (0.5, -0.25, NAN, NAN, NAN, NAN, 0.0), 0.2 + 0.05 * k)
    s.command(SET_MODE, (1.0, 6.0, 0.0), 0.5, gcs=True)  # with setpoints flowing: taken
    for k in range(20):  # setpoints again from 4.0 s: PX4 stays in MANUAL
        s.command(SET_ACTUATOR, (0.5, -0.25, NAN, NAN, NAN, NAN, 0.0), 4.0 + 0.05 * k)
    s.beats(0.0, 6.0, 0.5, gcs=False)
    s.beats(0.0, 6.0, 1.0, gcs=True)
    s.vehicle.run()

    assert s.acks(ARM) == [(0.0, m.MAV_RESULT_ACCEPTED)]
    assert [r for _, r in s.acks(SET_MODE)] == [m.MAV_RESULT_TEMPORARILY_REJECTED, m.MAV_RESULT_ACCEPTED]
    (t_lost,) = s.texts("failsafe: offboard setpoints lost, mode MANUAL")
    last_setpoint = 0.2 + 0.05 * 35
    assert 1.0 < t_lost - last_setpoint <= 1.0 + DT + EPS  # COM_OF_LOSS_T, checked once a step
    assert s.vehicle.mode == "MANUAL" and s.vehicle.armed
    rows = s.applied()
    # from the first setpoint after the mode change (0.55 s; the one at 0.5 came before it and
    # was refused, not kept) to the failsafe
    offboard = (rows[:, 0] > 0.55 - EPS) & (rows[:, 0] < t_lost - EPS)
    assert np.all(rows[offboard, 1:] == (0.5, -0.25)) and offboard.sum() == round((t_lost - 0.55) / DT)
    assert np.all(rows[~offboard, 1:] == 0.0)  # before OFFBOARD, and after the failsafe for good
    # HEARTBEAT custom_mode: MANUAL (main mode 1 << 16), OFFBOARD (6 << 16), MANUAL again
    modes = [c for _, c in s.modes()]
    assert modes[0] == 1 << 16 and 6 << 16 in modes and modes[-1] == 1 << 16
    # the accepted setpoints outside OFFBOARD were answered TEMPORARILY_REJECTED, not applied
    results = [r for t, r in s.acks(SET_ACTUATOR) if t > 4.0]
    assert results and set(results) == {m.MAV_RESULT_TEMPORARILY_REJECTED}


def test_ardupilot_gcs_failsafe_disarms_after_fs_gcs_timeout_of_gcs_heartbeats_only():
    """ArduSub: SET_MODE GUIDED from the GCS id, DO_SET_SERVO from the controller drives the
    stern rudder (1700 us: +0.5); the GCS's heartbeats stop at 2 s while the controller's go
    on: after FS_GCS_TIMEOUT (5 s) FS_GCS_ENABLE's default (2) disarms, rudders neutral."""
    s = Scene("ardupilot", duration=9.0)
    s.command(ARM, (1.0,), 0.05, gcs=True)  # after the first heartbeat (disarmed, MANUAL)
    s.from_gcs(m.SetMode(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ARDUPILOT.modes["GUIDED"]), 0.1)
    s.command(SET_SERVO, (1.0, 1700.0), 0.2)
    s.command(SET_SERVO, (3.0, 1700.0), 0.3)  # not a rudder: DENIED
    s.beats(0.0, 2.0, 1.0, gcs=True)
    s.beats(0.0, 9.0, 0.5, gcs=False)
    s.vehicle.run()

    assert [r for _, r in s.acks(SET_SERVO)] == [m.MAV_RESULT_ACCEPTED, m.MAV_RESULT_DENIED]
    (t_lost,) = s.texts("failsafe: GCS heartbeat lost, disarmed")
    assert 5.0 < t_lost - 2.0 <= 5.0 + DT + EPS
    assert not s.vehicle.armed
    rows = s.applied()
    driven = (rows[:, 0] > 0.2 - EPS) & (rows[:, 0] < t_lost - EPS)
    assert np.all(rows[driven, 1] == 0.5) and np.all(rows[driven, 2] == 0.0)
    assert np.all(rows[~driven, 1:] == 0.0)
    # ArduSub's base_mode: STABILIZE | MANUAL_INPUT | CUSTOM, + GUIDED in GUIDED, + SAFETY_ARMED
    beats = [(h.custom_mode, h.base_mode) for _, h in s.link.sent_of(m.Heartbeat)]
    assert beats[0] == (19, 81) and (4, 217) in beats and beats[-1] == (4, 89)


def test_ardupilot_watches_no_gcs_before_one_is_heard():
    """failsafe_gcs_check does nothing until a GCS has been seen: armed by the controller, with
    no ground station at all, the vehicle never fails safe."""
    s = Scene("ardupilot", duration=7.0)
    s.command(ARM, (1.0,), 0.0)
    s.vehicle.run()
    assert s.vehicle.armed and s.vehicle.failsafe_latencies == []


def test_rc_override_only_from_the_gcs_id_as_pilot_input_in_manual():
    """RC_CHANNELS_OVERRIDE: dropped from the controller's ids, obeyed from SYSID_MYGCS in
    MANUAL for RC_OVERRIDE_TIME (3 s); 65535 leaves a channel as it is."""
    s = Scene("ardupilot", duration=5.0)
    s.command(ARM, (1.0,), 0.0, gcs=True)
    s.beats(0.0, 5.0, 1.0, gcs=True)
    s.link.deliver(m.RcOverride((1900, 1100)), 0.1)  # from the controller: dropped
    s.from_gcs(m.RcOverride((1300, 0xFFFF)), 0.5)  # stern -0.5, bow left alone (neutral)
    s.vehicle.run()
    assert s.vehicle.refused["not_gcs"] == 1
    rows = s.applied()
    held = (rows[:, 0] > 0.5 - EPS) & (rows[:, 0] < 3.5 - EPS)  # from its step for RC_OVERRIDE_TIME
    assert np.all(rows[held, 1] == -0.5) and np.all(rows[:, 2] == 0.0)
    assert np.all(rows[~held, 1] == 0.0) and held.sum() == 300


@pytest.mark.parametrize("flavor", sorted(FLAVORS))
def test_parameters_list_read_set_and_a_bad_value_refused(flavor):
    """The PARAM protocol under the flavor's names: the list holds every parameter once with its
    index and count; a set is echoed with the new value and applied; a bad one is refused,
    answered with the value kept and said in STATUSTEXT."""
    s = Scene(flavor, duration=1.0)
    f = FLAVORS[flavor]
    name = f.failsafe.timeout_param
    s.from_gcs(m.ParamRequestList(1, 1), 0.1)
    s.from_gcs(m.ParamSet(name, 2.5, m.MAV_PARAM_TYPE_REAL32, 1, 1), 0.2)
    s.from_gcs(m.ParamSet(name, -1.0, m.MAV_PARAM_TYPE_REAL32, 1, 1), 0.3)
    gcs_id = f.names["gcs_system"]
    s.from_gcs(m.ParamSet(gcs_id, encode(200, m.MAV_PARAM_TYPE_INT32, f.bytewise_params),
                          m.MAV_PARAM_TYPE_INT32, 1, 1), 0.4)
    s.from_gcs(m.ParamRequestRead(gcs_id, -1, 1, 1), 0.5)
    s.vehicle.run()

    values = [(t, v) for t, v in s.link.sent_of(m.ParamValue)]
    listed = [v for t, v in values if t < 0.15]
    count = len(listed)
    assert sorted(v.index for v in listed) == list(range(count)) and {v.count for v in listed} == {count}
    assert len({v.name for v in listed}) == count and {name, gcs_id} <= {v.name for v in listed}
    by_name = {v.name: v for v in listed}
    assert by_name[name].value == pytest.approx(f.failsafe.timeout, abs=1e-6)
    echoes = [v for t, v in values if t > 0.15]
    assert [(v.name, v.value) for v in echoes[:2]] == [(name, 2.5), (name, 2.5)]  # set; bad: kept
    assert s.vehicle.guard.timeout == 2.5 and s.vehicle.gate.gcs_system == 200
    assert [decode(v.value, v.type, f.bytewise_params) for v in echoes[2:]] == [200.0, 200.0]
    assert len(s.texts(f"refused {name}: -1 outside")) == 1 and s.vehicle.params.refused == 1


def test_px4_integer_parameters_go_bytewise_and_ardupilot_by_value():
    """PX4 puts an int32's bits in param_value (MAVSDK decodes so for PX4), ArduPilot its value."""
    assert encode(245, m.MAV_PARAM_TYPE_INT32, PX4.bytewise_params) == pytest.approx(3.4332e-43, rel=1e-3)
    assert encode(245, m.MAV_PARAM_TYPE_INT32, ARDUPILOT.bytewise_params) == 245.0
    for v in (0, 1, 245, 2**31 - 1, -5):
        assert decode(encode(v, m.MAV_PARAM_TYPE_INT32, True), m.MAV_PARAM_TYPE_INT32, True) == v


def test_unknown_commands_are_unsupported_from_anyone_and_known_ones_denied_for_authority():
    s = Scene("generic", duration=0.5)
    s.command(22, (), 0.1)  # MAV_CMD_NAV_TAKEOFF from the controller
    s.command(22, (), 0.1, gcs=True)  # and from the ground station
    s.link.deliver(m.CommandLong(ARM, (1, 0, 0, 0, 0, 0, 0)), 0.2, codec=PymavlinkCodec(9, 9))  # a stranger
    s.link.deliver(m.CommandInt(m.MAV_CMD_REQUEST_MESSAGE, (148.0, 0, 0, 0)), 0.3)
    s.from_gcs(m.Timesync(0, 123), 0.25)  # read before the step due at 0.25: vehicle time 0.24 s
    s.from_gcs(m.MissionRequestList(1, 1), 0.3)
    s.from_gcs(m.Ping(77, 5), 0.3)
    s.vehicle.run()
    assert [x for _, x in s.link.sent_of(m.Ping)] == [m.Ping(77, 5, *GCS)]
    assert [x for _, x in s.link.sent_of(m.Timesync)] == [m.Timesync(240_000_000, 123)]
    assert [x for _, x in s.link.sent_of(m.MissionCount)] == [m.MissionCount(0, *GCS)]
    assert [r for _, r in s.acks(22)] == [m.MAV_RESULT_UNSUPPORTED] * 2
    assert [r for _, r in s.acks(ARM)] == [m.MAV_RESULT_DENIED]
    assert [r for _, r in s.acks(m.MAV_CMD_REQUEST_MESSAGE)] == [m.MAV_RESULT_ACCEPTED]
    (version,) = [v for _, v in s.link.sent_of(m.AutopilotVersion)]
    assert version.capabilities == FLAVORS["generic"].capabilities


def test_lockstep_is_refused_for_a_flavor_without_a_stamped_rudder_command():
    with pytest.raises(ParameterError, match="lockstep needs a stamped rudder command"):
        VehicleConfig(flavor="px4")


def test_ardupilot_servo_calibration_is_a_parameter_and_maps_pwm():
    """SERVO1_TRIM/MAX set by the ground station: DO_SET_SERVO 1650 is then +0.5 of full scale
    (trim 1500, max 1800); a trim at or above max is refused and the servo left as it was."""
    s = Scene("ardupilot", duration=1.0)
    s.command(ARM, (1.0,), 0.0, gcs=True)
    s.from_gcs(m.SetMode(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ARDUPILOT.modes["GUIDED"]), 0.05)
    s.from_gcs(m.ParamSet("SERVO1_MAX", 1800.0, m.MAV_PARAM_TYPE_INT32, 1, 1), 0.1)
    s.from_gcs(m.ParamSet("SERVO1_TRIM", 1900.0, m.MAV_PARAM_TYPE_INT32, 1, 1), 0.15)  # >= max: refused
    s.command(SET_SERVO, (1.0, 1650.0), 0.2)
    s.vehicle.run()
    assert (s.vehicle.servos[0].max, s.vehicle.servos[0].trim) == (1800, 1500)
    rows = s.applied()
    assert np.all(rows[rows[:, 0] > 0.2 - EPS, 1] == 0.5) and np.all(rows[rows[:, 0] < 0.2 - EPS, 1] == 0.0)
    assert len(s.texts("refused SERVO1_TRIM: 800 <= min < trim < max")) == 1


@pytest.mark.parametrize(("flavor", "given", "obeyed"), [
    ("px4", None, {245, 255}),  # MAVSDK's and QGroundControl's ids, as PX4 takes either
    ("generic", None, {255}),
    ("ardupilot", None, {255}),  # SYSID_MYGCS
    ("px4", "200,245", {200, 245}),
    ("ardupilot", "245", {245}),
])
def test_the_ground_stations_that_may_arm(flavor, given, obeyed):
    """An arm command from each of four system ids (the controller's 1 aside): ACCEPTED from the
    flavor's ground stations (or --gcs-system's list), refused from every other, and disarmed
    again between. Known answer: the sets above."""
    cfg = VehicleConfig(mode="realtime", duration=1.0, flavor=flavor, gcs_system=given)
    s = Scene(flavor, duration=1.0)
    s.vehicle = Vehicle(cfg, Plant(PlantParams(dt=DT, rudders=Rudders(full_scale=0.5))), s.link, s.clock)
    accepted = set()
    for k, system in enumerate((200, 245, 254, 255)):
        codec = PymavlinkCodec(system, 190)
        arm = m.CommandLong(m.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, *(0.0,) * 6))
        disarm = m.CommandLong(m.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, *(0.0,) * 6))
        s.link.deliver(arm, 0.1 + 0.2 * k, codec=codec)
        s.link.deliver(disarm, 0.2 + 0.2 * k, codec=codec)
    s.vehicle.run()
    acks = s.acks(m.MAV_CMD_COMPONENT_ARM_DISARM)
    for k, system in enumerate((200, 245, 254, 255)):
        result = next(r for t, r in acks if 0.1 + 0.2 * k <= t < 0.2 + 0.2 * k)
        if result == m.MAV_RESULT_ACCEPTED:
            accepted.add(system)
    assert accepted == obeyed
    assert s.vehicle.gate.gcs_system == min(obeyed)


@pytest.mark.parametrize(("flavor", "given", "message"), [
    ("px4", "245,x", r"--gcs-system must be ids 1-255, comma-separated, got '245,x'"),
    ("px4", "0", r"--gcs-system must be up to 8 different ids 1-255, got '0'"),
    ("px4", "245,245", r"different ids"),
    ("ardupilot", "245,255", r"ardupilot takes one ground station id \(SYSID_MYGCS\)"),
])
def test_a_ground_station_list_that_cannot_be_is_refused(flavor, given, message):
    with pytest.raises(ParameterError, match=message):
        VehicleConfig(mode="realtime", flavor=flavor, gcs_system=given)
