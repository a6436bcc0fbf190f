"""What the closed loop cannot go below, and the rejected weld chain, measured in
pairs against the station's plant alone (``dualarm bench``'s reference).

    python scripts/bench_floor.py [--duration 1.0] [--repeats 6]

Each repeat runs, in turn:

- ``plant``: the station's plant (two weld constraints) with zero torque, as ``bench``;
- ``chain``: the cube instead a child of arm A's tool by a weld joint, held at arm B's tool
  by one weld constraint (14 velocities and 6 constraint rows instead of 20 and 12). Rejected
  as the station's grasp: it changes the squeeze loop's discrete response (docs/performance.md);
- ``one_callback``: the plant with the least a Python controller needs, one periodic update
  that reads the plant state and writes the torque (zero): ``bench.floor_s``;
- ``one_callback_wrist``: the same callback also reading the two wrist reactions from the
  plant's reaction-force port (pydrake converts all 19 joints' forces to Python objects):
  the floor ``dualarm bench`` measures beside the circle.

It prints each one's min / median / max ratio to ``plant`` and its microseconds per tick.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.multibody.tree import SpatialInertia, UnitInertia, WeldJoint
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dualarm_drake.app.bench import floor_s
from dualarm_drake.robot.arms import (
    add_iiwa_arms,
    arm_q_start,
    flange_poses_at_start,
    object_pose_at_start,
)
from dualarm_drake.robot.iiwa import ARMS, TOOL_BODY
from dualarm_drake.scenario.schema import StationConfig
from dualarm_drake.station.station import add_station


def chain_plant(builder: DiagramBuilder, config: StationConfig):
    """The station's arms and cube with the cube welded to arm A's tool by a joint and to
    arm B's by one constraint."""
    plant, _ = AddMultibodyPlant(config.plant_config, builder)
    plant.mutable_gravity_field().set_gravity_vector(np.asarray(config.gravity, float))
    arms = add_iiwa_arms(plant, config)
    tools = {a: plant.GetBodyByName(TOOL_BODY, arms[a]) for a in ARMS}
    X_WO, X_WF = object_pose_at_start(config), flange_poses_at_start(config)
    side = config.object_side
    cube = plant.AddRigidBody("cube", plant.AddModelInstance("object"), SpatialInertia(
        config.object_mass, np.zeros(3), UnitInertia.SolidBox(side, side, side)))
    plant.AddJoint(WeldJoint("cube_weld", tools[ARMS[0]].body_frame(), cube.body_frame(),
                             X_WF[ARMS[0]].inverse() @ X_WO))
    plant.AddWeldConstraint(tools[ARMS[1]], RigidTransform(), cube,
                            X_WO.inverse() @ X_WF[ARMS[1]])
    plant.Finalize()
    q0 = arm_q_start(config)
    for arm in ARMS:
        plant.SetDefaultPositions(arms[arm], q0[arm])
    return plant, arms


def run(kind: str, duration: float) -> float:
    """Wall seconds of ``duration`` simulated seconds of ``kind`` (AdvanceTo only)."""
    if kind.startswith("one_callback"):
        return floor_s(duration, wrist=kind == "one_callback_wrist")
    config = StationConfig()
    builder = DiagramBuilder()
    if kind == "chain":
        plant, _ = chain_plant(builder, config)
    else:
        plant = add_station(builder, config).plant
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(14)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


KINDS = ("plant", "chain", "one_callback", "one_callback_wrist")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds")
    parser.add_argument("--repeats", type=int, default=6)
    args = parser.parse_args()
    times: dict[str, list[float]] = {k: [] for k in KINDS}
    for _ in range(args.repeats):
        for kind in KINDS:
            times[kind].append(run(kind, args.duration))
    ticks = args.duration / StationConfig().plant_config.time_step
    for kind in KINDS:
        ratio = [a / p for a, p in zip(times[kind], times["plant"], strict=True)]
        print(f"{kind:20s} / plant: {min(ratio):.2f} {statistics.median(ratio):.2f} "
              f"{max(ratio):.2f}   {statistics.median(times[kind]) / ticks * 1e6:.0f} us/tick")


if __name__ == "__main__":
    main()
