"""Faults around the work rather than in it, through real ``dualarm`` processes: standard
streams closed or broken, a signal while Drake is still loading, more workers than cores, and
sweep points that failed for a reason outside the run (resumed, nothing left behind)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from dualarm_drake.app import runner
from dualarm_drake.app.runner import Job, _run_many, local_workers, read_rows, usable_cores
from dualarm_drake.base.results import output_folder
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.loading import dump_scenario
from tests.conftest import ROOT, TINY_STUDY

CIRCLE = str(ROOT / "diagrams/circle_transport.yaml")
DUALARM = [sys.executable, "-m", "dualarm_drake.app.entry"]
RUN = ["run", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh", "--no-render"]


def _shell(command: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", command], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, **kw)


def _cmd(args: list[str]) -> str:
    import shlex

    return " ".join(shlex.quote(a) for a in DUALARM + args)


@pytest.mark.parametrize("redirect", ["| true", ">&-", "2>&- >/dev/null", ">&- 2>&-",
                                      ">/dev/full"])
def test_closed_or_broken_streams_neither_fail_nor_fake_the_run(redirect, tmp_path):
    """``| true`` (the reader gone before the first line, unbuffered output), stdout closed,
    stderr closed, both closed, stdout a full device: the run is simulated and written, and
    the exit code is the run's (0), not 0 for nothing simulated, 1 before starting or 120."""
    out = tmp_path / "out"
    args = RUN + ["--scenario_text", "{duration: 0.05}", "--output", str(out)]
    done = _shell(f"{_cmd(args)} {redirect}; exit ${{PIPESTATUS[0]}}",
                  env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert done.returncode == 0, done.stderr
    assert (out / "log.npz").is_file() and (out / "metrics.json").is_file()
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr
    if "full" in redirect:  # a full disk behind stdout is said, once
        assert done.stderr.count("standard output: No space left on device") == 1


def test_a_closed_stderr_does_not_become_a_result_file(tmp_path):
    """With descriptor 2 closed the first file the run opens would get it, and every warning
    would land in that file; /dev/null is opened there first."""
    out = tmp_path / "out"
    args = RUN + ["--scenario_text", "{duration: 0.05}", "--output", str(out)]
    # The child writes to fd 2 after the run: that must reach /dev/null, not a run's file.
    script = tmp_path / "child.py"
    script.write_text(
        "import os, sys\n"
        "from dualarm_drake.app.entry import main\n"
        f"sys.argv = ['dualarm'] + {args!r}\n"
        "rc = main()\n"
        "os.write(2, b'STRAY-STDERR-TEXT')\n"
        "sys.exit(rc)\n")
    done = _shell(f"{sys.executable} {script} 2>&-")
    assert done.returncode == 0, done.stdout
    for path in out.rglob("*"):
        if path.is_file():
            assert b"STRAY-STDERR-TEXT" not in path.read_bytes(), path


@pytest.mark.serial
@pytest.mark.parametrize("delay", [0.15, 0.6, 1.5, 3.0])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_at_any_moment_of_start_up_is_one_line(delay, sig, tmp_path):
    """A signal while Python imports the command, while pydrake initialises (which turns an
    exception inside it into ``ImportError: initialization failed``), while the parser is
    built, or while the run starts: exit 128 + N, one line, no traceback."""
    out = tmp_path / "out"
    # 20 s of circle: still running at the last delay on a fast machine (the signal ends it).
    # faulthandler: should the process crash instead (a signal it does not handle), its
    # Python stack is in the stderr the assertions print.
    proc = subprocess.Popen(DUALARM + RUN + ["--scenario_text", "{duration: 20.0}",
                                             "--output", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONFAULTHANDLER="1"))
    time.sleep(delay)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=300)
    if proc.returncode == -sig:  # before Python ran a line of ours: killed, nothing said
        assert stderr == "" and not out.exists()
        return
    if stderr.startswith("Fatal Python error: init_import_site"):
        # Before Python ran a line of ours either: the interpreter was still importing its
        # own site module (a slow start on a loaded machine), and CPython ends that itself.
        assert "dualarm_drake" not in stderr and not out.exists(), stderr
        return
    assert proc.returncode == 128 + sig, stderr
    assert "Traceback" not in stderr and "Error" not in stderr, stderr
    assert f"dualarm: {signal.Signals(sig).name}" in stderr or \
        f"interrupted by {signal.Signals(sig).name}" in stderr, stderr


