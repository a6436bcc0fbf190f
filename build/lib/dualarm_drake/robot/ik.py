"""Damped least-squares inverse kinematics of one arm's flange pose on the D-H table."""

from __future__ import annotations

import numpy as np

from dualarm_drake.robot import iiwa as P
from dualarm_drake.robot.kinematics import rotation_log

IK_TOL_POS = 1e-4


IK_TOL_ROT = 1e-3


IK_MAX_ITER = 60


IK_DAMPING = 1e-2


def flange_pose_and_jacobian(q: np.ndarray, base: np.ndarray) -> tuple[np.ndarray,
                                                                        np.ndarray]:
    """Flange pose (4x4) and its 6x7 geometric Jacobian [v; w] (world) from the D-H table."""
    T = np.eye(4)
    T[:3, 3] = base
    z = np.empty((7, 3))
    o = np.empty((7, 3))
    for i, (qi, row) in enumerate(zip(q, P.DH_TABLE, strict=True)):
        z[i], o[i] = T[:3, 2], T[:3, 3]
        Rz = np.eye(4)
        Rz[:3, :3] = P.rot_z(qi)
        T = T @ Rz @ P.dh_row_constant(*row)
    J = np.empty((6, 7))
    J[:3] = np.cross(z, T[:3, 3] - o).T
    J[3:] = z.T
    return T, J


def ik_dls(q: np.ndarray, base: np.ndarray, p_d: np.ndarray, R_d: np.ndarray,
           limits: np.ndarray) -> tuple[np.ndarray, str | None]:
    """Damped least-squares IK of one arm's flange pose from ``q``, clamped to ``limits``.

    Joints at a limit that the step would push further out are frozen for that step.
    Returns (q, None) on success or (best q, "e_p m, e_R rad") if it did not converge.
    """
    q = np.clip(q, -limits, limits)
    e_p = e_r = np.inf
    for _ in range(IK_MAX_ITER):
        T, J = flange_pose_and_jacobian(q, base)
        e = np.concatenate([p_d - T[:3, 3], rotation_log(R_d @ T[:3, :3].T)])
        e_p, e_r = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
        if e_p < IK_TOL_POS and e_r < IK_TOL_ROT:
            return q, None
        free = np.ones(7)
        for _pass in range(3):
            Jf = J * free
            dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + IK_DAMPING**2 * np.eye(6), e)
            out = ((q <= -limits + 1e-12) & (dq < 0)) | ((q >= limits - 1e-12) & (dq > 0))
            out &= free > 0
            if not out.any():
                break
            free[out] = 0.0
        q = np.clip(q + dq, -limits, limits)
    return q, f"{e_p:.3g} m and {e_r:.3g} rad away"
