"""Run many scenarios on dask.distributed: a laptop, a workstation or a cluster, one API.

    rows = run_many(jobs, Path("results/sweep"))                    # LocalCluster, 1 per core
    rows = run_many(jobs, out, scheduler="tcp://10.0.0.5:8786")     # an existing cluster

Every run goes through ``run.run_to_folder`` (the code path of ``dualarm run``) and writes
``<output>/<name>/``; ``<output>/summary.csv`` (and ``summary.json``, the same rows typed) get
one row per finished run, rewritten atomically after each run, so an interrupted sweep loses
nothing that finished and the same call later runs only what is missing.

Memory: Python LeafSystems are never freed (each built diagram keeps about 2.7 MB alive), so a
Dask worker that ran the simulations itself would grow without bound. Instead every run is a
fresh process: each Dask worker process keeps a ``concurrent.futures.ProcessPoolExecutor`` of
one process at a time, ``max_tasks_per_child=1``, on the standard library's ``forkserver``
(``_RunPool``). The forkserver has imported and warmed the run path once (its preload,
``PRELOAD``), so each run process is a fork of a warm single-threaded process: the run's leak
dies with it, and the Dask worker never builds a diagram. (Restarting workers after N runs
with Dask's own lifetime machinery costs a worker restart, seconds of import and
reconnection, every N runs and lets memory grow N x 2.7 MB in between; ``dualarm bench``
measures both.)

Stopping: a ``distributed.Event`` set by the client is polled by each running task a few times
per wall second; the task then creates the run's stop file, which the run process's
``should_stop`` hook looks for: the simulation ends and the partial result is written marked
``interrupted``. Queued tasks see the event before they start and return without running.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses as dc
import hashlib
import io as _io
import json
import os
import signal
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

from dualarm_drake.base.interrupt import Interrupted

__all__ = ["FINISHED", "HEADLINE_KEYS", "PRELOAD", "Interrupted", "Job", "Progress",
           "RunnerError", "execute", "make_row", "open_client", "read_rows", "run_many",
           "run_task", "write_rows"]

HEADLINE_KEYS = (
    "complete", "stop_reason", "pos_err_rms_m", "pos_err_max_m", "fI_settling_time_s",
    "fI_err_rms_after_settling_N", "dtau_max_Nm_max", "tau_hf_frac_max", "tau_peak_Nm_max",
    "q_err_rms_after_rad", "v_err_rms_after_rad_s", "dtau_max_Nm", "simulated_s",
    "wall_time_s",
)
"""metrics.json keys copied into each summary row."""

FINISHED = ("complete", "stopped", "failed")
"""Row statuses a rerun skips (runs are deterministic: they would end the same way).
``interrupted`` rows, and ``lost`` ones (the worker died, the result never came back), are
run again."""

POLL_S = 0.25
"""How often a running task asks the scheduler whether to stop (a few times per second)."""


class RunnerError(ValueError):
    """Bad input to ``run_many`` (duplicate names, an output holding another sweep, a
    scheduler that does not answer): the CLI's exit 2. (Not a ScenarioError, whose module
    imports pydrake: a Dask worker imports this module and should stay small.)"""


@dc.dataclass
class Job:
    """One run: its subfolder ``name`` (unique), the full resolved scenario YAML and the
    parameter columns of its summary row."""

    name: str
    scenario_text: str
    params: dict = dc.field(default_factory=dict)
    figures: bool = False
    """Also draw the run's PNGs and export its diagram (``dualarm reproduce``)."""
    allow_unstable: bool = False
    """Run a squeeze loop that fails its stability check (``--allow-unstable``; the guards
    stop it): the sensitivity study maps the stability boundary this way."""

    @property
    def sha(self) -> str:
        """Identity of what runs: a finished row is reused only for the same scenario."""
        text = (self.scenario_text + ("\nfigures" if self.figures else "")
                + ("\nallow_unstable" if self.allow_unstable else ""))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --------------------------------------------------------------------------- the run process

PRELOAD = ("dualarm_drake.app.run", "dualarm_drake.app.preload")
"""What each worker's forkserver imports before it forks any run process: the run path, then
``preload``, which warms it (every kernel, matplotlib's first figure)."""

_CHECK_S = 0.05
"""How often a run process reads its stop event and looks for its Dask worker."""


