"""The controller: one Drake Diagram of the paper's blocks, wired to the station from outside."""

from __future__ import annotations

import dataclasses as dc
import typing

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer

from dualarm_drake.base.systems import ConstantVector
from dualarm_drake.control import CONTROLLER_PATHS
from dualarm_drake.control.fused import FusedController
from dualarm_drake.control.impedance import ObjectImpedance
from dualarm_drake.control.model import ModelEvaluator
from dualarm_drake.control.sensing import WristSensing
from dualarm_drake.control.trajectory import JointSineTrajectory, ObjectTrajectory
from dualarm_drake.laws.base import BlockInputs, Law
from dualarm_drake.laws.registry import default_config, law_of
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.robot.arms import arm_description
from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.robot.layouts import N_WRENCH, SENSING
from dualarm_drake.scenario.schema import ImpedanceConfig, TrajectoryConfig
from dualarm_drake.station.station import Station


@dc.dataclass
class Controller:
    """The built controller Diagram and what its callers read besides its ports."""

    diagram: Diagram
    object_motion: typing.Callable | None = None
    """t -> desired object (p, v, a) of an object trajectory (None otherwise)."""
    F_eId: np.ndarray | None = None
    """The impedance's desired internal wrench (a parameter: constant), if it has one."""
    path: str = "blocks"
    """``blocks``: one system per block of the paper; ``fused``: ``FusedController``."""
    trajectory_params: np.ndarray | None = None
    """The object trajectory's compiled parameters (``kernels.object_sample``), if any."""
    guard_signals: dict[str, str] = dc.field(default_factory=dict)
    """The Diagram's output ports of the sensing ``bundle`` and the flat ``model``
    evaluation, which the guards read; a key is absent where there is none."""
    tick_system: FusedController | None = None
    """The fused path's one system (``set_monitor``), None on the block path."""


def wrist_sensing(station: Station) -> WristSensing:
    """The wrist sensing (eq. 13-16) of ``station``'s rigid grasp."""
    return WristSensing(station.grasp_offsets(), station.tool_mass, station.config.gravity)


