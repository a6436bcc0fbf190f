"""Shared resources are private or bounded: Dask's scratch folder is the command's own, and a
signal ends a command whatever it waits on (``app.runner``)."""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT

CIRCLE = ROOT / "diagrams/circle_transport.yaml"
DUALARM = Path(sys.executable).with_name("dualarm")


@pytest.fixture
def hostile_tmpdir():
    """A temporary folder holding what another user could plant there: Dask's default
    scratch folder, open to everyone, its lock held (by this process); (tmpdir, lock fd).
    A short path of its own (the run processes' forkserver puts its socket there, and a
    socket's path is limited to 107 bytes)."""
    tmpdir = Path(tempfile.mkdtemp(prefix="dualarm-t-"))
    scratch = tmpdir / "dask-scratch-space"
    scratch.mkdir()
    os.chmod(scratch, 0o777)
    fd = os.open(scratch / "global.lock", os.O_CREAT | os.O_RDWR, 0o666)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        yield tmpdir, fd
    finally:
        with contextlib.suppress(OSError):
            os.close(fd)
        shutil.rmtree(tmpdir, ignore_errors=True)


CLUSTER = textwrap.dedent("""
    from dualarm_drake.app.runner import open_client
    if __name__ == "__main__":
        with open_client(workers=1) as client:
            dirs = client.run(lambda dask_worker: dask_worker.local_directory)
            print(list(dirs.values())[0])
""")


def test_a_planted_locked_dask_scratch_folder_neither_stalls_nor_receives_the_cluster(
        hostile_tmpdir):
    tmpdir, fd = hostile_tmpdir
    try:
        res = subprocess.run([sys.executable, "-c", CLUSTER], capture_output=True, text=True,
                             timeout=120, env={**os.environ, "TMPDIR": str(tmpdir)})
    except subprocess.TimeoutExpired as err:
        raise AssertionError("the local cluster waited on the planted lock") from err
    assert res.returncode == 0, res.stderr[-2000:]
    used = Path(res.stdout.strip().splitlines()[-1])
    scratch = tmpdir / "dask-scratch-space"
    assert scratch not in used.parents, used
    # Nothing of the cluster is left anywhere in the temporary folder, and nothing was put
    # into the planted one.
    assert sorted(p.name for p in tmpdir.iterdir()) == ["dask-scratch-space"]
    assert sorted(p.name for p in scratch.iterdir()) == ["global.lock"]


def test_a_sweep_is_unaffected_by_a_planted_locked_dask_scratch_folder(tmp_path,
                                                                       hostile_tmpdir):
    tmpdir, _ = hostile_tmpdir
    res = subprocess.run([str(DUALARM), "sweep", "--scenario_file", str(CIRCLE),
                          "--scenario_name", "msmic_tanh",
                          "--scenario_text", "{duration: 0.02}", "--set",
                          "control_delay_ticks=0", "--output", str(tmp_path / "sw"),
                          "--no-progress"], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "TMPDIR": str(tmpdir)})
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "sw/point0000/log.npz").is_file()
    assert sorted(p.name for p in (tmpdir / "dask-scratch-space").iterdir()) == [
        "global.lock"]


@pytest.mark.serial
def test_ctrl_c_ends_a_sweep_waiting_for_a_scheduler_that_never_answers(tmp_path):
    # A "scheduler" that accepts the connection and says nothing: the client waits for its
    # handshake. A Ctrl-C there has no run to stop: the command ends at once (130), writing
    # nothing, instead of at the end of the connect timeout.
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    out = tmp_path / "sw"
    proc = subprocess.Popen([str(DUALARM), "sweep", "--scenario_file", str(CIRCLE),
                             "--scenario_name", "msmic_tanh", "--set",
                             "control_delay_ticks=0,1", "--output", str(out),
                             "--scheduler", f"tcp://127.0.0.1:{port}", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        server.settimeout(240)
        conn, _ = server.accept()
        time.sleep(0.5)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        waited = time.monotonic() - sent
        conn.close()
    finally:
        proc.kill()
        server.close()
    assert proc.returncode == 130, err[-1500:]
    assert waited < 6.0, waited  # well inside the client's 10 s connect timeout
    assert "SIGINT" in err and "Traceback" not in err, err[-1500:]
    assert not out.exists()


@pytest.mark.serial
def test_a_scheduler_that_accepts_and_never_answers_is_one_line_within_its_bound(tmp_path):
    from dualarm_drake.app.runner import SCHEDULER_ANSWER_S

    server = socket.create_server(("127.0.0.1", 0))  # the kernel accepts; nobody answers
    out = tmp_path / "sw"
    try:
        start = time.monotonic()
        res = subprocess.run([str(DUALARM), "sweep", "--scenario_file", str(CIRCLE),
                              "--scenario_name", "msmic_tanh", "--set",
                              "control_delay_ticks=0", "--output", str(out), "--scheduler",
                              f"tcp://127.0.0.1:{server.getsockname()[1]}", "--no-progress"],
                             capture_output=True, text=True, timeout=120)
        took = time.monotonic() - start
    except subprocess.TimeoutExpired as err:
        raise AssertionError("the sweep waited on a silent scheduler without a bound") from err
    finally:
        server.close()
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr[-1500:]
    assert "--scheduler" in lines[0] and "no answer within" in lines[0], lines
    assert took < SCHEDULER_ANSWER_S + 30  # the bound, plus the command's start-up
    assert not out.exists()