def execute(request: dict, should_stop: Callable[[], str | None]) -> dict:
    """One run by ``run_to_folder`` in this process; the result of its summary row: status,
    message, metrics (a run that raises is ``failed``, with its traceback).

    ``request``: ``folder``, ``scenario_text``, ``figures``, ``allow_unstable``.
    """
    from dualarm_drake.app.run import run_to_folder
    from dualarm_drake.model.feasibility import load_scenario

    try:
        unstable = request.get("allow_unstable", False)
        scenario = load_scenario(None, None, request["scenario_text"], allow_unstable=unstable)
        folder = Path(request["folder"])
        run_to_folder(scenario, folder, force=True, progress=False, figures=request["figures"],
                      allow_unstable=unstable, should_stop=should_stop)
        metrics = json.loads((folder / "metrics.json").read_text())
    except Exception as err:  # recorded in the row; one failed run must not stop the others
        message = " ".join(str(err).split())[:300]
        return {"status": "failed", "message": f"{type(err).__name__}: {message}",
                "traceback": traceback.format_exc(limit=4), "metrics": {}}
    status = ("complete" if metrics.get("complete", True) else
              "interrupted" if metrics.get("stopped_by") == "interrupted" else "stopped")
    return {"status": status, "message": metrics.get("stop_reason") or "", "metrics": metrics}


_process_watch = 0
"""In a run process: the pid of the Dask worker it runs for."""
_process_busy = False
"""In a run process: whether its run has started."""


