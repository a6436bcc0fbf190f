"""`dualarm run` / `dualarm graph` end to end, for every scenario of the paper."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from dualarm_drake.app.cli import main
from dualarm_drake.base.reading import load_logs
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.report.graph import DOT_HEADER
from tests.conftest import ROOT

SHORT = "{duration: 0.3}"
CIRCLE_ARRAYS = {"t": None, "q": 14, "v": 14, "tau": 14, "q_d": 14, "v_d": 14, "p_obj": 3,
                 "p_obj_d": 3, "F_A": 6, "F_B": 6, "F_eI": 12, "F_eId": 12, "s": 14, "V": None}


@pytest.mark.parametrize("name", ["msmic_tanh", "smic_sgn", "ifc"])
def test_run_circle_scenarios(tmp_path, name):
    out = tmp_path / name
    rc = main(["run", "--scenario_file", str(ROOT / "diagrams/circle_transport.yaml"),
               "--scenario_name", name, "--scenario_text", SHORT, "--output", str(out)])
    assert rc == 0
    logs = load_logs(out / "log.npz")
    n = len(logs["t"])
    assert n == 301 and logs["t"][1] - logs["t"][0] == pytest.approx(1e-3)
    for key, cols in CIRCLE_ARRAYS.items():
        assert logs[key].shape == ((n,) if cols is None else (n, cols)), key
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] and m["controller"] == name and m["pos_err_rms_m"] < 1e-3
    again = load_scenario(scenario_text=(out / "scenario.yaml").read_text())
    assert again.law.name == name and again.duration == 0.3
    for png in ("internal_force", "torques_A", "torques_B", "positions_A", "positions_B",
                "object_path", "wrist_forces"):
        assert (out / f"{png}.png").stat().st_size > 10_000, png
    assert (out / "diagram.dot").read_text().startswith(DOT_HEADER + "digraph")
    assert (out / "versions.json").exists()


@pytest.mark.parametrize("name", ["msmic_tanh", "smic_sgn"])
def test_run_disturbance_scenarios(tmp_path, name):
    out = tmp_path / name
    rc = main(["run", "--scenario_file", str(ROOT / "diagrams/disturbance.yaml"),
               "--scenario_name", name, "--scenario_text", SHORT, "--output", str(out)])
    assert rc == 0
    logs = load_logs(out / "log.npz")
    assert logs["f_d"].shape == (len(logs["t"]), 3) and logs["V"].shape == logs["t"].shape
    assert (out / "disturbance.png").exists()


def test_existing_output_is_refused_unless_forced(tmp_path, capsys):
    out = tmp_path / "r"
    args = ["run", "--scenario_file", str(ROOT / "diagrams/station.yaml"), "--scenario_name",
            "hold", "--scenario_text", "{duration: 0.05}", "--output", str(out)]
    assert main(args) == 0
    stamp = (out / "log.npz").stat().st_mtime_ns
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err
    assert (out / "log.npz").stat().st_mtime_ns == stamp
    assert main(args + ["--force"]) == 0


def test_console_script_reports_bad_key(tmp_path):
    exe = ROOT / ".venv" / "bin" / "dualarm"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "dualarm_drake.app.cli"]
    result = subprocess.run(
        cmd + ["run", "--scenario_file", str(ROOT / "diagrams/circle_transport.yaml"),
               "--scenario_name", "msmic_tanh", "--scenario_text", "{sliding_mod: {}}",
               "--output", str(tmp_path / "x")],
        capture_output=True, text=True,
    )
    assert result.returncode == 2
    assert "sliding_mod: unknown key" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "x").exists()


def test_graph_writes_dot(tmp_path):
    rc = main(["graph", "--scenario_file", str(ROOT / "diagrams/circle_transport.yaml"),
               "--scenario_name", "msmic_tanh", "--output", str(tmp_path)])
    assert rc == 0
    text = (tmp_path / "msmic_tanh.dot").read_text()
    for system in ("trajectory", "impedance", "law", "sensing", "plant"):
        assert f"name={system}" in text
