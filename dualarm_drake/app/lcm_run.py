"""``dualarm station`` and ``dualarm control``: the two LCM programs, each into its own output
folder (docs/lcm.md).

The controller's folder is a run folder as ``dualarm run`` writes it (log.npz, metrics.json
with an ``lcm`` entry, figures, diagram), so ``render``, the plots and the report read it.
The station's holds the plant's truth: ``log.npz`` (t, q, v, the cube's pose, the torques
applied) and ``station.json`` (steps, deadline misses, holds, round-trip latency, pace).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from dualarm_drake.analysis.logs import derive_logs
from dualarm_drake.app.run import json_safe, progress_bar, quiet_if, write_result
from dualarm_drake.base import reading, results
from dualarm_drake.report.graph import write_graph
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.scenario.schema import Scenario, ScenarioError
from dualarm_drake.scenario.stochastic import resolve
from dualarm_drake.simulation.lcm_loops import (
    REPLAY_ARRAYS,
    ControllerLoop,
    ReplayLoop,
    StationLoop,
)
from dualarm_drake.simulation.lcm_programs import (
    check_lcm_scenario,
    make_controller_program,
    make_lcm,
    make_station_program,
)
from dualarm_drake.simulation.simulate import StopRequest


class _Progress:
    """``progress_bar`` every 0.5 s of simulated time, driven by a loop's step count."""

    def __init__(self, loop, duration: float) -> None:
        self.loop, self.duration, self.next = loop, duration, 0.5

    def __call__(self) -> bool:
        t = max(self.loop.k, 0) * self.loop.period
        if t >= self.next - 1e-12:
            progress_bar(min(t, self.duration), self.duration)
            self.next += 0.5
        return False


def _stop_and_progress(progress: _Progress | None, should_stop: StopRequest | None):
    def check():
        if progress is not None:
            progress()
        return should_stop() if should_stop is not None else None
    return check


@contextmanager
def _program_folder(scenario: Scenario, output: Path, force: bool, make_program, loop_class,
                    kind: str) -> Iterator[tuple[Path, object, object]]:
    """The output folder (``results.output_folder`` of ``kind``) with scenario.yaml, and the
    program and its loop on the scenario's LCM bus, opened first (a bad URL writes
    nothing): yields (work folder, program, loop)."""
    lcm = make_lcm(scenario)
    with results.output_folder(output, force=force, kind=kind) as tmp:
        results.write_text_atomic(tmp / "scenario.yaml", dump_scenario(scenario))
        program = make_program(scenario, lcm)
        yield tmp, program, loop_class(program, lcm)


def check_realtime_priority(priority: int | None) -> None:
    """``--rt-priority``: a SCHED_FIFO priority this process may take, else one line
    (``ScenarioError``, exit 2) before anything is built."""
    if priority is None:
        return
    low, high = (os.sched_get_priority_min(os.SCHED_FIFO),
                 os.sched_get_priority_max(os.SCHED_FIFO))
    if not low <= priority <= high:
        raise ScenarioError(f"--rt-priority: {priority} is not a SCHED_FIFO priority "
                            f"({low}-{high})")
    try:  # try it (and drop it again) now, not after the start-up
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as err:
        raise ScenarioError(f"--rt-priority: this process may not use SCHED_FIFO "
                            f"({err.strerror}; needs CAP_SYS_NICE or an rtprio limit)") from err
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


@contextmanager
def realtime_priority(priority: int | None) -> Iterator[None]:
    """A program's loop at SCHED_FIFO ``priority`` (as a real cell runs its controller: no
    process of lower priority takes its core while a status waits), its start-up and the
    writing of results at the normal policy. The controller's loop blocks while no message
    waits, so it holds its core only for its answers; a station behind its schedule holds
    its core for the whole run. None: unchanged."""
    if priority is None:
        yield
        return
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    try:
        yield
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def station_to_folder(scenario: Scenario, output: str | Path, force: bool = False,
                      should_stop: StopRequest | None = None, progress: bool = True,
                      rt_priority: int | None = None) -> tuple[Path, dict]:
    """Run the simulated station over LCM into ``output``; returns (folder, summary).
    ``rt_priority``: ``realtime_priority``'s, for the loop alone."""
    scenario = resolve(scenario)
    check_lcm_scenario(scenario)
    check_realtime_priority(rt_priority)
    output = Path(output)
    with _program_folder(scenario, output, force, make_station_program, StationLoop,
                         "station") as (tmp, program, loop):
        bar = _Progress(loop, scenario.duration) if progress else None
        try:
            with realtime_priority(rt_priority):
                summary = loop.run(should_stop=_stop_and_progress(bar, should_stop))
        finally:
            results.save_logs(tmp / "log.npz", loop.logs())
        results.save_json(tmp / "station.json", json_safe(summary))
        write_graph(program.diagram, tmp / "diagram")
    return output, summary


