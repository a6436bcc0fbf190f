"""Studies (``app.studies``, ``dualarm study``): the study file, each kind end to end on two short
runs, and the replay of a drawn Monte Carlo row with ``dualarm run``."""

from __future__ import annotations

import copy
import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from dualarm_drake.app import cli
from dualarm_drake.app.studies import DOC_STUDIES, STUDIES_FILE, kind_of, load_study, plan
from dualarm_drake.app.studies.pareto import pareto_front
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.schema import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
CIRCLE = ROOT / "diagrams" / "circle_transport.yaml"

MINI = f"""
pareto2: !Pareto
  scenario_file: {CIRCLE}
  scenario_text: "{{duration: 0.3}}"
  controllers: [smic_sgn, msmic_tanh]
  switching_gain: [5]
  epsilon: [10]
  smic_switching_gain: [5]
mc2: !MonteCarlo
  scenario_file: {CIRCLE}
  controllers: [msmic_tanh]
  samples: 2
  seed: 11
  success: {{force_after_s: 0.1}}
  scenario_text: |
    duration: 0.25
    model_error: {{payload_scale: !Uniform {{min: 0.7, max: 1.3}}}}
    sensor_noise:
      stddev: [0.3, 0.3, 0.3, 0.015, 0.015, 0.015, 0.3, 0.3, 0.3, 0.015, 0.015, 0.015]
    control_delay_ticks: 1
sens2: !Sensitivity
  scenario_file: {CIRCLE}
  scenario_name: msmic_tanh_no_ff
  scenario_text: "{{duration: 0.3}}"
  map_K_eId: [5]
  map_M_m: [20, 30, 100]
  boundary_tolerance: 0.05
  boundaries:
    - label: "10 ms"
      K_eId: [5]
      scenario_text: >-
        {{duration: 2.0, control_period: 0.01, station: {{plant_config: {{time_step: 0.01}}}},
        controller: {{switching_gain: [2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5,
        2.5, 2.5, 2.5]}}}}
"""


