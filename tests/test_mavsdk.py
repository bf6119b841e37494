"""MAVSDK (4.1.0, the C++ library in-process) as a real client of the vehicle, --flavor px4.

What a MAVSDK user gets from this vehicle, end to end over loopback UDP: discovery
(first_autopilot), health (sensors calibrated, positions and home known, armable), the
flight software version, the parameter protocol (list, read, set; PX4's bytewise ints),
arming, and the rudders driven through MAVSDK's actuator API. Against PX4, MAVSDK's
action.set_actuator(index, value) sends MAV_CMD_DO_SET_ACTUATOR with the value in
param<index> and NaN in the other five params (param7 = 0); the vehicle obeys it only from
its controller, armed, in OFFBOARD. What the rudders did is read back from the vehicle's own
trace, not from MAVSDK.

MAVSDK plays ground station and offboard controller at once, so the vehicle is told that
both are MAVSDK's ids (245/190). MAVSDK has no generic mode setter, and its offboard plugin
streams SET_POSITION_TARGET (ignored here); OFFBOARD is asked for with MAVSDK's MavlinkDirect
plugin (send_command: a COMMAND_LONG DO_SET_MODE of our making, retried until its ack), so
every message to the vehicle comes from MAVSDK.

A NaN in DO_SET_ACTUATOR releases that actuator (PX4's FunctionActuatorSet stores the NaN:
the output goes to its disarmed value, neutral here). So each set_actuator call moves one
rudder and puts the other to neutral: the rudders are driven one at a time (the stern, then
the bow), and each stretch shows one rudder at its command and the other at 0. A setpoint
armed but outside OFFBOARD is answered TEMPORARILY_REJECTED and not kept: nothing refused is
ever applied, so the first rudder to move is the first setpoint sent in OFFBOARD (the stern).

Robust on a busy machine: every wait is on an event with a generous deadline, the vehicle
runs until MAVSDK disarms it (--until-disarmed; --duration only caps it), and what is
asserted of the trace is exact values, not timing.
"""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.action import ActionError
from mavsdk.plugins.mavlink_direct import MavlinkMessage

from tests.procs import LineWatcher, free_port, reap, start

T = TypeVar("T")
MAVSDK_IDS = (245, 190)  # MAVSDK's own system/component ids as a ground station
# rad, a command of 1.0 (--full-scale): ideal rudders of 0.5 and -0.25 rad. The paper's default,
# 1000 rad, makes the plant diverge within a second of 500 rad of rudder (measured: yaw rate > 100).
FULL_SCALE = 1.0
STERN, BOW = 0.5, -0.25  # normalized commands, actuators 1 and 2
DEADLINE = 30.0  # wall s for any one exchange on a busy machine (each takes ms when idle)
RATE_S = 0.05  # 20 Hz: the setpoint stream's period (a pace, not a wait)
PX4_OFFBOARD = 6  # PX4 main mode (px4_custom_mode.h)
MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 176, 1
SESSION_S = 240.0  # wall s for the whole session, however busy the machine (about 6 s when idle)
STRETCH = 20  # steps (0.2 s at 100 Hz): fewest consecutive steps a rudder must hold a command


async def within(aw: Awaitable[T], what: str, timeout: float = DEADLINE) -> T:
    try:
        return await asyncio.wait_for(aw, timeout)
    except TimeoutError:
        raise AssertionError(f"{what}: not within {timeout:g} s") from None


async def first(stream: AsyncIterator[T], ok: Callable[[T], bool], what: str) -> T:
    """The first item of a MAVSDK stream for which ok(item) holds, within DEADLINE."""
    async def scan() -> T:
        async for item in stream:
            if ok(item):
                return item
        raise AssertionError(f"{what}: the stream ended")
    try:
        return await within(scan(), what)
    finally:
        await stream.aclose()  # type: ignore[attr-defined]


class VehicleClock:
    """The vehicle's model time as MAVSDK last saw it: ODOMETRY's time_usec (boot time 0)."""

    def __init__(self, tel: TelemetryAsync) -> None:
        self.t = -1.0
        self._task = asyncio.create_task(self._follow(tel))

    async def _follow(self, tel: TelemetryAsync) -> None:
        async for odo in tel.subscribe_odometry():
            self.t = odo.time_usec * 1e-6

    def stop(self) -> None:
        self._task.cancel()


