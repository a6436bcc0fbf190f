"""`dualarm sweep` and `runner.run_many`: grid expansion, validation of every point, rows on
this machine and on separately started `dask scheduler` / `dask worker` processes, resuming,
failures recorded, flat memory, clean SIGINT."""

from __future__ import annotations

import contextlib
import csv
import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from dualarm_drake.app.cli import main
from dualarm_drake.app.runner import (
    SUMMARY_FILES,
    Job,
    _run_many,
    read_rows,
    run_many,
    write_rows,
)
from dualarm_drake.app.sweep import grid, override_text, parse_axis
from dualarm_drake.base import results
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.scenario.schema import ScenarioError
from tests.conftest import ROOT

CIRCLE = str(ROOT / "diagrams/circle_transport.yaml")
BIN = Path(sys.executable).parent
SWEEP = ["sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
         "--scenario_text", "{duration: 0.1}", "--set", "controller.eta=1,4",
         "--set", "guards.max_internal_force_N=200,1"]
# max_internal_force_N = 1 N is below the 15 N squeeze: those two points stop at once.
POINTS = [("0", "1", "200"), ("1", "1", "1"), ("2", "4", "200"), ("3", "4", "1")]


def test_axes_grid_and_overrides():
    axes = [parse_axis("controller.eta=1,2"), parse_axis("impedance.K_eId=[0,5];[0,1]")]
    assert axes[1].values == [[0, 5], [0, 1]]
    points = grid(axes)
    assert len(points) == 4 and points[1] == {"controller.eta": 1, "impedance.K_eId": [0, 1]}
    assert override_text({"a.b": 1, "a.c": 2}) == "{a: {b: 1, c: 2}}"
    with pytest.raises(ScenarioError, match="key=value"):
        parse_axis("eta")


def _csv(out: Path) -> list[dict]:
    with (out / "summary.csv").open() as f:
        return list(csv.DictReader(f))


def _mtimes(out: Path) -> dict[str, int]:
    return {p.name: (p / "log.npz").stat().st_mtime_ns for p in out.glob("point*")}


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """The 4-point sweep on this machine, 2 at once (and its exit code)."""
    out = tmp_path_factory.mktemp("local") / "sweep"
    rc = main(SWEEP + ["--workers", "2", "--output", str(out)])
    return rc, out


def test_sweep_on_this_machine_writes_a_row_per_point(local_sweep, capsys):
    rc, out = local_sweep
    assert rc == 3  # two points stopped early by the guard
    rows = _csv(out)
    assert [(r["point"], r["controller.eta"], r["guards.max_internal_force_N"])
            for r in rows] == POINTS
    for row in rows:
        stopped = row["guards.max_internal_force_N"] == "1"
        assert row["status"] == ("stopped" if stopped else "complete"), row
        assert row["message"].startswith("internal_force: ") == stopped
        # The run folder holds the scenario the row's parameters describe.
        s = load_scenario(scenario_text=(out / row["name"] / "scenario.yaml").read_text())
        assert s.controller.eta == float(row["controller.eta"])
        assert s.guards.max_internal_force_N == float(row["guards.max_internal_force_N"])
        assert s.duration == 0.1
        m = json.loads((out / row["name"] / "metrics.json").read_text())
        assert m["complete"] is (not stopped)
        if not stopped:
            assert float(row["pos_err_rms_m"]) == m["pos_err_rms_m"] < 1e-3