@pytest.fixture(scope="module")
def mini(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("studies") / "studies.yaml"
    path.write_text(MINI)
    return path


def test_the_shipped_studies_load_and_have_the_issue_sizes():
    pareto = load_study("pareto")
    assert len(pareto.switching_gain) >= 5 and len(pareto.epsilon) >= 4
    assert len(pareto.smic_switching_gain) >= 20
    robust = load_study("robustness")
    assert robust.samples >= 200 and set(robust.controllers) == {"msmic_tanh", "smic_sgn", "ifc"}
    runs = plan(robust, samples=2)  # every draw validated; per controller nominal, ideal, 2
    assert [r.name for r in runs] == [
        "msmic_tanh_nominal", "msmic_tanh_ideal", "smic_sgn_nominal", "smic_sgn_ideal",
        "ifc_nominal", "ifc_ideal", "msmic_tanh_0000", "smic_sgn_0000", "ifc_0000",
        "msmic_tanh_0001", "smic_sgn_0001", "ifc_0001"]  # draw by draw: paired if stopped
    runs = [r for r in runs if r.params["controller"] == "msmic_tanh"]
    s = load_scenario(None, None, runs[2].scenario_text)
    assert s.control_delay_ticks == 1 and 0.7 <= s.model_error.payload_scale <= 1.3
    assert 0.8 <= s.model_error.link_mass_scale <= 1.2
    # Each law runs at its operating point (the comparison's: MSMIC k = 1, epsilon = 30).
    assert set(s.controller.switching_gain) == {1.0} and s.controller.epsilon == 30.0
    # The nominal run is the same scenario with the same white sensor noise (its own seed,
    # none of the draws') and without the model error, the bias, the delay, the offset.
    n = load_scenario(None, None, runs[0].scenario_text)
    assert n.control_delay_ticks == 0 and n.model_error.payload_scale == 1.0
    assert list(n.sensor_noise.stddev) == list(s.sensor_noise.stddev) and any(
        s.sensor_noise.stddev)
    assert not any(n.sensor_noise.bias) and any(s.sensor_noise.bias)
    assert not any(n.initial_offset.q_a) and n.controller == s.controller
    assert s.random_seed == robust.seed and n.random_seed == robust.nominal_seed
    assert not robust.seed <= robust.nominal_seed < robust.seed + robust.samples
    # Every law's nominal reads the same noise (the same seed), whatever --samples says.
    assert {load_scenario(None, None, r.scenario_text).random_seed
            for r in plan(robust, samples=3) if r.params.get("nominal")} == {
        robust.nominal_seed}
    ideal = load_scenario(None, None, runs[1].scenario_text)
    assert not any(ideal.sensor_noise.stddev) and ideal.controller == s.controller


def test_robustness_runs_each_law_at_the_comparisons_operating_point():
    """The robustness study's ``gains`` are the points the comparison study's tuning rule
    chose (docs/study_comparison.json), not a gain of our choosing."""
    robust, comp = load_study("robustness"), load_study("comparison")
    committed = json.loads((ROOT / "docs" / "study_comparison.json").read_text())
    points = {p["name"]: p for p in committed["points"]}
    grids = {g.law: g for g in comp.laws}
    for law in robust.controllers:
        chosen = points[f"rob_{law}_000"]  # stage 2 runs at the chosen point
        assert robust.gains[law] == {k: chosen[k] for k in grids[law].gains}, law
    # The same law, gains and uncertainty on the same seed is the same run: the comparison's
    # robustness draws are the robustness study's first draws, to the last bit.
    mine = json.loads((ROOT / "docs" / "study_robustness.json").read_text())["points"]
    drawn = {(p["controller"], p["random_seed"]): p["outcomes"] for p in mine
             if p["role"] == "draw"}
    shared = [p for p in committed["points"] if p.get("stage") == "robustness"
              and p["controller"] in robust.controllers
              and (p["controller"], p["random_seed"]) in drawn]
    assert len(shared) == len(robust.controllers) * comp.samples
    for p in shared:
        o = drawn[p["controller"], p["random_seed"]]
        assert (o["path_rms_after_mm"], o["torque_step_Nm"]) == (
            p["path_rms_after_mm"], p["torque_step_Nm"]), p["name"]


@pytest.mark.experiment  # plans (and validates) every run of every shipped study: a minute
def test_every_shipped_study_plans_whole_runs():
    # Every shipped study runs the paper's whole 10 s by default.
    for name in ("pareto", "pareto_disturbance", "robustness", "sensitivity"):
        study = load_study(name)
        first = plan(study, samples=1 if name == "robustness" else None)[0]
        assert load_scenario(None, None, first.scenario_text,
                             allow_unstable=True).duration == 10.0, name
    disturbance = plan(load_study("pareto_disturbance"))
    assert load_scenario(None, None, disturbance[0].scenario_text).disturbance.enabled
    sens = plan(load_study("sensitivity"))
    assert {r.params["group"] for r in sens} == {"K_eId", "M_m", "B_m", "map", "boundary"}
    # Only the squeeze axis (y of both arms) is varied.
    r = next(r for r in sens if r.params["group"] == "M_m" and r.params["M_m"] == 20)
    M_m = load_scenario(None, None, r.scenario_text, allow_unstable=True).impedance.M_m
    assert M_m[1] == M_m[7] == 20 and M_m[0] == 1


def test_bad_study_input_names_the_field(tmp_path):
    bad = tmp_path / "s.yaml"
    bad.write_text("x: !Pareto {swiching_gain: [1]}\ny: !Lottery {}\n"
                   "w: !MonteCarlo {samples: 0}\nv: !Sensitivity {controllers: [ifc]}\n")
    with pytest.raises(ScenarioError, match=r"\[x\]: swiching_gain: unknown key"):
        load_study("x", bad)
    with pytest.raises(ScenarioError, match=r"\[y\]: unknown study kind '!Lottery' \(known: "
                       r"!Pareto, !MonteCarlo, !Sensitivity, !Comparison\)"):
        load_study("y", bad)
    with pytest.raises(ScenarioError, match=r"\[w\]: samples: must be positive, got 0"):
        load_study("w", bad)
    # Each kind has its own fields: a sensitivity study runs the base scenario's controller.
    with pytest.raises(ScenarioError, match=r"\[v\]: controllers: unknown key"):
        load_study("v", bad)
    with pytest.raises(ScenarioError, match="no study named 'z'"):
        load_study("z", bad)
    # --samples/--seed replace a Monte Carlo study's own and are checked as they are.
    with pytest.raises(ScenarioError, match=r"--samples/--seed: samples: must be positive"):
        plan(load_study("robustness"), samples=0)
    # The nominal's noise seed must be none of the draws': a draw would be its own nominal.
    with pytest.raises(ScenarioError, match=r"--samples/--seed: nominal_seed: .* none of "
                       r"the draws' seeds \(1\.\.201\), got 201"):
        plan(load_study("robustness"), samples=201)
    assert cli.main(["study", "pareto", "--samples", "3", "--output",
                     str(tmp_path / "out")]) == 2  # --samples is for Monte Carlo only
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind, tag", [("pareto", "Pareto"), ("monte_carlo", "MonteCarlo"),
                                       ("sensitivity", "Sensitivity"), (None, "Pareto")])
