"""Every command that writes goes through one output transaction (``base/results.py``): it never
writes into, takes over or deletes a folder or file it cannot prove it made, ``--force``
replaces only what carries the tool's marker, a sweep's or study's folder is locked while a
command works in it, and a command that fails before its first result leaves nothing.

The hostile cases use a second user (uid 65534, a forked child that drops to it) in a shared
world-writable sticky folder, as /tmp is. Runs are cut to a few hundredths of a second; most
cases are refused before any simulation starts.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import stat
import tempfile
import time
from pathlib import Path

import pytest

from dualarm_drake.app import bench
from dualarm_drake.app.cli import main
from dualarm_drake.base import results
from tests.conftest import ROOT, TINY_STUDY

STATION = str(ROOT / "diagrams/station.yaml")
CIRCLE = str(ROOT / "diagrams/circle_transport.yaml")
HOLD = ["--scenario_file", STATION, "--scenario_name", "hold",
        "--scenario_text", "{duration: 0.05}"]
SWEEP = ["sweep", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
         "--scenario_text", "{duration: 0.01}", "--set", "controller.eta=1",
         "--workers", "1", "--no-progress"]
OTHER = 65534
"""The other user (nobody)."""


def tree(root: Path) -> dict[str, bytes | str | None]:
    """Every entry under ``root``: a file's bytes, a link's target, None for a folder."""
    out: dict[str, bytes | str | None] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath) / name
            rel = str(path.relative_to(root))
            out[rel] = (os.readlink(path) if path.is_symlink() else
                        None if path.is_dir() else path.read_bytes())
    return out


def one_line(capsys, *needles: str) -> str:
    """The command's stderr: one line, no traceback, holding every needle."""
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def marked(folder: Path, kind: str, listed: tuple[str, ...] = ()) -> Path:
    """``folder`` as a dualarm command of ``kind`` leaves it: its marker, listing ``listed``."""
    folder.mkdir(parents=True)
    (folder / results.MARKER_FILE).write_text(json.dumps(
        {results.MARKER_KEY: {"kind": kind, "files": ["versions.json", *listed]}}))
    return folder