def _init_run_process(watch_pid: int) -> None:
    """The pool's initializer, in each fresh run process (its main thread): SIGINT ignored
    (the client decides, see the module docstring), and a thread that ends the process if
    its Dask worker is gone before a run started (a worker killed outright cannot shut its
    pool down; the process would wait for a run forever)."""
    global _process_watch
    _process_watch = watch_pid
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while _pid_alive(watch_pid):
            time.sleep(POLL_S)
        if not _process_busy:  # idle: nothing to keep; a run stops itself (should_stop)
            os._exit(0)

    threading.Thread(target=watch, name="dualarm-watch-worker", daemon=True).start()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _run_in_process(request: dict) -> dict:
    """What the pool runs in a fresh run process: ``execute``, stopped by SIGTERM, by the
    pool's stop file (a cancelled sweep) or when its Dask worker is gone (killed outright:
    the run must not go on alone); with the run's wall time and the process's peak RSS."""
    import resource

    global _process_busy
    _process_busy = True  # from now on the watch thread leaves the run to stop and finish
    reason: list[str] = []
    last = [time.monotonic()]

    def should_stop() -> str | None:  # after every plant step: a list read, checks throttled
        now = time.monotonic()
        if not reason and now - last[0] > _CHECK_S:
            last[0] = now
            if os.path.exists(request["stop_file"]):
                reason.append("sweep cancelled")
            elif _process_watch and not _pid_alive(_process_watch):
                reason.append("the Dask worker is gone")
        return reason[0] if reason else None

    # SIGTERM during the run stops it (its partial result written); before, it ends the
    # process (the default).
    signal.signal(signal.SIGTERM, lambda *_: reason.append("SIGTERM"))
    start = time.perf_counter()
    result = execute(request, should_stop)
    result["run_wall_s"] = time.perf_counter() - start
    result["child_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


_preload_set = False


def _forkserver_context():
    """The ``forkserver`` context, its preload (``PRELOAD``) set once in this process."""
    import multiprocessing

    global _preload_set
    context = multiprocessing.get_context("forkserver")
    if not _preload_set:  # effective if this process's forkserver has not started yet
        context.set_forkserver_preload(list(PRELOAD))
        _preload_set = True
    return context


class _RunPool:
    """One Dask worker process's run processes: a ``ProcessPoolExecutor`` of one process, a
    fresh one per run (``max_tasks_per_child=1``), forked by the standard forkserver.

    Why the forkserver: a Dask worker has threads (its event loop, its task threads), and a
    fork of a threaded process may inherit a lock some other thread held, forever (Python
    3.12 warns about such forks). The forkserver is a fresh interpreter started by fork+exec,
    single-threaded, that imports and warms the run path once (``PRELOAD``): each run
    process is a fork of it, safe and warm. Runs of one worker go one at a time (``lock``).
    """

    def __init__(self) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # A worker under a Dask Nanny is a daemonic process, and multiprocessing refuses to
        # start children from one (they could outlive it); ours watch it and stop.
        multiprocessing.current_process().daemon = False
        context = _forkserver_context()
        self.executor = ProcessPoolExecutor(
            max_workers=1, mp_context=context, max_tasks_per_child=1,
            initializer=_init_run_process, initargs=(os.getpid(),))
        self.lock = threading.Lock()
        self.broken = False

    def run(self, request: dict, should_stop: Callable[[], bool]) -> dict:
        """Run ``request`` in a fresh process (``_run_in_process``); create its stop file
        once ``should_stop()`` (a file, not a multiprocessing Event: nothing named for a
        process the pool starts while the worker exits to find gone). A process that dies is
        a ``failed`` result (this pool is then broken: ``_run_pool`` makes another)."""
        import tempfile
        from concurrent.futures.process import BrokenProcessPool

        with self.lock, tempfile.TemporaryDirectory(prefix="dualarm-run-") as tmp:
            stop_file = Path(tmp) / "stop"
            try:
                future = self.executor.submit(_run_in_process,
                                              dict(request, stop_file=str(stop_file)))
                while True:
                    try:
                        return future.result(timeout=POLL_S)
                    except TimeoutError:
                        if not stop_file.exists() and should_stop():
                            stop_file.touch()
            except BrokenProcessPool as err:
                self.broken = True
                self.executor.shutdown(wait=False, cancel_futures=True)
                why = f"run process ended abruptly ({err})"
            except Exception as err:  # the request or the result did not cross the pipe
                why = f"run process: {type(err).__name__}: {err}"
        return {"status": "failed", "message": why, "metrics": {}}


_pool: _RunPool | None = None
_pool_lock = threading.Lock()


def _run_pool() -> _RunPool:
    """This worker process's ``_RunPool`` (a new one after a run process died)."""
    global _pool
    with _pool_lock:
        if _pool is None or _pool.broken:
            _pool = _RunPool()
        return _pool


def _worker_rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def _worker_closing() -> Callable[[], bool]:
    """Whether the Dask worker running this task is closing (its runs must stop: nobody will
    read their results); never, outside a worker."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except ValueError:
        return lambda: False
    return lambda: worker.status.name in ("closing", "closed", "failed")


def run_task(spec: dict, stop_event: str, isolate: bool = True) -> dict:
    """What a Dask worker runs for one job (``isolate=False``: in the worker itself, which
    leaks; kept for measuring the leak). Returns the result dict for the summary row."""
    from distributed import Event

    event = Event(stop_event)
    if event.is_set():
        return {"status": "cancelled"}
    last = [0.0, False]
    closing = _worker_closing()

    def should_stop() -> bool:  # throttled: each check is a round trip to the scheduler
        now = time.monotonic()
        if not last[1] and now - last[0] > POLL_S:
            last[0] = now
            last[1] = closing() or event.is_set()
        return last[1]

    start = time.perf_counter()
    if isolate:
        result = _run_pool().run(spec, should_stop)
    else:
        result = execute(spec, lambda: "sweep cancelled" if should_stop() else None)
    result["task_wall_s"] = time.perf_counter() - start
    result["worker_pid"] = os.getpid()
    result["worker_rss_mb"] = _worker_rss_mb()
    return result


# --------------------------------------------------------------------------- the client


def read_rows(output: Path) -> list[dict]:
    """The rows of ``<output>/summary.json`` (empty if there is none)."""
    path = Path(output) / "summary.json"
    if not path.exists():
        return []
    try:
        return json.loads(path.read_text())["rows"]
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise RunnerError(f"{path}: not a summary written by dualarm ({err})") from err


def write_rows(output: Path, rows: list[dict]) -> None:
    """summary.json (typed) and summary.csv, each replaced atomically."""
    from dualarm_drake.base import files

    files.save_json(output / "summary.json", {"rows": rows})
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    buf = _io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    files.write_text_atomic(output / "summary.csv", buf.getvalue())


def make_row(job: Job, result: dict) -> dict:
    """One summary row: name, parameters, status, message, headline metrics."""
    metrics = result.get("metrics") or {}
    row = {"name": job.name, **job.params, "status": result["status"],
           "message": result.get("message", "")}
    row.update({key: metrics.get(key) for key in HEADLINE_KEYS})
    row["sha"] = job.sha
    return row


class Progress:
    """Finished / failed / stopped counts with an estimate of the time left, on stderr:
    one line redrawn in place on a terminal, plain lines in a log."""

    def __init__(self, total: int, skipped: int, enabled: bool = True) -> None:
        self.total, self.skipped, self.enabled = total, skipped, enabled
        self.counts = {"complete": 0, "stopped": 0, "failed": 0, "interrupted": 0}
        self.start = self.first = time.perf_counter()
        self.tty = sys.stderr.isatty()
        if enabled and skipped:
            sys.stderr.write(f"  {skipped} of {total + skipped} runs already finished: "
                             "skipped\n")

    def update(self, name: str, status: str) -> None:
        """Count one finished run and show the state."""
        status = "failed" if status == "lost" else status
        self.counts[status] = self.counts.get(status, 0) + 1
        if not self.enabled:
            return
        done = sum(self.counts.values())
        now = time.perf_counter()
        elapsed = now - self.start
        if done == 1:
            self.first = now
        # The first result also paid for the cluster's start: rate from the ones after it.
        rate = (now - self.first) / (done - 1) if done > 2 else elapsed / done
        eta = rate * (self.total - done)
        c = self.counts
        text = (f"[{done}/{self.total}] {c['complete']} complete, {c['stopped']} stopped, "
                f"{c['failed']} failed, {c['interrupted']} interrupted; elapsed {elapsed:.0f} s,"
                f" about {eta:.0f} s left")
        if self.tty:
            end = "\n" if done == self.total else ""
            sys.stderr.write(f"\r\x1b[K  {text}{end}")
        else:
            sys.stderr.write(f"  {text} ({name}: {status})\n")
        sys.stderr.flush()

    def close(self) -> None:
        """End a redrawn line that did not reach the total."""
        if self.enabled and self.tty and sum(self.counts.values()) < self.total:
            sys.stderr.write("\n")


class _Signals:
    """SIGINT / SIGTERM set ``received`` (first signal) instead of raising."""

    def __init__(self) -> None:
        self.received: int | None = None
        self.count = 0

    @contextlib.contextmanager
    def installed(self) -> Iterator[_Signals]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def handler(signum, _frame):
            self.count += 1
            if self.received is None:
                self.received = signum
                sys.stderr.write(f"\n  {signal.Signals(signum).name}: stopping the runs "
                                 "(again to abandon them)\n")

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None):
    """A Client on ``scheduler``, or on a LocalCluster of ``workers`` single-threaded worker
    processes (default: one per core).

    On a LocalCluster the workers are forked from this process (Dask's ``fork`` start
    method: no second import of Dask, measured 0.1 s to start and close two workers against
    4.1 s spawned); each worker runs its jobs in processes of its own forkserver
    (``_RunPool``).
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError, ValueError) as err:
            raise RunnerError(f"--scheduler {scheduler}: cannot connect ({err})") from err
        with client:
            yield client
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise RunnerError(f"--workers: must be 1 or more, got {n}")
    main = threading.current_thread() is threading.main_thread()
    # Worker processes start with SIGINT ignored: a terminal's Ctrl-C goes to the whole
    # process group, and only the client must see it, to stop runs cleanly.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        with dask.config.set({"distributed.worker.multiprocessing-method": "fork"}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    with cluster, Client(cluster) as client:
        yield client


