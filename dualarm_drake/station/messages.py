"""The LCM messages of the wrist sensors and the cube pose, both ways (docs/lcm.md).

Each wrist's reading is an ``lcmt_force_torque`` (the sensor joint's reaction [n; f] on the
tool, tool frame: the station's ``wrist_wrench`` per arm), the cube's pose an ``lcmt_scope``
of 7 values (quaternion w, x, y, z and position: a motion-capture stand-in). The loops encode
and decode them (no Python-valued ports: those are deep-copied on every step).
"""

from __future__ import annotations

import numpy as np
from drake import lcmt_force_torque, lcmt_scope


def wrench_message(w: np.ndarray, utime: int) -> lcmt_force_torque:
    """One arm's reading [n; f] (6) as ``lcmt_force_torque`` stamped ``utime``."""
    msg = lcmt_force_torque()
    msg.timestamp = int(utime)
    msg.tx, msg.ty, msg.tz, msg.fx, msg.fy, msg.fz = (float(x) for x in w)
    return msg


def wrench_of(msg: lcmt_force_torque) -> np.ndarray:
    """The reading [n; f] (6) of ``wrench_message``'s message."""
    return np.array([msg.tx, msg.ty, msg.tz, msg.fx, msg.fy, msg.fz])


def pose_message(x: np.ndarray, utime: int) -> lcmt_scope:
    """The cube's pose (7) as ``lcmt_scope`` stamped ``utime``."""
    msg = lcmt_scope()
    msg.utime = int(utime)
    msg.size = 7
    msg.value = [float(v) for v in x]
    return msg


def pose_of(msg: lcmt_scope) -> np.ndarray:
    """The pose (7) of ``pose_message``'s message; ValueError if it does not hold 7."""
    if msg.size != 7 or len(msg.value) != 7:
        raise ValueError(f"object pose message holds {msg.size} values, not 7")
    return np.asarray(msg.value, float)
