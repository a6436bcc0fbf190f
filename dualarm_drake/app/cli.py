"""The ``dualarm`` command: run | render | graph | reproduce | sweep | study | station |
control | replay | bench."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import typing
from pathlib import Path

from dualarm_drake.base import exitcodes
from dualarm_drake.base.interrupt import Interrupted, StopOnSignal
from dualarm_drake.base.resources import diagrams_dir, scenario_path
from dualarm_drake.base.streams import sanitize_std_fds
from dualarm_drake.control import CONTROLLER_PATHS

if typing.TYPE_CHECKING:
    from dualarm_drake.scenario.schema import Scenario

# Heavy imports (pydrake) happen inside the commands, after the signal handlers are in
# place, so a Ctrl-C while Drake loads still ends with one line and no traceback.
DIAGRAMS_DIR = diagrams_dir()


def add_scenario_args(parser: argparse.ArgumentParser) -> None:
    """The scenario flags of Drake's hardware_sim."""
    parser.add_argument("--scenario_file", type=scenario_path,
                        help="YAML file of named scenarios (or the name of a packaged one)")
    parser.add_argument("--scenario_name", help="which scenario of the file")
    parser.add_argument(
        "--scenario_text", default="{}", help="YAML overrides, e.g. '{duration: 1.0}'"
    )


def say(text: str) -> None:
    """Print to stdout at once; a closed stdout (``dualarm run ... | head -0``) is not an
    error (``_SurvivesClosedReader``): the result is written and the exit code still tells
    how the run went."""
    print(text, flush=True)


def _load(args: argparse.Namespace):
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.scenario.schema import ScenarioError

    if args.scenario_file is not None and args.scenario_name is None:
        raise ScenarioError(f"{args.scenario_file}: --scenario_name is required")
    if args.scenario_name is not None and args.scenario_file is None:
        raise ScenarioError(f"--scenario_name {args.scenario_name}: needs --scenario_file "
                            "(the file that holds the named scenario)")
    return load_scenario(args.scenario_file, args.scenario_name, args.scenario_text,
                         allow_unstable=getattr(args, "allow_unstable", False))


def _print_squeeze_margins(scenario) -> None:
    """The squeeze loop's discrete stability margin per force axis (``model.feasibility``)."""
    from dualarm_drake.model.feasibility import squeeze_loop_margins

    rows = squeeze_loop_margins(scenario)
    for row in rows:
        state = "stable" if row.ratio < row.limit else "UNSTABLE (--allow-unstable)"
        print(f"squeeze loop {row.axis}: K_eId M_X / M_m = {row.K_eId:g} x {row.M_X:.3g} kg / "
              f"{row.M_m:g} kg = {row.ratio:.3g} (limit {row.limit:.3g}, margin "
              f"{row.margin:.2f}x): {state}")
    if rows and rows[0].switching:
        print(f"warning: {rows[0].switching}")