async def check_health_version_params(sysm: Any) -> None:
    tel, info, par = TelemetryAsync(sysm), InfoAsync(sysm), ParamAsync(sysm)
    h = await first(tel.subscribe_health(), lambda h: h.is_home_position_ok and h.is_armable, "health")
    assert (h.is_gyrometer_calibration_ok, h.is_accelerometer_calibration_ok,
            h.is_magnetometer_calibration_ok, h.is_local_position_ok,
            h.is_global_position_ok) == (True,) * 5, h
    v = await within(info.get_version(), "info.get_version")
    # plant_sim.firmware.station.SOFTWARE_VERSION
    assert (v.flight_sw_major, v.flight_sw_minor, v.flight_sw_patch) == (0, 1, 0), v
    every = await within(par.get_all_params(), "param.get_all_params")
    floats = {p.name: p.value for p in every.float_params}
    ints = {p.name: p.value for p in every.int_params}
    assert floats["COM_OF_LOSS_T"] == 1.0 and ints["AUV_GCS_SYSID"] == 245, (floats, ints)
    assert ints["AUV_CTRL_SYSID"] == 245 and ints["AUV_CTRL_COMPID"] == 190, ints  # bytewise ints decoded
    await within(par.set_param_float("COM_OF_LOSS_T", 2.0), "param.set_param_float")
    assert await within(par.get_param_float("COM_OF_LOSS_T"), "param.get_param_float") == 2.0


async def actuate(action: ActionAsync, commands: list[tuple[int, float]], periods: int) -> list[bool]:
    """set_actuator(index, value) for each of `commands` once a period, `periods` times (20 Hz):
    whether each call was accepted (ActionError: the vehicle's ack refused it)."""
    accepted = []
    for _ in range(periods):
        for index, value in commands:
            try:
                await within(action.set_actuator(index, value), "action.set_actuator")
                accepted.append(True)
            except ActionError:
                accepted.append(False)
        await asyncio.sleep(RATE_S)
    return accepted


async def ask_offboard(sysm: Any) -> int:
    """DO_SET_MODE (custom mode enabled, PX4 main mode OFFBOARD) through MavlinkDirect; its MAV_RESULT."""
    fields = {"target_system": 1, "target_component": 1, "command": MAV_CMD_DO_SET_MODE, "confirmation": 0,
              "param1": MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, "param2": PX4_OFFBOARD, "param3": 0, "param4": 0,
              "param5": 0, "param6": 0, "param7": 0}
    cmd = MavlinkMessage("COMMAND_LONG", *MAVSDK_IDS, 1, 1, json.dumps(fields))
    ack = await within(MavlinkDirectAsync(sysm).send_command(cmd), "DO_SET_MODE OFFBOARD")
    return int(json.loads(ack.fields_json)["result"])


async def session(port: int) -> dict[str, Any]:
    """Everything MAVSDK does; the vehicle's model times of its milestones, and what was accepted."""
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mav:
        await mav.add_any_connection(f"udpin://127.0.0.1:{port}")
        sysm = await within(mav.first_autopilot(timeout_s=DEADLINE), "first_autopilot", DEADLINE + 5)
        assert sysm is not None, "no autopilot discovered"
        await check_health_version_params(sysm)
        tel, action = TelemetryAsync(sysm), ActionAsync(sysm)
        clock = VehicleClock(tel)
        try:
            return await drive(sysm, tel, action, clock)
        finally:
            clock.stop()


async def drive(sysm: Any, tel: TelemetryAsync, action: ActionAsync, clock: VehicleClock) -> dict[str, Any]:
    await first(tel.subscribe_odometry(), lambda o: True, "odometry")
    t_before_arm = clock.t
    await within(action.arm(), "action.arm")
    await first(tel.subscribe_armed(), bool, "telemetry armed")
    # Setpoints before OFFBOARD: refused (wrong mode), but proof of life for the mode change.
    early = await actuate(action, [(1, STERN), (2, BOW)], 30)
    t_before_offboard = clock.t
    result = await ask_offboard(sysm)
    stern = await actuate(action, [(1, STERN)], 20)
    bow = await actuate(action, [(2, BOW)], 20)
    t_before_disarm = clock.t
    await within(action.disarm(), "action.disarm")
    return {"t_before_arm": t_before_arm, "t_before_offboard": t_before_offboard,
            "t_before_disarm": t_before_disarm, "offboard_result": result,
            "early": early, "stern": stern, "bow": bow}


async def beside(session: Awaitable[dict[str, Any]], sim: subprocess.Popen,
                 err: LineWatcher) -> dict[str, Any]:
    """The session's result, or a failure as soon as the vehicle exits before it (its stderr)."""
    loop = asyncio.get_running_loop()
    work = asyncio.ensure_future(session)
    exited = loop.run_in_executor(None, sim.wait)
    done, _ = await asyncio.wait({work, exited}, timeout=SESSION_S, return_when=asyncio.FIRST_COMPLETED)
    if work in done:
        return work.result()
    work.cancel()
    if exited in done:
        raise AssertionError(f"the vehicle exited ({sim.returncode}) before MAVSDK was done: {err.rest()}")
    raise AssertionError(f"the MAVSDK session took over {SESSION_S:g} s")