@pytest.mark.serial
@pytest.mark.parametrize("delay", [0.6, 2.0, 5.0])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_a_study_starts_or_runs_is_one_line(delay, sig, tmp_path):
    """``dualarm study``: a signal while Drake loads, while the cluster starts, or while the
    first runs go: exit 128 + N, one line, no traceback."""
    studies = tmp_path / "studies.yaml"
    studies.write_text(TINY_STUDY.replace("switching_gain: [5]", "switching_gain: [5, 10, 20]"
                                          ).replace("duration: 0.01", "duration: 10.0"))
    proc = subprocess.Popen(DUALARM + ["study", "tiny", "--file", str(studies), "--output",
                                       str(tmp_path / "study"), "--workers", "1"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 128 + sig, stderr
    assert "Traceback" not in stderr, stderr
    assert f"interrupted by {signal.Signals(sig).name}" in stderr, stderr


def test_more_workers_than_cores_are_capped_with_a_message(capsys):
    cores = usable_cores()
    assert local_workers(cores + 7) == cores
    err = capsys.readouterr().err
    assert f"--workers {cores + 7}: this machine runs {cores} at once" in err
    with pytest.raises(runner.RunnerError, match="must be 1 or more"):
        local_workers(0)


def _jobs(n: int, duration: float) -> list[Job]:
    scenario = load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {duration}}}")
    text = dump_scenario(scenario)
    return [Job(f"point{k}", text, {"k": k}) for k in range(n)]


def test_a_killed_run_is_transient_and_the_resume_runs_it(tmp_path):
    """A run process killed from outside (the OOM killer, kill -9) is no property of the run:
    its row says ``transient`` and the same call later runs it again to completion."""
    out = tmp_path / "sweep"
    # 10 s of circle: seconds of wall time even on a fast machine, so the kill lands mid-run.
    jobs = _jobs(1, 10.0)
    killed: list[int] = []

    def kill_the_run() -> None:  # the run: a child of this process's forkserver
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                servers = [c for c in psutil.Process().children()
                           if "forkserver" in " ".join(c.cmdline())]
                runs = [run for server in servers for run in server.children()]
                if runs and (out / "summary.json").exists():
                    time.sleep(0.3)  # the run has started; it lasts seconds more
                    runs[0].kill()
                    killed.append(runs[0].pid)
                    return
            except (psutil.Error, ProcessLookupError):
                pass  # a process gone meanwhile: look again
            time.sleep(0.05)

    import threading

    killer = threading.Thread(target=kill_the_run)
    killer.start()
    rows = _run_many(jobs, out, scheduler=None, workers=1, force=False, progress=False)
    killer.join()
    assert killed, "the run's process was never seen"
    assert rows[0]["status"] == "transient", rows[0]
    assert rows[0]["message"].startswith("run process ended with")
    rows = _run_many(jobs, out, scheduler=None, workers=1, force=False, progress=False)
    assert rows[0]["status"] == "complete"  # the resume (no --force) ran it again
    assert read_rows(out) == rows


def test_the_runs_are_forked_by_a_single_threaded_forkserver(tmp_path):
    """The session's fork check (conftest) sees this process's forks only. The runs are
    forked by the runner's forkserver, which must have no other thread when it forks (a fork
    of a threaded process can deadlock in the child): it is one per process, and warm."""
    rows = _run_many(_jobs(2, 0.05), tmp_path / "sweep", scheduler=None, workers=1,
                     force=False, progress=False)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    servers = [c for c in psutil.Process().children() if "forkserver" in " ".join(c.cmdline())]
    assert len(servers) == 1, [c.cmdline() for c in servers]
    assert servers[0].num_threads() == 1


class _Abandoned(Exception):
    pass


