"""Gain sweeps: a grid of scenario overrides run through the worker pool, one folder each.

    dualarm sweep --scenario_file diagrams/circle_transport.yaml --scenario_name msmic_tanh \\
        --set sliding_mode.eta=1,2,4 --set sliding_mode.epsilon=5,10 --output results/sweep

Each ``--set key=v1,v2,...`` is one axis (a dotted scenario field; values are YAML, and a
list value is written ``[1, 2]``, so separate axis values with ``;`` when they contain
commas). The grid is the product of the axes. ``--shard i/n`` runs every n-th grid point
starting at i, so n machines each run a disjoint share and ``summary.csv`` files from the
shards concatenate. Every point is validated before any simulation starts.
"""

from __future__ import annotations

import csv
import dataclasses as dc
import io as _io
import itertools
import json
from pathlib import Path

import yaml

from dualarm_drake import io
from dualarm_drake.parallel import Job, JobResult, run_jobs
from dualarm_drake.scenario import (
    ScenarioError,
    dump_scenario,
    load_scenario,
    yaml_dump,
    yaml_load,
)

SUMMARY_KEYS = (
    "complete", "stop_reason", "pos_err_rms_m", "pos_err_max_m", "fI_settling_time_s",
    "fI_err_rms_after_settling_N", "dtau_max_Nm_max", "tau_hf_frac_max", "tau_peak_Nm_max",
    "q_err_rms_after_rad", "v_err_rms_after_rad_s", "dtau_max_Nm", "wall_time_s",
)


@dc.dataclass
class Axis:
    """One swept field and its values."""

    key: str
    values: list


def parse_axis(text: str) -> Axis:
    """``key=v1,v2`` (or ``key=v1;v2``) -> Axis, values parsed as YAML."""
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected key=value1,value2,...")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"--set {text!r}: empty field name")
    parts = raw.split(";") if ";" in raw else raw.split(",")
    try:
        values = [yaml.safe_load(p) for p in parts]
    except yaml.YAMLError as err:
        raise ScenarioError(f"--set {key}: malformed value: {err}".splitlines()[0]) from err
    if not values or any(v is None for v in values):
        raise ScenarioError(f"--set {key}: every value must be non-empty")
    return Axis(key, values)


def override_text(point: dict[str, object]) -> str:
    """The nested YAML mapping that sets each dotted key of ``point``."""
    root: dict = {}
    for key, value in point.items():
        node = root
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return yaml.safe_dump(root, default_flow_style=True).strip()


def grid(axes: list[Axis]) -> list[dict[str, object]]:
    """Every combination of the axes' values, in order (last axis fastest)."""
    return [dict(zip([a.key for a in axes], combo, strict=True))
            for combo in itertools.product(*[a.values for a in axes])]


def parse_shard(text: str | None) -> tuple[int, int]:
    """``i/n`` -> (i, n) with 0 <= i < n."""
    if text is None:
        return 0, 1
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError as err:
        raise ScenarioError(f"--shard {text!r}: expected i/n, e.g. 0/4") from err
    if not (n >= 1 and 0 <= i < n):
        raise ScenarioError(f"--shard {text!r}: need 0 <= i < n")
    return i, n


def run_sweep(
    scenario_file: Path,
    scenario_name: str,
    axes: list[Axis],
    output: Path,
    base_text: str = "{}",
    workers: int = 2,
    shard: tuple[int, int] = (0, 1),
    force: bool = False,
    figures: bool = False,
) -> list[JobResult]:
    """Run the grid (this shard of it) into ``output``; write summary.csv and summary.json."""
    points = grid(axes)
    i, n = shard
    mine = [(k, p) for k, p in enumerate(points) if k % n == i]
    if not mine:
        raise ScenarioError(f"--shard {i}/{n}: no grid points for this shard")
    output = Path(output)
    # Every point is validated before the output folder exists: bad input writes nothing.
    base = dump_scenario(load_scenario(scenario_file, scenario_name, base_text))
    scenarios = []
    for k, point in mine:
        try:
            scenarios.append(load_scenario(None, None, _merge(base, override_text(point))))
        except ScenarioError as err:
            raise ScenarioError(f"sweep point {k} {point}: {err}") from err
    with io.output_folder(output, force=force) as tmp:
        jobs = [Job(f"point{k:04d}", scenario, tmp / f"point{k:04d}", figures=figures)
                for (k, _), scenario in zip(mine, scenarios, strict=True)]
        results = run_jobs(jobs, workers=workers)
        rows = []
        for (k, point), result in zip(mine, results, strict=True):
            row = {"point": k, **point}
            m = result.metrics or {}
            row.update({key: m.get(key) for key in SUMMARY_KEYS})
            row["error"] = (result.error or "").splitlines()[0] if result.error else ""
            rows.append(row)
        buf = _io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
        io.write_text_atomic(tmp / "summary.csv", buf.getvalue())
        io.write_text_atomic(tmp / "summary.json", json.dumps(
            {"scenario_file": str(scenario_file), "scenario_name": scenario_name,
             "axes": [dc.asdict(a) for a in axes], "shard": f"{i}/{n}", "points": rows},
            indent=2, default=str) + "\n")
    return results


def _merge(base_yaml: str, override: str) -> str:
    """Deep-merge the override mapping into the resolved base scenario (YAML text)."""
    base = yaml_load(base_yaml)  # the resolved scenario has Drake tags (cameras)
    over = yaml_load(override)

    def merge(a: dict, b: dict) -> dict:
        for key, value in b.items():
            if isinstance(value, dict) and isinstance(a.get(key), dict):
                merge(a[key], value)
            else:
                a[key] = value
        return a

    return yaml_dump(merge(base, over))
