"""Run many scenarios, each in a fresh process: on this machine or on a Dask cluster, one API.

    rows = run_many(jobs, Path("results/sweep"))                    # this machine, 1 per core
    rows = run_many(jobs, out, scheduler="tcp://10.0.0.5:8786")     # an existing cluster

Every run goes through ``run.run_to_folder`` (the code path of ``dualarm run``) and writes
``<output>/<name>/``; ``<output>/summary.csv`` (and ``summary.json``, the same rows typed) get
one row per finished run, rewritten atomically after each run, so an interrupted sweep loses
nothing that finished and the same call later runs only what is missing.

Memory: Python LeafSystems are never freed (each built diagram stays alive: its size, measured,
is in docs/parallel.md, "One process per run"), so a process that ran the simulations itself
would grow without bound. Every run is therefore a fresh process of the standard library's
``forkserver``, preloaded once with the warm run path (``app.preload``), on a
``ProcessPoolExecutor`` with ``max_tasks_per_child=1`` (``_run_jobs``): the run's leak dies
with its process, and the process that hands out the runs never builds a diagram. Locally
that process is the command (one forkserver per command, no Dask); with ``--scheduler`` it is
each Dask worker (one forkserver per worker process), which runs each task's one job the same
way. There is one status ladder for every run, wherever it runs (``_child``).

Stopping: each run goes on while its lease file exists (and the process that handed it out
lives). The command removes the lease on SIGINT/SIGTERM, a Dask task when the client sets its
``distributed.Event``; the run's ``should_stop`` hook then ends the simulation, and the
partial result is written marked ``interrupted``. Runs not yet started are dropped.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses as dc
import errno
import functools
import hashlib
import io as _io
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterator
from glob import escape as glob_escape
from pathlib import Path

from dualarm_drake.base import reading, results
from dualarm_drake.base.interrupt import Interrupted
from dualarm_drake.base.process import keep_single_threaded

HEADLINE_KEYS = (
    "complete", "stop_reason", "pos_err_rms_m", "pos_err_max_m", "fI_settling_time_s",
    "fI_err_rms_after_settling_N", "dtau_max_Nm_max", "tau_hf_frac_max", "tau_peak_Nm_max",
    "q_err_rms_after_rad", "v_err_rms_after_rad_s", "dtau_max_Nm", "simulated_s",
    "wall_time_s",
)
"""metrics.json keys copied into each summary row."""

FINISHED = ("complete", "stopped", "failed")
"""Row statuses a rerun skips (runs are deterministic: they would end the same way).
``interrupted`` rows, and ``transient`` ones (``TRANSIENT_ERRNOS``, another writer busy on the
point, the run's process killed, its worker lost), are run again."""

TRANSIENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.ENOMEM,
                              errno.EAGAIN, errno.EMFILE, errno.ENFILE})
"""OS errors that say nothing about the run itself (a full disk, a file-size limit, memory or
descriptors exhausted): a run that meets one is ``transient``, not ``failed``."""

POLL_S = 0.25
"""How often a run checks whether to stop, and a Dask task asks the scheduler (a few times
per second)."""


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


# --------------------------------------------------------------------------- the runs


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def is_transient(err: BaseException) -> bool:
    """Whether a run's error says nothing about the run (``TRANSIENT_ERRNOS``, another
    process writing the same point or a file in its folder, memory exhausted): a resume runs
    it again."""
    # OutputExistsError (busy included): a point's folder held by something else, which
    # may be gone at the next resume; nothing about the run itself.
    return (isinstance(err, (results.OutputExistsError, MemoryError))
            or (isinstance(err, OSError) and err.errno in TRANSIENT_ERRNOS))


def _drop_leftovers(folder: Path) -> None:
    """Remove what an earlier attempt at this point left beside it: ``<name>.partial`` (and
    ``.partial.N``) folders this tool wrote (``replace_refusal`` says so); a user's folder of
    that name is left alone. The hidden work folder is taken over by ``run_to_folder``."""
    for old in folder.parent.glob(glob_escape(folder.name) + ".partial*"):
        if old.name != folder.name + ".partial" and not old.name.startswith(
                folder.name + ".partial."):
            continue
        if (not old.is_symlink() and results.read_marker(old) is not None
                and results.replace_refusal(old) is None):
            shutil.rmtree(old)