def _check_jobs(jobs: list[Job]) -> None:
    names = [j.name for j in jobs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise RunnerError(f"job names must be unique; repeated: {', '.join(dup)}")
    for name in names:
        if not name or name.startswith(".") or "/" in name or name in ("summary.csv",
                                                                         "summary.json"):
            raise RunnerError(f"job name {name!r}: must be a plain folder name")


def run_many(jobs: list[Job], output: Path, *, scheduler: str | None = None,
             workers: int | None = None, force: bool = False,
             progress: bool = True) -> list[dict]:
    """Run ``jobs`` on dask.distributed into ``output``; the summary rows, in job order.

    ``scheduler``: address of an existing cluster (``tcp://host:8786``); otherwise a
    LocalCluster of ``workers`` single-threaded processes (default one per core). Finished
    runs (complete, stopped by a guard, failed) already in ``output`` are skipped unless
    ``force``; interrupted ones run again. A run that raises is recorded (status ``failed``)
    and the others go on. SIGINT/SIGTERM stop the runs cleanly and raise ``Interrupted``.
    """
    return _run_many(jobs, Path(output), scheduler=scheduler, workers=workers, force=force,
                     progress=progress)


def _run_many(jobs: list[Job], output: Path, *, scheduler: str | None, workers: int | None,
              force: bool, progress: bool, isolate: bool = True,
              on_result: Callable[[dict], None] | None = None, client=None) -> list[dict]:
    """``run_many`` with the measuring hooks of ``app.bench`` and the tests:
    ``isolate=False`` runs in the worker (leaks); ``on_result`` sees every raw result;
    ``client`` reuses a connected Client (no cluster start)."""
    _check_jobs(jobs)
    by_name = {j.name: j for j in jobs}
    old = [] if force else read_rows(output)
    for row in old:
        job = by_name.get(row.get("name"))
        if job is None or row.get("sha") != job.sha:
            raise RunnerError(
                f"{output}: holds results of other runs ({row.get('name')!r} differs from "
                "this sweep); pass --force to replace them, or choose another --output")
    if (not force and output.exists() and not (output / "summary.json").exists()
            and any(output.iterdir())):
        raise RunnerError(f"{output}: exists and is not a sweep's folder (no summary.json); "
                          "pass --force to replace it, or choose another --output")
    rows = {r["name"]: r for r in old if r["status"] in FINISHED}
    todo = [j for j in jobs if j.name not in rows]
    output.mkdir(parents=True, exist_ok=True)
    ordered = lambda: [rows[j.name] for j in jobs if j.name in rows]  # noqa: E731
    bar = Progress(len(todo), len(jobs) - len(todo), enabled=progress)
    if not todo:
        return ordered()
    write_rows(output, ordered())  # drop stale interrupted rows now: they are rerun
    from distributed import Event, wait

    signals = _Signals()
    given = contextlib.nullcontext(client) if client is not None else None
    with signals.installed(), given or open_client(scheduler, workers) as client:
        stop = Event(f"dualarm-stop-{uuid.uuid4().hex}", client=client)
        futures = {}
        for job in todo:
            spec = {"folder": str((output / job.name).resolve()),
                    "scenario_text": job.scenario_text, "figures": job.figures,
                    "allow_unstable": job.allow_unstable}
            future = client.submit(run_task, spec, stop.name, isolate, pure=False,
                                   key=f"dualarm-{job.name}-{uuid.uuid4().hex[:8]}")
            futures[future] = job
        pending = set(futures)
        stopping_since = None
        while pending:
            if signals.received is not None and stopping_since is None:
                stopping_since = time.monotonic()
                stop.set()
                _cancel_queued(client, pending)
            if signals.count >= 2 or (stopping_since is not None
                                      and time.monotonic() - stopping_since > 60):
                client.cancel(list(pending), force=True)
                break
            if not any(f.done() for f in pending):
                with contextlib.suppress(TimeoutError):
                    wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
            for future in [f for f in pending if f.done()]:
                pending.discard(future)
                job = futures[future]
                result = _outcome(future, stopping=stopping_since is not None)
                if result is None:
                    continue
                if on_result is not None:
                    on_result(result)
                if result["status"] == "cancelled":
                    continue
                rows[job.name] = make_row(job, result)
                write_rows(output, ordered())
                bar.update(job.name, result["status"])
        bar.close()
        if not pending:  # clearing lets the scheduler forget the event (no task waits on it)
            with contextlib.suppress(Exception):
                stop.clear()
    if signals.received is not None:
        raise Interrupted(signals.received, ordered())
    return ordered()


def _outcome(future, stopping: bool) -> dict | None:
    """The result of a done future; None for one cancelled (or lost while stopping)."""
    try:
        if future.status == "finished":
            return future.result(timeout=30)
        if future.status == "error":  # outside the run: a worker lost, a helper killed
            err = future.exception(timeout=30)
            return {"status": "lost", "message": f"{type(err).__name__}: {err}"}
    except Exception as err:  # the scheduler no longer has it
        if stopping:
            return None
        return {"status": "lost", "message": f"result lost: {type(err).__name__}: {err}"}
    return None


def _cancel_queued(client, pending: set) -> None:
    """Cancel the futures no worker has started (running ones stop through the event)."""
    try:
        processing = {k for keys in client.processing().values() for k in keys}
    except Exception:  # the scheduler is unreachable: the event and the timeout remain
        return
    queued = [f for f in pending if f.key not in processing]
    if queued:
        client.cancel(queued)
