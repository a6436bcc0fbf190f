"""`dualarm sweep`: grid expansion, sharding, validation of every point, summary files."""

from __future__ import annotations

import csv

import pytest

from dualarm_drake.cli import main
from dualarm_drake.scenario import ScenarioError
from dualarm_drake.sweep import grid, override_text, parse_axis, parse_shard
from tests.conftest import ROOT

CIRCLE = str(ROOT / "diagrams/circle_transport.yaml")


def test_axes_grid_and_overrides():
    axes = [parse_axis("sliding_mode.eta=1,2"), parse_axis("impedance.K_eId=[0,5];[0,1]")]
    assert axes[1].values == [[0, 5], [0, 1]]
    points = grid(axes)
    assert len(points) == 4 and points[1] == {"sliding_mode.eta": 1, "impedance.K_eId": [0, 1]}
    assert override_text({"a.b": 1, "a.c": 2}) == "{a: {b: 1, c: 2}}"
    assert parse_shard("1/3") == (1, 3)
    for bad in ("3/3", "x", "1/0"):
        with pytest.raises(ScenarioError, match="--shard"):
            parse_shard(bad)
    with pytest.raises(ScenarioError, match="key=value"):
        parse_axis("eta")


def test_sweep_runs_a_shard_and_validates_points(tmp_path, capsys):
    out = tmp_path / "sweep"
    rc = main(["sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
               "--scenario_text", "{duration: 0.2}", "--set", "sliding_mode.eta=1,2,4",
               "--shard", "1/2", "--output", str(out)])
    assert rc == 0
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["point"] for r in rows] == ["1"]  # points 0, 1, 2; shard 1/2 takes point 1
    assert rows[0]["sliding_mode.eta"] == "2" and rows[0]["complete"] == "True"
    assert (out / "point0001" / "log.npz").exists()
    # A bad value anywhere in the grid stops the sweep before any run, naming point and field.
    rc = main(["sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
               "--set", "sliding_mode.epsilon=10,-1", "--output", str(tmp_path / "bad")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "sweep point 1" in err and "sliding_mode.epsilon" in err
    assert not (tmp_path / "bad").exists() and not (tmp_path / "bad.partial").exists()
