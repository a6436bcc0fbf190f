"""Faults a user meets, through real ``dualarm`` processes: nothing of the user's is lost.

Each test starts the console script, sends real signals where it says so, and checks the exit
code (the rule of ``dualarm_drake.base.exitcodes``), the message (one line, no traceback) and the
file tree before and after: nothing of the user's removed, no hidden folders left, a partial
result present and marked ``complete: false``. Scenarios are cut to fractions of a second.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from dualarm_drake.base import exitcodes, results
from dualarm_drake.base.interrupt import Interrupted, StopOnSignal
from dualarm_drake.base.reading import load_logs
from tests.conftest import ROOT

EXE = ROOT / ".venv" / "bin" / "dualarm"
CMD = [str(EXE)] if EXE.exists() else [sys.executable, "-m", "dualarm_drake.app.cli"]
STATION = str(ROOT / "diagrams/station.yaml")
CIRCLE = str(ROOT / "diagrams/circle_transport.yaml")


def hold(duration: float = 0.05) -> list[str]:
    """The cheapest scenario: the station under gravity compensation."""
    return ["--scenario_file", STATION, "--scenario_name", "hold",
            "--scenario_text", f"{{duration: {duration}}}"]


def dualarm(*args: str, cwd: Path | None = None, timeout: float = 300,
            env: dict | None = None) -> subprocess.CompletedProcess:
    """``dualarm ARGS`` in a fresh process."""
    return subprocess.run(CMD + list(args), cwd=cwd or ROOT, capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.fixture
def inproc(capsys, monkeypatch):
    """``dualarm`` in this process (``cli.main``): the same code path for the variants of a
    fault whose first case is run as a real process."""
    from types import SimpleNamespace

    from dualarm_drake.app.cli import main

    def run(*args: str, cwd: Path | None = None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        code = main(list(args))
        out = capsys.readouterr()
        return SimpleNamespace(returncode=code, stdout=out.out, stderr=out.err)

    return run


def tree(root: Path) -> dict[str, bytes | None]:
    """Every entry under ``root`` (hidden ones too) with its content (None for folders)."""
    out: dict[str, bytes | None] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames:
            out[os.path.relpath(os.path.join(dirpath, name), root) + "/"] = None
        for name in filenames:
            path = os.path.join(dirpath, name)
            rel = os.path.relpath(path, root)
            out[rel] = os.readlink(path).encode() if os.path.islink(path) else (
                Path(path).read_bytes() if os.path.isfile(path) else b"<special>")
    return out


def hidden(root: Path) -> list[str]:
    """Hidden entries anywhere under ``root`` (work folders or temporaries left behind)."""
    return [p for p in tree(root) if any(part.startswith(".") for part in Path(p).parts)]


PROGRESS_LINE = re.compile(r"^t = +[0-9.]+ / [0-9.]+ s \( *[0-9]+ %\)$")
"""The plain progress line a run writes to a pipe every 2 simulated seconds."""


def message(err: str) -> list[str]:
    """stderr without the progress display: the lines a user reads."""
    lines = []
    for line in err.splitlines():
        line = line.split("\r")[-1].strip()
        if line and not line.startswith("[") and not PROGRESS_LINE.match(line):
            lines.append(line)
    return lines


def assert_one_line_error(done: subprocess.CompletedProcess, code: int, *needles: str) -> str:
    assert done.returncode == code, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    lines = message(done.stderr)
    assert len(lines) == 1, lines
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# ----------------------------------------------------------------- --force


@pytest.fixture(scope="module")
def result(tmp_path_factory) -> Path:
    """One finished result folder, written by a real ``dualarm run``."""
    out = tmp_path_factory.mktemp("result") / "r"
    done = dualarm("run", *hold(), "--output", str(out))
    assert done.returncode == 0, done.stderr
    return out


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst, symlinks=True)
    return dst


def test_force_replaces_a_result_folder_this_tool_wrote(result, tmp_path):
    out = _copy(result, tmp_path / "r")
    marker = json.loads((out / "versions.json").read_text())[results.MARKER_KEY]
    assert sorted(marker["files"]) == sorted(tree(out)), "the marker lists every entry"
    before = (out / "log.npz").stat().st_ino
    done = dualarm("run", *hold(), "--output", str(out), "--force")
    assert done.returncode == 0, done.stderr
    assert (out / "log.npz").stat().st_ino != before
    assert sorted(os.listdir(tmp_path)) == ["r"] and not hidden(tmp_path)


@pytest.mark.parametrize("case", ["user_folder", "file", "working_directory", "result_plus_mine"])
def test_force_refuses_what_this_tool_did_not_write(case, result, tmp_path, inproc):
    cwd = tmp_path / "work"
    cwd.mkdir()
    if case == "user_folder":
        target = cwd / "mine"
        target.mkdir()
        (target / "thesis.tex").write_text("months of work")
        (target / "versions.json").write_text('{"drake": "1.51.1"}')  # no marker key
        output, why = "mine", "has no versions.json with the 'dualarm_drake_output' key"
    elif case == "file":
        (cwd / "notes.txt").write_text("keep me")
        output, why = "notes.txt", "it is a file, not a result folder"
    elif case == "working_directory":
        (cwd / "data.csv").write_text("1,2,3")
        output, why = ".", "it is the working directory"
    else:
        target = _copy(result, cwd / "r")
        (target / "my_notes.md").write_text("what I saw")
        output, why = "r", "it holds my_notes.md, which dualarm did not write"
    before = tree(tmp_path)
    start = time.perf_counter()
    runner = dualarm if case == "user_folder" else inproc
    done = runner("run", *hold(5.0), "--output", output, "--force", cwd=cwd)
    wall = time.perf_counter() - start
    assert_one_line_error(done, exitcodes.BAD_INPUT, "--force will not replace it", why)
    assert tree(tmp_path) == before, "nothing added, nothing removed, no .NAME.old.PID"
    assert "t = " not in done.stderr and wall < 60, "refused before any simulation"


def test_force_replaces_an_empty_folder(tmp_path, inproc):
    (tmp_path / "r").mkdir()
    assert inproc("run", *hold(), "--output", str(tmp_path / "r")).returncode == 2
    assert inproc("run", *hold(), "--output", str(tmp_path / "r"), "--force").returncode == 0
    assert (tmp_path / "r" / "log.npz").exists() and not hidden(tmp_path)


def test_force_refuses_links_devices_and_fifos(result, tmp_path, inproc):
    link = tmp_path / "link"
    link.symlink_to(_copy(result, tmp_path / "r"))
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    before = tree(tmp_path)
    for output, why in ((link, "symbolic link"), (fifo, "FIFO"), ("/dev/null", "device")):
        done = inproc("run", *hold(), "--output", str(output), "--force")
        assert_one_line_error(done, 2, why, "will not replace it")
    assert tree(tmp_path) == before


def test_output_inside_a_file_path_is_refused(tmp_path, inproc):
    (tmp_path / "a.txt").write_text("x")
    done = inproc("run", *hold(), "--output", str(tmp_path / "a.txt" / "r"))
    assert_one_line_error(done, 2, "a.txt is not a folder")
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_output_with_unicode_and_spaces_works(tmp_path, inproc):
    out = tmp_path / "résultats été" / "run ✓"
    done = inproc("run", *hold(), "--output", str(out))
    assert done.returncode == 0, done.stderr
    assert (out / "metrics.json").exists() and not hidden(tmp_path)


# ---------------------------------------------------------- concurrent writers


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, f"{path} never appeared"
        time.sleep(0.05)


def test_second_writer_of_the_same_output_is_refused_at_its_start(tmp_path):
    out = tmp_path / "r"
    first = subprocess.Popen(CMD + ["run", *hold(60.0), "--output", str(out)], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(tmp_path / ".r.dualarm-tmp" / "scenario.yaml", first)
        for extra in ([], ["--force"]):
            second = dualarm("run", *hold(0.05), "--output", str(out), *extra)
            assert_one_line_error(second, 2, "another dualarm process is writing it")
    finally:
        first.send_signal(signal.SIGTERM)  # the first keeps its (partial) result
        _, err = first.communicate(timeout=300)
    assert first.returncode == 143, err
    assert sorted(os.listdir(tmp_path)) == ["r"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["duration_s"] == 60.0 and m["stopped_by"] == "interrupted"  # the first's


def test_output_created_meanwhile_by_someone_else_is_not_replaced(tmp_path):
    out = tmp_path / "r"
    with pytest.raises(results.OutputExistsError, match="appeared while this run worked"):
        with results.output_folder(out, force=True) as work:
            (work / "log.txt").write_text("result")
            out.mkdir()
            (out / "theirs.txt").write_text("theirs")
    assert (out / "theirs.txt").read_text() == "theirs"
    assert (tmp_path / "r.partial" / "log.txt").read_text() == "result"
    assert sorted(os.listdir(tmp_path)) == ["r", "r.partial"]


def test_work_folder_of_a_killed_run_is_taken_over(tmp_path):
    out = tmp_path / "r"
    proc = subprocess.Popen(CMD + ["run", *hold(10.0), "--output", str(out)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(tmp_path / ".r.dualarm-tmp" / "scenario.yaml", proc)
    proc.kill()  # SIGKILL: nothing can clean up
    proc.wait()
    assert os.listdir(tmp_path) == [".r.dualarm-tmp"]
    done = dualarm("run", *hold(), "--output", str(out))
    assert done.returncode == 0, done.stderr
    assert sorted(os.listdir(tmp_path)) == ["r"], "reused, not piled up"


# ------------------------------------------------------------------- signals


class Reader(threading.Thread):
    """Collects a process's stderr while it runs (to see the progress bar move)."""

    def __init__(self, stream) -> None:
        super().__init__(daemon=True)
        self.stream, self.text = stream, ""

    def run(self) -> None:
        for chunk in iter(lambda: self.stream.read(1), ""):
            self.text += chunk


