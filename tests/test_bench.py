"""`dualarm bench` (`make bench`) keeps working: a quick smoke run writes every documented figure.

Timing targets are not asserted here (they live in bench.json and the README); this checks
the benchmark measures what it says and that a Dask worker's memory stays flat.
"""

from __future__ import annotations

import json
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
                "friction_over_weld"):
        assert {"min", "median", "max"} <= set(bench[key]), key
        assert bench[key]["median"] > 0, key
    assert bench["msmic_circle_s"]["median"] > bench["plant_only_s"]["median"]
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
