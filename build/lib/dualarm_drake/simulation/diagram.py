"""The whole diagram for a scenario (docs/DESIGN.md §1)."""

from __future__ import annotations

import dataclasses as dc
import typing

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    DiscreteTimeDelay,
    LogVectorOutput,
    VectorLogSink,
)

from dualarm_drake.analysis import slip
from dualarm_drake.base.systems import ConstantVector
from dualarm_drake.control import kernels
from dualarm_drake.control.impedance import ObjectImpedance
from dualarm_drake.control.model import GravityCompensation, ModelEvaluator
from dualarm_drake.control.sensing import WristSensing
from dualarm_drake.control.sliding_mode import SlidingModeController
from dualarm_drake.control.trajectory import JointSineTrajectory, ObjectTrajectory
from dualarm_drake.model import friction
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.robot.kinematics import rotation_log_batch
from dualarm_drake.scenario.schema import CONTROLLERS, Scenario
from dualarm_drake.scenario.stochastic import noise_active, resolve
from dualarm_drake.station import pads
from dualarm_drake.station.disturbance import EndEffectorDisturbance
from dualarm_drake.station.noise import add_sensor_noise
from dualarm_drake.station.station import Station, add_station


@dc.dataclass
class DualArmDiagram:
    """The built diagram with handles to its parts and loggers.

    ``loggers`` are Drake VectorLogSinks by stream name; ``columns`` says which log array
    (``log.npz`` name) is which columns of which stream, so a few C++-served streams (the
    plant state, held controller state) carry most arrays without per-tick Python.
    """

    diagram: Diagram
    station: Station
    model: DualArmModel
    loggers: dict[str, VectorLogSink]
    columns: dict[str, tuple[str, np.ndarray]]
    object_motion: typing.Callable | None = None
    """t -> desired object (p, v, a): ``p_obj_d`` is computed from it, not logged."""
    scenario: Scenario | None = None
    """The resolved scenario it was built from (every distribution drawn)."""
    constants: dict[str, np.ndarray] = dc.field(default_factory=dict)
    """Log arrays that are constant (``F_eId``): one row, repeated for every sample by
    ``read_logs`` instead of a logger writing the same values every tick."""

    def prepare_context(self, root_context) -> None:
        """Seeded random state and offset start (uncertainty.py); no-op without them."""
        from dualarm_drake.station.initial import set_initial_offset
        from dualarm_drake.station.noise import set_random_state

        if self.scenario is not None:
            set_random_state(self.diagram, self.scenario, root_context)
            set_initial_offset(self.station, self.scenario, root_context)

    def read_logs(self, context) -> dict[str, np.ndarray]:
        """Every log array, N x k (``t`` is N), from the loggers in ``context``."""
        data = {name: logger.FindLog(context) for name, logger in self.loggers.items()}
        first = next(iter(data.values()))
        arrays = {"t": np.array(first.sample_times())}
        for name, (stream, cols) in self.columns.items():
            arrays[name] = np.array(data[stream].data()[cols].T)
        for name, row in self.constants.items():
            arrays[name] = np.tile(row, (len(arrays["t"]), 1))
        if self.station.pads is not None and "quat_obj" in arrays:
            x_obj = np.hstack([arrays["quat_obj"], arrays["p_obj"]])
            arrays.update(slip.slip_arrays(self.station, arrays["q"], x_obj))
        if "quat_obj" in arrays:
            arrays["rot_err"] = orientation_error(arrays["quat_obj"],
                                                  self.station.X_WO_start.rotation().matrix())
        if self.object_motion is not None:
            arrays["p_obj_d"] = np.array([self.object_motion(t)[0] for t in arrays["t"]])
        return arrays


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


def diagram_input_connected(builder: DiagramBuilder, port) -> bool:
    """Whether ``port`` (an input port of a system in ``builder``) is connected yet."""
    return builder.IsConnectedOrExported(port)


