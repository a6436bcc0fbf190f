"""Regenerate the committed diagrams/*.dot (and .svg) for every named scenario.

Run ``make graphs`` (or ``python scripts/export_graphs.py``); ``tests/test_graphs.py`` fails
when a committed .dot is stale. The plant's ports differ between Drake versions, so
``diagrams/graphs.json`` records the Drake that wrote them and the test compares only on it.
"""

from __future__ import annotations

import json
import sys
from importlib import metadata
from pathlib import Path

import yaml

from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.report.graph import dot_text, write_graph
from dualarm_drake.simulation.diagram import make_diagram

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"
SIDECAR = DIAGRAMS / "graphs.json"
"""Which Drake wrote the committed diagrams/*.dot (``{"drake": "1.51.1", ...}``)."""


# One exported diagram per scenario file: the first named scenario in it.
def graph_targets() -> list[tuple[Path, str, Path]]:
    """(scenario file, scenario name, output stem) of every committed diagram."""
    out = []
    for path in sorted(DIAGRAMS.glob("*.yaml")):
        if path.name == "studies.yaml":
            continue  # study definitions (dualarm study), not scenarios
        names = list(yaml.safe_load(path.read_text()))
        out.append((path, names[0], DIAGRAMS / path.stem))
    return out


def expected_dot(path: Path, name: str) -> str:
    """The text the committed ``.dot`` for this scenario must hold (``DOT_HEADER`` first)."""
    return dot_text(make_diagram(load_scenario(path, name)).diagram)


def main() -> int:
    """Write every diagram."""
    for path, name, stem in graph_targets():
        for written in write_graph(make_diagram(load_scenario(path, name)).diagram, stem):
            print(f"wrote {written}")
    SIDECAR.write_text(json.dumps({"drake": metadata.version("drake"),
                                   "regenerate": "make graphs"}, indent=2) + "\n")
    print(f"wrote {SIDECAR}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
