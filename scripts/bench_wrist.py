"""The wrist readout's candidates, each in the loop: microseconds a tick over a callback that
reads only the plant state (``bench.floor_s``'s plant and callback).

    python scripts/bench_wrist.py [--duration 1.0] [--repeats 5]

The plant's reaction forces are the only port that gives a joint's reaction (pydrake binds
them as one list of all the joints' ``SpatialForce``s). Each repeat runs, in turn, the
callback reading the state and then:

- ``none``: nothing more (the reference);
- ``compute``: ``EvalAbstract`` of the reaction forces without reading the value (the plant
  computes every joint's reaction; nothing is converted to Python);
- ``abstract``: ``EvalAbstract(...).get_value()`` and the two sensor joints picked
  (``wrist.pick_wrenches``; the fused tick's path);
- ``eval``: the port's ``Eval`` and the two joints picked;
- ``system``: the station's ``WristWrenches`` (a Python output port) evaluated through its
  vector port (a second Python entry a tick).

Times are the thread's CPU time of ``AdvanceTo`` (the machine is shared), medians of the
repeats; each line also gives the median difference to ``none`` of the same repeat.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dualarm_drake.base.systems import TickSystem
from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.scenario.schema import StationConfig
from dualarm_drake.station.station import add_station
from dualarm_drake.station.wrist import (
    WRENCH_SIZE,
    WristWrenches,
    pick_wrenches,
    reaction_forces_value,
)

MODES = ("none", "compute", "abstract", "eval", "system")


class Reader(TickSystem):
    """A periodic update reading the plant state and the wrist as ``mode`` says; zero torque."""

    def __init__(self, num_states: int, num_joints: int, joints: tuple[int, int], mode: str,
                 period: float) -> None:
        super().__init__()
        self.state = self.DeclareVectorInputPort("state", num_states)
        self.forces = self.DeclareAbstractInputPort("reaction_forces",
                                                    reaction_forces_value(num_joints))
        self.wrench = self.DeclareVectorInputPort("wrist_wrench", WRENCH_SIZE)
        self._tau = self.DeclareDiscreteState(np.zeros(14))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.torque = self.DeclareStateOutputPort("torque", self._tau)
        self._joints, self._mode = joints, mode
        self._reading = np.zeros(WRENCH_SIZE)

    def _update(self, context, state) -> None:
        self.state.Eval(context)
        mode = self._mode
        if mode == "compute":
            self.forces.EvalAbstract(context)
        elif mode == "abstract":
            pick_wrenches(self.forces.EvalAbstract(context).get_value(), *self._joints,
                          self._reading)
        elif mode == "eval":
            pick_wrenches(self.forces.Eval(context), *self._joints, self._reading)
        elif mode == "system":
            self._reading[:] = self.wrench.Eval(context)
        state.get_mutable_value(self._tau)[:] = 0.0


def run(mode: str, duration: float) -> float:
    """Thread CPU seconds of ``duration`` simulated seconds with ``mode``'s readout."""
    config = StationConfig()
    builder = DiagramBuilder()
    station = add_station(builder, config)
    plant = station.plant
    joints = tuple(station.sensor_joint_index[a] for a in ARMS)
    reader = builder.AddSystem(Reader(plant.num_multibody_states(), plant.num_joints(),
                                      joints, mode, config.plant_config.time_step))
    wrist = builder.AddSystem(WristWrenches(joints, plant.num_joints()))
    builder.Connect(plant.get_reaction_forces_output_port(), wrist.reaction_forces)
    builder.Connect(plant.get_state_output_port(), reader.state)
    builder.Connect(plant.get_reaction_forces_output_port(), reader.forces)
    builder.Connect(wrist.wrist_wrench, reader.wrench)
    builder.Connect(reader.torque, plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = time.thread_time()
    simulator.AdvanceTo(duration)
    return time.thread_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    times: dict[str, list[float]] = {m: [] for m in MODES}
    for _ in range(args.repeats):
        for mode in MODES:
            times[mode].append(run(mode, args.duration))
    ticks = args.duration / StationConfig().plant_config.time_step
    for mode in MODES:
        extra = [(a - b) / ticks * 1e6 for a, b in zip(times[mode], times["none"], strict=True)]
        print(f"{mode:10s} {statistics.median(times[mode]) / ticks * 1e6:7.1f} us/tick, "
              f"{statistics.median(extra):+6.1f} us over none ({min(extra):+.1f} to "
              f"{max(extra):+.1f})")


if __name__ == "__main__":
    main()
