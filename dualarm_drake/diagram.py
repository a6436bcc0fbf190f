"""The whole diagram for a scenario (DESIGN.md section 3)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, VectorLogSink

from dualarm_drake.dynamics import DualArmModel
from dualarm_drake.scenario import Scenario
from dualarm_drake.station import ARMS, Station, add_station
from dualarm_drake.systems.disturbance import EndEffectorDisturbance
from dualarm_drake.systems.impedance import ObjectImpedance
from dualarm_drake.systems.model import GravityCompensation, ModelEvaluator, ObjectState
from dualarm_drake.systems.sensing import WristSensing
from dualarm_drake.systems.sliding_mode import SlidingModeController
from dualarm_drake.systems.trajectory import JointSineTrajectory, ObjectTrajectory

TOOL_MASS = 0.01  # kg, the generated model's tool body (scripts/generate_iiwa14_model.py)
CONTROLLERS = ("msmic_tanh", "smic_sgn", "ifc", "gravity_compensation")


@dc.dataclass
class DualArmDiagram:
    """The built diagram with handles to its parts and loggers (by log array name)."""

    diagram: Diagram
    station: Station
    model: DualArmModel
    loggers: dict[str, VectorLogSink]


def make_diagram(scenario: Scenario) -> DualArmDiagram:
    """Build station, shared model evaluation, sensing, trajectory, impedance, torque law."""
    if scenario.controller not in CONTROLLERS:
        raise ValueError(
            f"controller: unknown controller '{scenario.controller}' (known: {CONTROLLERS})"
        )
    builder = DiagramBuilder()
    station = add_station(builder, scenario.station)
    plant = station.plant
    model = DualArmModel(scenario.station, scenario.model_error)
    evaluator = builder.AddNamedSystem("model", ModelEvaluator(station, model))
    builder.Connect(plant.get_state_output_port(), evaluator.plant_state)
    period = scenario.control_period
    loggers: dict[str, VectorLogSink] = {}

    def log(name: str, port) -> None:
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"log_{name}")

    log("q", evaluator.q_port)
    log("v", evaluator.v_port)
    sensing = None
    if station.object_body is not None:
        obj = builder.AddNamedSystem("object_state", ObjectState(station))
        builder.Connect(plant.get_state_output_port(), obj.plant_state)
        log("p_obj", obj.p_obj)
        sensing = builder.AddNamedSystem("sensing", WristSensing(station, TOOL_MASS))
        builder.Connect(plant.get_reaction_forces_output_port(), sensing.reaction_forces)
        builder.Connect(evaluator.model_port, sensing.model)
        for name in ("F_A", "F_B", "F_eI"):
            log(name, getattr(sensing, name))

    if scenario.controller == "gravity_compensation":
        controller = builder.AddNamedSystem("controller", GravityCompensation())
        builder.Connect(evaluator.model_port, controller.model)
    else:
        controller = _add_tracking_controller(builder, scenario, station, model, evaluator,
                                              sensing, log)
    builder.Connect(controller.torque, plant.get_actuation_input_port())
    log("tau", controller.torque)
    if scenario.disturbance.enabled:
        cfg = scenario.disturbance
        if cfg.arm not in ARMS:
            raise ValueError(f"disturbance.arm: '{cfg.arm}' is not one of {ARMS}")
        dist = builder.AddNamedSystem(
            "disturbance", EndEffectorDisturbance(cfg, station.tools[cfg.arm])
        )
        builder.Connect(dist.spatial_force, plant.get_applied_spatial_force_input_port())
        log("f_d", dist.f_d)
    builder.ExportOutput(plant.get_state_output_port(), "plant.state")
    diagram = builder.Build()
    diagram.set_name("dualarm_" + scenario.controller)
    return DualArmDiagram(diagram=diagram, station=station, model=model, loggers=loggers)


def _add_tracking_controller(builder, scenario, station, model, evaluator, sensing, log):
    """Trajectory -> impedance -> sliding-mode law, for msmic_tanh, smic_sgn and ifc.

    A ``joint_sine`` trajectory feeds joint references straight to the law (no impedance).
    """
    period = scenario.control_period
    plant = station.plant
    q_start = np.concatenate([scenario.station.q_start_a, scenario.station.q_start_b])
    law = "msmic_tanh" if scenario.controller == "ifc" else scenario.controller
    ev0 = model.evaluate(q_start, np.zeros(14))
    smc = builder.AddNamedSystem(
        "sliding_mode",
        SlidingModeController(scenario.sliding_mode, law, ev0.M, period, tau_start=ev0.G),
    )
    builder.Connect(evaluator.model_port, smc.model)
    log("s", smc.s)
    log("tau_law", smc.tau_law)
    if scenario.trajectory.kind == "joint_sine":
        refs = builder.AddNamedSystem(
            "trajectory", JointSineTrajectory(scenario.trajectory, q_start)
        )
        for name in ("q_d", "v_d", "a_d", "tau_ff"):
            builder.Connect(getattr(refs, name), getattr(smc, name))
        log("q_d", refs.q_d)
        log("v_d", refs.v_d)
        return smc
    ctx = plant.CreateDefaultContext()
    X_WT = [plant.EvalBodyPoseInWorld(ctx, station.tools[a]) for a in ARMS]
    traj = builder.AddNamedSystem(
        "trajectory", ObjectTrajectory(scenario.trajectory, station.X_WO_start, X_WT)
    )
    use_impedance = scenario.controller != "ifc"
    impedance = builder.AddNamedSystem(
        "impedance",
        ObjectImpedance(scenario.impedance, scenario.sliding_mode, q_start, period, use_impedance),
    )
    for name in ("ee_pose_d", "ee_twist_d", "ee_accel_d"):
        builder.Connect(getattr(traj, name), getattr(impedance, name))
    builder.Connect(evaluator.model_port, impedance.model)
    if sensing is not None:
        builder.Connect(sensing.F_eI, impedance.F_eI)
    else:
        zero = builder.AddNamedSystem("no_force", ConstantVectorSource(np.zeros(12)))
        builder.Connect(zero.get_output_port(), impedance.F_eI)
    f_d = builder.AddNamedSystem("F_d", ConstantVectorSource(np.zeros(12)))
    builder.Connect(f_d.get_output_port(), impedance.F_d)
    for name in ("q_d", "v_d", "a_d", "tau_ff"):
        builder.Connect(getattr(impedance, name), getattr(smc, name))
    log("q_d", impedance.q_d)
    log("v_d", impedance.v_d)
    log("p_obj_d", traj.p_obj_d)
    log("F_eId", impedance.F_eId_port)
    return smc
