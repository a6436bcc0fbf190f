"""The paper's station (section 5, Fig. 7) as a Drake Diagram with named ports.

Two iiwa14 arms (``iiwa_a`` at -y, ``iiwa_b`` at +y) start at the paper's q_start; the cube is
placed at the midpoint of the two flanges and held by one weld constraint to each arm's tool
body (``grasp: weld``), or only by the squeeze of a pad on each tool (``grasp: friction``,
``station.pads``). Each tool hangs from link 7 through a weld joint (``SENSOR_JOINT``) whose
reaction force is the wrist force/torque reading (docs/DESIGN.md §1).

``make_station`` builds the station the way Drake's ``examples/hardware_sim`` (and the
manipulation course's ``MakeHardwareStation``) do: one Diagram with exported, named ports,
connected to a controller from outside. ``add_station`` adds the bare plant to a caller's
builder (benchmarks, tests that wire the plant themselves).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.geometry import Box, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.multibody.tree import (
    ModelInstanceIndex,
    RigidBody,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, DiscreteTimeDelay

from dualarm_drake.model import friction
from dualarm_drake.robot.arms import (
    add_iiwa_arms,
    arm_q_start,
    flange_poses_at_start,
    object_pose_at_start,
)
from dualarm_drake.robot.iiwa import ARMS, SENSOR_JOINT, TOOL_BODY
from dualarm_drake.scenario.schema import (
    DisturbanceConfig,
    ImpedanceConfig,
    SensorNoiseConfig,
    StationConfig,
)
from dualarm_drake.station import pads
from dualarm_drake.station.disturbance import EndEffectorDisturbance
from dualarm_drake.station.noise import add_sensor_noise
from dualarm_drake.station.pads import PadGeometry
from dualarm_drake.station.wrist import WristWrenches

CUBE_RGBA = np.array([0.1, 0.35, 0.95, 1.0])
"""The cube's colour: a blue no arm part has (the arms are orange and grey)."""


@dc.dataclass
class Station:
    """Handles into the station plant; built by ``add_station`` (``diagram`` None) or
    ``make_station`` (``diagram`` the station Diagram that holds the plant)."""

    plant: MultibodyPlant
    config: StationConfig
    arms: dict[str, ModelInstanceIndex]
    tools: dict[str, RigidBody]
    sensor_joint_index: dict[str, int]
    object_body: RigidBody | None
    weld_ids: list
    q_index: np.ndarray
    """Indices of the 2n arm positions (arm A joints 1..n, then arm B) in the plant's q."""
    v_index: np.ndarray
    """Indices of the 2n arm velocities in the plant's v."""
    X_WO_start: RigidTransform
    """Initial pose of the object frame (COM, world-aligned)."""
    pads: PadGeometry | None = None
    """The friction grasp's pad and cube geometries (None for the weld grasp)."""
    scene_graph: SceneGraph | None = None
    diagram: Diagram | None = None
    """The station Diagram (``make_station``); its subsystems' contexts are found from any
    root context with ``GetMyContextFromRoot``."""

    def grasp_offsets(self) -> np.ndarray:
        """The object's COM in each tool frame at the start (2 x 3, arm A then B): the rigid
        grasp of eq. 17 that the wrist sensing refers the wrenches to."""
        plant = self.plant
        ctx = plant.CreateDefaultContext()
        return np.array([
            (plant.EvalBodyPoseInWorld(ctx, self.tools[a]).inverse() @ self.X_WO_start)
            .translation() for a in ARMS])

    @property
    def tool_mass(self) -> float:
        """The tool body's mass: the sensor reads its weight too."""
        return self.tools["iiwa_a"].default_mass()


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
    plant, scene_graph = AddMultibodyPlant(config.plant_config, builder)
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
        for i in range(1, plant.num_positions(arms[arm]) + 1):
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
        scene_graph=scene_graph,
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
        # Arm A's pad presses with its +y face, arm B's with its -y face.
        pad_ids[arm] = plant.RegisterCollisionGeometry(
            tools[arm], X_TP, pads.pad_shape(cfg, facing=-sign), f"pad_{arm}",
            pads.pad_properties(cfg))
    return PadGeometry(pads=pad_ids, cube=cube_id, depth_m=depth, squeeze_N=float(squeeze_N))


