"""The paper's iiwa14 numbers (Tables 1-2, section 5) and a plain D-H forward kinematics."""

from __future__ import annotations

import numpy as np

from dualarm_drake.base.resources import models_dir

# Paper Table 2: (d [m], a [m], alpha [rad]) per joint, standard D-H Rz(q) Tz(d) Tx(a) Rx(alpha).
DH_TABLE: tuple[tuple[float, float, float], ...] = (
    (0.36, 0.0, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.42, 0.0, np.pi / 2),
    (0.0, 0.0, -np.pi / 2),
    (0.40, 0.0, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.126, 0.0, 0.0),
)
# Paper Table 1: link masses [kg].
LINK_MASSES: tuple[float, ...] = (4.0, 4.0, 3.0, 2.7, 1.7, 1.8, 0.3)
# iiwa14 data sheet limits.
POSITION_LIMITS_DEG = (170, 120, 170, 120, 170, 120, 175)
VELOCITY_LIMITS_DEG = (85, 85, 100, 75, 130, 135, 135)
EFFORT_LIMITS = (320, 320, 176, 176, 110, 40, 40)

POSITION_LIMITS = np.deg2rad(POSITION_LIMITS_DEG)
VELOCITY_LIMITS = np.deg2rad(VELOCITY_LIMITS_DEG)
EFFORT_LIMITS_ARRAY = np.asarray(EFFORT_LIMITS, dtype=float)

ARMS = ("iiwa_a", "iiwa_b")
SENSOR_JOINT = "iiwa_ft_sensor"
"""The weld joint between link 7 and the tool whose reaction force is the wrist F/T reading
(the generated URDF, ``scripts/generate_iiwa14_model.py``)."""
TOOL_BODY = "iiwa_tool"
"""The tool body hanging from the sensor joint; the grasp holds the cube by it."""
"""Model instance names, arm A (at -y) first everywhere."""
JOINT_NAMES: tuple[str, ...] = tuple(f"{arm}{i}" for arm in "AB" for i in range(1, 8))
"""Names of the 14 joints in the order of every 14-vector: A1..A7, B1..B7."""
POSITION_LIMITS_14 = np.tile(POSITION_LIMITS, 2)
EFFORT_LIMITS_14 = np.tile(EFFORT_LIMITS_ARRAY, 2)

# Paper section 5: initial joint angles [rad] of arm A (at -y) and arm B (at +y).
Q_START_A = (1.61, -0.61, -0.56, -1.85, -2.28, -0.56, 0.46)
Q_START_B = (-1.61, -0.61, 0.56, -1.85, 2.28, -0.56, -0.46)
BASE_A = (0.0, -0.3, 0.0)
BASE_B = (0.0, 0.3, 0.0)
# Paper section 5: the cube.
OBJECT_SIDE = 0.15
OBJECT_MASS = 3.375
GRAVITY = (0.0, 0.0, -9.8)

MODELS_DIR = models_dir()
IIWA_URDF = MODELS_DIR / "iiwa14_dh.urdf"


def rot_x(a: float) -> np.ndarray:
    """Rotation matrix about x by ``a`` radians."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation matrix about z by ``a`` radians."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def dh_row_constant(d: float, a: float, alpha: float) -> np.ndarray:
    """Constant part ``Tz(d) Tx(a) Rx(alpha)`` of one standard D-H row (4x4)."""
    out = np.eye(4)
    out[:3, :3] = rot_x(alpha)
    out[:3, 3] = [a, 0.0, d]
    return out


def dh_forward_kinematics(q: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """Plain product of the paper's Table 2 rows: the flange pose (4x4) in the world.

    ``base`` is the base origin in the world (the base frame is world-aligned).
    """
    T = np.eye(4)
    if base is not None:
        T[:3, 3] = base
    for qi, row in zip(q, DH_TABLE, strict=True):
        Rz = np.eye(4)
        Rz[:3, :3] = rot_z(qi)
        T = T @ Rz @ dh_row_constant(*row)
    return T
