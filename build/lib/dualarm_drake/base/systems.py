"""Small Drake systems every layer above may use: the per-tick LeafSystem base, a constant."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem


class TickSystem(LeafSystem):
    """A ``LeafSystem`` that declares it has no witness functions the cheap way.

    The discrete plant's step is an unrestricted update, after which Drake's Simulator asks
    every system for its witness functions, every step. pydrake's C++ trampoline then looks
    for a Python override named ``DoGetWitnessFunctions``; pydrake binds no such method, so
    the lookup raises and clears an ``AttributeError`` each time, and pybind11 caches only
    overrides it finds to be C++ functions. Naming a bound C++ method here makes pybind11
    cache "not overridden" on the first step, and Drake's own (empty) implementation runs.
    The saving is measured by ``make bench`` (docs/performance.md).
    """

    DoGetWitnessFunctions = LeafSystem.GetWitnessFunctions


class ConstantVector(TickSystem):
    """Output ``y`` = a fixed vector, with no dependencies (never recomputed)."""

    def __init__(self, value: np.ndarray) -> None:
        super().__init__()
        self._value = np.asarray(value, float).copy()
        self.y = self.DeclareVectorOutputPort(
            "y", len(self._value), lambda c, o: o.SetFromVector(self._value),
            {self.nothing_ticket()},
        )