EXIT_BAD_INPUT = exitcodes.BAD_INPUT
EXIT_INCOMPLETE = exitcodes.INCOMPLETE


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate one scenario into an output folder (exit codes: ``exitcodes``).

    SIGINT / SIGTERM stop the simulator at the current step; the partial result is written
    to ``--output`` like a guard's stop, and the command exits 130 / 143.
    """
    from dualarm_drake.app.run import run_to_folder

    scenario = _load(args)
    _print_squeeze_margins(scenario)
    with StopOnSignal("flag") as stop:
        out = run_to_folder(scenario, args.output, force=args.force,
                            allow_unstable=args.allow_unstable, should_stop=stop,
                            render=not args.no_render, controller_path=args.controller_path)
    return report_run(out, stop.signum)


def report_run(out: Path, signum: int | None = None) -> int:
    """Print what ``run_to_folder`` wrote to ``out`` and return the exit code."""
    import json

    from dualarm_drake.app.run import summary_lines

    metrics = json.loads((out / "metrics.json").read_text())
    say("\n".join(summary_lines(metrics, out)[:-1]))  # "wrote ..." is said below
    complete = metrics.get("complete", True)
    code = exitcodes.outcome(1, 0 if complete else 1, signum)
    if signum is not None:
        name = exitcodes.signal_name(signum)
        if complete:
            print(f"dualarm: {name} after the run completed; wrote {out}", file=sys.stderr)
        else:
            print(f"dualarm: {name}: stopped at t = {metrics['stop_time_s']:.4g} s; partial "
                  f"result in {out} ({metrics['samples']} samples, metrics.json has "
                  "complete: false)", file=sys.stderr)
        return code
    if not complete:
        print(f"dualarm: run stopped early: {metrics['stop_reason']}", file=sys.stderr)
        say(f"wrote partial result {out} ({metrics['samples']} samples; metrics.json "
              "has complete: false)")
        return code
    say(f"wrote {out}")
    return code


def cmd_render(args: argparse.Namespace) -> int:
    """Fig. 10 snapshots (and an animation) of a run folder, from its log.npz."""
    from dualarm_drake.report.render import render_run
    from dualarm_drake.scenario.schema import ScenarioError

    if not args.strip and not args.gif:
        raise ScenarioError("render: nothing to do (--no-strip without --gif)")
    report = render_run(args.run_dir, times=args.times, gif=args.gif, strip=args.strip,
                        fps=args.fps, camera=args.camera, scenario_text=args.scenario_text,
                        progress=True)
    for path in report.paths:
        print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")
    print(f"{report.frames} images, {1e3 * report.render_s_per_frame:.1f} ms per image "
          f"({1e3 * report.render_cpu_s_per_frame:.1f} ms CPU; Drake VTK render), "
          f"{report.setup_s:.2f} s set-up")
    return 0


def cmd_graph(args: argparse.Namespace) -> int:
    """Write the scenario's diagram as Graphviz to ``--output`` (default: the current
    folder), named after the scenario (``--stem``: a file name)."""
    from dualarm_drake.report.graph import check_graph_targets, write_graph
    from dualarm_drake.scenario.schema import ScenarioError
    from dualarm_drake.simulation.diagram import make_diagram

    # Named after the scenario (ifc.dot): the graphs of two scenarios of one file never
    # share a name, and the committed diagrams (`make graphs`) are never the default target.
    flag, name = (("--stem", args.stem) if args.stem is not None else
                  ("--scenario_name", args.scenario_name or "default"))
    if name in ("", ".", "..") or "/" in name or "\0" in name:
        raise ScenarioError(f"{flag}: the graph's file name must be a name, not a path, got "
                            f"{name!r}" + (" (give --stem)" if flag != "--stem" else ""))
    scenario = _load(args)
    stem = Path(args.output) / name
    check_graph_targets(stem)  # a .dot/.svg dualarm did not write is refused before the build
    # The paper's blocks, one system each (the run's own diagram.dot shows the path it ran).
    for path in write_graph(make_diagram(scenario, "blocks").diagram, stem):
        say(f"wrote {path}")
    return 0


def add_dask_args(parser: argparse.ArgumentParser) -> None:
    """Where the runs go: processes on this machine (``--workers``) or a Dask cluster
    (``--scheduler``)."""
    parser.add_argument("--workers", type=int, help="runs at once on this machine (default "
                        "and at most: one per usable core)")
    parser.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                        help="run on this existing Dask scheduler instead of this machine")
    parser.add_argument("--no-progress", dest="progress", action="store_false",
                        help="no progress lines on stderr")


def _check_dask_args(args: argparse.Namespace) -> None:
    from dualarm_drake.scenario.schema import ScenarioError

    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be 1 or more, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise ScenarioError("--workers and --scheduler: give one (the cluster has its workers)")
    _check_scheduler(args.scheduler)


def _check_scheduler(address: str | None) -> None:
    """``--scheduler``'s scheme, port, host and answer, before anything is written."""
    from dualarm_drake.app.runner import RunnerError, check_scheduler
    from dualarm_drake.scenario.schema import ScenarioError

    if address is None:
        return
    try:
        check_scheduler(address)
    except RunnerError as err:
        raise ScenarioError(str(err)) from err


