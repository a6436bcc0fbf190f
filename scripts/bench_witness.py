"""The per-step witness query's cost in this pydrake: 8 Python LeafSystems with an
unrestricted update, 2000 steps, best of 5, in three forms of ``DoGetWitnessFunctions``:

    python scripts/bench_witness.py none       # pydrake's lookup as it is
    python scripts/bench_witness.py override   # a Python override returning []
    python scripts/bench_witness.py shortcut   # base/systems.py's pybind11-only shortcut

(``shortcut`` crashes under nanobind, Drake 1.58: see ``TickSystem``.)
"""

import sys
import time

from pydrake.common.value import Value
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem


class Plain(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareAbstractState(Value(0))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1e-3, 0.0, lambda c, s: None)


def main(mode: str) -> float:
    """Best wall time [s] of 2000 steps of 8 ``Plain`` systems with ``mode``."""
    if mode == "override":
        Plain.DoGetWitnessFunctions = lambda self, context: []
    elif mode == "shortcut":
        Plain.DoGetWitnessFunctions = LeafSystem.GetWitnessFunctions
    builder = DiagramBuilder()
    for _ in range(8):
        builder.AddSystem(Plain())
    sim = Simulator(builder.Build())
    sim.Initialize()
    sim.AdvanceTo(0.005)
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        sim.AdvanceTo(sim.get_context().get_time() + 2.0)
        best = min(best, time.perf_counter() - start)
    return best


if __name__ == "__main__":
    mode = sys.argv[1] if len(sys.argv) > 1 else "none"
    print(f"{mode}: 2000 steps x 8 systems {main(mode):.4f} s")