def runs(mask: np.ndarray) -> list[int]:
    """Lengths of the runs of consecutive True in mask."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return list(edges[1::2] - edges[::2])


def check_trace(trace: Path, s: dict[str, Any]) -> None:
    with np.load(trace) as tr:
        t, a_s, a_b = tr["t"], tr["alpha_s"], tr["alpha_b"]
    tol = 1e-6 * FULL_SCALE  # the wire's float32: 0.5 and -0.25 are exact, the tolerance is a bound
    neutral = (a_s == 0.0) & (a_b == 0.0)
    stern = np.isclose(a_s, STERN * FULL_SCALE, rtol=0, atol=tol) & (a_b == 0.0)
    bow = (a_s == 0.0) & np.isclose(a_b, BOW * FULL_SCALE, rtol=0, atol=tol)
    assert np.count_nonzero(t < s["t_before_arm"]) > 0 and s["t_before_arm"] < s["t_before_offboard"]
    assert np.all(neutral[t < s["t_before_offboard"]])  # disarmed, then armed in MANUAL: neutral
    assert np.all(neutral | stern | bow), "a rudder angle nobody commanded"
    moved = np.flatnonzero(~neutral)
    enter, first_stern, last = moved[0], np.flatnonzero(stern)[0], moved[-1]
    # Entering OFFBOARD: the setpoints refused before it were not kept; the first to move the
    # rudders is the first one sent in OFFBOARD, the stern's.
    assert enter == first_stern
    assert not np.any(neutral[enter:last + 1]), "the rudders went neutral while setpoints streamed"
    longest = (max(runs(stern), default=0), max(runs(bow[first_stern:]), default=0))
    assert min(longest) >= STRETCH, longest
    assert np.flatnonzero(stern)[-1] < np.flatnonzero(bow[first_stern:])[0] + first_stern  # stern, then bow
    # neutral once disarmed (1 s: the ODOMETRY MAVSDK last saw before the disarm may be that old)
    assert t[last] <= s["t_before_disarm"] + 1.0


@pytest.mark.slow
def test_mavsdk_connects_reads_sets_arms_and_drives_the_rudders(tmp_path: Path) -> None:
    port = free_port()
    trace, summary = tmp_path / "trace.npz", tmp_path / "vehicle.json"
    sim = start("plant_sim", "--flavor", "px4", "--mode", "realtime", "--dt", "0.01", "--duration", "120",
                "--until-disarmed", "--connect", f"udpout:127.0.0.1:{port}", "--gcs-system", "245",
                "--full-scale", str(FULL_SCALE),
                "--controller-system", "245", "--controller-component", "190",
                "--trace", str(trace), "--summary", str(summary), "--tlog", str(tmp_path / "vehicle.tlog"))
    err = LineWatcher(sim)
    try:
        s = asyncio.run(beside(session(port), sim, err))
        assert sim.wait(timeout=60) == 0, err.rest()
    finally:
        reap(sim)
    print(f"\nMAVSDK: armed at vehicle time {s['t_before_arm']:.2f} s, disarmed at "
          f"{s['t_before_disarm']:.2f} s; "
          f"set_actuator refused {s['early'].count(False)} before OFFBOARD, accepted "
          f"{sum(s['stern'])} stern + {sum(s['bow'])} bow in OFFBOARD")
    assert s["offboard_result"] == 0  # MAV_RESULT_ACCEPTED: the early setpoints were proof of life
    assert not any(s["early"]) and all(s["stern"]) and all(s["bow"]), s  # refused before OFFBOARD only
    v = json.loads(summary.read_text())
    assert v["refused"]["not_controller"] == 0 and v["refused"]["wrong_mode"] >= len(s["early"]), v["refused"]
    assert v["accepted"]["targets"] >= len(s["stern"]) + len(s["bow"]) > 0, v["accepted"]
    assert v["mode"] == "OFFBOARD" and v["failsafes"] == 0 and math.isclose(v["failsafe_timeout_s"], 2.0), v
    check_trace(trace, s)


async def arm_only(port: int) -> bool:
    """MAVSDK as a ground station, as a new user starts it: discover, arm, see it armed, disarm."""
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mav:
        await mav.add_any_connection(f"udpin://127.0.0.1:{port}")
        sysm = await within(mav.first_autopilot(timeout_s=DEADLINE), "first_autopilot", DEADLINE + 5)
        assert sysm is not None, "no autopilot discovered"
        tel, action = TelemetryAsync(sysm), ActionAsync(sysm)
        await within(action.arm(), "action.arm")
        armed = await first(tel.subscribe_armed(), bool, "telemetry armed")
        await within(action.disarm(), "action.disarm")
        return armed


@pytest.mark.slow
def test_mavsdk_arms_a_px4_vehicle_without_any_id_flags() -> None:
    """auv-sim --flavor px4 as it starts by default takes MAVSDK's ground-station id (245)."""
    port = free_port()
    sim = start("plant_sim", "--flavor", "px4", "--mode", "realtime", "--dt", "0.01", "--duration", "120",
                "--until-disarmed", "--connect", f"udpout:127.0.0.1:{port}")
    err = LineWatcher(sim)
    try:
        assert asyncio.run(beside(arm_only(port), sim, err))
        assert sim.wait(timeout=60) == 0, err.rest()  # until the disarm: ended by it
    finally:
        reap(sim)