def make_station(
    config: StationConfig,
    squeeze_N: float | None = None,
    *,
    control_period: float | None = None,
    disturbance: DisturbanceConfig | None = None,
    sensor_noise: SensorNoiseConfig | None = None,
    control_delay_ticks: int = 0,
    name: str = "station",
) -> Station:
    """The station Diagram (``Station.diagram``): the plant and what is physically part of it.

    Besides the plant and its SceneGraph: the wrist readout (``wrist.WristWrenches``), the
    pad contact sensing of the friction grasp (``pads.PadContactSensing``), the disturbance
    source (``disturbance``, when enabled), the wrist sensors' error (``sensor_noise``, when
    given: sampled every ``control_period``) and the actuation path's delay of
    ``control_delay_ticks`` control periods. ``config`` and ``squeeze_N`` are
    ``add_station``'s.

    .. pydrake_system::

        name: station
        input_ports:
        - actuation
        output_ports:
        - state
        - wrist_wrench
        - wrist_wrench_true (with sensor_noise)
        - reaction_forces
        - object_pose (with the cube)
        - net_actuation
        - contact_results
        - pad_contact (friction grasp)
        - f_d (with disturbance)
        - F_d (with disturbance)
        - body_poses
        - query_object

    ``actuation`` (one per joint of the pair) is the arms' joint torques, arm A then B;
    ``state`` the plant's full state [q; v]; ``wrist_wrench`` (``wrist.WRENCH_SIZE``) each
    arm's sensor-joint reaction [n; f] on the tool,
    tool frame, arm A then B, with the sensor error when there is one (the error-free reading
    is then ``wrist_wrench_true``); ``reaction_forces`` the plant's (every joint's
    ``SpatialForce``, for a controller that picks the sensor joints in its own tick);
    ``object_pose`` (7) the cube's quaternion (w, x, y, z)
    and position; ``net_actuation`` the torques the plant applies (after the delay);
    ``pad_contact`` (``pads.PAD_CONTACT``) ``pads.PadContactSensing``'s; ``f_d`` (3) and
    ``F_d`` (N_WRENCH) ``disturbance.EndEffectorDisturbance``'s.
    """
    builder = DiagramBuilder()
    station = add_station(builder, config, squeeze_N)
    plant = station.plant
    needs_period = sensor_noise is not None or control_delay_ticks > 0
    if needs_period and control_period is None:
        raise ValueError("make_station: the sensor noise and the control delay need "
                         "control_period")

    actuation = plant.get_actuation_input_port()
    if control_delay_ticks > 0:
        # The law's torque reaches the plant whole control periods late. The delay samples
        # at multiples of the period. With P > h the law updates h before that (its offset
        # P - h), so the sample is fresh and n buffered samples delay by n ticks; with P = h
        # both update together, the sample is the previous tick's torque, already one tick
        # late, so n - 1 more (measured in tests/test_uncertainty.py).
        ticks = int(control_delay_ticks)
        period = float(control_period)
        fresh = abs(period - config.plant_config.time_step) > 1e-12 * period
        delay = builder.AddNamedSystem("control_delay", DiscreteTimeDelay(
            period, ticks if fresh else ticks - 1, plant.num_actuated_dofs()))
        builder.Connect(delay.get_output_port(), actuation)
        actuation = delay.get_input_port()
    builder.ExportInput(actuation, "actuation")
    builder.ExportOutput(plant.get_state_output_port(), "state")

    wrist = builder.AddNamedSystem("wrist_wrench", WristWrenches(
        tuple(station.sensor_joint_index[a] for a in ARMS), plant.num_joints(),
        noise_input=sensor_noise is not None))
    builder.Connect(plant.get_reaction_forces_output_port(), wrist.reaction_forces)
    builder.ExportOutput(wrist.wrist_wrench, "wrist_wrench")
    # For a controller that picks the sensor joints itself (``wrist.pick_wrenches``) in its
    # own tick, with no Python system between (``make_controller(reaction_forces=True)``).
    builder.ExportOutput(plant.get_reaction_forces_output_port(), "reaction_forces")
    if sensor_noise is not None:
        add_sensor_noise(builder, sensor_noise, float(control_period), wrist.wrench_noise)
        builder.ExportOutput(wrist.wrist_wrench_true, "wrist_wrench_true")

    if station.object_body is not None:
        # The cube's 7 floating positions, picked from the state by a C++ Demultiplexer.
        start = station.object_body.floating_positions_start()
        nx = plant.num_multibody_states()
        sizes = [n for n in (start, 7, nx - start - 7) if n > 0]
        pick = builder.AddNamedSystem("object_pose", Demultiplexer(sizes))
        builder.Connect(plant.get_state_output_port(), pick.get_input_port())
        builder.ExportOutput(pick.get_output_port(1 if start > 0 else 0), "object_pose")
    builder.ExportOutput(plant.get_net_actuation_output_port(), "net_actuation")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    if station.pads is not None:
        pad_sensing = builder.AddNamedSystem(
            "pad_contact", pads.PadContactSensing(station.pads, ARMS))
        builder.Connect(plant.get_contact_results_output_port(), pad_sensing.contact_results)
        builder.ExportOutput(pad_sensing.pad_contact, "pad_contact")

    if disturbance is not None and disturbance.enabled:
        if disturbance.arm not in ARMS:
            raise ValueError(f"disturbance.arm: '{disturbance.arm}' is not one of {ARMS}")
        dist = builder.AddNamedSystem("disturbance", EndEffectorDisturbance(
            disturbance, station.tools[disturbance.arm], ARMS.index(disturbance.arm)))
        builder.Connect(dist.spatial_force, plant.get_applied_spatial_force_input_port())
        builder.ExportOutput(dist.f_d, "f_d")
        builder.ExportOutput(dist.F_d, "F_d")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(station.scene_graph.get_query_output_port(), "query_object")
    station.diagram = builder.Build()
    station.diagram.set_name(name)
    return station
