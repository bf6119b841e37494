"""Plausibility of what comes off the wire, before it reaches a plant or a controller.

Each check returns None for a usable message, else a short reason. A value is refused when
it is not finite or beyond a bound no AUV reaches (ten to a hundred times the paper's
vehicle: it tracks at 1 m/s with sway speeds of a few m/s), so a garbled or hostile field
(1e38, NaN, inf) never becomes a state or a command. The bounds are generous on purpose:
they catch garbage, they do not judge a controller.
"""

from __future__ import annotations

import math

from link import messages as m

MAX_TIME_S = 1e8  # s since boot (three years)
MAX_POSITION_M = 1e7  # m from the local origin
MAX_SPEED_M_S = 100.0
MAX_RATE_RAD_S = 100.0
MAX_ANGLE_RAD = 4 * math.pi


def _bad(values: tuple[float, ...], bound: float) -> bool:
    return any(not -bound <= x <= bound for x in values)  # NaN fails every comparison


def odometry_problem(o: m.Odometry) -> str | None:
    if not 0.0 <= o.time_s <= MAX_TIME_S:
        return "time"
    if _bad((o.x, o.y, o.z), MAX_POSITION_M):
        return "position"
    if _bad((o.yaw, o.roll, o.pitch), MAX_ANGLE_RAD):
        return "attitude"
    if _bad((o.u, o.v, o.w), MAX_SPEED_M_S):
        return "velocity"
    if _bad((o.r, o.p, o.q), MAX_RATE_RAD_S):
        return "rate"
    return None


def attitude_problem(a: m.Attitude) -> str | None:
    if not 0.0 <= a.time_s <= MAX_TIME_S:
        return "time"
    if _bad((a.roll, a.pitch, a.yaw), MAX_ANGLE_RAD):
        return "attitude"
    if _bad((a.rollspeed, a.pitchspeed, a.yawspeed), MAX_RATE_RAD_S):
        return "rate"
    return None


def local_position_problem(p: m.LocalPositionNed) -> str | None:
    if not 0.0 <= p.time_s <= MAX_TIME_S:
        return "time"
    if _bad((p.x, p.y, p.z), MAX_POSITION_M):
        return "position"
    if _bad((p.vx, p.vy, p.vz), MAX_SPEED_M_S):
        return "velocity"
    return None


def finite(*values: float) -> bool:
    return all(math.isfinite(x) for x in values)