def test_rerunning_the_sweep_runs_nothing_new(local_sweep, capsys):
    _, out = local_sweep
    before, rows = _mtimes(out), _csv(out)
    capsys.readouterr()
    assert main(SWEEP + ["--workers", "2", "--output", str(out)]) == 3
    assert "4 of 4 runs already finished" in capsys.readouterr().err
    assert _mtimes(out) == before and _csv(out) == rows
    # Another sweep into the same folder is refused (exit 2), nothing touched.
    assert main(SWEEP[:-1] + ["200,2", "--output", str(out)]) == 2
    assert _mtimes(out) == before


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path):
    """A `dask scheduler` and two `dask worker` processes on 127.0.0.1; killed afterwards."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = (tmp_path / "dask.log").open("w")
    procs = [subprocess.Popen([BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard"], stdout=log, stderr=log)]
    for k in range(2):
        procs.append(subprocess.Popen(
            [BIN / "dask", "worker", address, "--nthreads", "1", "--name", f"w{k}",
             "--no-dashboard", "--host", "127.0.0.1"], stdout=log, stderr=log))
    try:
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()


def test_the_same_sweep_on_a_dask_scheduler_gives_the_same_rows(local_sweep, dask_cluster,
                                                                 tmp_path):
    _, local = local_sweep
    out = tmp_path / "remote"
    assert main(SWEEP + ["--scheduler", dask_cluster, "--output", str(out)]) == 3
    timing = ("wall_time_s",)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in timing} for r in rows]  # noqa: E731
    assert strip(_csv(out)) == strip(_csv(local))  # runs are deterministic: same numbers
    assert main(["sweep", "--scheduler", "tcp://127.0.0.1:1", "--scenario_file", CIRCLE,
                 "--scenario_name", "msmic_tanh", "--set", "controller.eta=1",
                 "--output", str(tmp_path / "nowhere")]) == 2


def test_bad_points_stop_the_sweep_before_anything_runs(tmp_path, capsys):
    rc = main(["sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
               "--set", "controller.epsilon=10,-1", "--output", str(tmp_path / "bad")])
    assert rc == 2
    err = capsys.readouterr().err
    # Each value is checked alone first: the line names it, before any point is built.
    assert "--set controller.epsilon=-1: controller.epsilon: must be positive" in err
    assert not (tmp_path / "bad").exists()
    # A point whose values are fine alone but not together names the point.
    rc = main(["sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
               "--set", "duration=0.004,1", "--set", "control_period=0.001,0.003",
               "--output", str(tmp_path / "bad")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "sweep point 1 {'duration': 0.004, 'control_period': 0.003}: --set: duration" in err
    assert not (tmp_path / "bad").exists()
    assert main(["sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
                 "--set", "controller.eta=1", "--workers", "0",
                 "--output", str(tmp_path / "bad")]) == 2


def _jobs(n: int, duration: float = 0.05) -> list[Job]:
    text = dump_scenario(load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {duration}}}"))
    return [Job(f"run{k:03d}", text, {"k": k}) for k in range(n)]


def test_a_run_that_raises_is_recorded_and_the_others_finish(tmp_path):
    jobs = _jobs(3)
    jobs[1].scenario_text = jobs[1].scenario_text.replace("duration: 0.05", "duration: -1.0")
    with results.claim_folder(tmp_path / "out", "sweep", names=SUMMARY_FILES):
        write_rows(tmp_path / "out", [])  # as a sweep interrupted before its first row leaves it
    rows = run_many(jobs, tmp_path / "out", workers=2, progress=False)
    assert [r["status"] for r in rows] == ["complete", "failed", "complete"]
    assert rows[1]["message"].startswith("ScenarioError: ") and "duration" in rows[1]["message"]
    assert [r["k"] for r in rows] == [0, 1, 2] and read_rows(tmp_path / "out") == rows
    assert (tmp_path / "out" / "run002" / "log.npz").exists()
    assert not (tmp_path / "out" / "run001").exists()


@pytest.mark.experiment  # a minute; make test keeps test_a_run_that_raises_is_recorded...
def test_a_worker_serving_100_runs_keeps_its_memory_flat(tmp_path):
    """One worker, 100 runs. Each run builds a diagram whose Python LeafSystems are never
    freed (about 2.7 MB a run, measured in-process by `make bench`: 90 runs would add about
    240 MB). The runs are handed out by this process (the "worker" of each result) and run in
    fresh processes of its forkserver, so this process must grow by less than 45 MB from run
    10 to run 100 (a sixth of what the runs themselves would leak)."""
    results: list[dict] = []
    rows = _run_many(_jobs(100, duration=0.01), tmp_path / "mem", scheduler=None, workers=1,
                     force=False, progress=False, on_result=results.append)
    assert all(r["status"] == "complete" for r in rows) and len(rows) == 100
    rss = [r["worker_rss_mb"] for r in results]
    assert len({r["worker_pid"] for r in results}) == 1  # the same worker served every run
    assert max(rss[10:]) - rss[10] < 45.0, rss
    # Each run's own process starts from the same preloaded image: no growth there either.
    child = [r["child_peak_rss_mb"] for r in results]
    assert max(child[10:]) - min(child[10:]) < 15.0, child


def _descendants(pid: int) -> list[psutil.Process]:
    with contextlib.suppress(psutil.NoSuchProcess):
        return psutil.Process(pid).children(recursive=True)
    return []


@pytest.mark.parametrize("sig, code", [
    (signal.SIGINT, 130),
    pytest.param(signal.SIGTERM, 143, marks=pytest.mark.experiment),  # the same path, slower
])
def test_an_interrupted_sweep_keeps_finished_rows_and_resumes(tmp_path, sig, code):
    out = tmp_path / "sweep"
    cmd = [str(BIN / "dualarm"), "sweep", "--scenario_file", CIRCLE, "--scenario_name",
           "msmic_tanh", "--set", "duration=0.3,3,3.01,3.02", "--workers", "2", "--output",
           str(out)]
    # The short first run finishes while the other worker is seconds into a 3 s run, so
    # the signal always finds a run to stop (equal runs finish together on a fast loop).
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out / "summary.json").exists() \
            or not read_rows(out):
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.1)
    family = _descendants(proc.pid)
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode == code, err
    assert "rerun the same command to resume" in err
    time.sleep(1.0)
    alive = [p for p in family if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert not alive, [p.cmdline() for p in alive]  # nothing keeps simulating
    rows = read_rows(out)
    done = [r for r in rows if r["status"] == "complete"]
    assert 1 <= len(done) < 4
    # The other worker was mid-run when the first row appeared: it stops and is recorded.
    assert any(r["status"] == "interrupted" for r in rows), rows
    for r in rows:
        m = json.loads((out / r["name"] / "metrics.json").read_text())
        if r["status"] == "interrupted":  # partial result written and marked
            assert m["stopped_by"] == "interrupted" and m["simulated_s"] < 3.0
            assert r["message"].startswith("interrupted: sweep cancelled at t = ")
        else:
            assert m["complete"] and m["simulated_s"] == pytest.approx(m["duration_s"])
    stamps = {r["name"]: (out / r["name"] / "log.npz").stat().st_mtime_ns for r in done}
    assert subprocess.run(cmd, capture_output=True, timeout=300).returncode == 0
    rows = read_rows(out)
    assert [r["status"] for r in rows] == ["complete"] * 4
    assert [r["duration"] for r in rows] == [0.3, 3, 3.01, 3.02]
    for name, stamp in stamps.items():  # the finished runs were not run again
        assert (out / name / "log.npz").stat().st_mtime_ns == stamp
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]
