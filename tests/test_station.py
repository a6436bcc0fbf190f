"""Station structure, the station and top-level Diagrams' ports, mass matrix, and the
gravity-compensation hold."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import WeldJoint
from pydrake.systems.analysis import Simulator

from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.scenario.schema import (
    DisturbanceConfig,
    Scenario,
    SensorNoiseConfig,
    StationConfig,
)
from dualarm_drake.simulation.diagram import make_diagram
from dualarm_drake.station.station import make_station


def test_station_structure(station):
    plant = station.plant
    assert plant.num_actuators() == 14
    assert plant.num_constraints() == 2
    assert len(station.weld_ids) == 2
    sensors = [plant.get_joint(plant.GetJointByName("iiwa_ft_sensor", station.arms[a]).index())
               for a in ARMS]
    assert all(isinstance(j, WeldJoint) for j in sensors)
    assert all(j.child_body().name() == "iiwa_tool" for j in sensors)
    cube = station.object_body
    assert cube.is_floating_base_body()
    assert abs(cube.default_mass() - 3.375) < 1e-12
    assert plant.num_positions() == 14 + 7 and plant.num_velocities() == 14 + 6
    assert plant.time_step() == 1e-3


def test_mass_matrix_spd(station, rng):
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    for _ in range(10):
        q = plant.GetPositions(ctx)
        q[station.q_index] = rng.uniform(-2.0, 2.0, 14)
        plant.SetPositions(ctx, q)
        M = plant.CalcMassMatrix(ctx)
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 0


def test_gravity_compensation_hold():
    scenario = Scenario(duration=1.0)
    built = make_diagram(scenario)
    sim = Simulator(built.diagram)
    sim.AdvanceTo(1.0)
    logs = built.read_logs(sim.get_context())
    p = logs["p_obj"]
    assert np.linalg.norm(p - p[0], axis=1).max() < 1e-3
    weight = scenario.station.object_mass * 9.8
    for name in ("F_A", "F_B"):
        fz = logs[name][-1, 2]
        assert abs(fz - weight / 2) < 0.02 * weight / 2, (name, fz)
    total = logs["F_A"][-1, :3] + logs["F_B"][-1, :3]
    np.testing.assert_allclose(total, [0, 0, weight], atol=0.01 * weight)


def _port_names(system, kind: str) -> set[str]:
    n = system.num_input_ports() if kind == "in" else system.num_output_ports()
    get = system.get_input_port if kind == "in" else system.get_output_port
    return {get(i).get_name() for i in range(n)}


def test_station_diagram_exports_named_ports():
    """make_station: one input, the named outputs; the optional ones only when asked for."""
    plain = make_station(StationConfig())
    assert _port_names(plain.diagram, "in") == {"actuation"}
    common = {"state", "wrist_wrench", "reaction_forces", "net_actuation", "contact_results",
              "body_poses", "query_object"}
    assert _port_names(plain.diagram, "out") == common | {"object_pose"}
    assert plain.diagram.get_name() == "station"
    full = make_station(
        StationConfig(), control_period=1e-3, control_delay_ticks=2,
        disturbance=DisturbanceConfig(enabled=True, arm="iiwa_b"),
        sensor_noise=SensorNoiseConfig(stddev=[0.1] * 12, bias=[0.0] * 12))
    assert _port_names(full.diagram, "out") == common | {"object_pose", "wrist_wrench_true",
                                                         "f_d", "F_d"}
    for name in ("control_delay", "disturbance", "sensor_noise", "wrist_wrench"):
        assert full.diagram.HasSubsystemNamed(name), name
    bare = make_station(StationConfig(with_object=False))
    assert _port_names(bare.diagram, "out") == common
    sizes = {name: full.diagram.GetOutputPort(name).size()
             for name in ("state", "wrist_wrench", "wrist_wrench_true", "f_d", "F_d",
                          "net_actuation")}
    assert sizes == {"state": 41, "wrist_wrench": 12, "wrist_wrench_true": 12, "f_d": 3,
                     "F_d": 12, "net_actuation": 14}


def test_station_wrist_wrench_is_the_sensor_joints_reaction(rng):
    """The station's ``wrist_wrench`` is, bit for bit, the two sensor joints' reaction forces
    as the plant gives them ([n; f], tool frame, arm A then B); with a sensor error,
    ``wrist_wrench_true`` is and ``wrist_wrench`` adds the error ([f; n] per arm) to it;
    ``object_pose`` is the cube's 7 floating positions."""
    noise = SensorNoiseConfig(stddev=[0.0] * 12, bias=list(np.arange(1.0, 13.0)))
    for sensor_noise in (None, noise):
        station = make_station(StationConfig(), control_period=1e-3, sensor_noise=sensor_noise)
        plant, diagram = station.plant, station.diagram
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        pc = plant.GetMyMutableContextFromRoot(context)
        diagram.GetInputPort("actuation").FixValue(context, rng.uniform(-5.0, 5.0, 14))
        simulator.AdvanceTo(0.01)  # the arms sag and strain the welds
        forces = plant.get_reaction_forces_output_port().Eval(pc)
        expected = np.concatenate([forces[station.sensor_joint_index[a]].get_coeffs()
                                   for a in ARMS])
        assert np.linalg.norm(expected) > 1.0
        read = diagram.GetOutputPort("wrist_wrench").Eval(context)
        if sensor_noise is None:
            assert np.array_equal(read, expected)
        else:
            assert np.array_equal(diagram.GetOutputPort("wrist_wrench_true").Eval(context),
                                  expected)
            bias = np.arange(1.0, 13.0).reshape(2, 2, 3)[:, ::-1].ravel()
            assert np.array_equal(read, expected + bias)
        start = station.object_body.floating_positions_start()
        assert np.array_equal(diagram.GetOutputPort("object_pose").Eval(context),
                              plant.GetPositions(pc)[start:start + 7])