def as_other_user(body) -> None:
    """Run ``body()`` in a forked child as uid/gid 65534; raise if it failed."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover (the child)
        code = 1
        try:
            os.setgroups([])
            os.setgid(OTHER)
            os.setuid(OTHER)
            body()
            code = 0
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, "the other user's part failed"


@pytest.fixture
def shared():
    """A world-writable sticky folder, like /tmp (under the system's temporary folder: the
    other user cannot reach into pytest's private tmp_path)."""
    if os.geteuid() != 0:
        pytest.skip("needs root to act as a second user")
    path = Path(tempfile.mkdtemp(prefix="dualarm-shared-"))
    os.chmod(path, 0o1777)
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture
def study_file(tmp_path) -> Path:
    path = tmp_path / "studies.yaml"
    path.write_text(TINY_STUDY)
    return path


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A finished run folder (no snapshots)."""
    out = tmp_path_factory.mktemp("guard") / "run"
    assert main(["run", *HOLD, "--output", str(out), "--no-render"]) == 0
    return out


# ---------------------------------------------------------------- a second user in /tmp


def test_a_work_folder_planted_by_another_user_is_refused_and_left_alone(shared, capsys):
    victim = shared / "victim.txt"
    victim.write_text("the victim's own file")
    os.chmod(victim, 0o644)
    work = shared / ".out.dualarm-tmp"

    def plant() -> None:  # before the victim's run: a forged marker and a link to redirect
        os.mkdir(work)
        os.chmod(work, 0o777)
        (work / "versions.json").write_text(json.dumps(
            {results.MARKER_KEY: {"kind": "run", "files": []}}))
        os.symlink(victim, work / "snapshots.png")
        os.symlink(victim, work / "log.npz")

    as_other_user(plant)
    before = tree(work)
    assert main(["run", *HOLD, "--output", str(shared / "out")]) == 2
    one_line(capsys, str(work), "belongs to another user (uid 65534)")
    assert victim.read_text() == "the victim's own file"
    assert tree(work) == before, "the other user's folder is neither used nor deleted"
    assert not os.path.lexists(shared / "out"), "nothing published the other user can rewrite"


def test_a_work_folder_that_is_a_link_or_open_to_others_is_refused(shared, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (shared / ".a.dualarm-tmp").symlink_to(mine)  # a link to a folder of the victim's
    own_open = shared / ".b.dualarm-tmp"
    own_open.mkdir()
    os.chmod(own_open, 0o777)  # this user's, but anyone can plant into it
    for name, why in (("a", "not a dualarm work folder"), ("b", "others can write into it")):
        assert main(["run", *HOLD, "--output", str(shared / name)]) == 2
        one_line(capsys, why)
        assert not os.path.lexists(shared / name)
    assert list(mine.iterdir()) == []


def test_a_killed_runs_own_leftovers_are_cleared_without_following_links(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (tmp_path / "victim_dir").mkdir()
    (tmp_path / "victim_dir" / "inside.txt").write_text("keep too")
    work = tmp_path / ".r.dualarm-tmp"  # as a run killed with SIGKILL leaves it
    work.mkdir(mode=0o700)
    results._write_marker(work, "run", [], {})
    (work / "log.npz").symlink_to(victim)
    (work / "figures").symlink_to(tmp_path / "victim_dir")
    (work / "sub").mkdir()
    (work / "sub" / "link").symlink_to(victim)
    with results.output_folder(tmp_path / "r") as out:
        assert out == work and sorted(os.listdir(work)) == ["versions.json"]
        results.save_logs(out / "log.npz", {"t": [0.0]})
    assert victim.read_text() == "keep"
    assert (tmp_path / "victim_dir" / "inside.txt").read_text() == "keep too"
    assert sorted(os.listdir(tmp_path)) == ["r", "victim.txt", "victim_dir"]


def test_an_atomic_write_replaces_a_planted_link_not_its_target(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    link = tmp_path / "out.txt"
    link.symlink_to(victim)
    results.write_bytes_atomic(link, b"new")
    assert victim.read_text() == "keep"
    assert not link.is_symlink() and link.read_bytes() == b"new"


def test_results_are_built_private_and_published_not_writable_by_others(shared, capsys):
    old = os.umask(0)  # the most open umask: the result must still not be world-writable
    try:
        with results.output_folder(shared / "probe") as work:
            assert stat.S_IMODE(os.lstat(work).st_mode) == 0o700
        assert main(["run", *HOLD, "--output", str(shared / "out"), "--no-render"]) == 0
    finally:
        os.umask(old)
    out = shared / "out"
    for path in [out, *out.iterdir()]:
        st = os.lstat(path)
        assert st.st_uid == os.geteuid() and not st.st_mode & stat.S_IWOTH, (path, st)


def test_force_does_not_replace_a_marked_folder_of_another_user(shared, capsys):
    out = shared / "r"

    def forge() -> None:
        out.mkdir()
        (out / "versions.json").write_text(json.dumps(
            {results.MARKER_KEY: {"kind": "run", "files": ["versions.json"]}}))

    as_other_user(forge)
    before = tree(out)
    assert main(["run", *HOLD, "--output", str(out), "--force"]) == 2
    one_line(capsys, "--force will not replace it", "belongs to another user")
    assert tree(out) == before


def test_a_sweep_folder_made_by_another_user_is_not_resumed(shared, capsys):
    out = shared / "sweep"

    def forge() -> None:  # a marked, world-writable sweep folder, ready to be "resumed"
        marked(out, "sweep", ("summary.csv", "summary.json"))
        (out / "summary.json").write_text('{"rows": []}')
        os.chmod(out, 0o777)

    as_other_user(forge)
    before = tree(out)
    assert main(SWEEP + ["--output", str(out)]) == 2
    one_line(capsys, "will not write into it: it belongs to another user (uid 65534)")
    assert tree(out) == before


# ------------------------------------------------------- a user's files are never replaced


def test_study_refuses_a_folder_holding_a_users_summary(study_file, tmp_path, capsys):
    out = tmp_path / "study"
    out.mkdir()
    (out / "summary.md").write_text("my summary")
    (out / "table.csv").write_text("my,table\n")
    before = tree(out)
    assert main(["study", "tiny", "--file", str(study_file), "--output", str(out),
                 "--workers", "1"]) == 2
    one_line(capsys, str(out), "dualarm did not make it")
    assert tree(out) == before


def test_study_never_replaces_an_unlisted_file_in_its_own_folder(study_file, tmp_path, capsys):
    out = marked(tmp_path / "study", "study")  # as an earlier study leaves it (no summary yet)
    (out / "summary.md").write_text("my notes, not the study's")
    before = tree(out)
    assert main(["study", "tiny", "--file", str(study_file), "--output", str(out),
                 "--workers", "1", "--force"]) == 2
    one_line(capsys, "summary.md, which dualarm did not write")
    assert tree(out) == before


@pytest.mark.parametrize("force", [[], ["--force"]], ids=["resume", "force"])
def test_sweep_refuses_a_users_folder_with_a_summary(tmp_path, capsys, force):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "summary.csv").write_text("my,own\n1,2\n")
    (out / "summary.json").write_text('{"rows": []}')
    before = tree(out)
    assert main(SWEEP + ["--output", str(out), *force]) == 2
    one_line(capsys, "dualarm did not make it")
    assert tree(out) == before


def test_sweep_refuses_its_own_folder_once_something_foreign_is_in_it(tmp_path, capsys):
    out = marked(tmp_path / "sweep", "sweep", ("summary.csv",))
    (out / "summary.csv").write_text("")
    (out / "notes.txt").write_text("mine")
    (out / "point0000").mkdir()  # a folder of the user's under a run's name
    before = tree(out)
    assert main(SWEEP + ["--output", str(out), "--force"]) == 2
    one_line(capsys, "holds notes.txt (and 1 more), which dualarm did not write")
    assert tree(out) == before


def test_reproduce_force_refuses_a_users_results_md(tmp_path, capsys):
    out = tmp_path / "repro"
    out.mkdir()
    (out / "RESULTS.md").write_text("my results")
    before = tree(out)
    assert main(["reproduce", "--output", str(out), "--force", "--duration", "0.01",
                 "--workers", "1", "--no-render", "--no-progress"]) == 2
    one_line(capsys, "dualarm did not make it")
    assert tree(out) == before


def test_a_folder_of_one_kind_is_not_taken_by_another_command(tmp_path, capsys):
    out = marked(tmp_path / "sweep", "sweep")
    assert main(["reproduce", "--output", str(out), "--duration", "0.01", "--workers", "1",
                 "--no-render"]) == 2
    one_line(capsys, "holds a dualarm sweep output, not a reproduce")


def test_render_writes_only_into_a_marked_folder_and_over_its_own_pictures(run_dir, tmp_path,
                                                                          capsys):
    out = Path(shutil.copytree(run_dir, tmp_path / "run"))
    (out / "snapshots.png").write_bytes(b"my picture")
    before = tree(out)
    assert main(["render", str(out)]) == 2
    one_line(capsys, "snapshots.png, which dualarm did not write")
    assert tree(out) == before
    unmarked = Path(shutil.copytree(run_dir, tmp_path / "unmarked"))
    (unmarked / "versions.json").unlink()
    before = tree(unmarked)
    assert main(["render", str(unmarked), "--no-strip", "--gif"]) == 2
    one_line(capsys, "dualarm did not make it")
    assert tree(unmarked) == before


def test_graph_replaces_only_the_graphs_it_wrote(tmp_path, capsys):
    args = ["graph", "--scenario_file", STATION, "--scenario_name", "hold",
            "--output", str(tmp_path)]
    (tmp_path / "hold.dot").write_text("digraph mine { a -> b }\n")
    before = tree(tmp_path)
    assert main(args) == 2
    one_line(capsys, "hold.dot: will not replace it: dualarm did not write it")
    assert tree(tmp_path) == before
    (tmp_path / "hold.dot").unlink()
    assert main(args) == 0  # writes, then replaces its own graphs
    assert main(args) == 0
    assert (tmp_path / "hold.dot").read_text().startswith("// Written by `dualarm graph`")
    if (tmp_path / "hold.svg").exists():
        (tmp_path / "hold.svg").write_text("<svg>mine</svg>")
        assert main(args) == 2
        assert (tmp_path / "hold.svg").read_text() == "<svg>mine</svg>"


def test_bench_refuses_a_file_it_did_not_write_before_measuring(tmp_path, capsys):
    out = tmp_path / "bench.json"
    out.write_text('{"mine": true}\n')
    start = time.perf_counter()
    assert main(["bench", "--quick", "--friction-only", "--output", str(out)]) == 2
    one_line(capsys, "bench.json: will not replace it: dualarm did not write it")
    assert out.read_text() == '{"mine": true}\n' and time.perf_counter() - start < 5
    out.unlink()
    bench.write_result(out, {"plant_only_s": 1.0})  # bench's own output is replaced
    bench.write_result(out, {"plant_only_s": 2.0})
    assert json.loads(out.read_text())["plant_only_s"] == 2.0
    results.check_own_file(out, bench.is_bench_output)


# --------------------------------------------------------------------------- the lock


def test_a_second_command_on_a_locked_sweep_or_study_folder_is_refused_busy(
        study_file, tmp_path, capsys):
    """The first command is simulated by holding the folder's lock from this process."""
    for kind, command in (("sweep", SWEEP), ("study", ["study", "tiny", "--file",
                                                        str(study_file), "--workers", "1"])):
        out = marked(tmp_path / kind, kind)
        before = tree(out)
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            assert main(command + ["--output", str(out)]) == 2
            one_line(capsys, "another dualarm command is working in it now")
        finally:
            os.close(fd)
        assert tree(out) == before


def test_a_forked_child_does_not_keep_the_folder_locked(tmp_path):
    """A process forked while the sweep folder is locked, and outliving the command: its copy
    of the lock must not keep the folder busy once the command is done."""
    out = tmp_path / "sweep"
    ready, up = os.pipe()
    with results.claim_folder(out, "sweep"):
        pid = os.fork()
        if pid == 0:  # pragma: no cover (the child: its fork hooks have run by now)
            os.write(up, b"x")
            time.sleep(30)
            os._exit(0)
        assert os.read(ready, 1) == b"x"
    os.close(ready)
    os.close(up)
    try:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # BlockingIOError if still held
        finally:
            os.close(fd)
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)


