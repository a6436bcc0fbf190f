"""Arrays derived from a run's raw logs: what ``log.npz`` holds besides the loggers' streams.

``simulate`` returns the loggers' arrays; ``derive_logs`` adds the Lyapunov function ``V``
(eq. 33), the friction grasp's slip (``slip.slip_arrays``), the object's orientation error
``rot_err`` and the desired object path ``p_obj_d``.
"""

from __future__ import annotations

import typing

import numpy as np

from dualarm_drake.analysis import slip
from dualarm_drake.robot.kinematics import rotation_log_batch
from dualarm_drake.simulation.simulate import Logs
from dualarm_drake.station.station import Station


def orientation_error(quat_wxyz: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """Object orientation error log(R_d R^T) (rotation vector, world, rad) per sample, from
    the plant's unit quaternions (w, x, y, z); the desired orientation R_d is constant."""
    q = quat_wxyz / np.linalg.norm(quat_wxyz, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)
    return rotation_log_batch(np.einsum("ij,nkj->nik", R_d, R))


def derived_arrays(arrays: dict[str, np.ndarray], station: Station | None,
                   object_motion: typing.Callable | None) -> dict[str, np.ndarray]:
    """The arrays computed from the logged ones (``arrays``: N x k each, ``t`` N), in the
    order ``log.npz`` lists them: slip (friction grasp), ``rot_err``, ``p_obj_d``, ``V``.

    ``station``: the station that ran (its plant gives the tool poses of the logged q, its
    start pose the desired orientation); ``object_motion``: t -> the desired object (p, v, a).
    """
    out: dict[str, np.ndarray] = {}
    if station is not None and station.pads is not None and "quat_obj" in arrays:
        x_obj = np.hstack([arrays["quat_obj"], arrays["p_obj"]])
        out.update(slip.slip_arrays(station, arrays["q"], x_obj))
    if station is not None and "quat_obj" in arrays:
        out["rot_err"] = orientation_error(arrays["quat_obj"],
                                           station.X_WO_start.rotation().matrix())
    if object_motion is not None:
        out["p_obj_d"] = np.array([object_motion(t)[0] for t in arrays["t"]])
    if "s" in arrays:
        out["V"] = 0.5 * np.einsum("ij,ij->i", arrays["s"], arrays["s"])  # eq. 33
    return out


def derive_logs(logs: Logs) -> Logs:
    """``logs`` with the derived arrays (``derived_arrays``) added, from the station and the
    object motion ``simulate`` left in it; returns ``logs``."""
    raw = {k: v for k, v in logs.arrays.items() if k not in _DERIVED}
    logs.arrays = {**raw, **derived_arrays(raw, logs.station, logs.object_motion)}
    return logs


_DERIVED = ("slip_A", "slip_B", "slip_rot_A", "slip_rot_B", "rot_err", "p_obj_d", "V")
