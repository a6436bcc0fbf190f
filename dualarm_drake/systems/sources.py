"""A constant vector source that declares it depends on nothing.

Drake's ConstantVectorSource declares the default "all sources" dependency, so every time
update (the simulator sets the time each step) invalidates everything downstream of it and
the controller's cached references get computed twice per tick.
"""

from __future__ import annotations

import numpy as np

from dualarm_drake.systems.leaf import TickSystem


class ConstantVector(TickSystem):
    """Output ``y`` = a fixed vector, with no dependencies (never recomputed)."""

    def __init__(self, value: np.ndarray) -> None:
        super().__init__()
        self._value = np.asarray(value, float).copy()
        self.y = self.DeclareVectorOutputPort(
            "y", len(self._value), lambda c, o: o.SetFromVector(self._value),
            {self.nothing_ticket()},
        )