def test_top_level_diagram_is_station_controller_loggers():
    """make_diagram's direct children: the station, the controller and the loggers; with a
    noisy sensor also ``sensing_true`` (the wrist sensing of the error-free readings, for
    F_eI_true), which belongs to neither (the controller never sees the truth). Where the
    fused tick logs the plant state and its own fields itself (``fused.TickLog``), only the
    other streams have a logger, and without them there is no loggers Diagram."""
    from dualarm_drake.model.feasibility import load_scenario
    from tests.conftest import ROOT

    circle = ROOT / "diagrams/circle_transport.yaml"
    tick_logged = {"plant_state", "controller"}
    for text, extra, sinks in (
            ("{}", set(), set()),
            ("{sensor_noise: {bias: [0.1,0,0,0,0,0,0,0,0,0,0,0]}}", {"sensing_true", "loggers"},
             {"sensing_true"}),
            ("{disturbance: {enabled: true, known_to_impedance: true}}", {"loggers"},
             {"plant_state", "sensing", "held", "tau", "f_d"})):
        built = make_diagram(load_scenario(circle, "msmic_tanh", text))
        names = {s.get_name() for s in built.diagram.GetSystems()}
        assert names == {"station", "controller"} | extra, text
        assert built.station.diagram.get_name() == "station"
        fused = built.controller.tick_system
        if fused is not None:
            assert fused.tick_log is not None and tick_logged <= set(built.loggers), text
        if sinks:
            assert {s.get_name() for s in built.logger_diagram.GetSystems()} == {
                f"log_{name}" for name in sinks}, text
        else:
            assert built.logger_diagram is None, text
    ctrl = built.controller.diagram
    assert _port_names(ctrl, "in") == {"state", "wrist_wrench", "F_d"}
    assert _port_names(ctrl, "out") == {"torque", "model", "bundle", "held"}
    for name in ("model", "sensing", "trajectory", "impedance", "law", "F_eI"):
        assert ctrl.HasSubsystemNamed(name), name
