"""Run many scenarios in worker processes (sweeps, the paper reproduction).

Python LeafSystems are not freed when a diagram is discarded (docs/DESIGN.md §1), so each
run gets a fresh worker process (``max_tasks_per_child=1``): memory stays flat however many
runs a sweep has.
"""

from __future__ import annotations

import dataclasses as dc
import multiprocessing
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from dualarm_drake.scenario import Scenario


@dc.dataclass
class Job:
    """One simulation: a name, its scenario, and the folder it writes."""

    name: str
    scenario: Scenario
    output: Path
    figures: bool = True
    """False skips the PNGs and the diagram export (sweeps)."""


@dc.dataclass
class JobResult:
    """What a worker sends back (metrics, or the error that stopped it)."""

    name: str
    output: Path
    metrics: dict | None
    error: str | None
    wall_time_s: float
    peak_rss_mb: float


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_job(job: Job, force: bool = True) -> JobResult:
    """Run one job in this process (what each worker does)."""
    import json

    from dualarm_drake.run import run_to_folder

    start = time.perf_counter()
    try:
        run_to_folder(job.scenario, job.output, force=force, progress=False,
                      figures=job.figures)
        metrics = json.loads((job.output / "metrics.json").read_text())
        error = None
    except Exception as err:  # reported per job; one failed run must not lose the others
        metrics = None
        error = f"{type(err).__name__}: {err}\n{traceback.format_exc(limit=3)}"
    return JobResult(job.name, job.output, metrics, error, time.perf_counter() - start,
                     _peak_rss_mb())


def default_progress(done: int, total: int, result: JobResult, elapsed: float) -> None:
    """Print one line per finished job with an estimate of the time left."""
    eta = elapsed / done * (total - done)
    status = "ok" if result.error is None else "FAILED"
    if result.metrics is not None and not result.metrics.get("complete", True):
        status = f"stopped early ({result.metrics.get('stop_reason')})"
    sys.stderr.write(
        f"  [{done}/{total}] {result.name}: {status} in {result.wall_time_s:.1f} s"
        f" (elapsed {elapsed:.0f} s, about {eta:.0f} s left)\n"
    )
    sys.stderr.flush()


def run_jobs(
    jobs: Sequence[Job],
    workers: int = 2,
    force: bool = True,
    progress: Callable[[int, int, JobResult, float], None] | None = default_progress,
) -> list[JobResult]:
    """Run ``jobs`` on ``workers`` fresh processes each; results in the order of ``jobs``.

    ``workers=0`` runs them one after another in this process (no recycling).
    """
    start = time.perf_counter()
    results: dict[str, JobResult] = {}
    if workers == 0:
        for job in jobs:
            results[job.name] = run_job(job, force)
            if progress:
                progress(len(results), len(jobs), results[job.name],
                         time.perf_counter() - start)
        return [results[j.name] for j in jobs]
    # A forkserver that has imported pydrake once forks each fresh worker in milliseconds
    # (a spawned worker would spend about a second importing Drake again).
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["dualarm_drake.run", "dualarm_drake.parallel"])
    with ProcessPoolExecutor(workers, mp_context=context, max_tasks_per_child=1) as pool:
        futures = {pool.submit(run_job, job, force): job for job in jobs}
        for future in as_completed(futures):
            result = future.result()
            results[result.name] = result
            if progress:
                progress(len(results), len(jobs), result, time.perf_counter() - start)
    return [results[j.name] for j in jobs]
