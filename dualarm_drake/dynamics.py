"""The controller's model of the two arms (paper eq. 8, 10-11) and its per-tick evaluation.

The controller does not read the simulated plant: it owns a separate continuous
MultibodyPlant of the two arms, each carrying half of the object as a payload welded at its
tool (the W = I split of eq. 16: G_o^+ = 1/2 [I6; I6], so each arm bears half of the object's
Newton-Euler wrench). Scale factors on the payload and on the links' masses and inertias
give the controller a wrong model on purpose (the paper's uncertainty term Phi, eq. 10).

One ``ModelEval`` per tick holds every model quantity (M, C qdot, G, tool poses, J, Jdot qdot);
the systems that need them share it instead of evaluating the plant again.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    JacobianWrtVariable,
    MultibodyForces,
    SpatialInertia,
    UnitInertia,
)

from dualarm_drake.scenario import ModelErrorConfig, StationConfig
from dualarm_drake.station import (
    ARMS,
    TOOL_BODY,
    add_iiwa_arms,
    flange_poses_at_start,
    object_pose_at_start,
)

N_ARM = 7
N_Q = 2 * N_ARM
_PAPER_ORDER = np.array([3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8])
_BLOCK_ROWS = np.arange(12).reshape(2, 6, 1)
_BLOCK_COLS = np.arange(14).reshape(2, 1, 7)


@dc.dataclass
class ModelEval:
    """Model quantities of both arms at one state (q, v); arm A first everywhere.

    ``J`` is the paper's 12x14 block-diagonal Jacobian with rows [v_A; w_A; v_B; w_B]
    (linear before angular, eq. 5), ``Jdot_v`` its bias term Jdot(q) qdot (eq. 6), both for
    the tool frame origins in the world frame. ``p``/``R``: tool origins and orientations.
    """

    q: np.ndarray
    v: np.ndarray
    M: np.ndarray
    h: np.ndarray
    """C(q, qdot) qdot + G(q), the only combination the torque laws use (one Drake call)."""
    Cv: np.ndarray | None
    """C(q, qdot) qdot; None when evaluated with ``split=False`` (the per-tick path)."""
    G: np.ndarray | None
    p: np.ndarray  # (2, 3)
    R: np.ndarray  # (2, 3, 3)
    J: np.ndarray  # (12, 14)
    Jdot_v: np.ndarray  # (12,)
    blocks: np.ndarray  # (2, 6, 7): each arm's own 6x7 block of J

    def x_dot(self) -> np.ndarray:
        """End-effector twists [v_A; w_A; v_B; w_B] = J qdot (eq. 5)."""
        return self.J @ self.v


class DualArmModel:
    """The controller's plant: both arms plus half the object each, continuous, no welds."""

    def __init__(
        self,
        station: StationConfig,
        errors: ModelErrorConfig | None = None,
        with_payload: bool | None = None,
    ) -> None:
        errors = errors or ModelErrorConfig()
        if with_payload is None:
            with_payload = station.with_object
        plant = MultibodyPlant(0.0)
        plant.mutable_gravity_field().set_gravity_vector(np.asarray(station.gravity, float))
        arms = add_iiwa_arms(plant, station)
        self.tool_frames = [plant.GetBodyByName(TOOL_BODY, arms[a]).body_frame() for a in ARMS]
        self.payloads = []
        if with_payload:
            X_WO = object_pose_at_start(station)
            X_WF = flange_poses_at_start(station)
            side = station.object_side
            half = 0.5 * station.object_mass * errors.payload_scale
            for arm in ARMS:
                if half <= 0.0:
                    break
                body = plant.AddRigidBody(
                    "payload",
                    arms[arm],
                    SpatialInertia(half, np.zeros(3), UnitInertia.SolidBox(side, side, side)),
                )
                plant.WeldFrames(
                    plant.GetFrameByName(TOOL_BODY, arms[arm]),
                    body.body_frame(),
                    X_WF[arm].inverse() @ X_WO,
                )
                self.payloads.append(body)
        plant.Finalize()
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        if errors.link_mass_scale != 1.0:
            for arm in ARMS:
                for i in range(1, 8):
                    body = plant.GetBodyByName(f"iiwa_link_{i}", arms[arm])
                    M = body.default_spatial_inertia()
                    scaled = SpatialInertia(
                        M.get_mass() * errors.link_mass_scale,
                        M.get_com(),
                        M.get_unit_inertia(),
                    )
                    body.SetSpatialInertiaInBodyFrame(self.context, scaled)
        assert plant.num_positions() == N_Q and plant.num_velocities() == N_Q
        self._world = plant.world_frame()
        self._origin = np.zeros(3)
        self._zero_vdot = np.zeros(N_Q)
        self._forces = MultibodyForces(plant)

    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """Point the model's context at the arms' state (14 + 14)."""
        self.plant.SetPositionsAndVelocities(self.context, np.concatenate([q, v]))

    def kinematics(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Tool poses, the 12x14 Jacobian and Jdot qdot at the context's state."""
        plant, ctx, world, o = self.plant, self.context, self._world, self._origin
        fa, fb = self.tool_frames
        kv = JacobianWrtVariable.kV
        X = np.array([fa.CalcPoseInWorld(ctx).GetAsMatrix34(),
                      fb.CalcPoseInWorld(ctx).GetAsMatrix34()])
        # Drake orders spatial vectors [angular; linear]; the paper (eq. 5) linear first.
        J = np.concatenate([
            plant.CalcJacobianSpatialVelocity(ctx, kv, fa, o, world, world),
            plant.CalcJacobianSpatialVelocity(ctx, kv, fb, o, world, world),
        ])[_PAPER_ORDER]
        Jdot_v = np.concatenate([
            plant.CalcBiasSpatialAcceleration(ctx, kv, fa, o, world, world).get_coeffs(),
            plant.CalcBiasSpatialAcceleration(ctx, kv, fb, o, world, world).get_coeffs(),
        ])[_PAPER_ORDER]
        return X[:, :, 3], X[:, :, :3], J, Jdot_v

    def evaluate(self, q: np.ndarray, v: np.ndarray, split: bool = True) -> ModelEval:
        """Every model quantity the controllers need at (q, v), each computed once.

        ``split=False`` skips the separate C qdot and G (one more Drake call): the torque
        laws only need their sum h, which inverse dynamics at zero acceleration gives.
        """
        self.set_state(q, v)
        plant, ctx = self.plant, self.context
        M = plant.CalcMassMatrix(ctx)
        # Inverse dynamics at zero acceleration with the force elements (gravity) as applied
        # forces is C qdot - tau_g = C qdot + G, in fewer operations than the two calls.
        plant.CalcForceElementsContribution(ctx, self._forces)
        h = plant.CalcInverseDynamics(ctx, self._zero_vdot, self._forces)
        Cv = G = None
        if split:
            Cv = plant.CalcBiasTerm(ctx)
            G = h - Cv
        p, R, J, Jdot_v = self.kinematics()
        return ModelEval(q=q, v=v, M=M, h=h, Cv=Cv, G=G, p=p, R=R, J=J, Jdot_v=Jdot_v,
                         blocks=J[_BLOCK_ROWS, _BLOCK_COLS])


def task_space_dynamics(
    ev: ModelEval, J_pinv: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 11 with the pseudo-inverse J^+ for J^-1: (M_X, C_X xdot, G_X).

    M_X = J^+T M J^+, C_X xdot = J^+T (C qdot - M J^+ Jdot qdot), G_X = J^+T G.
    """
    JpT = J_pinv.T
    M_X = JpT @ ev.M @ J_pinv
    if ev.Cv is None or ev.G is None:
        raise ValueError("task_space_dynamics needs a ModelEval evaluated with split=True")
    Cx_xdot = JpT @ (ev.Cv - ev.M @ (J_pinv @ ev.Jdot_v))
    G_X = JpT @ ev.G
    return M_X, Cx_xdot, G_X