def _run_then_signal(args: list[str], sig: int, wait_text: str, times: int = 1,
                     cwd: Path = ROOT) -> tuple[int, str]:
    proc = subprocess.Popen(CMD + args, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    reader = Reader(proc.stderr)
    reader.start()
    end = time.monotonic() + 180
    while wait_text not in reader.text:
        assert proc.poll() is None, reader.text
        assert time.monotonic() < end, reader.text
        time.sleep(0.02)
    for _ in range(times):
        proc.send_signal(sig)
        time.sleep(0.3)
    proc.wait(timeout=180)
    reader.join(timeout=10)
    return proc.returncode, reader.text


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_the_run_and_keeps_the_partial_result(sig, tmp_path):
    out = tmp_path / "r"
    # SIGINT on the circle (a controller, the cube, every figure); SIGTERM on the cheap
    # station. Each is signalled once the progress (a plain line every 2 s in a pipe) shows
    # t = 2 s; the runs are long enough to be still going then.
    circle = sig == signal.SIGINT
    scenario = (["--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh", "--scenario_text",
                 "{duration: 20.0}"] if circle else hold(20.0))
    code, err = _run_then_signal(["run", *scenario, "--output", str(out)], sig, "t =  2.00")
    assert code == exitcodes.for_signal(sig) == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig]
    assert "Traceback" not in err
    lines = message(err)
    assert len(lines) == 1 and lines[0].startswith(f"dualarm: {sig.name}: stopped at t = "), lines
    assert not hidden(tmp_path) and sorted(os.listdir(tmp_path)) == ["r"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is False and m["stopped_by"] == "interrupted"
    assert m["stop_reason"].startswith(f"interrupted: {sig.name} at t = ")
    assert 2.0 <= m["stop_time_s"] < 20.0
    logs = load_logs(out / "log.npz")
    assert len(logs["t"]) == m["samples"] and math.isclose(logs["t"][-1], m["stop_time_s"],
                                                            abs_tol=1e-3)
    assert "metrics_error" not in m and "figures_not_drawn" not in m
    assert (out / "wrist_forces.png").stat().st_size > 10_000
    if circle:  # everything the partial log allows: the metrics and each figure
        assert m["pos_err_rms_m"] < 1e-3
        for png in ("internal_force", "torques_A", "object_path", "lyapunov"):
            assert (out / f"{png}.png").stat().st_size > 10_000, png
    assert results.read_marker(out) is not None, "a partial result is a result: --force replaces it"


@pytest.mark.serial  # the second signal must land while the figures draw: paced
def test_second_signal_stops_at_once_and_keeps_what_was_written(tmp_path):
    out = tmp_path / "r"
    # The circle's figures take seconds to draw: the second signal lands while they are.
    args = ["run", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
            "--scenario_text", "{duration: 20.0}", "--output", str(out)]
    code, err = _run_then_signal(args, signal.SIGINT, "t =  2.00", times=2)
    assert code == 130 and "Traceback" not in err
    lines = message(err)
    assert len(lines) == 1, lines
    assert lines[0].startswith("dualarm: ") and "r.partial" in lines[0], lines
    assert sorted(os.listdir(tmp_path)) == ["r.partial"]
    assert not hidden(tmp_path)


def test_stop_on_signal_is_a_flag_then_an_interrupt():
    before = signal.getsignal(signal.SIGTERM)
    with StopOnSignal("flag", notice=False) as stop:
        assert stop() is None
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop() == "SIGTERM" and stop.exit_code == 143
        with pytest.raises(Interrupted) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.1)  # the handler runs between bytecodes
        assert info.value.exit_code == 143
    assert signal.getsignal(signal.SIGTERM) is before