def _runner_error(err) -> int:
    print(f"dualarm: error: {err}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _interrupted(err) -> int:
    """The exit code of a stopped ``run_many`` (130 SIGINT, 143 SIGTERM), with a note."""
    kept = sum(1 for r in err.rows if r["status"] != "interrupted")
    print(f"dualarm: {err}; kept {kept} finished runs (rerun the same command to resume)",
          file=sys.stderr)
    return exitcodes.for_signal(err.signum)


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Every paper experiment (``runner.run_many``), figures and RESULTS.md."""
    from dualarm_drake.app.reproduce import make_jobs, reproduce
    from dualarm_drake.app.runner import RunnerError
    from dualarm_drake.scenario.schema import ScenarioError

    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ScenarioError(f"--duration: must be a positive finite number of seconds, "
                                f"got {args.duration}")
        try:  # every run's scenario with this duration, before anything is written
            make_jobs(args.duration)
        except ScenarioError as err:
            why = str(err).split(": ", 1)[-1].removeprefix("duration: ")
            raise ScenarioError(f"--duration: {why}") from err
    _check_dask_args(args)
    try:
        out = reproduce(args.output, force=args.force, workers=args.workers,
                        duration=args.duration, docs=args.docs, scheduler=args.scheduler,
                        progress=args.progress, render=not args.no_render)
    except Interrupted as err:
        return _interrupted(err)
    except RunnerError as err:
        return _runner_error(err)
    say(f"wrote {out / 'RESULTS.md'}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """A grid of overrides of one scenario (``runner.run_many``); exit 3 if any run did not
    complete (the count is printed), 130/143 when interrupted (finished rows kept)."""
    from dualarm_drake.app.runner import RunnerError
    from dualarm_drake.app.sweep import MAX_POINTS, check_axes, parse_axis, run_sweep
    from dualarm_drake.scenario.schema import ScenarioError

    if args.scenario_file is None or args.scenario_name is None:
        raise ScenarioError("sweep: --scenario_file and --scenario_name are required")
    if not args.set:
        raise ScenarioError("sweep: give at least one --set key=v1,v2,...")
    axes = [parse_axis(text) for text in args.set]
    if args.max_points is None:
        args.max_points = MAX_POINTS
    check_axes(axes, args.max_points)  # a grid's size is refused before anything is built
    _check_dask_args(args)
    try:
        rows = run_sweep(args.scenario_file, args.scenario_name, axes, args.output,
                         base_text=args.scenario_text, workers=args.workers,
                         scheduler=args.scheduler, force=args.force, figures=args.figures,
                         progress=args.progress, max_points=args.max_points)
    except Interrupted as err:
        return _interrupted(err)
    except RunnerError as err:
        return _runner_error(err)
    bad = [r for r in rows if r["status"] != "complete"]
    counts = {s: sum(r["status"] == s for r in rows) for s in ("stopped", "failed",
                                                                  "transient")}
    retry = (f", {counts['transient']} to retry (rerun the same command)"
             if counts["transient"] else "")
    say(f"wrote {args.output / 'summary.csv'} ({len(rows)} runs: "
        f"{len(rows) - len(bad)} complete, {counts['stopped']} stopped early, "
        f"{counts['failed']} failed{retry})")
    return 0 if not bad else EXIT_INCOMPLETE


def _study_command(args: argparse.Namespace, output: Path) -> str:
    """The ``dualarm study`` command that regenerates what ``args`` copies to ``--docs``
    (recorded beside the copies: what a reader needs to reproduce them)."""
    import shlex

    words = ["dualarm", "study", args.name]
    if args.file != DIAGRAMS_DIR / "studies.yaml":
        words += ["--file", str(args.file)]
    for flag in ("samples", "seed"):
        if getattr(args, flag) is not None:
            words += [f"--{flag}", str(getattr(args, flag))]
    if args.scenario_text != "{}":
        words += ["--scenario_text", args.scenario_text]
    words += ["--output", str(output), "--docs", str(args.docs)]
    return shlex.join(words)


def cmd_study(args: argparse.Namespace) -> int:
    """One study of diagrams/studies.yaml (``app.studies``): runs, table.csv, figures."""
    from dualarm_drake.app.runner import RunnerError
    from dualarm_drake.app.studies import run_study
    from dualarm_drake.scenario.schema import ScenarioError

    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be 1 or more, got {args.workers}")
    _check_scheduler(args.scheduler)
    output = args.output or Path("results") / "studies" / args.name
    if args.docs is not None:  # before any run: a refusal there is exit 2 with nothing written
        from dualarm_drake.app.studies import doc_names
        from dualarm_drake.base.docs_folder import check_copies

        check_copies(args.docs, doc_names(args.name))
    try:
        summary = run_study(args.name, output, studies_file=args.file, samples=args.samples,
                            seed=args.seed, scenario_text=args.scenario_text,
                            workers=args.workers, scheduler=args.scheduler, force=args.force)
    except Interrupted as err:
        return _interrupted(err)
    except RunnerError as err:
        return _runner_error(err)
    if args.docs is not None:
        from dualarm_drake.app.studies import copy_to_docs

        for path in copy_to_docs(output, args.docs, _study_command(args, output)):
            print(f"wrote {path}")
    print(f"wrote {output / 'table.csv'}, {output / 'summary.md'} "
          f"({summary['runs']} runs, {summary['complete']} complete, "
          f"{summary['wall_time_s']:.0f} s)")
    # A study's runs may stop early by design (unstable gains): that is its result, not a
    # failure of the command; runs that raised are.
    return 0 if summary.get("failed", 0) == 0 else 3


def _load_lcm(args: argparse.Namespace) -> Scenario:
    """The scenario, with ``--lcm_url``, ``--lock-step`` and ``--realtime_rate`` applied to
    its ``lcm`` (the URL replaces that of the bus ``lcm.lcm_bus`` names)."""
    return _apply_lcm_flags(_load(args), args)


def _apply_lcm_flags(scenario: Scenario, args: argparse.Namespace) -> Scenario:
    """``_load_lcm``'s flags applied to ``scenario``."""
    import dataclasses as dc

    from pydrake.lcm import DrakeLcmParams

    from dualarm_drake.scenario.lcm_urls import probe_lcm_url
    from dualarm_drake.scenario.schema import ScenarioError

    if args.lcm_url is not None:  # before anything is built: one line, nothing written
        probe_lcm_url(args.lcm_url, "--lcm_url")
    lcm = scenario.lcm
    if args.lcm_url is not None and lcm.lcm_bus in lcm.lcm_buses:  # else: the check says so
        old = lcm.lcm_buses[lcm.lcm_bus]
        bus = DrakeLcmParams(lcm_url=args.lcm_url, channel_suffix=old.channel_suffix)
        lcm = dc.replace(lcm, lcm_buses={**lcm.lcm_buses, lcm.lcm_bus: bus})
    if getattr(args, "lock_step", False):
        lcm = dc.replace(lcm, lock_step=True)
    if getattr(args, "realtime_rate", None) is not None:
        if not args.realtime_rate > 0:
            raise ScenarioError(f"--realtime_rate: must be > 0, got {args.realtime_rate}")
        lcm = dc.replace(lcm, realtime_rate=args.realtime_rate)
    return dc.replace(scenario, lcm=lcm)


def cmd_station(args: argparse.Namespace) -> int:
    """The simulated station over LCM (``app.lcm_run``): exit 0 when it ran its duration
    under the controller's commands, 3 when its cabinets had to hold (the controller fell
    silent), 130 / 143 when a signal stopped it."""
    from dualarm_drake.app.lcm_run import station_to_folder

    _pin(args)
    scenario = _load_lcm(args)
    with StopOnSignal("flag") as stop:
        out, summary = station_to_folder(scenario, args.output, force=args.force,
                                         should_stop=stop, rt_priority=args.rt_priority)
    rt = summary["round_trip"]
    say(f"station: {summary['simulated_s']:.4g} s simulated in {summary['wall_time_s']:.1f} s "
        f"wall ({'lock-step' if summary['lock_step'] else 'real time'}); "
        f"{summary['deadline_misses']} deadline misses, {summary['held_steps']} steps held; "
        f"round trip median {_ms(rt['median_ms'])}, max {_ms(rt['max_ms'])}")
    if stop.signum is not None:
        return exitcodes.for_signal(stop.signum)
    say(f"wrote {out}")
    return exitcodes.OK if summary["complete"] and not summary["hold_events"] else (
        exitcodes.INCOMPLETE)


def _pin(args: argparse.Namespace) -> None:
    """``--cpu N``: this process on core N alone (``os.sched_setaffinity``), before any
    thread starts; a core this process may not use is one line, exit 2."""
    import os

    from dualarm_drake.scenario.schema import ScenarioError

    if getattr(args, "cpu", None) is None:
        return
    allowed = sorted(os.sched_getaffinity(0))
    if args.cpu not in allowed:
        raise ScenarioError(f"--cpu: {args.cpu} is not a core this process may use "
                            f"({allowed})")
    os.sched_setaffinity(0, {args.cpu})


def cmd_replay(args: argparse.Namespace) -> int:
    """A station folder's statuses and wrist readings at the control period over LCM
    (``app.lcm_run.replay``): exit 0 when every status was answered, 3 otherwise."""
    import dataclasses as dc

    from dualarm_drake.app.lcm_run import read_station_folder, replay
    from dualarm_drake.model.feasibility import load_scenario

    _pin(args)
    text, arrays = read_station_folder(args.station_dir)
    scenario = load_scenario(scenario_text=text, validate=False,
                             text_label=str(args.station_dir / "scenario.yaml"))
    scenario = _apply_lcm_flags(scenario, args)
    if scenario.lcm.lock_step:  # the recorded run's mode; a replay keeps the wall clock's
        scenario = dc.replace(scenario, lcm=dc.replace(scenario.lcm, lock_step=False))
    with StopOnSignal("flag") as stop:
        summary = replay(scenario, arrays, args.output, force=args.force, should_stop=stop,
                         rt_priority=args.rt_priority)
    rt = summary["round_trip"]
    say(f"replay: {summary['statuses']} statuses in {summary['wall_time_s']:.2f} s "
        f"({summary['realtime_rate_achieved'] or 0:.3f} x real time); "
        f"{summary['answered_on_time']} answered on time, {summary['unanswered']} not at all; "
        f"round trip median {_ms(rt['median_ms'])}, p99 {_ms(rt['p99_ms'])}, "
        f"max {_ms(rt['max_ms'])}")
    if stop.signum is not None:
        return exitcodes.for_signal(stop.signum)
    return exitcodes.OK if summary["complete"] and not summary["unanswered"] else (
        exitcodes.INCOMPLETE)


def _ms(value) -> str:
    return "-" if value is None else f"{value:.3g} ms"


def cmd_control(args: argparse.Namespace) -> int:
    """The paper's controller over LCM (``app.lcm_run``); exit codes as ``dualarm run``
    (3: the station fell silent; the partial result is written)."""
    from dualarm_drake.app.lcm_run import control_to_folder

    _pin(args)
    scenario = _load_lcm(args)
    with StopOnSignal("flag") as stop:
        out, metrics = control_to_folder(scenario, args.output, force=args.force,
                                         should_stop=stop, figures=not args.no_figures,
                                         controller_path=args.controller_path,
                                         rt_priority=args.rt_priority)
    info = metrics["lcm"]
    lat, ans = info["one_way_latency"], info["answer_time"]
    say(f"control: {info['statuses_answered']} statuses answered, "
        f"{info['statuses_skipped']} skipped; one-way latency median "
        f"{_ms(lat['median_ms'])}, max {_ms(lat['max_ms'])}")
    code = report_run(out, stop.signum)
    # Last: the controller's own answer time (a status's arrival to its command's publish).
    say(f"control: answer time ({info['controller_path']} tick) median "
        f"{_ms(ans['median_ms'])}, p99 {_ms(ans['p99_ms'])}, max {_ms(ans['max_ms'])} "
        f"over {ans['count']} statuses")
    return code


def cmd_bench(args: argparse.Namespace) -> int:
    """The benchmark suite (``app.bench``: ``bench.main`` on the parsed flags)."""
    from dualarm_drake.app import bench

    return bench.run(args)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``dualarm``."""
    parser = argparse.ArgumentParser(prog="dualarm", description=__doc__)
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate a scenario into an output folder")
    add_scenario_args(run)
    run.add_argument("--output", required=True, type=Path)
    run.add_argument("--force", action="store_true", help="replace an existing output folder")
    run.add_argument("--no-render", action="store_true",
                     help="skip the Fig. 10 snapshots (snapshots.png)")
    run.add_argument("--allow-unstable", action="store_true",
                     help="run a scenario whose squeeze loop fails its stability check "
                     "(the guards stop it)")
    run.add_argument("--controller_path", choices=CONTROLLER_PATHS, default="auto",
                     help="the tracking controller's tick: fused (one callback) or blocks "
                     "(one system per block of the paper); the same logs bit for bit "
                     "(default auto: fused wherever it applies)")
    run.set_defaults(func=cmd_run)
    ren = sub.add_parser("render", help="Fig. 10 snapshots / animation of a run folder")
    ren.add_argument("run_dir", type=Path, help="a folder written by run, reproduce or sweep")
    ren.add_argument("--times", help="snapshot times [s], e.g. 0,2.5,5,7.5,10 "
                     "(default: 5 from the start to the end of the log)")
    ren.add_argument("--gif", action="store_true", help="also write animation.gif")
    ren.add_argument("--no-strip", dest="strip", action="store_false",
                     help="skip snapshots.png")
    ren.add_argument("--fps", type=int, default=10,
                     help="animation frames per simulated second (real-time playback)")
    ren.add_argument("--camera", help="the animation's camera (default: the first)")
    ren.add_argument("--scenario_text", default="{}",
                     help="YAML overrides of the run's scenario, e.g. its cameras")
    ren.set_defaults(func=cmd_render)
    graph = sub.add_parser("graph", help="export the diagram as Graphviz (.dot, .svg)")
    add_scenario_args(graph)
    graph.add_argument("--output", type=Path, default=Path("."),
                       help="the folder to write into (default: the current folder)")
    graph.add_argument("--stem", help="file name without suffix (default: the scenario's "
                       "name)")
    graph.set_defaults(func=cmd_graph)
    rep = sub.add_parser("reproduce", help="run every paper experiment, write RESULTS.md")
    rep.add_argument("--output", required=True, type=Path)
    rep.add_argument("--force", action="store_true",
                     help="rerun every experiment (default: skip the runs that finished)")
    add_dask_args(rep)
    rep.add_argument("--duration", type=float, help="shorten every run [s] (for tests)")
    rep.add_argument("--docs", type=Path, help="also copy the headline figures here")
    rep.add_argument("--no-render", action="store_true",
                     help="skip the circle runs' snapshots (Fig. 10)")
    rep.set_defaults(func=cmd_reproduce)
    sw = sub.add_parser("sweep", help="run a grid of scenario overrides")
    add_scenario_args(sw)
    sw.add_argument("--set", action="append", default=[],
                    help="key=v1,v2,... one swept field (repeatable: the grid is the product)")
    sw.add_argument("--output", required=True, type=Path)
    sw.add_argument("--max-points", dest="max_points", type=int, default=None,
                    help="the largest grid to run (default 10000: a bigger one is refused "
                    "before anything is built)")
    add_dask_args(sw)
    sw.add_argument("--figures", action="store_true", help="also draw every run's figures")
    sw.add_argument("--force", action="store_true",
                    help="rerun every point (default: skip the points that finished)")
    sw.set_defaults(func=cmd_sweep)
    st = sub.add_parser("study", help="a study beyond the paper (diagrams/studies.yaml)")
    st.add_argument("name", help="pareto, robustness, sensitivity, ... (a key of --file)")
    st.add_argument("--file", type=Path, default=DIAGRAMS_DIR / "studies.yaml")
    st.add_argument("--samples", type=int, help="Monte Carlo draws per controller")
    st.add_argument("--seed", type=int, help="Monte Carlo seed (sample i uses seed + i)")
    st.add_argument("--scenario_text", default="{}",
                    help="YAML overrides for every run, e.g. '{duration: 1.0}'")
    st.add_argument("--workers", type=int, help="runs at once on this machine (default and "
                    "at most: one per usable core)")
    st.add_argument("--scheduler", help="address of a running Dask scheduler")
    st.add_argument("--output", type=Path, help="default results/studies/NAME")
    st.add_argument("--force", action="store_true", help="rerun runs already finished")
    st.add_argument("--docs", type=Path, help="also copy the summary and figures here")
    st.set_defaults(func=cmd_study)
    for name, func, text in (
            ("station", cmd_station, "the simulated station over LCM (iiwa cabinets)"),
            ("control", cmd_control, "the paper's controller over LCM, into a run folder")):
        lcm = sub.add_parser(name, help=text)
        add_scenario_args(lcm)
        lcm.add_argument("--output", required=True, type=Path)
        lcm.add_argument("--force", action="store_true",
                         help="replace an existing output folder")
        lcm.add_argument("--lcm_url", help="the LCM URL (default: the scenario's lcm_buses)")
        lcm.add_argument("--cpu", type=int, help="run on this core alone "
                         "(os.sched_setaffinity; e.g. the station on 0, the controller on 1)")
        lcm.add_argument("--rt-priority", dest="rt_priority", type=int,
                         help="run the loop at this SCHED_FIFO priority (1-99), as a real "
                         "cell runs its controller (needs CAP_SYS_NICE)")
        if name == "station":
            lcm.add_argument("--lock-step", dest="lock_step", action="store_true",
                             help="step only when the step's command has arrived")
            lcm.add_argument("--realtime_rate", type=float,
                             help="the pace without --lock-step (default 1)")
        else:
            lcm.add_argument("--no-figures", action="store_true",
                             help="skip the figures and the diagram export")
            lcm.add_argument("--controller_path", choices=CONTROLLER_PATHS, default="auto",
                             help="the controller's tick: fused or blocks (default auto: "
                             "fused wherever it applies, as dualarm run)")

        lcm.set_defaults(func=func)
    replay = sub.add_parser("replay", help="a station folder's statuses and wrist readings at "
                         "the control period over LCM (the controller's answer time alone)")
    replay.add_argument("station_dir", type=Path, help="a folder `dualarm station` wrote")
    replay.add_argument("--output", type=Path, help="also write OUTPUT/replay.json")
    replay.add_argument("--force", action="store_true", help="replace an existing output folder")
    replay.add_argument("--lcm_url", help="the LCM URL (default: the recorded scenario's)")
    replay.add_argument("--realtime_rate", type=float, help="the pace (default 1)")
    replay.add_argument("--cpu", type=int, help="run on this core alone (os.sched_setaffinity)")
    replay.add_argument("--rt-priority", dest="rt_priority", type=int,
                        help="pace the statuses at this SCHED_FIFO priority (1-99)")
    replay.set_defaults(func=cmd_replay)
    from dualarm_drake.app.bench_flags import add_arguments as add_bench_args

    bench = sub.add_parser("bench", help="benchmarks of this machine, writes bench.json")
    add_bench_args(bench)
    bench.set_defaults(func=cmd_bench)
    return parser


def run_script(default_file: Path, argv: list[str] | None = None) -> int:
    """``dualarm run`` with ``--scenario_file`` defaulting to ``default_file`` (the thin
    scripts in scripts/ share this one code path with the CLI)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if "--scenario_file" not in args:
        args = ["--scenario_file", str(default_file)] + args
    return main(["run"] + args)


def error_message(err: BaseException) -> str:
    """One readable line for the user: an OSError as ``<path>: <problem>``, plus the notes
    added on the way up (where a partial result was kept).

    Messages echo the user's input (a key, a value, a path), so the line is bounded: over
    500 characters its middle is cut to " … " (the start names the file and field, the end
    holds the hint and the notes), and characters a terminal would act on (escapes, control
    characters, undecodable bytes) are shown as Python escapes."""
    limit, tail = 500, 120
    if isinstance(err, OSError) and err.strerror is not None:
        where = err.filename if err.filename is not None else ""
        if err.filename2 is not None:
            where = f"{where} -> {err.filename2}"
        text = f"{where}: {err.strerror}" if where else err.strerror
    else:
        text = str(err) or type(err).__name__
    notes = getattr(err, "__notes__", None) or []
    line = " ".join("; ".join([str(t) for t in (text, *notes)]).split())
    if len(line) > 4 * limit:  # only its two ends can be shown: escape no more than those
        line = line[: 2 * limit] + line[-2 * limit:]
    line = "".join(c if c.isprintable() else repr(c)[1:-1] for c in line)
    if len(line) > limit:
        line = f"{line[: limit - tail - 3]} … {line[-tail:]}"
    return line


class _SurvivesClosedReader:
    """A standard stream whose reader went away (``dualarm run ... | head -1``) or whose file
    cannot take more (``> /dev/full``), without turning the command into a failure or a
    silent success: the first write that fails points the descriptor at ``/dev/null`` (a full
    disk is said once on stderr) and the work goes on, so the result is written and the exit
    code says how the work went."""

    def __init__(self, stream, name: str) -> None:
        self._stream = stream
        self._name = name

    def _drop(self, err: OSError) -> None:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, self._stream.fileno())
        finally:
            os.close(null)
        if not isinstance(err, BrokenPipeError) and self._name == "stdout":
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.write(f"dualarm: standard output: {err.strerror}; the rest of "
                                 "what it would print is dropped\n")

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError as err:
            self._drop(err)
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as err:
            self._drop(err)
            with contextlib.suppress(OSError, ValueError):
                self._stream.flush()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


