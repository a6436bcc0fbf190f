"""Every input bounded before work starts, resumes that verify, studies that end with their
tables: one line naming the field and its range (exit 2), never a traceback, a silent wrong
result or unbounded work.

The bounds are ``scenario.checks`` (``MAX_DURATION_S``, ``MAX_LOG_SAMPLES``,
``MAX_PLANT_STEPS``, ``MAX_CONTROL_DELAY_TICKS``, ...), ``base.reading.MAX_NUMBER_CHARS``,
``app.sweep.MAX_POINTS``, ``report.render`` (``MAX_SNAPSHOTS``) and ``app.bench.check_args``;
docs/usage.md, "Input bounds", lists them.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dualarm_drake.app.cli import main
from dualarm_drake.base import reading
from dualarm_drake.model import feasibility
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario import checks
from dualarm_drake.scenario.schema import ScenarioError
from tests.conftest import ROOT

CIRCLE = str(ROOT / "diagrams/circle_transport.yaml")
MSMIC = ["--scenario_file", CIRCLE, "--scenario_name", "msmic_tanh"]
MAX_LINE = 520


def one_line(code: int, err: str, *needles: str) -> str:
    """Exit 2, one ``dualarm: error:`` line holding every needle, no traceback."""
    assert "Traceback" not in err, err[-3000:]
    lines = [line for line in err.strip().splitlines() if not line.startswith("squeeze loop")]
    assert len(lines) == 1, err[:2000]
    assert code == 2, (code, err)
    assert lines[0].startswith("dualarm: error: ") and len(lines[0]) <= MAX_LINE, lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@pytest.fixture
def cli(capsys):
    """``dualarm ARGS`` in this process: (exit code, stderr, seconds)."""

    def run(*args) -> tuple[int, str, float]:
        capsys.readouterr()
        start = time.perf_counter()
        code = main([str(a) for a in args])
        return code, capsys.readouterr().err, time.perf_counter() - start

    return run


def _refused(text: str, field: str) -> str:
    with pytest.raises(ScenarioError) as err:
        load_scenario(CIRCLE, "msmic_tanh", text)
    message = str(err.value)
    assert message.startswith("--scenario_text: ") and f"{field}:" in message, message
    return message


# ------------------------------------------------------------ class 5: tracebacks -> one line


def test_a_number_of_5000_digits_is_one_line_naming_its_key(cli, tmp_path):
    digits = "1" * 5000
    code, err, _ = cli("run", *MSMIC, "--output", tmp_path / "r",
                       "--scenario_text", f"{{duration: {digits}}}")
    one_line(code, err, "--scenario_text", "duration", f"at most {reading.MAX_NUMBER_CHARS}")
    code, err, _ = cli("sweep", *MSMIC, "--output", tmp_path / "s",
                       "--set", f"duration=1,{digits}")
    one_line(code, err, "--set duration", f"at most {reading.MAX_NUMBER_CHARS}")
    assert not any(tmp_path.iterdir())
    # 100 characters are still a number: a long but plain decimal is read.
    ok = "0." + "1" * 98
    assert load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {ok}}}").duration == float(ok)


def test_physically_impossible_stations_are_refused_by_the_value_checks():
    message = _refused("{station: {object_side: 1e308}}", "station.object_side")
    assert "between the bases" in message
    # A cube that fits but whose inertia is not a physical one (Drake's own check).
    _refused("{station: {object_side: 0.3, object_mass: 1e300}}", "station.object_mass")
    _refused("{model_error: {link_mass_scale: 1e308}}", "model_error.link_mass_scale")
    _refused("{impedance: {pinv_sigma0: 1e308}}", "impedance.pinv_sigma0")
    _refused("{control_period: 1e308}", "control_period")


def test_a_period_near_zero_and_a_delay_of_1e9_are_refused_before_anything_is_built():
    message = _refused("{trajectory: {period: 1e-300}}", "trajectory.period")
    assert "at least 2 control periods (0.002 s)" in message
    message = _refused("{control_delay_ticks: 1000000000}", "control_delay_ticks")
    assert f"0..{checks.MAX_CONTROL_DELAY_TICKS}" in message
    # The bound's end is a run (the delay line of 1000 torques is built in a blink).
    ok = load_scenario(CIRCLE, "msmic_tanh",
                       f"{{control_delay_ticks: {checks.MAX_CONTROL_DELAY_TICKS}}}",
                       allow_unstable=True)
    assert ok.control_delay_ticks == checks.MAX_CONTROL_DELAY_TICKS


def test_a_log_scale_of_nothing_positive_still_draws_the_robustness_figure(tmp_path):
    """Runs too short to settle: every settling time none, every torque step 0."""
    from dualarm_drake.report.study_report import robustness_figure

    metrics = [{"label": name, "log": True} for name in ("path", "settle", "dtau", "fI")]
    nothing = [np.array([np.nan]), np.array([np.nan]), np.array([0.0]), np.array([-1.0])]
    data = {"laws": [{"label": "MSMIC", "sorted": nothing}], "metrics": metrics,
            "path_limit_mm": 2.0, "draws": 1}
    robustness_figure(data, tmp_path / "cdf.png")
    assert (tmp_path / "cdf.png").stat().st_size > 1000


def test_a_study_figure_that_cannot_be_drawn_leaves_the_tables_and_says_why(tmp_path, capsys):
    from dualarm_drake.app.studies.running import draw_figures

    def broken(data, path):
        raise ValueError("Data cannot be log-scaled because all values are <= 0.")

    def fine(data, path):
        path.write_text("figure")

    class Kind:
        FIGURES = {"a.png": broken, "b.png": fine}

    not_drawn = draw_figures(Kind, {"a.png": {}, "b.png": {}}, tmp_path)
    assert list(not_drawn) == ["a.png"] and "log-scaled" in not_drawn["a.png"]
    assert (tmp_path / "b.png").read_text() == "figure" and not (tmp_path / "a.png").exists()
    assert "a.png not drawn" in capsys.readouterr().err


@pytest.mark.parametrize("address, needle", [
    ("ucx://127.0.0.1:8786", "unsupported scheme 'ucx://'"),
    ("tls://127.0.0.1:8786", "unsupported scheme 'tls://'"),
    ("tcp://127.0.0.1:99999", "port"),
    ("tcp://127.0.0.1:abc", "bad address"),
    ("tcp://no-such-host.invalid:8786", "unknown host"),
    ("tcp://127.0.0.1:1", "no scheduler answers on port 1"),
])
def test_a_bad_scheduler_address_is_one_line_within_seconds_and_writes_nothing(
        cli, tmp_path, address, needle):
    code, err, seconds = cli("sweep", *MSMIC, "--output", tmp_path / "s", "--set",
                             "controller.eta=1", "--scheduler", address)
    one_line(code, err, f"--scheduler {address}", needle)
    assert seconds < 10, seconds
    code, err, _ = cli("study", "robustness", "--output", tmp_path / "st", "--scheduler",
                       address)
    one_line(code, err, f"--scheduler {address}", needle)
    assert not any(tmp_path.iterdir())


# ------------------------------------------------------------ class 7: late checks


def test_bench_into_a_missing_folder_fails_before_measuring(tmp_path):
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "dualarm_drake.app.cli", "bench", "--quick",
                           "--output", str(tmp_path / "missing" / "bench.json")],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    one_line(done.returncode, done.stderr, "--output", "does not exist")
    assert time.perf_counter() - start < 60
    assert not (tmp_path / "missing").exists()


def test_bench_flags_are_bounded(cli, tmp_path):
    for flag, value in (("--repeats", "0"), ("--memory-runs", "-1"), ("--duration", "1e9"),
                        ("--sweep-duration", "nan")):
        code, err, _ = cli("bench", flag, value, "--output", tmp_path / "b.json")
        one_line(code, err, flag)
    assert not any(tmp_path.iterdir())


# ------------------------------------------------------------ class 8: silent wrong results


def test_the_same_set_key_twice_or_a_value_twice_is_refused(cli, tmp_path):
    out = tmp_path / "s"
    base = ["sweep", *MSMIC, "--scenario_text", "{duration: 0.05}", "--output", out,
            "--workers", "1"]
    one_line(*cli(*base, "--set", "controller.eta=1", "--set", "controller.eta=2")[:2],
             "--set controller.eta", "given twice")
    one_line(*cli(*base, "--set", "controller.eta=1,2,1")[:2], "--set controller.eta",
             "the value 1 is given twice")
    one_line(*cli(*base, "--set", "controller={eta: 1}", "--set", "controller.eta=2")[:2],
             "--set controller.eta", "inside the swept key")
    assert not out.exists()


def _rows(out: Path) -> dict[str, dict]:
    return {r["name"]: r for r in json.loads((out / "summary.json").read_text())["rows"]}


def test_a_resume_verifies_the_finished_points_and_reruns_what_changed(cli, tmp_path):
    from dualarm_drake.app.runner import UNRECORDED
    from dualarm_drake.base.results import MARKER_FILE
    from dualarm_drake.report.render import ANIMATION, STRIP

    # What dualarm render may redraw in a finished point (the runner cannot import render).
    assert set(UNRECORDED) == {MARKER_FILE, STRIP, ANIMATION}
    out = tmp_path / "s"
    args = ["sweep", *MSMIC, "--scenario_text", "{duration: 0.05}", "--set",
            "controller.eta=1,2,3", "--output", out, "--workers", "1", "--no-progress"]
    assert cli(*args)[0] == 0
    first = _rows(out)
    assert set(first["point0000"]["files"]) >= {"log.npz", "metrics.json", "scenario.yaml"}
    (out / "point0001" / "log.npz").unlink()
    metrics = out / "point0002" / "metrics.json"
    text = metrics.read_text()
    metrics.write_text(text.replace('"complete": true', '"complete": fals'))  # same size
    code, err, _ = cli(*args)
    assert code == 0, err
    assert "point0001 finished before, but point0001/log.npz is missing" in err
    assert "point0002/metrics.json differs from what the run wrote" in err
    rows = _rows(out)
    assert "rerun" not in rows["point0000"]
    assert rows["point0000"]["files"] == first["point0000"]["files"]
    assert "log.npz is missing" in rows["point0001"]["rerun"]
    assert "differs" in rows["point0002"]["rerun"]
    assert (out / "point0001" / "log.npz").is_file()
    assert json.loads(metrics.read_text())["complete"] is True
    assert all(r["status"] == "complete" for r in rows.values())
    # A deleted point folder is run again too.
    import shutil

    shutil.rmtree(out / "point0000")
    code, err, _ = cli(*args)
    assert code == 0 and "its folder point0000/ is missing" in err, err
    assert (out / "point0000" / "log.npz").is_file()
    assert "summary.csv" in {p.name for p in out.iterdir()}
    assert "files" not in (out / "summary.csv").read_text().splitlines()[0].split(",")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A 0.05 s circle run folder (no snapshots)."""
    out = tmp_path_factory.mktemp("bounds") / "run"
    assert main(["run", *MSMIC, "--scenario_text", "{duration: 0.05}", "--output", str(out),
                 "--no-render"]) == 0
    return out


