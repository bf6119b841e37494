"""Plausibility of what comes off the wire, before it reaches a plant or a controller.

Each check returns None for a usable message, else a short reason. A value is refused when
it is not finite or beyond a bound no AUV reaches (ten to a hundred times the paper's
vehicle: it tracks at 1 m/s with sway speeds of a few m/s), so a garbled or hostile field
(1e38, NaN, inf) never becomes a state or a command. The bounds are generous on purpose:
they catch garbage, they do not judge a controller.
"""

from __future__ import annotations

import math

from link.wire import messages as m

MAX_TIME_S = 1e8  # s since boot (three years)
MAX_POSITION_M = 1e7  # m from the local origin
MAX_SPEED_M_S = 100.0
MAX_RATE_RAD_S = 100.0
MAX_ANGLE_RAD = 4 * math.pi


# Written out rather than looped: odometry_problem runs once per control step (a generator
# over the fields costs 5 us here, these comparisons 1 us). NaN fails every comparison.

def odometry_problem(o: m.Odometry) -> str | None:
    if not 0.0 <= o.time_s <= MAX_TIME_S:
        return "time"
    p, a, v, r = MAX_POSITION_M, MAX_ANGLE_RAD, MAX_SPEED_M_S, MAX_RATE_RAD_S
    if not (-p <= o.x <= p and -p <= o.y <= p and -p <= o.z <= p):
        return "position"
    if not (-a <= o.yaw <= a and -a <= o.roll <= a and -a <= o.pitch <= a):
        return "attitude"
    if not (-v <= o.u <= v and -v <= o.v <= v and -v <= o.w <= v):
        return "velocity"
    if not (-r <= o.r <= r and -r <= o.p <= r and -r <= o.q <= r):
        return "rate"
    return None


def attitude_problem(a: m.Attitude) -> str | None:
    if not 0.0 <= a.time_s <= MAX_TIME_S:
        return "time"
    b, r = MAX_ANGLE_RAD, MAX_RATE_RAD_S
    if not (-b <= a.roll <= b and -b <= a.pitch <= b and -b <= a.yaw <= b):
        return "attitude"
    if not (-r <= a.rollspeed <= r and -r <= a.pitchspeed <= r and -r <= a.yawspeed <= r):
        return "rate"
    return None


def local_position_problem(q: m.LocalPositionNed) -> str | None:
    if not 0.0 <= q.time_s <= MAX_TIME_S:
        return "time"
    p, v = MAX_POSITION_M, MAX_SPEED_M_S
    if not (-p <= q.x <= p and -p <= q.y <= p and -p <= q.z <= p):
        return "position"
    if not (-v <= q.vx <= v and -v <= q.vy <= v and -v <= q.vz <= v):
        return "velocity"
    return None


def finite(*values: float) -> bool:
    return all(math.isfinite(x) for x in values)


def whole(x: float, lo: int, hi: int) -> int | None:
    """x as an int when it is finite, integral and lo <= x < hi; else None. A command's
    parameter is a float on the wire: this comes before any int() of it (int(inf) raises)."""
    if not (math.isfinite(x) and x == int(x) and lo <= x < hi):
        return None
    return int(x)
