"""Initial offsets: the arms started away from q_start, the grasp kept closed (IK)."""

from __future__ import annotations

import numpy as np

from dualarm_drake.robot import iiwa as P
from dualarm_drake.robot.ik import ik_dls
from dualarm_drake.scenario.schema import Scenario, ScenarioError
from dualarm_drake.scenario.stochastic import offset_active


def offset_start(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Start joints (q_a, q_b) and the cube's start pose (4x4, or None without the cube).

    Arm A starts at q_start_a + q_a. With the cube, arm B's flange must keep its pose
    relative to arm A's (the two welds hold at t = 0): damped least squares from
    q_start_b + q_b puts it there (the 7th, redundant direction keeps the offset), and the
    cube moves rigidly with arm A's flange. Without the cube arm B starts at q_start_b + q_b.
    """

    st, o = scenario.station, scenario.initial_offset
    base_a, base_b = np.asarray(st.base_a, float), np.asarray(st.base_b, float)
    qa0, qb0 = np.asarray(st.q_start_a, float), np.asarray(st.q_start_b, float)
    qa, qb = qa0 + np.asarray(o.q_a, float), qb0 + np.asarray(o.q_b, float)
    if not st.with_object:
        return qa, qb, None
    Xa0 = P.dh_forward_kinematics(qa0, base_a)
    Xb0 = P.dh_forward_kinematics(qb0, base_b)
    Xo0 = np.eye(4)
    Xo0[:3, 3] = 0.5 * (Xa0[:3, 3] + Xb0[:3, 3])  # arms.object_pose_at_start
    Xa = P.dh_forward_kinematics(qa, base_a)
    Xb_d = Xa @ np.linalg.solve(Xa0, Xb0)
    qb, err = ik_dls(qb, base_b, Xb_d[:3, 3], Xb_d[:3, :3], P.POSITION_LIMITS)
    if err is not None:
        raise ScenarioError(f"initial_offset: arm B cannot keep its grasp with arm A offset "
                            f"by [{', '.join(f'{x:.4g}' for x in np.asarray(o.q_a, float))}] rad "
                            f"({err})")
    return qa, qb, Xa @ np.linalg.solve(Xa0, Xo0)


def set_initial_offset(station, scenario: Scenario, root_context) -> None:
    """Put the plant in ``root_context`` (the context of any diagram that holds ``station``,
    nested or not) at the offset start (``offset_start``), at rest."""
    if not offset_active(scenario):
        return
    from pydrake.math import RigidTransform

    plant = station.plant
    ctx = plant.GetMyMutableContextFromRoot(root_context)
    qa, qb, X_WO = offset_start(scenario)
    plant.SetPositions(ctx, station.arms["iiwa_a"], qa)
    plant.SetPositions(ctx, station.arms["iiwa_b"], qb)
    if X_WO is not None and station.object_body is not None:
        plant.SetFreeBodyPose(ctx, station.object_body, RigidTransform(X_WO))