def make_diagram(scenario: Scenario) -> DualArmDiagram:
    """Build station, shared model evaluation, sensing, trajectory, impedance, torque law.

    Distributions in ``scenario`` are drawn first (``uncertainty.resolve``)."""
    scenario = resolve(scenario)
    if scenario.controller not in CONTROLLERS:
        raise ValueError(
            f"controller: unknown controller '{scenario.controller}' (known: {CONTROLLERS})"
        )
    kernels.warm_up()  # compile or load the per-tick kernels before any tick runs
    builder = DiagramBuilder()
    station = add_station(builder, scenario.station, friction.desired_squeeze(scenario))
    plant = station.plant
    model = DualArmModel(scenario.station, scenario.model_error)
    evaluator = builder.AddNamedSystem(
        "model", ModelEvaluator(station, model, split=scenario.controller == "gravity_compensation",
                                backend=scenario.model_backend)
    )
    builder.Connect(plant.get_state_output_port(), evaluator.plant_state)
    period = scenario.control_period
    loggers: dict[str, VectorLogSink] = {}
    columns: dict[str, tuple[str, np.ndarray]] = {}

    def log(name: str, port, split: dict[str, np.ndarray] | None = None) -> None:
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"log_{name}")
        for array, cols in (split or {name: np.arange(port.size())}).items():
            columns[array] = (name, np.asarray(cols))

    nq = plant.num_positions()
    state_split = {"q": station.q_index, "v": nq + station.v_index}
    if station.object_body is not None:
        start = station.object_body.floating_positions_start()
        state_split["quat_obj"] = np.arange(start, start + 4)  # also gives rot_err below
        state_split["p_obj"] = np.arange(start + 4, start + 7)
    log("plant_state", plant.get_state_output_port(), state_split)
    sensing = None
    if station.object_body is not None:
        noisy = noise_active(scenario)
        sensing = builder.AddNamedSystem("sensing", WristSensing(station, noise_input=noisy))
        if noisy:
            add_sensor_noise(builder, scenario, sensing)
            # The squeeze the welds really carry (what the controller would read from a
            # perfect sensor), logged as F_eI_true so the metrics judge the force, not noise.
            truth = builder.AddNamedSystem("sensing_true", WristSensing(station))
            builder.Connect(plant.get_reaction_forces_output_port(), truth.reaction_forces)
            builder.Connect(evaluator.model_port, truth.model)
            log("sensing_true", truth.F_eI, {"F_eI_true": np.arange(12)})
        builder.Connect(plant.get_reaction_forces_output_port(), sensing.reaction_forces)
        builder.Connect(evaluator.model_port, sensing.model)
        log("sensing", sensing.bundle, {"F_A": np.arange(0, 6), "F_B": np.arange(6, 12),
                                        "F_eI": np.arange(12, 24)})

    if station.pads is not None:
        pad_sensing = builder.AddNamedSystem(
            "pad_contact", pads.PadContactSensing(station.pads, ARMS))
        builder.Connect(plant.get_contact_results_output_port(), pad_sensing.contact_results)
        log("pad_contact", pad_sensing.pad_contact, {"pad_force": np.r_[0:3, 6:9],
                                              "pad_normal": np.r_[3:6, 9:12]})

    object_motion = None
    impedance_F_d = None
    if scenario.controller == "gravity_compensation":
        controller = builder.AddNamedSystem("controller", GravityCompensation())
        builder.Connect(evaluator.model_port, controller.model)
    else:
        controller, object_motion, impedance_F_d = _add_tracking_controller(
            builder, scenario, station, model, evaluator, sensing, log
        )
    torque = controller.torque
    if scenario.control_delay_ticks > 0:
        # The law's torque reaches the plant whole control periods late (tau is logged as
        # the law computed it, tau_applied as the plant applies it: its net actuation).
        # The delay samples at multiples of the period. With P > h the law updates h
        # before that (its offset P - h), so the sample is fresh and n buffered samples
        # delay by n ticks; with P = h both update together, the sample is the previous
        # tick's torque, already one tick late, so n - 1 more (measured in
        # tests/test_uncertainty.py).
        ticks = int(scenario.control_delay_ticks)
        fresh = abs(period - scenario.station.plant_config.time_step) > 1e-12 * period
        delay = builder.AddNamedSystem("control_delay", DiscreteTimeDelay(
            period, ticks if fresh else ticks - 1, plant.num_actuated_dofs()))
        builder.Connect(torque, delay.get_input_port())
        torque = delay.get_output_port()
        log("tau_applied", plant.get_net_actuation_output_port())
    builder.Connect(torque, plant.get_actuation_input_port())
    log("tau", controller.torque)
    if scenario.disturbance.enabled:
        cfg = scenario.disturbance
        if cfg.arm not in ARMS:
            raise ValueError(f"disturbance.arm: '{cfg.arm}' is not one of {ARMS}")
        dist = builder.AddNamedSystem(
            "disturbance",
            EndEffectorDisturbance(cfg, station.tools[cfg.arm], ARMS.index(cfg.arm)),
        )
        builder.Connect(dist.spatial_force, plant.get_applied_spatial_force_input_port())
        log("f_d", dist.f_d)
        if cfg.known_to_impedance and impedance_F_d is not None:
            builder.Connect(dist.F_d, impedance_F_d)  # the impedance knows f_d (eq. 21)
    if impedance_F_d is not None and not diagram_input_connected(builder, impedance_F_d):
        # The impedance has no model of the disturbance: F_d = 0 (docs/DESIGN.md §5).
        zero = builder.AddNamedSystem("F_d", ConstantVector(np.zeros(12)))
        builder.Connect(zero.y, impedance_F_d)
    builder.ExportOutput(plant.get_state_output_port(), "plant.state")
    diagram = builder.Build()
    diagram.set_name("dualarm_" + scenario.controller)
    constants = {}
    if diagram.HasSubsystemNamed("impedance"):
        # The desired internal wrench is a parameter of the impedance (its F_eId port
        # depends on nothing), so it is not logged every tick.
        constants["F_eId"] = diagram.GetSubsystemByName("impedance").F_eId
    return DualArmDiagram(diagram=diagram, station=station, model=model, loggers=loggers,
                          columns=columns, object_motion=object_motion, scenario=scenario,
                          constants=constants)