def test_the_runner_inside_a_command_shares_the_commands_claim(tmp_path):
    out = tmp_path / "repro"
    with results.claim_folder(out, "reproduce", names=("RESULTS.md",)):
        with results.claim_folder(out, "sweep", names=("summary.csv",)):  # run_many's
            pass
        assert results.read_marker(out)["kind"] == "reproduce"
    assert set(results.read_marker(out)["files"]) == {"versions.json", "RESULTS.md",
                                                      "summary.csv"}


# ------------------------------------------------------------ failing before any result


def test_an_unreachable_scheduler_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "new" / "sweep"
    assert main(SWEEP[:-3] + ["--scheduler", "tcp://127.0.0.1:1", "--no-progress",
                              "--output", str(out)]) == 2
    one_line(capsys, "--scheduler tcp://127.0.0.1:1: no scheduler answers on port 1")
    assert os.listdir(tmp_path) == []


def test_a_study_whose_scheduler_does_not_answer_leaves_no_folder(study_file, tmp_path,
                                                                  capsys, monkeypatch):
    from dualarm_drake.app import runner

    def unreachable(scheduler=None, workers=None, **_):
        raise runner.RunnerError(f"--scheduler {scheduler}: cannot connect (refused)")

    monkeypatch.setattr(runner, "open_client", unreachable)  # as open_client says it, at once
    # A scheduler that answers the up-front check but not the client (it went away since).
    monkeypatch.setattr(runner, "check_scheduler", lambda address, timeout=None: ("", 1))
    out = tmp_path / "study"
    assert main(["study", "tiny", "--file", str(study_file), "--output", str(out),
                 "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "cannot connect" in capsys.readouterr().err.splitlines()[-1]  # after "study tiny: ..."
    assert os.listdir(tmp_path) == ["studies.yaml"]
    # A folder that was there before (an empty one made for the study) stays, emptied.
    out.mkdir()
    assert main(["study", "tiny", "--file", str(study_file), "--output", str(out),
                 "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert list(out.iterdir()) == []