def control_to_folder(scenario: Scenario, output: str | Path, force: bool = False,
                      should_stop: StopRequest | None = None, progress: bool = True,
                      figures: bool = True, controller_path: str = "auto",
                      rt_priority: int | None = None) -> tuple[Path, dict]:
    """Run the controller over LCM into ``output`` (a run folder); returns (folder,
    metrics). ``controller_path``: the tick's (``make_controller``'s; ``auto``: fused
    wherever it applies, as ``dualarm run``); ``rt_priority``: ``realtime_priority``'s,
    for the loop alone."""
    scenario = resolve(scenario)
    check_lcm_scenario(scenario)
    check_realtime_priority(rt_priority)
    output = Path(output)

    def make_program(scenario, lcm):
        return make_controller_program(scenario, lcm, controller_path)

    with _program_folder(scenario, output, force, make_program,
                         ControllerLoop, "run") as (tmp, program, loop):
        bar = _Progress(loop, scenario.duration) if progress else None
        with realtime_priority(rt_priority):
            logs = loop.run(should_stop=_stop_and_progress(bar, should_stop))
        logs = derive_logs(logs)
        if progress and not logs.complete:
            sys.stderr.write("\n")
        with quiet_if(not logs.complete):
            write_result(scenario, logs, tmp, figures, diagram=program.diagram,
                         extra={"lcm": loop.summary()})
    return output, json.loads((output / "metrics.json").read_text())


def read_station_folder(folder: str | Path) -> tuple[str, dict]:
    """A station folder's ``scenario.yaml`` text and the ``log.npz`` arrays a replay sends
    (``REPLAY_ARRAYS``), checked: a missing file or array is one line naming it
    (``reading.InputFileError``)."""
    folder = Path(folder)
    text = reading.read_text_limited(folder / "scenario.yaml", what="scenario file")
    log = folder / "log.npz"
    arrays = reading.read_logs(log, ("t", *REPLAY_ARRAYS))
    missing = [k for k in ("t", *REPLAY_ARRAYS) if k not in arrays]
    if missing:
        raise reading.InputFileError(f"{log}: not a station log (no {', '.join(missing)}): "
                                     "give a folder `dualarm station` wrote")
    n = len(arrays["t"])
    bad = [k for k in REPLAY_ARRAYS if arrays[k].shape != (n, REPLAY_ARRAYS[k])
           or not np.all(np.isfinite(arrays[k]))]
    if bad or n < 2:
        raise reading.InputFileError(
            f"{log}: damaged station log ({', '.join(bad) or 't'}: not {n} rows of finite "
            "numbers of the station's widths, or fewer than 2 samples)")
    return text, arrays


def replay(scenario: Scenario, arrays: dict, output: str | Path | None = None,
           force: bool = False, should_stop: StopRequest | None = None,
           rt_priority: int | None = None) -> dict:
    """Publish a station log's messages at the control period (``ReplayLoop``) on the
    scenario's LCM bus; returns the replay's summary, also written to ``output``/replay.json
    when given. ``rt_priority``: ``realtime_priority``'s, for the loop alone (it sleeps
    between statuses)."""
    scenario = resolve(scenario)
    check_lcm_scenario(scenario)
    check_realtime_priority(rt_priority)
    lcm = make_lcm(scenario)

    def run() -> dict:
        loop = ReplayLoop(arrays, scenario, lcm)
        with realtime_priority(rt_priority):
            return loop.run(should_stop=should_stop)

    if output is None:
        return run()
    with results.output_folder(Path(output), force=force, kind="replay") as tmp:
        summary = run()
        results.save_json(tmp / "replay.json", json_safe(summary))
    return summary