def make_controller(
    station: Station,
    model: DualArmModel,
    controller: object,
    control_period: float,
    *,
    trajectory: TrajectoryConfig | None = None,
    impedance: ImpedanceConfig | None = None,
    model_backend: str = "fast",
    F_d_input: bool = False,
    path: str = "blocks",
    name: str = "controller",
    reaction_forces: bool = False,
) -> Controller:
    """The controller Diagram for the law ``controller`` configures (one law's config,
    ``laws.registry.ControllerConfig``; a law's name: its defaults) on ``station``.

    A law that tracks nothing (``gravity_compensation``) is its block on the model; a
    tracking law is trajectory -> object impedance (without its admittance where the law does
    not use it: ``ifc``) -> the law's block, and a ``joint_sine`` trajectory feeds joint
    references straight to the law. Every block reads
    one shared model evaluation (``ModelEvaluator``) of ``state``. ``F_d_input`` exports the
    impedance's external wrench F_d (eq. 21) as an input; without it F_d is zero.

    .. pydrake_system::

        name: controller
        input_ports:
        - state
        - wrist_wrench (with the cube)
        - F_d (optional)
        - reaction_forces (optional)
        output_ports:
        - torque
        - model
        - bundle (with the cube)
        - held (tracking controllers)

    ``reaction_forces`` (fused path): read the wrist sensors as the plant's reaction forces
    (input ``reaction_forces``, the station's port of that name), picking the two sensor
    joints in the tick, instead of ``wrist_wrench`` (a station without a sensor error gives
    the same values). ``path``: one of ``CONTROLLER_PATHS`` (``auto``: ``fused`` wherever
    ``fused_does_not_apply`` says nothing, else ``blocks``); the fused path also exports
    ``logged`` (97: [torque, held, bundle]) and ``model_vector`` (the flat model, a vector).

    ``state`` is the station's plant state, ``wrist_wrench`` its N_WRENCH wrist readings
    (``WristSensing``'s input); ``torque`` (one per joint of the pair) the joint torques for
    the station's ``actuation``; ``model`` the shared evaluation (``ModelEvaluator``);
    ``bundle`` (``layouts.SENSING``) the wrist sensing's [F_A, F_B, F_eI, p_obj_est];
    ``held`` (``layouts.HELD``) the law's [s, tau_law, q_d, v_d] of its last tick.
    """
    config = default_config(controller) if isinstance(controller, str) else controller
    law = law_of(config)
    if path not in CONTROLLER_PATHS:
        raise ValueError(f"controller_path: '{path}' is not one of {CONTROLLER_PATHS}")
    trajectory = TrajectoryConfig() if trajectory is None else trajectory
    impedance = ImpedanceConfig() if impedance is None else impedance
    why = fused_does_not_apply(station, law, trajectory, model_backend, F_d_input)
    if path == "auto":
        path = "blocks" if why else "fused"
    elif path == "fused" and why:
        raise ValueError(f"controller_path: fused does not apply here: {why}")
    builder = DiagramBuilder()
    plant = station.plant
    evaluator = ModelEvaluator(
        model, station.q_index, station.v_index, plant.num_positions(),
        plant.num_velocities(), split=law.needs_split_model,
        backend=model_backend)
    sensing = wrist_sensing(station) if station.object_body is not None else None
    result = Controller(diagram=None, path=path)
    if path == "fused":
        blocks = _tracking_blocks(station, model, law, config, control_period, trajectory,
                                  impedance)
        joints = tuple(station.sensor_joint_index[a] for a in ARMS) if reaction_forces \
            else None
        fused = builder.AddNamedSystem("controller_tick", FusedController(
            evaluator, sensing, blocks["trajectory"], blocks["impedance"],
            blocks["law"], plant.num_multibody_states(), control_period,
            blocks["offset"], reaction_joints=joints, num_joints=plant.num_joints()))
        builder.ExportInput(fused.state, "state")
        builder.ExportInput(fused.wrist_wrench, "wrist_wrench")
        if joints is not None:
            builder.ExportInput(fused.reaction_forces, "reaction_forces")
        # The tick's state, split by Drake's C++ Demultiplexers into the ports the block
        # diagram exports (Drake serves them to the plant and the loggers without Python):
        # ``logged`` is what a run logs every tick ([torque, held, bundle]), in one piece.
        sizes = list(fused.layout.values())
        split = builder.AddNamedSystem("tick_split", Demultiplexer([sum(sizes[:3])] + sizes[3:]))
        builder.Connect(fused.tick, split.get_input_port())
        logged = builder.AddNamedSystem("logged_split", Demultiplexer(sizes[:3]))
        builder.Connect(split.get_output_port(0), logged.get_input_port())
        builder.ExportOutput(split.get_output_port(0), "logged")
        for k, port in enumerate(("torque", "held", "bundle")):
            builder.ExportOutput(logged.get_output_port(k), port)
        builder.ExportOutput(split.get_output_port(2), "model_vector")
        builder.ExportOutput(fused.model_port, "model")
        result.object_motion = blocks["trajectory"].object_motion
        result.F_eId = blocks["impedance"].F_eId
        result.trajectory_params = blocks["trajectory"].params
        result.guard_signals = {"bundle": "bundle", "model": "model_vector"}
        result.tick_system = fused
        result.diagram = builder.Build()
        result.diagram.set_name(name)
        return result
    builder.AddNamedSystem("model", evaluator)
    builder.ExportInput(evaluator.plant_state, "state")
    if sensing is not None:
        builder.AddNamedSystem("sensing", sensing)
        builder.ExportInput(sensing.wrist_wrench, "wrist_wrench")
        builder.Connect(evaluator.model_port, sensing.model)
    if not law.tracks:
        block = builder.AddNamedSystem("law", law.make_block(None))
        builder.Connect(evaluator.model_port, block.model)
        if F_d_input:
            raise ValueError(f"make_controller: {law.name} has no F_d input")
    else:
        block = _add_tracking(builder, station, model, law, config, control_period,
                              trajectory, impedance, evaluator, sensing, F_d_input, result)
        builder.ExportOutput(block.held, "held")
    builder.ExportOutput(block.torque, "torque")
    builder.ExportOutput(evaluator.model_port, "model")
    if sensing is not None:
        builder.ExportOutput(sensing.bundle, "bundle")
    result.guard_signals = {"model": "model"}
    if sensing is not None:
        result.guard_signals["bundle"] = "bundle"
    result.diagram = builder.Build()
    result.diagram.set_name(name)
    return result


def fused_does_not_apply(station: Station, law: Law, trajectory: TrajectoryConfig,
                         model_backend: str, F_d_input: bool) -> str:
    """Why ``controller_path: fused`` cannot run ``law`` (empty when it can): it covers
    the tracking laws with the cube, an object trajectory, the fast model and no known
    disturbance."""
    if not law.tracks:
        return f"{law.name} tracks no motion (no impedance)"
    if station.object_body is None:
        return "the station has no cube (station.with_object: false)"
    if trajectory.kind == "joint_sine":
        return "a joint_sine trajectory feeds the law without the impedance"
    if model_backend != "fast":
        return f"model_backend '{model_backend}' (the fused path compiles the fast model)"
    if F_d_input:
        return "the impedance knows the disturbance (disturbance.known_to_impedance)"
    return ""


