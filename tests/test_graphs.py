"""The committed diagrams/*.dot are what `make graphs` writes now."""

from __future__ import annotations

from tests.conftest import load_script


def test_committed_graphs_are_current():
    export = load_script("export_graphs")
    targets = export.graph_targets()
    assert targets
    for path, name, stem in targets:
        dot = stem.with_suffix(".dot")
        assert dot.exists(), f"{dot} missing: run make graphs"
        assert dot.read_text() == export.expected_dot(path, name), f"{dot} stale: make graphs"