def test_a_busy_point_is_transient_and_rerun_once_free(tmp_path):
    """Another process writing the same point (its work folder locked) makes that point
    ``transient``; the other points complete; the resume runs only the busy one."""
    out = tmp_path / "sweep"
    jobs = _jobs(2, 0.05)
    _run_many(jobs[:1], out, scheduler=None, workers=1, force=False, progress=False)
    with pytest.raises(_Abandoned), output_folder(out / "point1"):  # holds point1's lock
        rows = _run_many(jobs, out, scheduler=None, workers=1, force=False, progress=False)
        assert [r["status"] for r in rows] == ["complete", "transient"], rows
        assert "another dualarm process is writing it" in rows[1]["message"]
        raise _Abandoned  # the other writer gives up: its work is kept as point1.partial
    assert (out / "point1.partial").is_dir()
    first = (out / "point0" / "log.npz").stat().st_mtime_ns
    rows = _run_many(jobs, out, scheduler=None, workers=1, force=False, progress=False)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    assert (out / "point0" / "log.npz").stat().st_mtime_ns == first  # not rerun
    assert read_rows(out) == rows
    assert not list(out.glob("*.partial*"))  # the rerun point's leftover is gone


@pytest.mark.experiment  # a minute: a fresh interpreter's first run; CI runs it
def test_a_full_disk_is_transient_and_the_rerun_leaves_no_partial(tmp_path):
    """A file-size limit (``ulimit -f``, what a full file system looks like to the run: the
    write fails with EFBIG) makes the point ``transient`` with its partial folder kept; the
    rerun without the limit completes it and removes that ``.partial``."""
    out = tmp_path / "sweep"
    script = tmp_path / "sweep.py"
    script.write_text(
        "import sys\n"
        "from pathlib import Path\n"
        "from tests.test_robust_cli import _jobs\n"
        "from dualarm_drake.app.runner import _run_many\n"
        "if __name__ == '__main__':  # each run process imports this script\n"
        "    rows = _run_many(_jobs(1, 1.0), Path(sys.argv[1]), scheduler=None,\n"
        "                     workers=1, force=False, progress=False)\n"
        "    print(rows[0]['status'], rows[0]['message'])\n")
    # 400 blocks of 512 bytes: the summary fits, the 1 s log.npz (several MB) does not.
    done = _shell(f"ulimit -f 400; {sys.executable} {script} {out}",
                  env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert done.returncode == 0, done.stderr[-2000:]
    status, message = done.stdout.strip().splitlines()[-1].split(" ", 1)
    assert status == "transient", done.stdout
    assert "File too large" in message
    assert (out / "point0.partial").is_dir()
    assert not (out / "point0").exists()
    rows = _run_many(_jobs(1, 1.0), out, scheduler=None, workers=1, force=False,
                     progress=False)
    assert rows[0]["status"] == "complete"
    assert (out / "point0" / "log.npz").is_file()
    assert not list(out.glob("*.partial*")) and not list(out.glob(".*dualarm-tmp"))


def test_a_partial_folder_holding_a_users_file_is_left_alone(tmp_path):
    """Only a ``.partial`` folder that dualarm wrote and that holds nothing else is removed
    before a point is rerun: one the user put a file into stays, with the file."""
    out = tmp_path / "sweep"
    jobs = _jobs(2, 0.05)
    _run_many(jobs[:1], out, scheduler=None, workers=1, force=False, progress=False)
    partial = out / "point1.partial"
    partial.mkdir()
    (partial / "versions.json").write_text(
        '{"dualarm_drake_output": {"kind": "run", "files": ["versions.json"]}}')
    (partial / "notes.txt").write_text("a user's notes")
    rows = _run_many(jobs, out, scheduler=None, workers=1, force=False, progress=False)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    assert (partial / "notes.txt").read_text() == "a user's notes"
    # The same folder without the user's file is dualarm's own leftover: removed on a rerun.
    (partial / "notes.txt").unlink()
    rows = _run_many(jobs, out, scheduler=None, workers=1, force=True, progress=False)
    assert not partial.exists()


def test_entry_point_is_the_console_script():
    """``dualarm`` (the installed script) goes through ``app.entry``, where the streams are
    made safe before the command's module is imported."""
    text = (ROOT / "pyproject.toml").read_text()
    assert 'dualarm = "dualarm_drake.app.entry:main"' in text
    assert Path(sys.executable).with_name("dualarm").read_text().count("app.entry") == 1