def _tracking_blocks(station: Station, model: DualArmModel, law: Law, law_config: object,
                     period: float, trajectory: TrajectoryConfig,
                     impedance: ImpedanceConfig) -> dict:
    """The tracking controller's blocks (not yet in a diagram): ``law`` (the law's block,
    built from ``law_config``), and for an object trajectory ``trajectory`` and
    ``impedance``; ``offset`` is their ticks' offset."""
    config = station.config
    # Drake steps the discrete plant before the controllers' updates at the same time, so a
    # controller tick at t sees the plant state of t + time_step (tests/test_timing.py):
    # the targets it tracks are those of that time, and its torque has no delay.
    lookahead = config.plant_config.time_step
    # Ticks at k P + (P - h) see the state of (k + 1) P, which is when the loggers (period P,
    # offset 0) sample: every logged state is paired with the values computed from it, for
    # any control period P that is a multiple of the plant step h.
    offset = period - lookahead
    q_start = np.concatenate([config.q_start_a, config.q_start_b])
    ev0 = model.evaluate(q_start, np.zeros(len(q_start)))
    effort = np.tile(arm_description(config).effort_limits_array, 2)
    # What a law with a squeeze loop and an object-level impedance of its own reads: the
    # scenario's desired internal wrench and the object load the controller's model carries.
    object_mass = float(sum(body.default_mass() for body in model.payloads))
    gravity = np.asarray(model.plant.gravity_field().gravity_vector(), float)
    blocks = {"offset": offset, "law": law.make_block(BlockInputs(
        law_config, ev0.M, ev0.G, q_start, period, offset, effort,
        F_eId=np.asarray(impedance.F_eId, float), object_mass=object_mass, gravity=gravity))}
    if trajectory.kind == "joint_sine":
        blocks["trajectory"] = JointSineTrajectory(trajectory, q_start, lookahead)
        return blocks
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    X_WT = [plant.EvalBodyPoseInWorld(ctx, station.tools[a]) for a in ARMS]
    blocks["trajectory"] = ObjectTrajectory(trajectory, station.X_WO_start, X_WT, lookahead)
    blocks["impedance"] = ObjectImpedance(impedance, q_start, period, law.uses_impedance,
                                          offset)
    return blocks


def _add_tracking(builder: DiagramBuilder, station: Station, model: DualArmModel,
                  law: Law, config: object, period: float, trajectory: TrajectoryConfig,
                  impedance: ImpedanceConfig, evaluator: ModelEvaluator,
                  sensing: WristSensing | None, F_d_input: bool, result: Controller):
    """Trajectory -> impedance -> the law's block, for a tracking law; fills ``result``'s
    object motion and F_eId. Returns the law's block."""
    blocks = _tracking_blocks(station, model, law, config, period, trajectory, impedance)
    smc = builder.AddNamedSystem("law", blocks["law"])
    builder.Connect(evaluator.model_port, smc.model)
    if smc.HasInputPort("bundle"):  # a law that reads the wrist sensing itself
        if sensing is None:
            raise ValueError(f"make_controller: {law.name} needs the wrist sensing (the cube)")
        builder.Connect(sensing.bundle, smc.GetInputPort("bundle"))
    if trajectory.kind == "joint_sine":
        if F_d_input:
            raise ValueError("make_controller: a joint_sine trajectory has no impedance to "
                             "take F_d")
        if smc.HasInputPort("ee_targets"):
            raise ValueError(f"make_controller: {law.name} tracks the tools' targets: a "
                             "joint_sine trajectory has none")
        refs = builder.AddNamedSystem("trajectory", blocks["trajectory"])
        builder.Connect(refs.refs, smc.refs)
        return smc
    traj = builder.AddNamedSystem("trajectory", blocks["trajectory"])
    imp = builder.AddNamedSystem("impedance", blocks["impedance"])
    builder.Connect(traj.ee_targets, imp.ee_targets)
    if smc.HasInputPort("ee_targets"):  # a law with an object-level impedance of its own
        builder.Connect(traj.ee_targets, smc.GetInputPort("ee_targets"))
    builder.Connect(evaluator.model_port, imp.model)
    if sensing is not None:
        # F_eI reaches the impedance through Drake's C++ Demultiplexer of the sensing bundle
        # [F_A, F_B | F_eI | p_obj_est] (the same numbers as sensing's F_eI port, which is a
        # Python slice of the bundle: one Python callback a tick fewer).
        F_eI = SENSING.slice("F_eI")
        split = builder.AddNamedSystem("F_eI", Demultiplexer(
            [F_eI.start, F_eI.stop - F_eI.start, SENSING.size - F_eI.stop]))
        builder.Connect(sensing.bundle, split.get_input_port())
        builder.Connect(split.get_output_port(1), imp.F_eI)
    else:
        zero = builder.AddNamedSystem("no_force", ConstantVector(np.zeros(N_WRENCH)))
        builder.Connect(zero.y, imp.F_eI)
    builder.Connect(imp.refs, smc.refs)
    if F_d_input:
        builder.ExportInput(imp.F_d, "F_d")  # the impedance knows f_d (eq. 21)
    else:
        # The impedance has no model of the disturbance: F_d = 0 (docs/DESIGN.md §5).
        zero = builder.AddNamedSystem("F_d", ConstantVector(np.zeros(N_WRENCH)))
        builder.Connect(zero.y, imp.F_d)
    result.object_motion = traj.object_motion
    result.trajectory_params = traj.params
    # The desired internal wrench is a parameter of the impedance (its F_eId port depends on
    # nothing), so it is not logged every tick.
    result.F_eId = imp.F_eId
    return smc
