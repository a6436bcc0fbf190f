"""Results are written through the folder that was checked (``base/results.py``): the parent is
opened and checked once, and every later step is relative to it; the folders the tool makes
are never writable by others; a reader that writes into a result (``render``) and a command
replacing it exclude each other; a path the system cannot hold is refused before any folder
is made."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np

from dualarm_drake.app.cli import main
from dualarm_drake.base import results
from tests.conftest import ROOT
from tests.test_output_guard import HOLD, as_other_user, one_line, shared, tree  # noqa: F401

CIRCLE = str(ROOT / "diagrams/circle_transport.yaml")


def _hold(duration: float) -> list[str]:
    return [*HOLD[:-1], "{duration: " + f"{duration:g}" + "}"]


# ------------------------------------------------------------ the folder that was checked


def test_a_work_folder_swapped_during_the_run_is_not_published(tmp_path):
    out = tmp_path / "r"
    impostor_files = {"log.npz": b"the attacker's log"}
    try:
        with results.output_folder(out) as work:
            results.save_logs(work / "log.npz", {"t": np.zeros(3)})
            os.rename(work, tmp_path / "moved-away")  # what a user who can write the parent
            work.mkdir()                               # could do: their folder in its place
            os.chmod(work, 0o777)
            for name, data in impostor_files.items():
                (work / name).write_bytes(data)
    except results.OutputExistsError as err:
        assert "was replaced while the command worked" in str(err)
    else:
        raise AssertionError("a folder put in place of the work folder was published")
    assert not out.exists()


def test_a_parent_that_others_can_write_without_the_sticky_bit_is_refused(tmp_path, capsys):
    parent = tmp_path / "open"
    parent.mkdir()
    os.chmod(parent, 0o777)
    assert main(["run", *_hold(0.01), "--output", str(parent / "sub" / "out"),
                 "--no-render"]) == 2
    one_line(capsys, "others can write into it and it is not sticky")
    assert list(parent.iterdir()) == []


def test_a_link_to_another_users_folder_is_not_written_through(shared, capsys):  # noqa: F811
    theirs, link = shared / "theirs", shared / "link"

    def plant() -> None:  # their folder, and a link in the sticky folder they can re-point
        theirs.mkdir()
        os.chmod(theirs, 0o755)
        os.symlink(theirs, link)

    as_other_user(plant)
    assert main(["run", *_hold(0.01), "--output", str(link / "out"), "--no-render"]) == 2
    one_line(capsys, "not safe to publish a result in", "belongs to another user (uid 65534)")
    assert list(theirs.iterdir()) == []


def test_under_umask_000_no_folder_the_tool_makes_is_writable_by_others(tmp_path):
    old = os.umask(0)
    try:
        with results.output_folder(tmp_path / "a/b/c/run") as work:
            results.save_json(work / "x.json", {})
        with results.claim_folder(tmp_path / "d/e/sweep", "sweep"):
            pass
        run = tmp_path / "f/g/cli"
        assert main(["run", *_hold(0.01), "--output", str(run), "--no-render"]) == 0
    finally:
        os.umask(old)
    made = [tmp_path / p for p in ("a", "a/b", "a/b/c", "a/b/c/run", "d", "d/e", "d/e/sweep",
                                   "f", "f/g", "f/g/cli")]
    made += [p for p in run.rglob("*")]
    for path in made:
        st = os.lstat(path)
        assert not st.st_mode & stat.S_IWOTH, (path, oct(st.st_mode))


# --------------------------------------------------- readers and writers of one folder


def test_a_render_and_a_forced_run_on_one_folder_never_mix_their_results(tmp_path, capsys,
                                                                         monkeypatch):
    from dualarm_drake.report import render

    out = tmp_path / "run"
    assert main(["run", *_hold(0.1), "--output", str(out), "--no-render"]) == 0
    old_samples = len(np.load(out / "log.npz")["t"])
    forced: list[int] = []
    frames = render.animation_frames

    def frames_then_forced_run(*args, **kwargs):
        # While render draws: `run --force` on the same folder, a different duration.
        forced.append(main(["run", *_hold(0.05), "--output", str(out), "--force",
                            "--no-render"]))
        return frames(*args, **kwargs)

    monkeypatch.setattr(render, "animation_frames", frames_then_forced_run)
    capsys.readouterr()
    assert main(["render", str(out), "--gif", "--no-strip", "--fps", "10"]) == 0
    assert forced == [2]  # refused at its start: render holds the folder
    assert "another dualarm command is working in it" in capsys.readouterr().err
    # One whole result: the picture drawn from the log beside it, every entry listed.
    assert len(np.load(out / "log.npz")["t"]) == old_samples
    assert (out / "animation.gif").is_file()
    assert results.replace_refusal(out) is None
    monkeypatch.undo()
    # ... and the next forced run replaces it.
    assert main(["run", *_hold(0.05), "--output", str(out), "--force", "--no-render"]) == 0
    assert len(np.load(out / "log.npz")["t"]) < old_samples
    assert not (out / "animation.gif").exists()


def test_a_render_while_a_forced_run_replaces_the_folder_is_refused(tmp_path, capsys,
                                                                    monkeypatch):
    from dualarm_drake.app import run as run_module
    from dualarm_drake.report.render import render_run

    out = tmp_path / "run"
    assert main(["run", *_hold(0.05), "--output", str(out), "--no-render"]) == 0
    write_result = run_module.write_result
    seen: list[str] = []

    def write_then_render(*args, **kwargs):
        write_result(*args, **kwargs)
        try:  # what a `dualarm render` started now would do
            render_run(out, gif=True, strip=False)
            seen.append("rendered")
        except results.OutputBusyError as err:
            seen.append(str(err))

    monkeypatch.setattr(run_module, "write_result", write_then_render)
    assert main(["run", *_hold(0.05), "--output", str(out), "--force", "--no-render"]) == 0
    assert len(seen) == 1 and "another dualarm command is working in it" in seen[0], seen
    assert not (out / "animation.gif").exists() and results.replace_refusal(out) is None


# ------------------------------------------------------------------------- leftovers


def test_a_path_over_path_max_is_refused_before_any_folder_is_made(tmp_path, capsys):
    # Parents the system can hold, an output it can just hold, a work folder beside it it
    # cannot: refused before the parents are made, not after.
    parents = tmp_path.joinpath(*(["d" * 200] * ((4000 - len(str(tmp_path))) // 201)))
    just = parents / ("r" * (4090 - len(str(parents)) - 1))
    assert len(str(just)) == 4090
    deeper = tmp_path.joinpath(*(["d" * 250] * 20), "run")
    for out in (just, deeper):
        assert main(["run", *_hold(0.01), "--output", str(out), "--no-render"]) == 2
        assert list(tmp_path.iterdir()) == []  # no parent left behind
        one_line(capsys, "path too long")
    long_name = tmp_path / ("n" * 250)  # fits NAME_MAX, but not with the work folder's suffix
    assert main(["run", *_hold(0.01), "--output", str(long_name), "--no-render"]) == 2
    one_line(capsys, "path too long")
    assert list(tmp_path.iterdir()) == []


def test_an_initial_offset_the_grasp_cannot_follow_leaves_nothing_and_prints_numbers(
        tmp_path, capsys):
    out = tmp_path / "r"
    text = "{duration: 0.05, initial_offset: {q_a: [10.0, 0, 0, 0, 0, 0, 0]}}"
    assert main(["run", "--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh",
                 "--scenario_text", text, "--output", str(out), "--no-render"]) == 2
    line = one_line(capsys, "initial_offset", "[10, 0, 0, 0, 0, 0, 0]")
    assert "np." not in line
    assert list(tmp_path.iterdir()) == []


def test_graph_without_output_writes_the_scenarios_name_here_and_never_the_committed_one(
        tmp_path, monkeypatch, capsys):
    committed = ROOT / "diagrams/circle_transport.dot"
    before = committed.read_bytes() if committed.exists() else None
    monkeypatch.chdir(tmp_path)
    assert main(["graph", "--scenario_file", CIRCLE, "--scenario_name", "ifc"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".dot") == ["ifc.dot"]
    assert (committed.read_bytes() if committed.exists() else None) == before
    for stem in ("../x", "sub/x", "/tmp/x", ".", ""):
        assert main(["graph", "--scenario_file", CIRCLE, "--scenario_name", "ifc",
                     "--stem", stem]) == 2
        one_line(capsys, "--stem")
    assert not (tmp_path.parent / "x.dot").exists() and not Path("/tmp/x.dot").exists()
    hostile = tmp_path / "names.yaml"  # a scenario named like a path: not a file name
    hostile.write_text("'../evil': {}\n")
    assert main(["graph", "--scenario_file", str(hostile), "--scenario_name", "../evil"]) == 2
    one_line(capsys, "--scenario_name", "give --stem")
    hostile.unlink()
    assert not (tmp_path.parent / "evil.dot").exists()
    assert {p.stem for p in tmp_path.iterdir()} == {"ifc"}


def test_a_planted_model_in_the_cache_is_replaced_not_loaded(tmp_path, monkeypatch):
    import hashlib

    from dualarm_drake.robot import urdf
    from dualarm_drake.robot.catalog import IIWA14_6R

    monkeypatch.setenv("DUALARM_MODEL_CACHE", str(tmp_path / "cache"))
    text = urdf.generate_urdf(IIWA14_6R)
    name = f"{IIWA14_6R.name}_{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf"
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / name).write_text("<robot name='planted'/>")
    path = urdf.arm_urdf(IIWA14_6R)
    assert path.read_text() == text
    assert urdf.arm_urdf(IIWA14_6R) == path  # then reused as it is
