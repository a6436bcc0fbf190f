"""Desired trajectories: the object circle of eq. 38 and the joint sine of Figs. 17-19."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from dualarm_drake.scenario import TrajectoryConfig


def quintic(t: float, T: float) -> tuple[float, float, float]:
    """s(t), ds, dds of the rest-to-rest quintic 10 u^3 - 15 u^4 + 6 u^5, u = t / T."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= T:
        return 1.0, 0.0, 0.0
    u = t / T
    s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) ** 2 / T
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T**2
    return s, ds, dds


def circle_point(
    t: float, p0: np.ndarray, radius: float, T: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 38 shifted to start at p0: p = c + r [cos th, sin th, 0], c = p0 - [r, 0, 0].

    Returns position, velocity and acceleration; theta(t) = 2 pi quintic(t, T).
    """
    s, ds, dds = quintic(t, T)
    th, dth, ddth = 2 * np.pi * s, 2 * np.pi * ds, 2 * np.pi * dds
    c, sn = np.cos(th), np.sin(th)
    center = p0 - np.array([radius, 0.0, 0.0])
    p = center + radius * np.array([c, sn, 0.0])
    v = radius * dth * np.array([-sn, c, 0.0])
    a = radius * (ddth * np.array([-sn, c, 0.0]) - dth * dth * np.array([c, sn, 0.0]))
    return p, v, a


class ObjectTrajectory(LeafSystem):
    """Time -> desired object and end-effector motion (eq. 17-18, 38).

    Outputs: ``p_obj_d`` (3), ``v_obj_d`` (3), ``a_obj_d`` (3) of the object COM;
    ``ee_pose_d`` (24: per arm p (3) then R (9, row-major)), ``ee_twist_d`` (12) and
    ``ee_accel_d`` (12) of both tools, [linear; angular] per arm. The object orientation is
    constant (R_o = its initial orientation), so the tools translate with the object.
    """

    def __init__(
        self, config: TrajectoryConfig, X_WO: RigidTransform, X_WT: list[RigidTransform]
    ) -> None:
        super().__init__()
        if config.kind not in ("circle", "hold"):
            raise ValueError(f"trajectory.kind: ObjectTrajectory cannot do '{config.kind}'")
        self._config = config
        self._p0 = X_WO.translation().copy()
        self._r = np.array([X.translation() - self._p0 for X in X_WT])
        self._R = np.concatenate([X.rotation().matrix().ravel() for X in X_WT])
        self.p_obj_d = self.DeclareVectorOutputPort("p_obj_d", 3, self._calc_p)
        self.v_obj_d = self.DeclareVectorOutputPort("v_obj_d", 3, self._calc_v)
        self.a_obj_d = self.DeclareVectorOutputPort("a_obj_d", 3, self._calc_a)
        self.ee_pose_d = self.DeclareVectorOutputPort("ee_pose_d", 24, self._calc_pose)
        self.ee_twist_d = self.DeclareVectorOutputPort("ee_twist_d", 12, self._calc_twist)
        self.ee_accel_d = self.DeclareVectorOutputPort("ee_accel_d", 12, self._calc_accel)

    def object_motion(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired object COM position, velocity, acceleration at time t."""
        if self._config.kind == "hold":
            return self._p0.copy(), np.zeros(3), np.zeros(3)
        return circle_point(t, self._p0, self._config.radius, self._config.period)

    def _calc_p(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self.object_motion(context.get_time())[0])

    def _calc_v(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self.object_motion(context.get_time())[1])

    def _calc_a(self, context: Context, out: BasicVector) -> None:
        out.SetFromVector(self.object_motion(context.get_time())[2])

    def _calc_pose(self, context: Context, out: BasicVector) -> None:
        p = self.object_motion(context.get_time())[0]
        v = out.get_mutable_value()
        for k in range(2):
            v[12 * k : 12 * k + 3] = p + self._r[k]
            v[12 * k + 3 : 12 * k + 12] = self._R[9 * k : 9 * k + 9]

    def _calc_twist(self, context: Context, out: BasicVector) -> None:
        vel = self.object_motion(context.get_time())[1]
        out.SetFromVector(np.concatenate([vel, np.zeros(3), vel, np.zeros(3)]))

    def _calc_accel(self, context: Context, out: BasicVector) -> None:
        acc = self.object_motion(context.get_time())[2]
        out.SetFromVector(np.concatenate([acc, np.zeros(3), acc, np.zeros(3)]))


class JointSineTrajectory(LeafSystem):
    """Joint references for the disturbance test (Figs. 17-19): every joint holds q_start but
    ``joint``, which tracks offset + amplitude sin(omega t) with its exact rates.

    Outputs ``q_d``, ``v_d``, ``a_d`` (14 each) and ``tau_ff`` (14 zeros: no internal force),
    the same ports the object impedance feeds to the sliding-mode law.
    """

    def __init__(self, config: TrajectoryConfig, q_start: np.ndarray) -> None:
        super().__init__()
        if not 0 <= config.joint < 14:
            raise ValueError(f"trajectory.joint: {config.joint} is not a joint index 0..13")
        if config.offset not in ("q_start", "zero"):
            raise ValueError(f"trajectory.offset: '{config.offset}' is not q_start or zero")
        self._config = config
        self._q0 = np.asarray(q_start, float).copy()
        self._offset = self._q0[config.joint] if config.offset == "q_start" else 0.0
        self.q_d = self.DeclareVectorOutputPort("q_d", 14, self._calc_q)
        self.v_d = self.DeclareVectorOutputPort("v_d", 14, self._calc_v)
        self.a_d = self.DeclareVectorOutputPort("a_d", 14, self._calc_a)
        self.tau_ff = self.DeclareVectorOutputPort(
            "tau_ff", 14, lambda c, o: o.SetFromVector(np.zeros(14))
        )

    def joint_motion(self, t: float) -> tuple[float, float, float]:
        """Desired position, velocity and acceleration of the driven joint."""
        c = self._config
        w = c.omega
        return (
            self._offset + c.amplitude * np.sin(w * t),
            c.amplitude * w * np.cos(w * t),
            -c.amplitude * w * w * np.sin(w * t),
        )

    def _calc(self, context: Context, out: BasicVector, which: int, hold: np.ndarray) -> None:
        v = hold.copy()
        v[self._config.joint] = self.joint_motion(context.get_time())[which]
        out.SetFromVector(v)

    def _calc_q(self, context: Context, out: BasicVector) -> None:
        self._calc(context, out, 0, self._q0)

    def _calc_v(self, context: Context, out: BasicVector) -> None:
        self._calc(context, out, 1, np.zeros(14))

    def _calc_a(self, context: Context, out: BasicVector) -> None:
        self._calc(context, out, 2, np.zeros(14))
