"""Gain sweeps: a grid of scenario overrides, one run and one folder each.

    dualarm sweep --scenario_file diagrams/circle_transport.yaml --scenario_name msmic_tanh \\
        --set controller.eta=1,2,4 --set controller.epsilon=5,10 --output results/sweep

Each ``--set key=v1,v2,...`` is one axis (a dotted scenario field; values are YAML, and a
list value is written ``[1, 2]``, so separate axis values with ``;`` when they contain
commas). The grid is the product of the axes, at most ``--max-points`` (``MAX_POINTS``) points,
counted before anything is built. A key given twice (or inside another swept key), or a value
repeated within an axis, is refused: it would run the same points twice. Every value is then
checked once over the base scenario, alone (``check_values``: an error names ``--set`` and the
value within seconds, however long the grid), then every point is validated, before any
simulation starts. The runs go through ``runner.run_many``: fresh processes on this machine, or an
existing Dask cluster with ``--scheduler tcp://host:8786``; rerunning the same command skips
the points that finished.
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from dualarm_drake.app.runner import Job, run_many
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.loading import dump_scenario, parse_yaml
from dualarm_drake.scenario.schema import ScenarioError

MAX_POINTS = 10_000
"""The largest grid ``dualarm sweep`` accepts without ``--max-points``: each point is
validated before the first run (about 0.1 s a point: 10 000 take a quarter of an hour) and
runs for seconds to minutes, so a bigger grid is most likely a typo."""


@dataclass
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
    # Bounded like every YAML the tool reads (depth, aliases): one line naming the axis.
    values = [parse_yaml(p, f"--set {key}", tagged=False) for p in parts]
    if not values or any(v is None for v in values):
        raise ScenarioError(f"--set {key}: every value must be non-empty")
    seen: list = []
    for value in values:
        if value in seen:
            raise ScenarioError(f"--set {key}: the value {_flow(value)} is given twice (the "
                                "grid would run the same points twice)")
        seen.append(value)
    return Axis(key, values)


def _flow(value) -> str:
    """``value`` as one line of YAML."""
    return yaml.safe_dump(value, default_flow_style=True, width=10**6).strip().removesuffix(
        "\n...").strip()


def check_axes(axes: list[Axis], max_points: int = MAX_POINTS) -> int:
    """The grid's size, refused (one line naming ``--set`` or ``--max-points``) before
    anything is built: a key given twice or inside another swept key (the last would win
    silently, or two axes set one field), or more than ``max_points`` points."""
    if max_points < 1:
        raise ScenarioError(f"--max-points: must be 1 or more, got {max_points}")
    for i, a in enumerate(axes):
        for b in axes[:i]:
            if a.key == b.key:
                raise ScenarioError(f"--set {a.key}: given twice (give every value of a key in "
                                    "one --set key=v1,v2,...)")
            outer, inner = sorted((a.key, b.key), key=len)
            if inner.startswith(outer + "."):
                raise ScenarioError(f"--set {inner}: inside the swept key --set {outer} (one "
                                    "axis would override the other)")
    sizes = [len(a.values) for a in axes]
    n = math.prod(sizes)
    if n > max_points:
        raise ScenarioError(f"--set: the grid has {n:,} points ({' x '.join(map(str, sizes))}), "
                            f"at most --max-points {max_points:,} (pass a larger --max-points "
                            "to run it)")
    return n


def check_values(base: str, axes: list[Axis]) -> None:
    """Every value of every axis applied alone over the ``base`` scenario text and validated,
    in one pass before any point is built; the first bad one is a one-line ScenarioError
    naming ``--set key=value``. (A value valid only beside another axis's value is refused:
    set such fields together, as one mapping: ``--set 'station.plant_config={...}'``.)"""
    for axis in axes:
        for value in axis.values:
            label = f"--set {axis.key}={_flow(value)}"
            load_scenario(None, None, [base, override_text({axis.key: value})],
                          text_label=label)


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


def make_jobs(
    scenario_file: Path, scenario_name: str, axes: list[Axis], base_text: str = "{}",
    figures: bool = False, max_points: int = MAX_POINTS, progress: bool = False,
) -> list[Job]:
    """One Job per grid point (``point0000``, ...), each validated; raises ScenarioError
    naming ``--set`` (the grid's size, ``check_axes``; a value, ``check_values``; then the
    point and the field) before anything runs or is written."""
    n = check_axes(axes, max_points)
    base = dump_scenario(load_scenario(scenario_file, scenario_name, base_text))
    check_values(base, axes)
    jobs = []
    last = time.monotonic()
    for k, point in enumerate(grid(axes)):
        if progress and time.monotonic() - last > 5.0:
            last = time.monotonic()
            sys.stderr.write(f"  checked {k} of {n} sweep points\n")
        try:
            scenario = load_scenario(None, None, [base, override_text(point)], text_label="--set")
        except ScenarioError as err:
            raise ScenarioError(f"sweep point {k} {point}: {err}") from err
        jobs.append(Job(f"point{k:04d}", dump_scenario(scenario), {"point": k, **point},
                        figures=figures))
    return jobs


def run_sweep(
    scenario_file: Path,
    scenario_name: str,
    axes: list[Axis],
    output: Path,
    base_text: str = "{}",
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    figures: bool = False,
    progress: bool = True,
    max_points: int = MAX_POINTS,
) -> list[dict]:
    """Run the grid into ``output`` (``point<k>/`` folders, summary.csv/json); the rows."""
    jobs = make_jobs(scenario_file, scenario_name, axes, base_text, figures, max_points,
                     progress)
    return run_many(jobs, Path(output), scheduler=scheduler, workers=workers, force=force,
                    progress=progress)