# ----------------------------------------------------------------- OS errors


@contextlib.contextmanager
def _tmpfs(path: Path, options: str):
    """A small tmpfs at ``path`` (root only); skips the test where mounting is not allowed."""
    path.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", str(path)], check=False)


@pytest.fixture
def read_only(tmp_path):
    """A folder nobody can write into: a read-only tmpfs, or a chmod 555 folder for non-root."""
    if os.geteuid() != 0:
        path = tmp_path / "ro"
        path.mkdir(mode=0o555)
        yield path, "Permission denied"
        path.chmod(0o755)
        return
    with _tmpfs(tmp_path / "ro", "ro,size=1m") as path:
        yield path, "Read-only file system"


@pytest.mark.parametrize("command", ["run", "graph", "sweep", "reproduce"])
def test_unwritable_output_is_one_line_naming_the_path(command, read_only, inproc):
    folder, problem = read_only
    out = str(folder / "out")
    args = {"run": ["run", *hold(), "--output", out],
            "graph": ["graph", "--scenario_file", STATION, "--scenario_name", "hold",
                      "--output", out],
            "sweep": ["sweep", "--scenario_file", STATION, "--scenario_name", "hold",
                      "--set", "duration=0.05,0.06", "--workers", "1", "--output", out],
            "reproduce": ["reproduce", "--duration", "0.05", "--workers", "1",
                          "--output", out]}[command]
    done = (dualarm if command in ("run", "reproduce") else inproc)(*args)
    assert_one_line_error(done, 2, str(folder), problem)
    assert os.listdir(folder) == []


