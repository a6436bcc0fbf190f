"""Station structure, mass matrix, and the gravity-compensation hold."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import WeldJoint
from pydrake.systems.analysis import Simulator

from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.scenario.schema import Scenario
from dualarm_drake.simulation.diagram import make_diagram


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
