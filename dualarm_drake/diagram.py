"""The whole diagram for a scenario (DESIGN.md section 3)."""

from __future__ import annotations

import dataclasses as dc

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

from dualarm_drake.dynamics import DualArmModel
from dualarm_drake.scenario import Scenario
from dualarm_drake.station import Station, add_station
from dualarm_drake.systems.model import GravityCompensation, ModelEvaluator, ObjectState
from dualarm_drake.systems.sensing import WristSensing

TOOL_MASS = 0.01  # kg, the generated model's tool body (scripts/generate_iiwa14_model.py)


@dc.dataclass
class DualArmDiagram:
    """The built diagram with handles to its parts and loggers (by log array name)."""

    diagram: Diagram
    station: Station
    loggers: dict[str, VectorLogSink]


def make_diagram(scenario: Scenario) -> DualArmDiagram:
    """Build the station, the shared model evaluation, sensing and the controller."""
    builder = DiagramBuilder()
    station = add_station(builder, scenario.station)
    plant = station.plant
    model = DualArmModel(scenario.station, scenario.model_error)
    evaluator = builder.AddNamedSystem("model", ModelEvaluator(station, model))
    builder.Connect(plant.get_state_output_port(), evaluator.plant_state)
    period = scenario.station.time_step
    loggers: dict[str, VectorLogSink] = {}

    def log(name: str, port) -> None:
        loggers[name] = LogVectorOutput(port, builder, period)
        loggers[name].set_name(f"log_{name}")

    log("q", evaluator.q_port)
    log("v", evaluator.v_port)
    if station.object_body is not None:
        obj = builder.AddNamedSystem("object_state", ObjectState(station))
        builder.Connect(plant.get_state_output_port(), obj.plant_state)
        log("p_obj", obj.p_obj)
        sensing = builder.AddNamedSystem("sensing", WristSensing(station, TOOL_MASS))
        builder.Connect(plant.get_reaction_forces_output_port(), sensing.reaction_forces)
        builder.Connect(evaluator.model_port, sensing.model)
        for name in ("F_A", "F_B", "F_eI"):
            log(name, getattr(sensing, name))
    controller = builder.AddNamedSystem("controller", GravityCompensation())
    builder.Connect(evaluator.model_port, controller.model)
    builder.Connect(controller.torque, plant.get_actuation_input_port())
    log("tau", controller.torque)
    builder.ExportOutput(plant.get_state_output_port(), "plant.state")
    diagram = builder.Build()
    diagram.set_name("dualarm_" + scenario.controller)
    return DualArmDiagram(diagram=diagram, station=station, loggers=loggers)