def test_render_refuses_a_scenario_text_that_changes_what_was_simulated(cli, short_run):
    for text, key in (("{station: {base_a: [0, -0.5, 0], object_side: 0.5}}", "station"),
                      ("{controller: smic_sgn}", "controller"), ("{duration: 1}", "duration")):
        code, err, _ = cli("render", short_run, "--scenario_text", text)
        one_line(code, err, "--scenario_text", f"{key}:", "only cameras")
    assert not (short_run / "snapshots.png").exists()


def test_render_of_a_log_with_nan_in_q_is_one_line(cli, short_run, tmp_path):
    import shutil

    run = tmp_path / "nan"
    shutil.copytree(short_run, run)
    with np.load(run / "log.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["q"][-3:, 2] = np.nan
    np.savez(run / "log.npz", **arrays)
    code, err, _ = cli("render", run)
    line = one_line(code, err, "log.npz", "not finite", "give --times before")
    t_bad = float(arrays["t"][-3])
    assert f"t = {t_bad:.4g} s" in line
    assert not (run / "snapshots.png").exists()
    code, err, _ = cli("render", run, "--times", "0")  # before the divergence: drawn
    assert code == 0, err


def test_a_nan_squeeze_loop_ratio_is_unstable(monkeypatch):
    """A ratio that is no number (NaN task-space mass) cannot be shown to be below the
    limit: refused without --allow-unstable, as an unstable one is."""
    scenario = load_scenario(CIRCLE, "msmic_tanh")
    rows = feasibility.squeeze_loop_margins(scenario)
    assert rows and all(r.ratio < r.limit for r in rows)
    rows[0].M_X = math.nan
    monkeypatch.setattr(feasibility, "squeeze_loop_margins", lambda s: rows)
    with pytest.raises(feasibility.UnstableScenarioError, match="squeeze loop"):
        feasibility.validate_scenario(scenario)
    feasibility.validate_scenario(scenario, allow_unstable=True)


# ------------------------------------------------------------ class 9: unbounded work


def test_durations_steps_and_samples_are_bounded():
    message = _refused("{duration: 1e9}", "duration")
    assert f"at most {checks.MAX_DURATION_S:g} s" in message
    message = _refused("{station: {plant_config: {time_step: 1e-300}}, control_period: 1e-300}",
                       "duration")
    assert "log samples" in message
    _refused("{station: {plant_config: {time_step: 1e-5}}, control_period: 1e-3, "
             "duration: 300}", "duration")  # 3e7 plant steps
    _refused("{disturbance: {omega: 1e9}}", "disturbance.omega")
    ok = load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {checks.MAX_DURATION_S}}}")
    assert ok.duration == checks.MAX_DURATION_S


