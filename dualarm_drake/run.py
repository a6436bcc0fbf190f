"""One code path for ``dualarm run`` and ``scripts/*.py``: scenario -> output folder."""

from __future__ import annotations

import sys
from pathlib import Path

from dualarm_drake import io, plotting
from dualarm_drake.diagram import make_diagram
from dualarm_drake.graph import write_graph
from dualarm_drake.scenario import Scenario, dump_scenario
from dualarm_drake.simulate import simulate


def _progress(t: float, duration: float) -> None:
    width = 30
    done = int(width * t / duration)
    sys.stderr.write(f"\r  [{'#' * done}{'.' * (width - done)}] t = {t:5.2f} / {duration:g} s")
    if t >= duration:
        sys.stderr.write("\n")
    sys.stderr.flush()


def run_to_folder(
    scenario: Scenario, output: str | Path, force: bool = False, progress: bool = True
) -> Path:
    """Simulate ``scenario`` and write log.npz, metrics.json, scenario.yaml, figures, graph."""
    output = Path(output)
    with io.output_folder(output, force=force) as tmp:
        io.write_text_atomic(tmp / "scenario.yaml", dump_scenario(scenario))
        io.save_json(tmp / "versions.json", io.package_versions())
        logs = simulate(scenario, progress=_progress if progress else None)
        io.save_logs(tmp / "log.npz", logs.arrays)
        metrics = {
            "complete": logs.complete,
            "stop_reason": logs.stop_reason,
            "wall_time_s": logs.wall_time_s,
            "duration_s": scenario.duration,
        }
        io.save_json(tmp / "metrics.json", metrics)
        if "F_A" in logs:
            plotting.save(
                plotting.wrist_forces(logs.arrays, f"{scenario.controller}: sensed wrist forces"),
                tmp / "wrist_forces.png",
            )
        write_graph(make_diagram(scenario).diagram, tmp / "diagram")
    return output
