"""`dualarm bench` (`make bench`) keeps working: a quick smoke run writes every documented figure.

Timing targets are not asserted here (they live in bench.json and the README); this checks
the benchmark measures what it says and that a Dask worker's memory stays flat.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest


@pytest.mark.experiment
@pytest.mark.serial  # it times runs one and two at a time: alone, after the others
def test_bench_quick_writes_every_figure(tmp_path):
    out = tmp_path / "bench.json"
    subprocess.run([sys.executable, "-m", "dualarm_drake.app.cli", "bench", "--quick",
                    "--output", str(out)], check=True, capture_output=True, text=True)
    bench = json.loads(out.read_text())
    for key in ("plant_only_s", "msmic_circle_s", "ratio", "controller_us_per_tick",
                "sweep_speedup", "friction_circle_s",
                "friction_over_weld", "friction_plant_over_weld_plant"):
        assert {"min", "median", "max"} <= set(bench[key]), key
        assert bench[key]["median"] > 0, key
    assert bench["msmic_circle_s"]["median"] > bench["plant_only_s"]["median"]
    # The pads' hydroelastic contact costs the plant itself more than the welds do.
    assert bench["friction_plant_over_weld_plant"]["median"] > 1.2
    # Both Drake ends (or this one and how to make the other), the LCM answer time.
    ends = bench["drake_ends"]
    assert ends["this"]["ratio"]["median"] > 1 and ("newest" in ends or ends["newest_missing"])
    assert "skipped" in bench["lcm"] or bench["lcm"]["answer_p99_ms"]["median"] > 0
    assert bench["peak_rss_mb"] > 50
    # A fresh process per run keeps the Dask worker flat; runs inside the worker leak.
    assert bench["worker_rss_mb_fork"]["growth_per_run_mb"] < 0.5
    assert bench["worker_rss_mb_inline"]["growth_per_run_mb"] > 1.0
    assert bench["dask_overhead_per_run_s"] < 1.0
    # Two forked runs at once against one: between no gain and the two cores' limit.
    assert 0.8 < bench["parallel_ceiling"]["ceiling"]["median"] < 2.3
    # The same runs on the zygote runner this one replaced (from git): the same work, so the
    # same order of wall time (a factor 2 either way would mean one of them lost a worker).
    ab = bench["runner_ab"]
    if ab:  # empty only outside a git checkout holding that commit
        assert 0.5 < ab["pool_over_zygote_8_runs"]["median"] < 2.0


def test_bench_reads_the_scenario_files_of_the_tree_it_runs_from(tmp_path):
    """A copy of the package run by this environment (whose install points elsewhere): the
    bench's circle and friction files are the copy's, not the installed package's."""
    import shutil

    from tests.conftest import ROOT

    ignore = shutil.ignore_patterns("__pycache__")
    shutil.copytree(ROOT / "dualarm_drake", tmp_path / "dualarm_drake", ignore=ignore)
    shutil.copytree(ROOT / "diagrams", tmp_path / "diagrams", ignore=ignore)
    code = ("from dualarm_drake.app import bench; from dualarm_drake.base.resources import "
            "diagrams_dir; print(bench.CIRCLE); print(bench.FRICTION); print(diagrams_dir())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(tmp_path)})
    circle, friction, installed = out.stdout.split()
    assert circle == str(tmp_path / "diagrams/circle_transport.yaml")
    assert friction == str(tmp_path / "diagrams/friction_grasp.yaml")
    assert not installed.startswith(str(tmp_path))  # what bench read before


def test_drake_ends_without_the_newest_venv_says_how_and_measures_this_end(monkeypatch,
                                                                           tmp_path):
    from dualarm_drake.app import bench_lcm

    calls = []

    def end(python, duration, circle):
        calls.append((python, duration))
        return {"drake": "1.51.1", "python": "3.11", "plant_only_s": 1.0,
                "msmic_circle_s": 1.5, "ratio": 1.5, "controller_us_per_tick": 30.0}

    monkeypatch.setattr(bench_lcm, "NEWEST_VENV", tmp_path / "absent")
    monkeypatch.setattr(bench_lcm, "_end", end)
    out = bench_lcm.drake_ends(tmp_path / "c.yaml", 2.0, 3, lambda _: None)
    assert "make test-newest" in out["newest_missing"] and set(out) == {
        "newest_missing", "this"}
    assert out["this"]["ratio"]["n"] == 3 and {p for p, _ in calls} == {sys.executable}
    assert [d for _, d in calls] == [0.01, 2.0, 2.0, 2.0]  # one untimed warm-up


def test_one_drake_end_runs_this_trees_package_in_a_fresh_process():
    from importlib.metadata import version

    from dualarm_drake.app import bench, bench_lcm

    out = bench_lcm._end(sys.executable, 0.05, bench.CIRCLE)
    assert out["drake"] == version("drake")
    assert out["msmic_circle_s"] > 0 and out["plant_only_s"] > 0
    # 50 ticks of the fused controller: tens of microseconds each, not zero, not a second.
    assert 1 < out["controller_us_per_tick"] < 1e4


def test_floor_and_the_cpu_clock():
    """``floor_s`` runs the plant with one callback a tick; a run's CPU seconds (one thread's)
    cannot exceed its wall seconds, and ``--clock cpu`` times by them."""
    from dualarm_drake.app import bench
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.simulation.simulate import simulate

    logs = simulate(load_scenario(bench.CIRCLE, "msmic_tanh", "{duration: 0.05}"))
    assert 0 < logs.cpu_time_s <= logs.wall_time_s
    try:
        bench.set_clock("cpu")
        assert bench.run_seconds(logs) == logs.cpu_time_s
        assert bench.floor_s(0.02) > 0
    finally:
        bench.set_clock("wall")
    assert bench.run_seconds(logs) == logs.wall_time_s


def test_the_replayed_plant_ends_where_its_run_did_and_refuses_other_torques():
    """``replayed_plant_s``: the station alone on a run's logged torques retraces the run bit
    for bit (what makes it that run's physics alone); torques off by 1e-6 N m do not, and it
    says so rather than timing another trajectory."""
    from dualarm_drake.app import bench
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.simulation.simulate import simulate

    for file in (bench.CIRCLE, bench.FRICTION):
        scenario = load_scenario(file, "msmic_tanh", "{duration: 0.05}")
        logs = simulate(scenario)
        assert bench.replayed_plant_s(scenario, logs) > 0
        logs.arrays["tau"] = logs["tau"] + 1e-6
        with pytest.raises(RuntimeError, match="did not end where the run did"):
            bench.replayed_plant_s(scenario, logs, file.stem)