def test_a_million_point_grid_is_refused_at_once(cli, tmp_path):
    values = ",".join(str(k + 1) for k in range(100))
    code, err, seconds = cli("sweep", *MSMIC, "--output", tmp_path / "s",
                             "--set", f"controller.eta={values}",
                             "--set", f"controller.epsilon={values}",
                             "--set", f"impedance.null_space_gain={values}")
    one_line(code, err, "1,000,000 points", "--max-points 10,000")
    assert seconds < 10, seconds
    code, err, _ = cli("sweep", *MSMIC, "--output", tmp_path / "s", "--max-points", "2",
                       "--set", "controller.eta=1,2,3")
    one_line(code, err, "3 points", "--max-points 2")
    assert not any(tmp_path.iterdir())


def test_a_bad_value_late_in_a_set_list_is_blamed_on_set_in_one_pass(cli, tmp_path):
    values = ",".join(str(k + 1) for k in range(8)) + ",-1"
    code, err, _ = cli("sweep", *MSMIC, "--output", tmp_path / "s",
                       "--set", f"controller.eta={values}", "--set", "controller.epsilon=1,2")
    line = one_line(code, err, "--set controller.eta=-1", "controller.eta: must be positive")
    assert "--scenario_text" not in line and "sweep point" not in line
    assert not any(tmp_path.iterdir())