def test_an_untagged_study_is_refused_with_its_tag(kind, tag, tmp_path):
    """The former format (``kind:`` in an untagged mapping) is one line saying what to
    write instead, before anything runs."""
    old = tmp_path / "old.yaml"
    old.write_text("s:\n" + (f"  kind: {kind}\n" if kind else "") + "  description: x\n")
    with pytest.raises(ScenarioError) as err:
        load_study("s", old)
    (line,) = str(err.value).splitlines()
    assert line.startswith(f"{old}[s]: ") and f"'s: !{tag} {{...}}'" in line, line
    if kind:
        assert f"without 'kind: {kind}'" in line, line
    assert cli.main(["study", "s", "--file", str(old), "--output", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_each_kind_is_looked_up_from_its_config_type():
    from dualarm_drake.app.studies import (
        DOC_STUDIES,
        comparison,
        kind_of,
        monte_carlo,
        pareto,
        sensitivity,
    )

    modules = {name: kind_of(load_study(name)) for name in DOC_STUDIES}
    assert modules == {"pareto": pareto, "pareto_disturbance": pareto,
                       "robustness": monte_carlo, "sensitivity": sensitivity,
                       "comparison": comparison}
    assert load_study("pareto_disturbance").axes == "disturbance"
    assert isinstance(load_study("robustness"), monte_carlo.MonteCarlo)


def test_pareto_front_is_the_non_dominated_set():
    pts = np.array([[1.0, 5.0], [2.0, 2.0], [3.0, 3.0], [4.0, 1.0], [np.nan, 0.0]])
    assert list(pareto_front(pts)) == [0, 1, 3]


def _rows(folder: Path) -> list[dict]:
    with open(folder / "table.csv") as f:
        return list(csv.DictReader(f))


def test_pareto_study_end_to_end(mini, tmp_path):
    out = tmp_path / "pareto"
    assert cli.main(["study", "pareto2", "--file", str(mini), "--output", str(out),
                     "--workers", "1"]) == 0
    rows = _rows(out)
    assert [r["controller"] for r in rows] == ["smic_sgn", "msmic_tanh"]
    assert (out / "pareto.png").stat().st_size > 10_000
    by = {r["controller"]: r for r in rows}
    # The paper's claim at its own gains: sgn chatters, tanh does not.
    assert float(by["smic_sgn"]["m.dtau_max_Nm_max"]) > 100 * float(
        by["msmic_tanh"]["m.dtau_max_Nm_max"])
    assert "| SMIC(sgn) |" in (out / "summary.md").read_text()
    # Resumed, the study reuses both runs: the pass is quick, the runs' time is still theirs.
    first = json.loads((out / "study.json").read_text())
    assert cli.main(["study", "pareto2", "--file", str(mini), "--output", str(out),
                     "--workers", "1"]) == 0
    again = json.loads((out / "study.json").read_text())
    runs_s = sum(float(r["m.wall_time_s"]) for r in rows)
    assert first["runs_simulation_s"] == again["runs_simulation_s"] == pytest.approx(runs_s)
    assert again["wall_time_s"] < first["wall_time_s"]
    assert f"took {runs_s:.0f} s in all" in (out / "summary.md").read_text()


def test_monte_carlo_study_end_to_end_and_a_row_replays(mini, tmp_path):
    out = tmp_path / "mc"
    assert cli.main(["study", "mc2", "--file", str(mini), "--output", str(out),
                     "--workers", "1"]) == 0
    rows = _rows(out)
    assert rows[0]["name"] == "msmic_tanh_nominal" and rows[0]["nominal"] == "True"
    assert rows[1]["name"] == "msmic_tanh_ideal" and rows[1]["ideal"] == "True"
    rows = rows[2:]
    assert [int(r["random_seed"]) for r in rows] == [11, 12]
    drawn = [float(r["drawn.model_error.payload_scale"]) for r in rows]
    assert all(0.7 <= x <= 1.3 for x in drawn) and drawn[0] != drawn[1]
    assert (out / "robustness_cdf.png").stat().st_size > 10_000
    study = json.loads((out / "study.json").read_text())
    assert study["headline"][0]["runs"] == 2
    (deg,) = study["degradation"]  # scored against its own nominal run, with intervals
    assert deg["controller"] == "MSMIC(tanh)" and "[" in deg["keeps nominal [95 % CI]"]
    assert "[" in study["headline"][0]["success [95 % CI]"]
    # The run folder's scenario.yaml is the drawn scenario, numbers only: `dualarm run` on it
    # reproduces the row's metrics (the noise too: it is a function of random_seed).
    folder = out / "runs" / rows[1]["name"]
    text = (folder / "scenario.yaml").read_text()
    assert not re.search(r"!(Uniform|Gaussian|Deterministic)", text)  # cameras keep !Rpy
    assert "random_seed: 12" in text
    replay = tmp_path / "replay"
    assert cli.main(["run", "--scenario_text", text, "--output", str(replay)]) == 0
    a = json.loads((folder / "metrics.json").read_text())
    b = json.loads((replay / "metrics.json").read_text())
    for m in (a, b):
        m.pop("wall_time_s")
    assert a == b
    assert float(rows[1]["m.pos_err_rms_m"]) == pytest.approx(b["pos_err_rms_m"], rel=1e-12)
    assert "true_fI_settling_time_s" in b  # scored on the true squeeze under sensor noise
    # Same seed, same draws: planning again gives the same resolved scenarios, which run
    # bit for bit the same (the replay above), so the same rows.
    again = plan(load_study("mc2", mini))
    assert [r.scenario_text for r in again if "random_seed" in r.params
            and not r.params.get("nominal")] == [
        (out / "runs" / r["name"] / "scenario.yaml").read_text() for r in rows]


def test_sensitivity_study_end_to_end_finds_the_boundary(mini, tmp_path):
    out = tmp_path / "sens"
    # The M_m = 20 run fails the squeeze-loop check on purpose (allow_unstable): it is
    # simulated and stopped by a guard, which is the study's result, so the command exits 0
    # (only runs that raised make a study exit 3).
    assert cli.main(["study", "sens2", "--file", str(mini), "--output", str(out),
                     "--workers", "1"]) == 0
    study = json.loads((out / "study.json").read_text())
    # r = K_eId m / M_m with m = 9.5 kg: on the 1 ms map M_m = 20 (r = 2.4) diverges; M_m = 30
    # (r = 1.6) is stable, which the naive one-tick rule r < 1 would call unstable; 100 too.
    assert 9.0 < study["task_space_mass_kg"]["held"] < 10.0
    stable = {p["M_m"]: p["stable"] for p in study["points"] if p["varied"] == "map"}
    assert stable == {"20": "no", "30": "yes", "100": "yes"}
    # The bisection at 10 ms, in stages (one run per stage after the first two), brackets
    # the boundary with a run on each side and holds the 10 ms M_m*, not the 1 ms 21.8 kg.
    (b,) = study["boundaries"]
    assert 18.5 < b["M_m_star_kg"] < 19.5 and b["both_sides"] and b["closed"]
    assert b["largest_unstable_M_m"] < b["M_m_star_kg"] <= b["smallest_stable_M_m"]
    assert b["agrees"] and b["runs"] >= 3 and study["headline"][0]["agrees"] == "yes"
    assert len(study["points"]) == study["runs"] == 3 + b["runs"]
    assert (out / "sensitivity_map.png").stat().st_size > 10_000
    assert (out / "sensitivity_boundary.png").stat().st_size > 10_000
    # Resumed, the stages are re-planned from the runs on disk: nothing new to run.
    assert cli.main(["study", "sens2", "--file", str(mini), "--output", str(out),
                     "--workers", "1"]) == 0
    again = json.loads((out / "study.json").read_text())
    assert again["boundaries"] == study["boundaries"] and again["runs"] == study["runs"]


def test_studies_file_is_the_default():
    assert STUDIES_FILE == ROOT / "diagrams" / "studies.yaml"


def test_committed_study_docs_are_complete():
    """docs/study_*: what `make studies` copies there: whole 10 s runs, every run's point kept,
    headlines that show each law's worst point, and RESULTS.md's section made from them."""
    from dualarm_drake.app.studies import DOC_STUDIES, beyond_the_paper_section

    docs = ROOT / "docs"
    for name in DOC_STUDIES:
        summary = json.loads((docs / f"study_{name}.json").read_text())
        assert summary["study"] == name and summary["headline"]
        assert summary["duration_s"] == 10.0, name
        assert len(summary["points"]) == summary["runs"], name
        for fig in summary["figures"]:
            assert (docs / fig).stat().st_size > 10_000, fig
    for name in ("pareto", "pareto_disturbance"):
        summary = json.loads((docs / f"study_{name}.json").read_text())
        for row in summary["headline"]:
            law = row["law"]
            (col,) = [c for c in row if c.startswith("largest") and "min / median / max" in c]
            shown_max = float(row[col].split(" / ")[2])
            key = col.removesuffix(" min / median / max")
            values = [float(p[key]) for p in summary["points"]
                      if p["law"] == law and p["run"] == "complete"]
            assert shown_max == pytest.approx(max(values), rel=5e-3), (name, law)
    section = beyond_the_paper_section(docs)
    assert section.startswith("## Beyond the paper")
    assert all(f"### {name}" in section for name in DOC_STUDIES)
    assert section in (docs / "RESULTS.md").read_text(), "run make figures after make studies"


@pytest.mark.parametrize("name", DOC_STUDIES)
def test_committed_tables_are_made_from_the_committed_points(name):
    """Each committed study's tables are its kind's ``tables`` of its committed points (and
    what else it measured): a reader can recheck every number from the JSON alone, and a
    table edited by hand, or made by other code than the points', fails here. Whatever a
    kind's ``tables`` returns is compared, every key."""
    study = load_study(name)
    committed = json.loads((ROOT / "docs" / f"study_{name}.json").read_text())
    data = copy.deepcopy(committed)
    fresh = kind_of(study).tables(study, data)
    assert fresh["headline"], name
    for key, value in fresh.items():
        assert json.dumps(value, sort_keys=True) == json.dumps(committed[key], sort_keys=True), (
            f"{name}: {key} is not what its points give: run make studies")
    # What ``tables`` derives on the points (a run's flags) is what they hold already.
    assert data["points"] == committed["points"], name


@pytest.mark.experiment
def test_committed_pareto_study_is_current(tmp_path):
    """docs/study_pareto.json equals a fresh `dualarm study pareto` (runs are deterministic)."""
    committed = json.loads((ROOT / "docs" / "study_pareto.json").read_text())
    out = tmp_path / "pareto"
    assert cli.main(["study", "pareto", "--output", str(out)]) == 0
    fresh = json.loads((out / "study.json").read_text())
    assert fresh["headline"] == committed["headline"], "docs/ is stale: run make studies"


def test_results_md_gets_the_beyond_the_paper_section():
    from dualarm_drake.app.reproduce import write_results_md

    text = write_results_md([], [], 0.0, "make figures", docs=True)
    assert "## Beyond the paper" in text and "](study_pareto_pareto.png)" in text
    # The output folder's RESULTS.md points at the docs/ copies.
    assert "](../../docs/study_pareto_pareto.png)" in write_results_md([], [], 0.0, "x")


def test_run_with_a_distribution_in_model_error(tmp_path, capsys):
    """`dualarm run` with a !Uniform payload scale (as docs/studies.md shows) draws it before
    the squeeze-margin print, and the margin is the drawn model's: M_X grows with the payload
    the controller believes, so two seeds that draw different scales print different M_X."""
    printed = {}
    for seed in (1, 2):
        out = tmp_path / f"run{seed}"
        text = (f"{{duration: 0.01, random_seed: {seed}, model_error: {{payload_scale: "
                "!Uniform {min: 0.5, max: 1.5}}}")
        rc = cli.main(["run", "--scenario_file", str(ROOT / "diagrams/circle_transport.yaml"),
                       "--scenario_name", "msmic_tanh", "--scenario_text", text,
                       "--output", str(out), "--no-render"])
        assert rc == 0
        scale = float(re.search(r"payload_scale: ([0-9.e-]+)",
                                (out / "scenario.yaml").read_text()).group(1))
        assert 0.5 <= scale <= 1.5
        lines = [x for x in capsys.readouterr().out.splitlines() if "squeeze loop A.y" in x]
        printed[scale] = re.search(r"x ([0-9.]+) kg", lines[0]).group(1)
    assert len(printed) == 2 and len(set(printed.values())) == 2, printed