def test_disk_full_is_one_line_and_keeps_what_was_written(tmp_path):
    with _tmpfs(tmp_path / "small", "size=200k") as small:
        done = dualarm("run", *hold(0.5), "--output", str(small / "r"))
        line = assert_one_line_error(done, 2, "No space left on device", "r.partial")
        assert "log.npz" in line, "names the file it could not write"
        assert os.listdir(small) == ["r.partial"] and not hidden(small)
        assert (small / "r.partial" / "scenario.yaml").exists()


@pytest.mark.parametrize("case", ["not_utf8", "dev_zero", "fifo", "folder", "empty", "list"])
def test_unreadable_scenario_file_is_one_line(case, tmp_path, inproc):
    path = tmp_path / "s.yaml"
    if case == "not_utf8":
        path.write_bytes(b"hold:\n  duration: 1.0 # \xe9t\xe9 in Latin-1\n")
        why = "is not UTF-8 text (byte 0xe9 at line 2"
    elif case == "dev_zero":
        path, why = Path("/dev/zero"), "is a device, not a regular file"
    elif case == "fifo":
        os.mkfifo(path)  # open() would block for ever: it must not be opened
        why = "is a FIFO (named pipe), not a regular file"
    elif case == "folder":
        path, why = tmp_path, "is a folder, not a scenario file"
    elif case == "empty":
        path.write_text("")
        why = "the file holds no scenarios (it is empty)"
    else:
        path.write_text("- duration: 1.0\n")
        why = "must be a mapping of scenario names to scenarios, got a list"
    runner = dualarm if case == "fifo" else inproc  # a real process for the one that hung
    done = runner("run", "--scenario_file", str(path), "--scenario_name", "hold",
                  "--output", str(tmp_path / "out"))
    assert_one_line_error(done, 2, str(path), why)
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------- validation


