"""The paper's station as a Drake MultibodyPlant (section 5, Fig. 7).

Two iiwa14 arms (``iiwa_a`` at -y, ``iiwa_b`` at +y) start at the paper's q_start; the cube is
placed at the midpoint of the two flanges and held by one weld constraint to each arm's tool
body (``grasp: weld``), or only by the squeeze of a pad on each tool (``grasp: friction``,
``station.pads``). Each tool hangs from link 7 through a weld joint (``SENSOR_JOINT``) whose
reaction force is the wrist force/torque reading (docs/DESIGN.md §1).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import (
    ModelInstanceIndex,
    RigidBody,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import DiagramBuilder

from dualarm_drake.model import friction
from dualarm_drake.robot.arms import (
    add_iiwa_arms,
    arm_q_start,
    flange_poses_at_start,
    object_pose_at_start,
)
from dualarm_drake.robot.iiwa import ARMS, SENSOR_JOINT, TOOL_BODY
from dualarm_drake.scenario.schema import ImpedanceConfig, StationConfig
from dualarm_drake.station import pads
from dualarm_drake.station.pads import PadGeometry

CUBE_RGBA = np.array([0.1, 0.35, 0.95, 1.0])
"""The cube's colour: a blue no arm part has (the arms are orange and grey)."""


@dc.dataclass
class Station:
    """Handles into the station plant; built by ``add_station``."""

    plant: MultibodyPlant
    config: StationConfig
    arms: dict[str, ModelInstanceIndex]
    tools: dict[str, RigidBody]
    sensor_joint_index: dict[str, int]
    object_body: RigidBody | None
    weld_ids: list
    q_index: np.ndarray
    """Indices of the 14 arm positions (arm A joints 1-7, then arm B) in the plant's q."""
    v_index: np.ndarray
    """Indices of the 14 arm velocities in the plant's v."""
    X_WO_start: RigidTransform
    """Initial pose of the object frame (COM, world-aligned)."""
    pads: PadGeometry | None = None
    """The friction grasp's pad and cube geometries (None for the weld grasp)."""


def add_cube_visual(plant: MultibodyPlant, body: RigidBody, side: float) -> None:
    """The cube's box as visual geometry, if ``plant`` has a SceneGraph (pictures only)."""
    if plant.geometry_source_is_registered():
        plant.RegisterVisualGeometry(body, RigidTransform(), Box(side, side, side), "cube",
                                     CUBE_RGBA)


def add_station(builder: DiagramBuilder, config: StationConfig,
                squeeze_N: float | None = None) -> Station:
    """Add the finalized station plant to ``builder`` and set its default state to q_start.

    ``config.grasp``: ``weld`` holds the cube with two weld constraints; ``friction`` puts a
    pad on each tool, pressed into the cube so that the contact's normal force is
    ``squeeze_N`` (default: the impedance's default desired internal force) at the start.
    """
    plant, _scene_graph = AddMultibodyPlant(config.plant_config, builder)
    plant.mutable_gravity_field().set_gravity_vector(np.asarray(config.gravity, float))
    arms = add_iiwa_arms(plant, config)
    tools = {arm: plant.GetBodyByName(TOOL_BODY, arms[arm]) for arm in ARMS}
    X_WO = object_pose_at_start(config)
    object_body = None
    weld_ids = []
    pads = None
    if config.with_object:
        instance = plant.AddModelInstance("object")
        side, mass = config.object_side, config.object_mass
        object_body = plant.AddRigidBody(
            "cube",
            instance,
            SpatialInertia(mass, np.zeros(3), UnitInertia.SolidBox(side, side, side)),
        )
        add_cube_visual(plant, object_body, side)
        X_WF = flange_poses_at_start(config)
        if config.grasp == "friction":
            if squeeze_N is None:
                squeeze_N = ImpedanceConfig().F_eId[friction.SQUEEZE_AXIS]
            pads = add_pads(plant, config, tools, object_body, X_WO, X_WF, squeeze_N)
        else:
            for arm in ARMS:
                weld_ids.append(
                    plant.AddWeldConstraint(
                        tools[arm], RigidTransform(), object_body, X_WO.inverse() @ X_WF[arm]
                    )
                )
    plant.Finalize()
    q0 = arm_q_start(config)
    for arm in ARMS:
        plant.SetDefaultPositions(arms[arm], q0[arm])
    if object_body is not None:
        plant.SetDefaultFloatingBaseBodyPose(object_body, X_WO)
    q_index, v_index = [], []
    for arm in ARMS:
        for i in range(1, 8):
            joint = plant.GetJointByName(f"iiwa_joint_{i}", arms[arm])
            q_index.append(joint.position_start())
            v_index.append(joint.velocity_start())
    sensor_joint_index = {
        arm: int(plant.GetJointByName(SENSOR_JOINT, arms[arm]).index()) for arm in ARMS
    }
    return Station(
        plant=plant,
        config=config,
        arms=arms,
        tools=tools,
        sensor_joint_index=sensor_joint_index,
        object_body=object_body,
        weld_ids=weld_ids,
        q_index=np.asarray(q_index),
        v_index=np.asarray(v_index),
        X_WO_start=X_WO,
        pads=pads,
    )


def add_pads(plant: MultibodyPlant, config: StationConfig, tools: dict[str, RigidBody],
             cube: RigidBody, X_WO: RigidTransform, X_WF: dict[str, RigidTransform],
             squeeze_N: float) -> PadGeometry:
    """The friction grasp's collision geometry: the cube's box (rigid hydroelastic) and a
    pad box on each tool (compliant hydroelastic), each pad pressed into its face of the
    cube by the depth whose hydroelastic force is ``squeeze_N``."""
    cfg, side = config.friction, config.object_side
    cube_id = plant.RegisterCollisionGeometry(cube, RigidTransform(), Box(side, side, side),
                                              "cube", pads.cube_properties(cfg))
    depth = pads.pad_penetration(cfg, side, squeeze_N)
    offset = pads.pad_center_offset(side, cfg, depth)
    pad_ids = {}
    for arm, sign in zip(ARMS, (-1.0, 1.0), strict=True):
        # Arm A (at -y) presses the cube's -y face, arm B its +y face; the pads are
        # aligned with the cube, which starts world-aligned.
        p_WP = X_WO.translation() + sign * offset * np.eye(3)[friction.SQUEEZE_AXIS]
        X_TP = X_WF[arm].inverse() @ RigidTransform(X_WO.rotation(), p_WP)
        pad_ids[arm] = plant.RegisterCollisionGeometry(
            tools[arm], X_TP, Box(*cfg.pad_size), f"pad_{arm}", pads.pad_properties(cfg))
    return PadGeometry(pads=pad_ids, cube=cube_id, depth_m=depth, squeeze_N=float(squeeze_N))