def _add_tracking_controller(builder, scenario, station, model, evaluator, sensing, log):
    """Trajectory -> impedance -> sliding-mode law, for msmic_tanh, smic_sgn and ifc.

    A ``joint_sine`` trajectory feeds joint references straight to the law (no impedance).
    """
    period = scenario.control_period
    # Drake steps the discrete plant before the controllers' updates at the same time, so a
    # controller tick at t sees the plant state of t + time_step (tests/test_timing.py):
    # the targets it tracks are those of that time, and its torque has no delay.
    lookahead = scenario.station.plant_config.time_step
    # Ticks at k P + (P - h) see the state of (k + 1) P, which is when the loggers (period P,
    # offset 0) sample: every logged state is paired with the values computed from it, for
    # any control period P that is a multiple of the plant step h.
    offset = period - lookahead
    plant = station.plant
    q_start = np.concatenate([scenario.station.q_start_a, scenario.station.q_start_b])
    law = "msmic_tanh" if scenario.controller == "ifc" else scenario.controller
    ev0 = model.evaluate(q_start, np.zeros(14))
    smc = builder.AddNamedSystem(
        "sliding_mode",
        SlidingModeController(scenario.sliding_mode, law, ev0.M, period, tau_start=ev0.G,
                              q_start=q_start, offset=offset),
    )
    builder.Connect(evaluator.model_port, smc.model)
    # s, tau_law and the references the law used (so no second evaluation of them), from
    # one state port that Drake serves without Python.
    log("held", smc.held, {name: np.arange(14 * k, 14 * k + 14)
                           for k, name in enumerate(("s", "tau_law", "q_d", "v_d"))})
    if scenario.trajectory.kind == "joint_sine":
        refs = builder.AddNamedSystem(
            "trajectory", JointSineTrajectory(scenario.trajectory, q_start, lookahead)
        )
        builder.Connect(refs.refs, smc.refs)
        return smc, None, None
    ctx = plant.CreateDefaultContext()
    X_WT = [plant.EvalBodyPoseInWorld(ctx, station.tools[a]) for a in ARMS]
    traj = builder.AddNamedSystem(
        "trajectory",
        ObjectTrajectory(scenario.trajectory, station.X_WO_start, X_WT, lookahead),
    )
    use_impedance = scenario.controller != "ifc"
    impedance = builder.AddNamedSystem(
        "impedance",
        ObjectImpedance(scenario.impedance, scenario.sliding_mode, q_start, period, use_impedance,
                        offset),
    )
    builder.Connect(traj.ee_targets, impedance.ee_targets)
    builder.Connect(evaluator.model_port, impedance.model)
    if sensing is not None:
        # F_eI reaches the impedance through Drake's C++ Demultiplexer of the sensing bundle
        # [F_A, F_B | F_eI | p_obj_est] (the same numbers as sensing's F_eI port, which is a
        # Python slice of the bundle: one Python callback a tick fewer).
        split = builder.AddNamedSystem("F_eI", Demultiplexer([12, 12, 3]))
        builder.Connect(sensing.bundle, split.get_input_port())
        builder.Connect(split.get_output_port(1), impedance.F_eI)
    else:
        zero = builder.AddNamedSystem("no_force", ConstantVector(np.zeros(12)))
        builder.Connect(zero.y, impedance.F_eI)
    builder.Connect(impedance.refs, smc.refs)
    # F_d is connected by make_diagram: to the disturbance when the impedance knows it.
    return smc, traj.object_motion, impedance.F_d
