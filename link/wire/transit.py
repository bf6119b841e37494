"""What the per-step messages do to their values in transit, over numpy arrays.

A batched study (autopilot.study.batched) steps many vehicles without encoding a frame per
vehicle per step; it puts each value through what the codec (link.wire.codec) does to it instead:
ODOMETRY's float32 fields, its yaw carried as a quaternion (float32) and read back with atan2,
its time_usec, and SET_ACTUATOR_CONTROL_TARGET's float32 controls normalized by the full scale.
tests/test_batch.py checks these against encoding and decoding real frames, bit for bit (the yaw
to one ulp).
"""

from __future__ import annotations

import numpy as np

F32 = np.float32


def f32(x: np.ndarray) -> np.ndarray:
    """A float32 field: rounded to nearest float32 (as struct's 'f'), read back as float64."""
    return x.astype(F32).astype(np.float64)


def yaw_in_transit(psi: np.ndarray) -> np.ndarray:
    """ODOMETRY's yaw: (cos psi/2, 0, 0, sin psi/2) as float32, then atan2(2 w z, 1 - 2 z^2)
    (messages.yaw_to_quaternion, quaternion_to_euler with x = y = 0). numpy's arctan2 is not libm's:
    it differs from math.atan2 by one ulp on some inputs (39 of 500 random yaws), the one value
    here that is not the codec's bit for bit; libm's per element would cost 0.1 us a vehicle."""
    w, z = f32(np.cos(0.5 * psi)), f32(np.sin(0.5 * psi))
    return np.arctan2(2.0 * (w * z + 0.0 * 0.0), 1.0 - 2.0 * (0.0 * 0.0 + z * z))


def stamp_in_transit(time_s: float) -> float:
    """time_usec: microseconds rounded (half to even, as round()), read back in seconds."""
    return round(time_s * 1e6) * 1e-6


def control_in_transit(alpha: np.ndarray, full_scale: float) -> np.ndarray:
    """A rudder angle (rad) sent as a float32 control normalized by `full_scale` and applied by
    the vehicle clipped to +/-1 (messages.to_normalized, from_normalized)."""
    return np.clip(f32(alpha / full_scale), -1.0, 1.0) * full_scale
