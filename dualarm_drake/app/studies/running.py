"""``dualarm study NAME``: plan, run through the runner (resumable), analyse, write.

Every run is a fully resolved scenario (every distribution replaced by its draw) handed to
the runner (``runner.run_many``); its folder ``runs/<name>/scenario.yaml`` replays it with
``dualarm run --scenario_text "$(cat .../scenario.yaml)"``. The study folder gets
``table.csv`` (one row per run: parameters, seed, drawn values, metrics), ``summary.md`` (the
headline table, ``report.study_report``), ``study.json`` and the figures.
"""

from __future__ import annotations

import csv
import io as _io
import os
import sys
import time
from pathlib import Path

from dualarm_drake.app.runner import RECORD_KEY, Job, run_many
from dualarm_drake.app.studies.common import PlannedRun, completed
from dualarm_drake.app.studies.kinds import (
    STUDIES_FILE,
    kind_of,
    load_study,
    plan,
    with_draws,
)
from dualarm_drake.base import reading, results
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.report.study_report import summary_markdown

STUDY_FILES = ("table.csv", "summary.md", "study.json", "runs/")
"""What ``run_study`` writes at the top of a study folder, besides its kind's ``FIGURES``."""


def run_planned(runs: list[PlannedRun], output: Path, *, workers: int | None,
                scheduler: str | None, force: bool, progress: bool) -> list[dict]:
    """Hand the runs to the runner; each row gets the run's full metrics.json."""

    jobs = [Job(r.name, r.scenario_text, r.params, allow_unstable=r.allow_unstable)
            for r in runs]
    rows = run_many(jobs, output, scheduler=scheduler, workers=workers, force=force,
                    progress=progress)
    out = []
    by_name = {row.get("name"): row for row in rows}
    for r in runs:
        row = dict(by_name.get(r.name, {"name": r.name, "status": "missing"}))
        row.pop(RECORD_KEY, None)  # the runner's record of the run's files: not a result
        row.update(r.params)
        row["metrics"] = _read_metrics(output / r.name / "metrics.json")
        out.append(row)
    return out


def _read_metrics(path: Path) -> dict:
    """A run's metrics.json ({} if there is none); a damaged one is a one-line error saying
    ``--force`` reruns the study's runs (it replaces only the folders dualarm wrote)."""
    if not os.path.lexists(path):
        return {}
    try:
        metrics = reading.read_json_limited(path, reading.MAX_TEXT_BYTES, "metrics file")
        if not isinstance(metrics, dict):
            raise reading.InputFileError(f"{path}: damaged metrics file: a JSON "
                                         f"{type(metrics).__name__}, not an object")
    except reading.InputFileError as err:
        raise reading.InputFileError(f"{err}; pass --force to rerun the study's runs (it "
                                     "replaces only what dualarm wrote)") from err
    return metrics


def write_table(rows: list[dict], path: Path) -> None:
    """table.csv: the parameter columns, status, and every scalar metric."""
    flat = []
    for r in rows:
        row = {k: v for k, v in r.items() if k != "metrics"}
        for k, v in r["metrics"].items():
            if isinstance(v, int | float | str | bool) or v is None:
                row.setdefault(f"m.{k}", v)
        flat.append(row)
    keys: list[str] = []
    for row in flat:
        keys += [k for k in row if k not in keys]
    buf = _io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys)
    writer.writeheader()
    writer.writerows(flat)
    results.write_text_atomic(path, buf.getvalue())


def draw_figures(kind, figures: dict, output: Path) -> dict[str, str]:
    """Draw each of the analysis's ``figures`` (its kind's ``FIGURES``); one that the data
    cannot draw (every run too short to score, say) is skipped with a warning, and the
    tables are written all the same. Returns ``{figure: why}`` of those not drawn."""
    not_drawn: dict[str, str] = {}
    for figure, data in figures.items():
        try:
            kind.FIGURES[figure](data, output / figure)
        except (ValueError, ArithmeticError, IndexError, KeyError) as err:
            why = " ".join(f"{type(err).__name__}: {err}".split())[:300]
            not_drawn[figure] = why
            sys.stderr.write(f"dualarm: warning: {figure} not drawn ({why}); the tables are "
                             "written\n")
    return not_drawn


