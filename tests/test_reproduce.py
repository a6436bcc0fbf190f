"""`dualarm reproduce` on shortened runs writes every expected file and claim row."""

from __future__ import annotations

import json
import re

import pytest

from dualarm_drake.cli import main
from dualarm_drake.reproduce import HEADLINE, RUNS
from tests.conftest import ROOT

RUN_FILES = ("log.npz", "metrics.json", "scenario.yaml", "versions.json", "diagram.dot",
             "lyapunov.png")


def test_reproduce_short(tmp_path):
    out, docs = tmp_path / "rep", tmp_path / "docs"
    rc = main(["reproduce", "--output", str(out), "--duration", "0.6", "--docs", str(docs)])
    assert rc == 0
    for name, _, _ in RUNS:
        for f in RUN_FILES:
            if f == "lyapunov.png" and "smic" in name:
                continue  # eq. 32-37 are derived for the tanh law only
            assert (out / name / f).exists(), (name, f)
    rows = json.loads((out / "claims.json").read_text())["claims"]
    assert len(rows) == 12
    for row in rows:
        assert row["measured"].strip() and row["verdict"] in ("agree", "differ", "partly")
    text = (out / "RESULTS.md").read_text()
    assert text.count("\n| §") == 12
    for rel in ("circle_msmic_tanh/object_path.png", "fig17_19_disturbance.png"):
        assert f"]({rel})" in text and (out / rel).exists()
    assert "drake" in text and "dualarm reproduce" in text
    for name in HEADLINE:  # what `make figures` puts under docs/ for the README
        assert (docs / name).stat().st_size > 10_000, name
        assert f"]({name})" in (docs / "RESULTS.md").read_text()
    for name in ("fig10_msmic_snapshots.png", "fig10_msmic_animation.gif"):  # rendered
        assert (docs / name).stat().st_size > 10_000, name
    assert (out / "circle_ifc" / "snapshots.png").exists()
    # An existing folder is refused without --force.
    assert main(["reproduce", "--output", str(out), "--duration", "0.6"]) == 2


@pytest.mark.experiment
def test_committed_docs_are_current(tmp_path):
    """docs/ (the README's figures and report) equals what `make figures` writes now."""
    committed = json.loads((ROOT / "docs" / "claims.json").read_text())
    out = tmp_path / "rep"
    assert main(["reproduce", "--output", str(out)]) == 0
    fresh = json.loads((out / "claims.json").read_text())["claims"]
    number = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
    for old, new in zip(committed["claims"], fresh, strict=True):
        assert old["verdict"] == new["verdict"], ("docs/ is stale: run make figures", new)
        a, b = number.findall(old["measured"]), number.findall(new["measured"])
        assert len(a) == len(b), ("docs/ is stale: run make figures", new["measured"])
        # Printed to 3 digits; round-off-level numbers (1e-9 N m) may differ across BLAS.
        for x, y in zip(map(float, a), map(float, b), strict=True):
            assert abs(x - y) <= max(0.02 * abs(y), 1e-6), (old["measured"], new["measured"])
