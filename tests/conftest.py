"""Shared fixtures: the station built once per test session where it is read-only."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from dualarm_drake.scenario.schema import StationConfig
from dualarm_drake.station.station import add_station

ROOT = Path(__file__).resolve().parents[1]


def load_script(name: str):
    """Import ``scripts/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def station():
    builder = DiagramBuilder()
    return add_station(builder, StationConfig())


@pytest.fixture
def rng():
    return np.random.default_rng(20210707)


def run_simulation(scenario, **kwargs):
    """``simulate`` with the derived arrays added (``analysis.logs.derive_logs``): the arrays
    ``dualarm run`` writes to log.npz."""
    from dualarm_drake.analysis.logs import derive_logs
    from dualarm_drake.simulation.simulate import simulate

    return derive_logs(simulate(scenario, **kwargs))


def leaf_systems(diagram) -> list:
    """Every system inside ``diagram``, through its nested Diagrams (these not included)."""
    from pydrake.systems.framework import Diagram

    out = []
    for system in diagram.GetSystems():
        out.extend(leaf_systems(system) if isinstance(system, Diagram) else [system])
    return out


TINY_STUDY = f"""
tiny:
  kind: pareto
  scenario_file: {ROOT / "diagrams/circle_transport.yaml"}
  scenario_text: "{{duration: 0.01}}"
  controllers: [msmic_tanh]
  switching_gain: [5]
  epsilon: [10]
"""
"""A studies file of one 0.01 s run (``dualarm study tiny --file ...``), for tests of the
study command's folder handling."""
