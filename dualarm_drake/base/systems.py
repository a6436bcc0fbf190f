"""Small Drake systems every layer above may use: the per-tick LeafSystem base, a constant."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

PYBIND11_BINDINGS = type(LeafSystem).__module__ == "pybind11_builtins"
"""Whether this pydrake binds C++ with pybind11 (Drake 1.51) rather than nanobind (1.58)."""


class TickSystem(LeafSystem):
    """A ``LeafSystem`` that declares it has no witness functions the cheap way, where that
    is safe.

    The discrete plant's step is an unrestricted update, after which Drake's Simulator asks
    every system for its witness functions, every step. pydrake's C++ trampoline then looks
    for a Python override named ``DoGetWitnessFunctions``; pydrake binds no such method, so
    the lookup raises and clears an ``AttributeError`` each time. pybind11 caches overrides it
    finds to be C++ functions as "not overridden", so naming a bound C++ method there makes
    Drake's own (empty) implementation run from the first step on. nanobind (Drake 1.58) calls
    whatever it finds: the same line would recurse into ``GetWitnessFunctions`` until the
    stack overflows (a segmentation fault), so there the lookup is left as Drake has it. The
    saving is measured by ``make bench`` (docs/performance.md).
    """

    if PYBIND11_BINDINGS:
        DoGetWitnessFunctions = LeafSystem.GetWitnessFunctions


class ConstantVector(TickSystem):
    """Output ``y`` = a fixed vector, with no dependencies (never recomputed).

    .. pydrake_system::

        name: ConstantVector
        output_ports:
        - y
    """

    def __init__(self, value: np.ndarray) -> None:
        super().__init__()
        self._value = np.asarray(value, float).copy()
        self.y = self.DeclareVectorOutputPort(
            "y", len(self._value), lambda c, o: o.SetFromVector(self._value),
            {self.nothing_ticket()},
        )