def test_render_times_are_bounded(cli, short_run):
    from dualarm_drake.report.render import MAX_SNAPSHOTS

    times = ",".join(["0"] * (MAX_SNAPSHOTS + 1))
    code, err, _ = cli("render", short_run, "--times", times)
    one_line(code, err, "--times", f"at most {MAX_SNAPSHOTS}")


def test_a_long_interrupted_run_writes_its_log_and_state_only(tmp_path, monkeypatch):
    """The partial result of a signal's stop after more than ``SCORED_PARTIAL_SAMPLES`` is
    the raw log and metrics.json's state, not the scoring, figures, diagram export and
    snapshots whose time grows with the log (here the bound is lowered to 100 samples)."""
    from dualarm_drake.app import run as run_module
    from dualarm_drake.app.run import run_to_folder

    monkeypatch.setattr(run_module, "SCORED_PARTIAL_SAMPLES", 100)

    scenario = load_scenario(CIRCLE, "msmic_tanh", "{duration: 1.0}")
    ticks = [0]

    def stop():
        ticks[0] += 1
        return "SIGTERM" if ticks[0] > 200 else None

    out = run_to_folder(scenario, tmp_path / "r", progress=False, should_stop=stop,
                        render=True)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and metrics["stopped_by"] == "interrupted"
    assert 100 < metrics["samples"] < 1000 and "not scored" in metrics["metrics_error"]
    names = {p.name for p in out.iterdir()}
    assert {"log.npz", "metrics.json", "scenario.yaml"} <= names
    assert not any(n.endswith((".png", ".svg", ".dot")) for n in names), names
    with np.load(out / "log.npz") as data:
        assert len(data["t"]) == metrics["samples"] and np.all(np.isfinite(data["q"]))


def test_study_draws_are_bounded_before_planning(cli, tmp_path):
    from dualarm_drake.app.studies.kinds import STUDIES_FILE, load_study, with_draws
    from dualarm_drake.app.studies.monte_carlo import MAX_SAMPLES

    study = load_study("robustness", STUDIES_FILE)
    with pytest.raises(ScenarioError, match=f"samples: at most {MAX_SAMPLES} draws"):
        with_draws(study, 10**9, None, "robustness")
    code, err, seconds = cli("study", "robustness", "--samples", "10", "--seed",
                             str(2**32 - 6), "--output", tmp_path / "st")
    one_line(code, err, "--samples/--seed: seed", f"0..{2**32 - 10}")
    assert seconds < 30 and not any(tmp_path.iterdir())
