"""What the vehicle says: its state each step, the slower messages, heartbeat, status, text.

Every stamp is vehicle time: seconds since the vehicle's boot, which is `boot_s` at the
simulation's start (0 for a vehicle the launcher starts with the autopilot; a real vehicle
has always been up for a while: `auv-sim --boot-time`). Model time inside the plant still
starts at 0, so currents and drift are the same whenever the vehicle booted.
"""

from __future__ import annotations

import enum
import logging
import math
from array import array
from collections.abc import Callable
from pathlib import Path

import numpy as np

from link import messages as m
from link import signals as sig
from link.endpoint import Endpoint
from link.watch import Periodic
from plant_sim.plant import PlantState

log = logging.getLogger(__name__)
EARTH_RADIUS = 6_378_137.0  # m, WGS-84 equatorial
TEXT_MAX = 50  # characters in a STATUSTEXT


def wrap_pi(angle: float) -> float:
    """`angle` in (-pi, pi], as MAVLink's ATTITUDE gives yaw."""
    w = math.remainder(angle, 2 * math.pi)
    return w + 2 * math.pi if w <= -math.pi else w


def odometry_of(s: PlantState, depth: float, boot_s: float = 0.0) -> m.Odometry:
    """The ODOMETRY a step publishes: NED pose, body-frame velocities over ground."""
    return m.Odometry(boot_s + s.t, s.x_n, s.y_e, depth, s.psi, s.u_g, s.v_g, 0.0, s.r)


class TelemetryKind(enum.StrEnum):
    ODOMETRY = "odometry"  # ODOMETRY every step (time_usec stamps it)
    ARDUPILOT = "ardupilot"  # ATTITUDE + LOCAL_POSITION_NED only, as ArduPilot sends


class Trace:
    """Per-step truth of the vehicle, kept for tests and studies (float64, 80 bytes a step).

    `t` is model time (the plant's, from 0), not the vehicle's boot-relative stamp. The columns
    are names of link.signals (x, y: north, east; alpha_s, alpha_b: the actual rudders).
    """

    FIELDS = (sig.T, sig.X, sig.Y, sig.PSI, sig.V, sig.R, sig.ALPHA_S, sig.ALPHA_B, sig.VC_N, sig.VC_E)

    def __init__(self) -> None:
        self.data = array("d")

    def add(self, s: PlantState) -> None:
        self.data.extend((s.t, s.x_n, s.y_e, s.psi, s.v, s.r, s.alpha_s, s.alpha_b, s.vc_n, s.vc_e))

    @property
    def steps(self) -> int:
        return len(self.data) // len(self.FIELDS)

    def array(self) -> np.ndarray:
        return np.frombuffer(self.data, dtype=float).reshape(-1, len(self.FIELDS)) if self.data else \
            np.zeros((0, len(self.FIELDS)))

    def save(self, path: Path) -> None:
        data = self.array()
        np.savez(path, **{name: data[:, i] for i, name in enumerate(self.FIELDS)})


class Publisher:
    """Telemetry out: per step (ODOMETRY, or ATTITUDE + LOCAL_POSITION_NED as ArduPilot), the
    secondary messages at `telemetry_rate` of model time, and the 1 Hz messages of wall time."""

    def __init__(self, link: Endpoint, *, telemetry: TelemetryKind | str, depth: float,
                 datum: tuple[float, float, float], secondary_every: int, full_scale: float,
                 boot_s: float = 0.0) -> None:
        self.link, self.telemetry, self.depth, self.datum = link, TelemetryKind(telemetry), depth, datum
        self.secondary_every, self.full_scale, self.boot_s = secondary_every, full_scale, boot_s
        self.heartbeat = Periodic(1.0)  # wall s
        self.sys_status = Periodic(1.0)  # wall s
        self.trace = Trace()

    def stamp_us(self, model_t: float) -> int:
        """The wire stamp (time_usec) of the state at model time `model_t`."""
        return round((self.boot_s + model_t) * 1e6)

    def say(self, severity: int, text: str) -> None:
        log.info(text)
        self.link.send(m.StatusText(severity, text[:TEXT_MAX]))

    def ack(self, command: int, result: int, rx: m.Received) -> None:
        self.link.send(m.CommandAck(command, result, rx.system, rx.component))

    def odometry(self, s: PlantState) -> None:
        self.link.send(odometry_of(s, self.depth, self.boot_s))

    def step(self, s: PlantState, k: int) -> None:
        """The state after step k."""
        if self.telemetry is TelemetryKind.ODOMETRY:
            self.odometry(s)  # first: the controller is waiting for it
        self.trace.add(s)
        if self.telemetry is TelemetryKind.ARDUPILOT or k % self.secondary_every == 0:
            self._secondary(s, k)

    def _secondary(self, s: PlantState, k: int) -> None:
        t = self.boot_s + s.t
        c, sn = math.cos(s.psi), math.sin(s.psi)
        vn, ve = s.u_g * c - s.v_g * sn, s.u_g * sn + s.v_g * c
        self.link.send(m.Attitude(t, 0.0, 0.0, wrap_pi(s.psi), 0.0, 0.0, s.r))  # -pi..pi, the spec's range
        self.link.send(m.LocalPositionNed(t, s.x_n, s.y_e, self.depth, vn, ve, 0.0))
        if self.telemetry is TelemetryKind.ARDUPILOT and k % self.secondary_every:
            return
        lat0, lon0, alt0 = self.datum
        lat = lat0 + math.degrees(s.x_n / EARTH_RADIUS)
        lon = lon0 + math.degrees(s.y_e / (EARTH_RADIUS * math.cos(math.radians(lat))))
        self.link.send(m.GlobalPosition(t, lat, lon, alt0 - self.depth, -self.depth, vn, ve, 0.0, s.psi))
        controls = (m.to_normalized(s.alpha_s, self.full_scale), m.to_normalized(s.alpha_b, self.full_scale))
        self.link.send(m.ServoOutputRaw(t, tuple(m.to_pwm(x) for x in controls)))
        self.link.send(m.ActuatorOutputs(t, controls))

    def housekeeping(self, now: float, *, armed: bool, failsafe: bool,
                     figures: Callable[[], tuple[int, tuple[int, int, int, int], float]]) -> bool:
        """The 1 Hz messages (wall time `now`); True when a heartbeat went out. `figures` gives
        SYS_STATUS's (errors_comm, errors_count, drop %), asked only when one is due: this runs
        at every poll."""
        beat = self.heartbeat.due(now)
        if beat:
            base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            status = m.MAV_STATE_CRITICAL if failsafe else (
                m.MAV_STATE_ACTIVE if armed else m.MAV_STATE_STANDBY)
            self.link.send(m.Heartbeat(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_GENERIC, base, 0, status))
        if self.sys_status.due(now):
            comm, errors, drop_percent = figures()
            self.link.send(m.SysStatus(errors_comm=comm, drop_rate_comm_percent=drop_percent,
                                       errors_count=errors))
        return beat