def run_study(name: str, output: Path, *, studies_file: Path = STUDIES_FILE,
              samples: int | None = None, seed: int | None = None,
              scenario_text: str = "{}", workers: int | None = None,
              scheduler: str | None = None, force: bool = False,
              progress: bool = True) -> dict:
    """Plan, run (resumable: finished runs in ``output/runs`` are kept), analyse (the kind's
    ``analyze``), draw (its ``FIGURES``), write.

    Returns the study's summary (also ``output/study.json``)."""
    study = with_draws(load_study(name, studies_file), samples, seed, name)
    kind = kind_of(study)
    start = time.perf_counter()
    runs = plan(study, scenario_text=scenario_text)  # every run validated: nothing written
    output = Path(output)
    # The study folder is claimed before any run (results.claim_folder): created with the
    # marker, or resumed only if dualarm made it, and never over a table.csv, summary.md,
    # study.json or figure of the user's; locked while the study works in it.
    with results.claim_folder(output, "study", names=STUDY_FILES + tuple(kind.FIGURES)):
        if progress:
            sys.stderr.write(f"study {name}: {len(runs)} runs into {output}\n")
        staged = hasattr(kind, "plan_next")
        if staged and not force:
            # A resumed study in stages: each next stage of whatever finished its last is
            # planned from what is on disk, so that the runner sees the whole study.
            while True:
                done = [{"name": r.name, **r.params,
                         "metrics": _read_metrics(output / "runs" / r.name / "metrics.json")}
                        for r in runs]
                more = kind.plan_next(study, done, runs, output, scenario_text)
                if not more:
                    break
                runs = runs + more
        rows = run_planned(runs, output / "runs", workers=workers, scheduler=scheduler,
                           force=force, progress=progress)
        # A kind in stages (``comparison``: the tuning, then each law at its operating
        # point; ``sensitivity``: one bisection step per stage) plans the next runs from
        # these rows until it plans none; the finished ones are kept (resumed).
        more = kind.plan_next(study, rows, runs, output, scenario_text) if staged else []
        while more:
            if progress:
                sys.stderr.write(f"study {name}: {len(more)} more runs\n")
            runs = runs + more
            rows = run_planned(runs, output / "runs", workers=workers, scheduler=scheduler,
                               force=False, progress=progress)
            more = kind.plan_next(study, rows, runs, output, scenario_text)
        analysis = kind.analyze(study, rows, runs, output)
        write_table(analysis.rows, output / "table.csv")
        not_drawn = draw_figures(kind, analysis.figures, output)
        summary = {
            "study": name, "kind": kind.KIND, "description": study.description,
            "runs": len(rows), "complete": sum(completed(r) for r in rows),
            "failed": sum(r.get("status") in ("failed", "missing", "transient", "interrupted")
                          for r in rows),
            "wall_time_s": time.perf_counter() - start,
            # The runs' own simulation time, whichever pass ran them (a resumed study's
            # wall_time_s covers only the runs of its last pass).
            "runs_simulation_s": float(sum(r["metrics"].get("wall_time_s") or 0.0
                                           for r in rows)),
            "workers": workers,
            "scheduler": scheduler, "duration_s": load_scenario(
                None, None, runs[0].scenario_text, validate=False).duration,
            **analysis.results,
        }
        if not_drawn:
            summary["figures"] = [f for f in summary["figures"] if f not in not_drawn]
            summary["figures_not_drawn"] = not_drawn
        results.record_in_marker(output, summary["figures"])  # (listed above already)
        results.save_json(output / "study.json", summary)
        results.write_text_atomic(output / "summary.md", summary_markdown(summary))
    return summary