@contextlib.contextmanager
def _guarded_streams():
    """``sys.stdout`` and ``sys.stderr`` as ``_SurvivesClosedReader`` for the block."""
    saved = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = (_SurvivesClosedReader(s, name) if hasattr(s, "fileno") else s
                              for s, name in zip(saved, ("stdout", "stderr"), strict=True))
    try:
        yield
    finally:
        for s in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                s.flush()
        sys.stdout, sys.stderr = saved


def main(argv: list[str] | None = None) -> int:
    """Entry point; the exit codes are ``exitcodes``' rule (README, "Exit codes"): 0 done and
    complete; 2 bad input or an OS error (one line, ``--debug`` for the traceback); 3 a run
    stopped early or failed (its partial result written, marked ``complete: false``); 130 /
    143 interrupted by SIGINT / SIGTERM (partial results kept and marked)."""
    sanitize_std_fds()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    # Outside a command's own handling a signal stops the command at once (Interrupted);
    # ``run`` turns the first one into a stop request instead (cmd_run). The handlers are in
    # place before the parser is built, so no Ctrl-C meets Python's default handler.
    guard = StopOnSignal("raise")
    try:
        with _guarded_streams(), guard:
            args = build_parser().parse_args(argv)
            code = _dispatch(args)
            if guard.signum is not None:  # raised where it was lost: the exit code still says
                raise Interrupted(guard.signum)
            return code
    except BaseException as err:
        # A signal can surface as another exception: pydrake's module initialisation turns
        # an exception raised inside it into "ImportError: initialization failed".
        signum = (err.signum if isinstance(err, Interrupted) else 2
                  if isinstance(err, KeyboardInterrupt) else guard.signum)
        if signum is None or debug:
            raise
        notes = getattr(err, "__notes__", [])
        text = "; ".join([f"interrupted by {exitcodes.signal_name(signum)}", *notes])
        print(f"dualarm: {text}", file=sys.stderr)
        return exitcodes.for_signal(signum)


def _dispatch(args: argparse.Namespace) -> int:
    from dualarm_drake.scenario.schema import ScenarioError
    from dualarm_drake.simulation.simulate import IncompleteRunError

    try:
        return args.func(args)
    except (ScenarioError, OSError) as err:
        if args.debug:
            raise
        print(f"dualarm: error: {error_message(err)}", file=sys.stderr)
        return exitcodes.BAD_INPUT
    except IncompleteRunError as err:
        if args.debug:
            raise
        print(f"dualarm: error: {error_message(err)}", file=sys.stderr)
        return exitcodes.INCOMPLETE


if __name__ == "__main__":
    sys.exit(main())