PRELOAD = ("dualarm_drake.app.preload",)
"""What the forkserver imports before it forks any run: the whole run path, warmed up by a
short run (importing ``app.preload`` runs it), so every run process starts warm."""

_SIGNALLED: list[str] = []
"""In a run process: the signal that asked it to stop (``_start_run_process``)."""


def _start_run_process() -> None:
    """A run process's set-up (the pool's initializer). Its stdout is the command's, not the
    run's to write, so it goes to stderr; SIGINT is the command's to act on (a terminal's
    Ctrl-C reaches the whole process group); SIGTERM ends the run as a stop does, so its
    partial result is written."""
    os.dup2(2, 1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda *_: _SIGNALLED.append("SIGTERM"))


def _child(request: dict, should_stop: Callable[[], object] | None = None) -> dict:
    """One run, and the only status ladder: ``run_to_folder``, then the result of its row
    (``complete`` / ``interrupted`` / ``stopped`` from its metrics, ``failed`` or
    ``transient`` (``is_transient``) for an error).

    In a run process (``_run_jobs``) it stops once its lease file is gone, its handing-out
    process (``watch_pid``) is gone, or it got SIGTERM; and it returns ``cancelled`` at once
    if the lease is gone before it starts. In the calling process (``should_stop`` given:
    ``dualarm bench``'s measurement of the leak) it stops when ``should_stop()`` says so."""
    # Lazy: Dask workers import this module, and Drake must load only where runs happen.
    from dualarm_drake.app.run import run_to_folder
    from dualarm_drake.model.feasibility import load_scenario

    lease = request.get("lease")
    if should_stop is None:
        if lease is not None and not os.path.exists(lease):
            return {"status": "cancelled"}
        Path(request["started"]).write_text(str(os.getpid()))
        should_stop = _stop_hook(lease, request["watch_pid"])
    start = time.perf_counter()
    try:
        unstable = request.get("allow_unstable", False)
        scenario = load_scenario(None, None, request["scenario_text"], allow_unstable=unstable)
        folder = Path(request["folder"])
        _drop_leftovers(folder)
        run_to_folder(scenario, folder, force=True, progress=False, figures=request["figures"],
                      allow_unstable=unstable, should_stop=should_stop)
        metrics = json.loads((folder / "metrics.json").read_text())
        result = {"metrics": metrics, "message": metrics.get("stop_reason") or ""}
        if metrics.get("complete", True):
            result["status"] = "complete"
        elif metrics.get("stopped_by") == "interrupted":
            result["status"] = "interrupted"
        else:
            result["status"] = "stopped"
    except Exception as err:  # recorded in the row; one failed run must not stop the others
        message = " ".join(str(err).split())[:300]
        result = {"status": "transient" if is_transient(err) else "failed",
                  "message": f"{type(err).__name__}: {message}",
                  "traceback": traceback.format_exc(limit=4), "metrics": {}}
    import resource

    result["run_wall_s"] = time.perf_counter() - start
    # The peak of the process that ran it: the run's own, unless it ran in the caller.
    result["child_peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def _stop_hook(lease: str | None, watch: int) -> Callable[[], str | None]:
    """A run process's ``should_stop``: the reason to stop, checked at most every
    ``POLL_S`` (a stat and a kill(0) each time)."""
    last = [0.0]

    def should_stop() -> str | None:
        if _SIGNALLED:
            return _SIGNALLED[0]
        now = time.monotonic()
        if now - last[0] > POLL_S:
            last[0] = now
            if lease is not None and not os.path.exists(lease):
                return "sweep cancelled"
            if not _pid_alive(watch):  # killed outright: its runs must not go on
                return "the process that started the run is gone"
        return None

    return should_stop


def forkserver_context():
    """The ``forkserver`` context the runs are started from, preloaded with ``PRELOAD``.

    The server is started at the first run of this process and serves every later one; it
    is a fresh interpreter (started by fork and exec), single-threaded, which forks each
    run process from its warm image. It inherits this process's environment, made
    single-threaded first (``keep_single_threaded``)."""
    import multiprocessing

    keep_single_threaded()
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(PRELOAD))
    return context


LOST = ("run process ended with no result: killed from outside (the OOM killer, a kill -9), "
        "or stopped with its pool when another run's process was")