def test_reproduce_duration_is_checked_up_front_naming_duration(tmp_path, inproc):
    for value, why in (("inf", "must be a positive finite number"),
                       ("nan", "must be a positive finite number"),
                       ("-1", "must be a positive finite number"),
                       ("0.001", "must be at least 2 control periods")):
        runner = dualarm if value == "inf" else inproc
        done = runner("reproduce", "--duration", value, "--output", str(tmp_path / "rep"))
        line = assert_one_line_error(done, 2, "--duration: ", why)
        assert "--scenario_text" not in line
        assert os.listdir(tmp_path) == [], "no .partial"


def test_scenario_name_without_file_is_refused(tmp_path):
    done = dualarm("run", "--scenario_name", "msmic_tanh", "--output", str(tmp_path / "r"))
    assert_one_line_error(done, 2, "--scenario_name msmic_tanh: needs --scenario_file")
    assert os.listdir(tmp_path) == []


def test_duplicate_key_names_the_key_and_both_lines(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("hold:\n  controller: gravity_compensation\n  duration: 0.05\n"
                    "  station: {with_object: true}\n  duration: 5.0\n")
    done = dualarm("run", "--scenario_file", str(path), "--scenario_name", "hold",
                   "--output", str(tmp_path / "r"))
    assert_one_line_error(done, 2, f"{path}: duplicate key 'duration' (first at line 3, "
                          "again at line 5)")


def test_diverging_run_shows_the_guard_line_not_numpy_warnings(tmp_path):
    # The Python controllers warned on overflow here; since the compiled kernels the run
    # itself emits none, and simulate's np.errstate keeps any Python path quiet too: the
    # guard's line is the only one.
    tiny = ", ".join(["1e-6"] * 12)
    done = dualarm("run", "--scenario_file", CIRCLE, "--scenario_name", "smic_sgn",
                   "--scenario_text", f"{{duration: 1.0, guards: {{enabled: false}}, "
                   f"impedance: {{M_m: [{tiny}]}}}}", "--allow-unstable",
                   "--output", str(tmp_path / "r"))
    assert done.returncode == exitcodes.INCOMPLETE, done.stderr
    assert "Warning" not in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert message(done.stderr) == [
        "dualarm: run stopped early: " +
        json.loads((tmp_path / "r" / "metrics.json").read_text())["stop_reason"]]
    assert "non_finite" in done.stderr


def test_sweep_exit_code_counts_stopped_points(tmp_path):
    # max_internal_force_N = 0.001 trips at the first tick (the squeeze asks for 15 N).
    done = dualarm("sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
                   "--scenario_text", "{duration: 0.01}", "--workers", "1",
                   "--set", "guards.max_internal_force_N=0.001,200", "--output",
                   str(tmp_path / "sw"))
    assert done.returncode == exitcodes.INCOMPLETE, done.stderr
    assert "1 stopped early" in done.stdout, done.stdout


def test_exit_code_rule():
    assert exitcodes.outcome(16, 0) == 0
    assert exitcodes.outcome(16, 3) == 3
    assert exitcodes.outcome(16, 0, signal.SIGINT) == 130
    assert exitcodes.outcome(16, 16, signal.SIGTERM) == 143
    assert exitcodes.summary(16, 3) == "3 of 16 runs stopped early or failed"
    with pytest.raises(ValueError):
        exitcodes.outcome(2, 3)


def test_a_signal_inside_numba_or_llvmlite_waits_until_they_return():
    """A signal that would raise while numba or llvmlite run Python (compiling, loading or
    freeing machine code: an exception there can leave an LLVM object half disposed) is held
    back and raised in the caller once they return; elsewhere it is raised at once."""
    from dualarm_drake.base.interrupt import Interrupted, StopOnSignal

    space: dict = {}
    returned = []
    exec(compile("def inside(handle, sig):\n    import sys\n    handle(sig, sys._getframe())\n"
                 "    return 'returned'\n",
                 "/venv/lib/python3.11/site-packages/llvmlite/binding/ffi.py", "exec"), space)
    stop = StopOnSignal("raise")
    start = time.monotonic()
    with pytest.raises(Interrupted) as raised:
        with stop:
            returned.append(space["inside"](stop._handle, signal.SIGTERM))
            time.sleep(5.0)  # the held-back signal ends this, once out of llvmlite
    assert returned == ["returned"]  # not raised in there
    assert raised.value.signum == signal.SIGTERM and time.monotonic() - start < 1.0
    with pytest.raises(Interrupted):
        with StopOnSignal("raise") as here:
            here._handle(signal.SIGINT, sys._getframe())
