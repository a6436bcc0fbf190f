"""simulate(scenario) -> Logs. No file I/O here."""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import Simulator

from dualarm_drake.diagram import DualArmDiagram, make_diagram
from dualarm_drake.scenario import Scenario


@dc.dataclass
class Logs:
    """Arrays sampled at the control period (see README, "log.npz"), plus run facts."""

    arrays: dict[str, np.ndarray]
    complete: bool = True
    stop_reason: str = ""
    wall_time_s: float = 0.0

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    def __contains__(self, key: str) -> bool:
        return key in self.arrays

    @property
    def t(self) -> np.ndarray:
        """Sample times [s]."""
        return self.arrays["t"]


def collect_logs(built: DualArmDiagram, context) -> dict[str, np.ndarray]:
    """Read every logger into N x k arrays with a shared time vector ``t``."""
    arrays: dict[str, np.ndarray] = {}
    for name, logger in built.loggers.items():
        log = logger.FindLog(context)
        if "t" not in arrays:
            arrays["t"] = np.array(log.sample_times())
        arrays[name] = np.array(log.data().T)
    n = min(len(a) for a in arrays.values())
    arrays = {k: v[:n] for k, v in arrays.items()}
    if "s" in arrays:
        arrays["V"] = 0.5 * np.einsum("ij,ij->i", arrays["s"], arrays["s"])  # eq. 33
    return arrays


def simulate(
    scenario: Scenario,
    progress: Callable[[float, float], None] | None = None,
) -> Logs:
    """Run ``scenario`` for its duration and return its logs.

    ``progress(t, duration)`` is called about every 0.5 s of simulated time.
    """
    built = make_diagram(scenario)
    simulator = Simulator(built.diagram)
    simulator.Initialize()
    start = time.perf_counter()
    step = 0.5
    t = 0.0
    while t < scenario.duration - 1e-12:
        t = min(scenario.duration, t + step)
        simulator.AdvanceTo(t)
        if progress is not None:
            progress(t, scenario.duration)
    wall = time.perf_counter() - start
    arrays = collect_logs(built, simulator.get_context())
    return Logs(arrays=arrays, wall_time_s=wall)