"""The message of a run whose process died before it could report (status ``transient``)."""


UNSTARTED = ("run process ended before its run began (its error is on stderr; a script "
             "that calls run_many must keep its own work under if __name__ == '__main__':, "
             "since each run process imports it)")
"""The message of the runs left when a pool broke before any of its runs began."""


def _run_jobs(requests: list[dict], workers: int, stopping: Callable[[], int],
              report: Callable[[int, dict], None]) -> None:
    """Run each request in a fresh process (``_child``), ``workers`` at once, and
    ``report(index, result)`` each as it ends.

    ``stopping()`` is polled every ``POLL_S``: 1 removes the lease, so the running runs stop
    and report their partial results and the queued ones are dropped; 2 also kills the
    running ones, unreported. A run process that dies breaks its pool (the standard library
    then ends the others): the runs that had started are reported ``transient`` (``LOST``),
    the others go to a new pool, unless none had begun (``UNSTARTED``: all ``transient``)."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    context = forkserver_context()
    with tempfile.TemporaryDirectory(prefix="dualarm-runs-") as tmp:
        lease = Path(tmp) / "lease"
        lease.touch()
        todo = dict(enumerate(requests))
        while todo and lease.exists():
            before = len(todo)
            with ProcessPoolExecutor(workers, mp_context=context, max_tasks_per_child=1,
                                     initializer=_start_run_process) as pool:
                futures = {pool.submit(_child, dict(request, lease=str(lease),
                                                    started=f"{tmp}/{k}.started",
                                                    watch_pid=os.getpid())): k
                           for k, request in todo.items()}
                pending = set(futures)
                while pending:
                    level = stopping()
                    if level and lease.exists():
                        lease.unlink()
                        for future in pending:
                            future.cancel()  # those not yet handed to a process
                    if level >= 2:
                        _kill_started(Path(tmp), [futures[f] for f in pending])
                        pool.shutdown(wait=False, cancel_futures=True)
                        return
                    done, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
                    for future in done:
                        k = futures[future]
                        result = _result_of(future, Path(tmp) / f"{k}.started")
                        if result is None:  # cancelled, or never started in a broken pool
                            continue
                        del todo[k]
                        if result["status"] != "cancelled":
                            report(k, result)
            if len(todo) == before and lease.exists():  # the pool broke before any run began
                for k in todo:
                    report(k, {"status": "transient", "message": UNSTARTED, "metrics": {}})
                return


def _result_of(future, started: Path) -> dict | None:
    """A done future's result; ``transient`` for a run whose process died; None for one
    cancelled or never started (its pool broke first)."""
    from concurrent.futures.process import BrokenProcessPool

    if future.cancelled():
        return None
    try:
        return future.result()
    except BrokenProcessPool:
        if not started.exists():
            return None
        return {"status": "transient", "message": LOST, "metrics": {}}
    except Exception as err:  # the result could not come back (it did not pickle)
        return {"status": "transient", "message": f"result lost: {type(err).__name__}: {err}",
                "metrics": {}}


def _kill_started(tmp: Path, indices: list[int]) -> None:
    """SIGKILL the run processes of ``indices`` that have started (a second signal)."""
    for k in indices:
        with contextlib.suppress(OSError, ValueError):
            os.kill(int((tmp / f"{k}.started").read_text()), signal.SIGKILL)


def _allow_children() -> None:
    """Let this process start run processes. A Dask worker under a Nanny is a daemonic
    process, which ``multiprocessing`` forbids to start any; the flag only makes its
    children be ended at its exit, and its run processes stop on their own once it is gone
    (``watch_pid``)."""
    import multiprocessing

    process = multiprocessing.current_process()
    if process.daemon:
        process.daemon = False


def _worker_rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def run_task(spec: dict, stop_event: str, isolate: bool = True) -> dict:
    """What a Dask worker runs for one job: the job in a fresh run process of the worker's
    forkserver (``_run_jobs``), or with ``isolate=False`` in the worker itself, which leaks
    (kept for measuring the leak). The result dict for the summary row."""
    from distributed import Event

    event = Event(stop_event)
    if event.is_set():
        return {"status": "cancelled"}
    last = [0.0, False]

    def should_stop() -> bool:  # throttled: each check is a round trip to the scheduler
        now = time.monotonic()
        if not last[1] and now - last[0] > POLL_S:
            last[0] = now
            last[1] = event.is_set()
        return last[1]

    start = time.perf_counter()
    if isolate:
        _allow_children()
        out: list[dict] = []
        _run_jobs([spec], 1, lambda: int(should_stop()), lambda _, result: out.append(result))
        result = out[0] if out else {"status": "cancelled"}
    else:
        result = _child(spec, should_stop=lambda: "sweep cancelled" if should_stop() else None)
    result["task_wall_s"] = time.perf_counter() - start
    result["worker_pid"] = os.getpid()
    result["worker_rss_mb"] = _worker_rss_mb()
    return result


# --------------------------------------------------------------------------- the client


def read_rows(output: Path) -> list[dict]:
    """The rows of ``<output>/summary.json`` (empty if there is none).

    A damaged one (not a regular file, over ``reading.MAX_SUMMARY_BYTES``, not UTF-8 or JSON,
    rows that are not the ones ``write_rows`` writes) is a one-line RunnerError that refuses
    the folder: its finished runs cannot be told, so nothing is run or written."""
    path = Path(output) / "summary.json"
    if not os.path.lexists(path):
        return []

    def damaged(why: str) -> RunnerError:
        return RunnerError(f"{path}: damaged summary ({why}), so the finished runs beside "
                           "it cannot be reused: pass --force to rerun every run (--force "
                           "replaces only what dualarm wrote), or choose another --output")

    try:
        data = reading.read_json_limited(path, reading.MAX_SUMMARY_BYTES, "summary file")
    except reading.InputFileError as err:
        why = str(err).removeprefix(f"{path}: ").removeprefix("damaged summary file: ")
        raise damaged(why.split(": give a ")[0]) from err
    rows = data.get("rows") if isinstance(data, dict) else None
    if not isinstance(rows, list):
        raise damaged('not a JSON object with a list of "rows"')
    for k, row in enumerate(rows):
        name = row.get("name") if isinstance(row, dict) else None
        if not (isinstance(name, str) and 0 < len(name) <= 255
                and isinstance(row.get("status"), str)
                and isinstance(row.get("sha", ""), str)):
            raise damaged(f"row {k} is not a mapping with a run's name and status")
    return rows


def write_rows(output: Path, rows: list[dict]) -> None:
    """summary.json (typed) and summary.csv, each replaced atomically, only in a folder
    dualarm made and only over the summaries it wrote (``results.guarded_write``)."""
    results.guarded_write(output, "summary.json",
                          json.dumps({"rows": rows}, indent=2, sort_keys=True) + "\n")
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    fields = [f for f in fields if f != RECORD_KEY]
    buf = _io.StringIO()
    if rows:
        writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    results.guarded_write(output, "summary.csv", buf.getvalue())


HASH_MAX_BYTES = 1 << 20
"""Files of a finished run up to this size are recorded by SHA-256 (metrics.json,
scenario.yaml, the figures), larger ones (the log) by size: a resume reads kilobytes a run,
not the logs again."""

RECORD_KEY = "files"
"""The summary.json key of a finished run's record (``folder_record``), kept out of
summary.csv."""

UNRECORDED = (results.MARKER_FILE, "snapshots.png", "animation.gif")
"""What may change in a finished run's folder: the marker (``dualarm render`` lists its
pictures there) and the pictures ``dualarm render`` draws again (``report.render``)."""

RESULT_FILES = ("metrics.json", "log.npz", "scenario.yaml")
"""What a run folder holds whenever its run wrote a result (``run.run_to_folder``)."""


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def folder_record(folder: Path) -> dict[str, list]:
    """``{name: [size, sha256 or None]}`` of each regular file in a run's folder (its
    subfolders too, by relative path) but ``UNRECORDED``; ``{}`` when there is no folder (a
    failed run)."""
    record: dict[str, list] = {}
    if folder.is_symlink() or not folder.is_dir():
        return record
    for path in sorted(folder.rglob("*")):
        if path.is_symlink() or not path.is_file() or path.name in UNRECORDED:
            continue
        size = path.stat().st_size
        record[path.relative_to(folder).as_posix()] = [
            size, _sha256(path) if size <= HASH_MAX_BYTES else None]
    return record


def record_mismatch(folder: Path, row: dict) -> str | None:
    """Why the finished run of ``row`` cannot be reused from ``folder`` (a file of its
    record missing, of another size or hash; without a record, for a complete or stopped
    run, one of ``RESULT_FILES`` missing), or None."""
    record = row.get(RECORD_KEY)
    if not isinstance(record, dict):
        if row.get("status") not in ("complete", "stopped"):
            return None
        record = {name: None for name in RESULT_FILES}
    if record and (folder.is_symlink() or not folder.is_dir()):
        return f"its folder {folder.name}/ is missing"
    for name, entry in record.items():
        path = folder / name
        if path.is_symlink() or not path.is_file():
            return f"{folder.name}/{name} is missing"
        if not (isinstance(entry, list) and len(entry) == 2):
            continue
        size, digest = entry
        actual = path.stat().st_size
        if actual != size:
            return f"{folder.name}/{name} is {actual} bytes, recorded {size}"
        if digest is not None and _sha256(path) != digest:
            return f"{folder.name}/{name} differs from what the run wrote (SHA-256)"
    return None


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
        self.counts = {"complete": 0, "stopped": 0, "failed": 0, "transient": 0,
                       "interrupted": 0}
        self.start = self.first = time.perf_counter()
        self.tty = sys.stderr.isatty()
        if enabled and skipped:
            sys.stderr.write(f"  {skipped} of {total + skipped} runs already finished: "
                             "skipped\n")

    def update(self, name: str, status: str) -> None:
        """Count one finished run and show the state."""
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
                f"{c['failed']} failed, {c['transient']} to retry, {c['interrupted']} "
                f"interrupted; elapsed {elapsed:.0f} s,"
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
    """SIGINT / SIGTERM set ``received`` (first signal) instead of raising, once runs are out
    (``running``): they are then stopped and their partial results kept. Before that (the
    command still connecting to a scheduler or starting its cluster, waits with no run to
    save) the first signal raises ``Interrupted`` at once, whatever the wait."""

    def __init__(self) -> None:
        self.received: int | None = None
        self.count = 0
        self.running = False

    @contextlib.contextmanager
    def installed(self) -> Iterator[_Signals]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def handler(signum, _frame):
            self.count += 1
            if not self.running:
                raise Interrupted(signum)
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


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)




def local_workers(workers: int | None = None) -> int:
    """How many runs this machine runs at once: ``workers`` (default one per usable core,
    ``usable_cores``), at most the usable cores (more is capped, with a message)."""
    cores = usable_cores()
    n = workers if workers is not None else cores
    if n < 1:
        raise RunnerError(f"--workers: must be 1 or more, got {n}")
    if n > cores:
        # Each worker's run is a simulation process of its own: more of them than cores only
        # share the cores (and multiply the memory: each run holds a few hundred MB).
        print(f"dualarm: --workers {n}: this machine runs {cores} at once (its usable cores); "
              f"using {cores}", file=sys.stderr)
        n = cores
    return n


SCHEDULER_SCHEMES = ("tcp",)
"""The Dask comm ``--scheduler`` may name: plain TCP. (``tls://`` needs certificates dualarm
is not given, ``ucx://`` a library it does not install, ``inproc://`` is one process's.)"""

DASK_PORT = 8786
"""The Dask scheduler's default port, used when ``--scheduler`` names none."""

SCHEDULER_CONNECT_S = 3.0
"""How long ``check_scheduler`` waits for the name to resolve and the port to answer."""


def check_scheduler(address: str, timeout: float = SCHEDULER_CONNECT_S) -> tuple[str, int]:
    """``(host, port)`` of a ``--scheduler`` address (``tcp://HOST:PORT``, ``HOST:PORT``),
    checked before anything is written: its scheme, its port (1..65535), that the host
    resolves and that something answers on the port, each within ``timeout`` s. A
    RunnerError naming ``--scheduler`` otherwise."""
    import socket
    import urllib.parse

    def refuse(why: str) -> RunnerError:
        return RunnerError(f"--scheduler {address}: {why}")

    text = address.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in SCHEDULER_SCHEMES:
        raise refuse(f"unsupported scheme '{scheme}://' (give "
                     f"{' or '.join(s + '://HOST:PORT' for s in SCHEDULER_SCHEMES)})")
    try:
        parts = urllib.parse.urlsplit(f"//{rest}")
        host, port = parts.hostname, parts.port
    except ValueError as err:
        raise refuse(f"bad address ({err}; give tcp://HOST:PORT, port 1..65535)") from err
    if not host or parts.path not in ("", "/") or parts.query or parts.username:
        raise refuse("bad address (give tcp://HOST:PORT)")
    port = DASK_PORT if port is None else port
    if not 1 <= port <= 65535:
        raise refuse(f"port must be in 1..65535, got {port}")
    found: list = []

    def resolve() -> None:
        try:
            found.append(socket.getaddrinfo(host, port, type=socket.SOCK_STREAM))
        except OSError as err:
            found.append(err)

    thread = threading.Thread(target=resolve, daemon=True)
    thread.start()
    thread.join(timeout)
    if not found:
        raise refuse(f"the host '{host}' did not resolve within {timeout:g} s")
    if isinstance(found[0], OSError):
        raise refuse(f"unknown host '{host}' ({found[0].strerror or found[0]})")
    errors = []
    for family, kind, proto, _, addr in found[0]:
        try:
            with socket.socket(family, kind, proto) as sock:
                sock.settimeout(timeout)
                sock.connect(addr)
            return host, port
        except OSError as err:
            errors.append(err.strerror or type(err).__name__)
    raise refuse(f"no scheduler answers on port {port} ({'; '.join(dict.fromkeys(errors))}; "
                 f"waited at most {timeout:g} s)")


@contextlib.contextmanager
def open_client(scheduler: str | None = None, workers: int | None = None):
    """A Dask Client on ``scheduler`` (a cluster's ``tcp://host:port``); without one, on a
    LocalCluster of ``workers`` single-threaded worker processes (Nanny workers, spawned:
    ``dualarm bench``'s stand-in for a cluster; ``run_many`` runs locally without Dask)."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler(scheduler)
        _check_scheduler_answers(scheduler)
        try:
            client = Client(scheduler, timeout=10)
        except Exception as err:  # noqa: BLE001 (what answered may be no Dask scheduler:
            # its bytes read as a frame size raise a MemoryError, a TypeError, ...)
            why = " ".join(str(err).split())[:200] or type(err).__name__
            raise RunnerError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                              f"there ({type(err).__name__}: {why})") from err
        with client:
            yield client
        return
    # Dask's scratch (``temporary-directory``, by default ``dask-scratch-space`` in the
    # shared temporary folder, locked with ``flock``) is a private folder of this command:
    # another user's folder of that name, or a lock held on it, cannot stall or redirect it.
    scratch = tempfile.mkdtemp(prefix="dualarm-dask-")
    log = logging.getLogger("distributed")
    level = log.level
    try:
        with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                              "temporary-directory": scratch}):
            cluster = LocalCluster(n_workers=local_workers(workers), threads_per_worker=1,
                                   processes=True, dashboard_address=":0",
                                   local_directory=scratch, silence_logs=logging.ERROR)
            with cluster, Client(cluster) as client:
                try:
                    yield client
                finally:
                    # What Dask logs while its comms shut down after the work is done or
                    # stopped (a scheduler gone before a client's read) is no news to the user.
                    log.setLevel(logging.CRITICAL)
    finally:
        log.setLevel(level)
        shutil.rmtree(scratch, ignore_errors=True)


SCHEDULER_ANSWER_S = 10.0
"""How long a ``--scheduler`` has to answer an identity request before the command gives up."""


def _check_scheduler_answers(scheduler: str, timeout_s: float = SCHEDULER_ANSWER_S) -> None:
    """Raise ``RunnerError`` naming ``--scheduler`` unless a Dask scheduler answers at
    ``scheduler`` within ``timeout_s``: a peer that accepts the connection and never speaks
    would hold ``Client`` past its own timeout (it bounds only the connection)."""
    import asyncio

    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.core import rpc

    async def identity() -> dict:
        remote = rpc(scheduler)
        try:
            return await remote.identity()
        finally:
            await remote.close_rpc()

    try:
        scheme, where = parse_address(scheduler)
        if scheme in ("tcp", "tls"):  # a refused connection is said at once, not retried
            import socket

            socket.create_connection(parse_host_port(where), timeout=timeout_s).close()
        answer = asyncio.run(asyncio.wait_for(identity(), timeout_s))
    except TimeoutError as err:
        raise RunnerError(f"--scheduler {scheduler}: no answer within {timeout_s:g} s (is a "
                          "Dask scheduler listening there?)") from err
    except OSError as err:  # refused, unreachable, no such host
        raise RunnerError(f"--scheduler {scheduler}: cannot connect "
                          f"({err.strerror or err})") from err
    except Exception as err:  # an unknown scheme, a bad address
        raise RunnerError(f"--scheduler {scheduler}: cannot connect ({type(err).__name__}: "
                          f"{' '.join(str(err).split())[:200]})") from err
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise RunnerError(f"--scheduler {scheduler}: what answers there is not a Dask "
                          "scheduler")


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
    """Run ``jobs`` into ``output``, each in a fresh process; the summary rows, in job order.

    ``scheduler``: address of an existing Dask cluster (``tcp://host:8786``); otherwise on
    this machine, ``workers`` runs at once (default one per core, ``local_workers``).
    Finished runs (complete, stopped by a guard, failed) already in ``output`` are skipped
    unless ``force``; interrupted and transient ones run again. A run that raises is recorded
    (status ``failed``) and the others go on. SIGINT/SIGTERM stop the runs cleanly and raise
    ``Interrupted``.
    """
    return _run_many(jobs, Path(output), scheduler=scheduler, workers=workers, force=force,
                     progress=progress)


SUMMARY_FILES = ("summary.csv", "summary.json")


def _in_claimed_folder(run: Callable[..., list[dict]]) -> Callable[..., list[dict]]:
    """``run(jobs, output, ...)`` inside ``results.claim_folder(output, "sweep")``: created with
    the marker or, when resumed (or rerun with ``--force``), only a folder dualarm made that
    holds nothing else and no summary it did not write; locked for the whole call (a second
    command on it is refused at its start); removed again if the call fails before any run
    wrote a result (an unreachable ``--scheduler``). A caller that holds the folder already
    (``dualarm reproduce``, a study's ``runs/``) shares its claim."""

    @functools.wraps(run)
    def claimed(jobs: list[Job], output: Path, *args, **kwargs) -> list[dict]:
        _check_jobs(jobs)  # bad names are refused before anything is created
        with results.claim_folder(output, "sweep", names=SUMMARY_FILES):
            return run(jobs, output, *args, **kwargs)

    return claimed




@_in_claimed_folder
def _run_many(jobs: list[Job], output: Path, *, scheduler: str | None, workers: int | None,
              force: bool, progress: bool, isolate: bool = True,
              on_result: Callable[[dict], None] | None = None, client=None) -> list[dict]:
    """``run_many`` with the measuring hooks of ``dualarm bench`` and the tests:
    ``isolate=False`` runs in the Dask worker (leaks); ``on_result`` sees every raw result;
    ``client`` runs on a connected Dask Client (no cluster start). The jobs were checked by
    ``_in_claimed_folder``, before the folder was claimed."""
    by_name = {j.name: j for j in jobs}
    old = [] if force else read_rows(output)
    for row in old:
        job = by_name.get(row.get("name"))
        if job is None or row.get("sha") != job.sha:
            raise RunnerError(
                f"{output}: holds results of other runs ({row.get('name')!r} differs from "
                "this sweep); pass --force to replace them, or choose another --output")
    # A finished row is reused only if its folder still holds what the run wrote (sizes and
    # hashes recorded when it finished); otherwise the run is run again, and its row says why.
    rows, rerun = {}, {}
    for r in old:
        if r["status"] in FINISHED:
            why = record_mismatch(output / r["name"], r)
            if why is None:
                rows[r["name"]] = r
            else:
                rerun[r["name"]] = why
    todo = [j for j in jobs if j.name not in rows]
    ordered = lambda: [rows[j.name] for j in jobs if j.name in rows]  # noqa: E731
    for name, why in rerun.items():
        sys.stderr.write(f"  {name} finished before, but {why}: running it again\n")
    bar = Progress(len(todo), len(jobs) - len(todo), enabled=progress)
    if not todo:
        return ordered()
    n = local_workers(workers) if scheduler is None and client is None else 0
    write_rows(output, ordered())  # drop stale interrupted rows now: they are rerun

    def finish(job: Job, result: dict) -> None:
        if on_result is not None:
            on_result(result)
        row = make_row(job, result)
        if job.name in rerun:
            row["rerun"] = rerun[job.name]
        row[RECORD_KEY] = folder_record(output / job.name)
        rows[job.name] = row
        write_rows(output, ordered())
        bar.update(job.name, result["status"])

    specs = [{"folder": str((output / job.name).resolve()), "scenario_text": job.scenario_text,
              "figures": job.figures, "allow_unstable": job.allow_unstable} for job in todo]
    signals = _Signals()
    with signals.installed():
        if n:
            _run_here(todo, specs, n, signals, finish)
        else:
            given = contextlib.nullcontext(client) if client is not None else None
            with given or open_client(scheduler) as client:
                _run_on_cluster(client, todo, specs, isolate, signals, finish)
        bar.close()
    if signals.received is not None:
        raise Interrupted(signals.received, ordered())
    return ordered()


STOP_WAIT_S = 60.0
"""How long stopped runs may take to write their partial results before they are abandoned,
as a second signal abandons them."""


def _stopping(signals: _Signals) -> Callable[[], int]:
    """``_run_jobs``'s ``stopping`` from the command's signals: 1 after the first, 2 after
    a second one or ``STOP_WAIT_S`` after the first."""
    since: list[float] = []

    def level() -> int:
        if signals.received is None:
            return 0
        if not since:
            since.append(time.monotonic())
        return 2 if signals.count >= 2 or time.monotonic() - since[0] > STOP_WAIT_S else 1

    return level


def _run_here(jobs: list[Job], specs: list[dict], workers: int, signals: _Signals,
              finish: Callable[[Job, dict], None]) -> None:
    """The jobs on this machine: ``_run_jobs`` in this process, ``workers`` at once."""
    signals.running = True

    def report(k: int, result: dict) -> None:
        result["worker_pid"] = os.getpid()  # the process that handed the run out
        result["worker_rss_mb"] = _worker_rss_mb()
        finish(jobs[k], result)

    _run_jobs(specs, workers, _stopping(signals), report)


def _run_on_cluster(client, jobs: list[Job], specs: list[dict], isolate: bool,
                    signals: _Signals, finish: Callable[[Job, dict], None]) -> None:
    """The jobs as Dask tasks (``run_task``) on ``client``'s cluster."""
    from distributed import Event, wait

    stop = Event(f"dualarm-stop-{uuid.uuid4().hex}", client=client)
    signals.running = True  # from the first task out, a signal stops them (the event)
    futures = {client.submit(run_task, spec, stop.name, isolate, pure=False,
                             key=f"dualarm-{job.name}-{uuid.uuid4().hex[:8]}"): job
               for job, spec in zip(jobs, specs, strict=True)}
    pending = set(futures)
    level, stopped = _stopping(signals), False
    while pending:
        if level() and not stopped:
            stopped = True
            # Queued tasks are not cancelled: each sees the event when it starts and returns
            # at once, so every task is still waited for (cancelling "queued" ones raced
            # with their start, and a run left untracked outlived the command).
            stop.set()
        if level() >= 2:
            client.cancel(list(pending), force=True)
            break
        if not any(f.done() for f in pending):
            with contextlib.suppress(TimeoutError):
                wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
        for future in [f for f in pending if f.done()]:
            pending.discard(future)
            result = _outcome(future, stopping=level() > 0)
            if result is not None and result["status"] != "cancelled":
                finish(futures[future], result)
    if not pending:  # clearing lets the scheduler forget the event (no task waits on it)
        with contextlib.suppress(Exception):
            stop.clear()


def _outcome(future, stopping: bool) -> dict | None:
    """The result of a done future; None for one cancelled (or lost while stopping)."""
    try:
        if future.status == "finished":
            return future.result(timeout=30)
        if future.status == "error":  # outside the run: a worker lost
            err = future.exception(timeout=30)
            return {"status": "transient", "message": f"{type(err).__name__}: {err}"}
    except Exception as err:  # the scheduler no longer has it
        if stopping:
            return None
        return {"status": "transient",
                "message": f"result lost: {type(err).__name__}: {err}"}
    return None

