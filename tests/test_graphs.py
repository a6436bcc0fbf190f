"""The committed diagrams/*.dot are what `make graphs` writes now, on the Drake that wrote them.

The plant's port list differs between Drake versions (pyproject allows a range), so the exact
comparison runs only on the version recorded in diagrams/graphs.json; on any version every
diagram must still build and show the paper's systems.
"""

from __future__ import annotations

import json
import re
from importlib import metadata

import pytest

from dualarm_drake.report.graph import DOT_HEADER
from tests.conftest import load_script

export = load_script("export_graphs")


def written_by() -> str:
    """The Drake version that wrote the committed graphs."""
    return json.loads(export.SIDECAR.read_text())["drake"]


def test_committed_graphs_name_the_drake_that_wrote_them():
    version = written_by()
    assert re.fullmatch(r"\d+\.\d+\.\d+", version), version
    assert json.loads(export.SIDECAR.read_text())["regenerate"] == "make graphs"


def test_committed_graphs_are_current():
    running = metadata.version("drake")
    if running != written_by():
        pytest.skip(f"diagrams/*.dot were written by Drake {written_by()}; this is Drake "
                    f"{running}, whose plant ports differ: compare on {written_by()}, or "
                    "regenerate them here with `make graphs`")
    targets = export.graph_targets() + export.lcm_targets()
    assert len(targets) > 2
    for path, name, stem in targets:
        dot = stem.with_suffix(".dot")
        assert dot.exists(), f"{dot} missing: run make graphs"
        assert dot.read_text() == export.expected_dot(path, name, stem), (
            f"{dot} stale: make graphs")


def test_every_graph_builds_on_the_running_drake():
    for path, name, _ in export.graph_targets():
        text = export.expected_dot(path, name)
        assert text.startswith(DOT_HEADER + "digraph"), path
        assert "name=plant" in text, path
        if "circle" in path.name:
            for system in ("trajectory", "impedance", "law", "sensing"):
                assert f"name={system}" in text, (path, system)


def test_the_lcm_programs_graphs_show_drakes_iiwa_stack():
    (path, name, station), (_, _, control) = export.lcm_targets()
    text = export.expected_dot(path, name, station)
    for system in ("iiwa_a_cabinet", "iiwa_status_sender", "iiwa_status_publisher",
                   "cabinet_hold", "name=plant"):
        assert system in text, system
    text = export.expected_dot(path, name, control)
    for system in ("iiwa_status_subscriber", "iiwa_status_receiver", "iiwa_command_sender",
                   "iiwa_command_publisher", "iiwa_a_cabinet_gravity",
                   "name=controller_tick"):  # the fused tick, as dualarm run's
        assert system in text, system
    assert "name=plant" not in text  # the controller never steps a plant
