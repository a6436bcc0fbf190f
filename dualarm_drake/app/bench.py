"""Benchmarks (``dualarm bench``, ``make bench``): simulation speed, controller cost, memory,
and the sweep runner, all measured in one run on this machine. Writes ``bench.json``.

Timing on a shared 2-core machine is noisy: every figure is the median of several
repetitions (min/median/max are printed), and the targets are ratios measured in one run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from dualarm_drake.app import bench_lcm
from dualarm_drake.app.bench_flags import add_arguments
from dualarm_drake.app.bench_lcm import stats
from dualarm_drake.app.run import run_to_folder
from dualarm_drake.app.runner import (
    Job,
    _run_many,
    forkserver_context,
    open_client,
    run_many,
)
from dualarm_drake.base import results
from dualarm_drake.base.resources import diagrams_dir
from dualarm_drake.base.systems import TickSystem
from dualarm_drake.control import kernels
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.robot.layouts import N_ARM
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.scenario.schema import ScenarioError, StationConfig
from dualarm_drake.simulation.simulate import simulate
from dualarm_drake.station.station import add_station
from dualarm_drake.station.wrist import WRENCH_SIZE, pick_wrenches, reaction_forces_value


def tree_diagrams() -> Path:
    """The scenario files of the tree this module runs from: a source checkout's
    ``diagrams/`` beside the package (a git worktree's own, not those of the checkout its
    environment was installed from), else the installed package's."""
    here = Path(__file__).resolve().parents[2] / "diagrams"
    return here if (here / "circle_transport.yaml").is_file() else diagrams_dir()


CIRCLE = tree_diagrams() / "circle_transport.yaml"
FRICTION = tree_diagrams() / "friction_grasp.yaml"
TARGETS = {"ratio_over_floor": 0.1, "controller_us_per_tick": 30.0,
           "friction_over_weld": 2.0, "sweep_speedup": 1.65, "answer_p99_ms": 0.3}
"""Acceptance targets: the circle's ratio to the (two-constraint) plant alone at most 0.1
above the floor's (``floor_s``, the same repeat), the fused controller's update per tick,
the friction circle against the weld circle, the sweep's speedup no worse than 1.65
(docs/performance.md), and the LCM controller's answer time's 99th percentile against the
replay (``bench_lcm``)."""

PIECES = (
    ("model", "dualarm_drake.control.model", "ModelEvaluator", "_calc_model"),
    ("sensing", "dualarm_drake.control.sensing", "WristSensing", "_calc"),
    ("trajectory", "dualarm_drake.control.trajectory", "ObjectTrajectory",
     "_calc_ee_targets"),
    ("impedance_refs", "dualarm_drake.control.impedance", "ObjectImpedance", "_calc_refs"),
    ("impedance_update", "dualarm_drake.control.impedance", "ObjectImpedance", "_update"),
    ("law", "dualarm_drake.laws.sliding_mode", "SlidingModeController", "_update"),
    ("guards", "dualarm_drake.simulation.guards", "GuardMonitor", "__call__"),
)
"""The per-tick Python entry points profiled by ``pieces``: (name, module, class, method)."""


CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}
"""``--clock``'s clocks: wall seconds, or the simulating thread's CPU seconds."""
_clock = CLOCKS["wall"]


def set_clock(name: str) -> None:
    """Time the simulation figures by ``CLOCKS[name]`` from now on."""
    global _clock
    _clock = CLOCKS[name]


def run_seconds(logs) -> float:
    """A simulated run's seconds on the clock in use (``simulate``'s ``Logs``)."""
    return logs.wall_time_s if _clock is CLOCKS["wall"] else logs.cpu_time_s


def plant_only_s(duration: float) -> float:
    """The paper's station (arms, cube, welds, sensors) with zero torque, 1 ms step: the
    reference every ratio is taken against."""
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource


    builder = DiagramBuilder()
    station = add_station(builder, StationConfig())
    zero = builder.AddSystem(ConstantVectorSource(
        np.zeros(station.plant.get_actuation_input_port().size())))
    builder.Connect(zero.get_output_port(), station.plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = _clock()
    simulator.AdvanceTo(duration)
    return _clock() - start


class OneCallback(TickSystem):
    """A periodic update that reads the plant state (and the wrist reactions) and writes a
    zero torque: the least per-tick Python a controller of the station needs (``floor_s``).

    .. pydrake_system::

        name: OneCallback
        input_ports:
        - state
        - reaction_forces
        output_ports:
        - torque
    """

    def __init__(self, num_states: int, num_joints: int, joints: tuple[int, int],
                 wrist: bool, period: float) -> None:
        super().__init__()
        import numpy as np

        self.state = self.DeclareVectorInputPort("state", num_states)
        self.forces = self.DeclareAbstractInputPort(
            "reaction_forces", reaction_forces_value(num_joints))
        self._tau = self.DeclareDiscreteState(np.zeros(2 * N_ARM))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.torque = self.DeclareStateOutputPort("torque", self._tau)
        self._joints, self._wrist = joints, wrist
        self._x_of, self._forces_of = self.state.Eval, self.forces.EvalAbstract
        self._reading = np.zeros(WRENCH_SIZE)

    def _update(self, context, state) -> None:
        self._x_of(context)
        if self._wrist:
            pick_wrenches(self._forces_of(context).get_value(), *self._joints, self._reading)
        state.get_mutable_value(self._tau)[:] = 0.0


def floor_s(duration: float, wrist: bool = True) -> float:
    """Wall seconds of the plant of ``plant_only_s`` driven by ``OneCallback`` at the plant
    step (AdvanceTo only): the floor of any controller that crosses into Python each tick
    (``wrist``: one that also reads both wrist reactions, as the fused tick does)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from dualarm_drake.robot.iiwa import ARMS

    config = StationConfig()
    builder = DiagramBuilder()
    station = add_station(builder, config)
    plant = station.plant
    joints = tuple(station.sensor_joint_index[a] for a in ARMS)
    ctrl = builder.AddSystem(OneCallback(
        plant.num_multibody_states(), plant.num_joints(), joints, wrist,
        config.plant_config.time_step))
    builder.Connect(plant.get_state_output_port(), ctrl.state)
    builder.Connect(plant.get_reaction_forces_output_port(), ctrl.forces)
    builder.Connect(ctrl.torque, plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    start = _clock()
    simulator.AdvanceTo(duration)
    return _clock() - start


def msmic_circle(duration: float, controller_path: str = "auto") -> float:
    """Wall seconds of the msmic_tanh circle (AdvanceTo only), logging and guards on; by
    default as ``dualarm run`` runs it (``controller_path``: ``simulate``'s)."""

    scenario = load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {duration}}}")
    return run_seconds(simulate(scenario, controller_path=controller_path))


CONTROLLER_PIECES = ("model", "sensing", "trajectory", "impedance_refs", "impedance_update",
                     "law")
"""The controller blocks' per-tick callbacks on the block path (their sum is
``blocks_controller_us_per_tick``)."""
FUSED_PIECES = (
    ("controller", "dualarm_drake.control.fused", "FusedController", "_update"),
    ("wrist", "dualarm_drake.control.fused", "FusedController", "_pick_wrenches"),
    ("finish", "dualarm_drake.control.fused", None, "tick_finish"),
)
"""The per-tick pieces of the fused path (``dualarm run``'s): the fused controller's update
(its one Python entry a tick), the wrist readout in it (the plant's reaction forces, the
two sensor joints picked), and its last compiled pass (``finish``: the admittance step, the
log's row and the guards), bound when the controller is built (a class of None: a module's
function). ``controller_us_per_tick`` is the update, ``finish`` included, the wrist readout
apart."""


def friction_circle_s(duration: float) -> float:
    """Wall time of the msmic_tanh circle on the friction grasp (diagrams/friction_grasp.yaml:
    hydroelastic pads, contact sensing and slip logs), logging and guards on."""
    return grasp_runs(FRICTION, duration, replay=False)[0]


def grasp_runs(file: Path, duration: float, replay: bool = True) -> tuple[float, float]:
    """The msmic_tanh circle of scenario file ``file`` (seconds on the clock in use, as
    ``dualarm run`` runs it), and with ``replay`` its station's plant alone driven by the
    torques that run logged (``replayed_plant_s``; else 0): the loop, and its physics on its
    own trajectory."""
    scenario = load_scenario(file, "msmic_tanh", f"{{duration: {duration}}}")
    logs = simulate(scenario)
    if not logs.complete:
        raise RuntimeError(f"{file.stem} circle stopped: {logs.stop_reason}")
    return run_seconds(logs), replayed_plant_s(scenario, logs, file.stem) if replay else 0.0


def replayed_plant_s(scenario, logs, label: str = "scenario") -> float:
    """Seconds (on the clock in use) of ``scenario``'s station alone, from the same start,
    driven by the torques ``logs`` recorded (Drake's zero-order-hold TrajectorySource: no
    Python a step). It ends where the closed loop did, bit for bit, or this raises: the
    physics of that run without its controller, loggers or sensing."""
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from dualarm_drake.scenario.stochastic import resolve
    from dualarm_drake.simulation.diagram import prepare_context, scenario_station

    scenario = resolve(scenario)
    station = scenario_station(scenario)
    t, tau = logs["t"], logs["tau"]
    # The torque logged at t_k is the one the plant applies over [t_k, t_k+1).
    hold = PiecewisePolynomial.ZeroOrderHold(np.r_[t, t[-1] + scenario.control_period],
                                             np.c_[tau.T, tau[-1]])
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    source = builder.AddSystem(TrajectorySource(hold))
    builder.Connect(source.get_output_port(), st.GetInputPort("actuation"))
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    prepare_context(station, scenario, context)
    simulator.Initialize()
    start = _clock()
    simulator.AdvanceTo(float(t[-1]))
    seconds = _clock() - start
    x = st.GetOutputPort("state").Eval(st.GetMyContextFromRoot(context))
    if not np.array_equal(x[station.q_index], logs["q"][-1]):
        raise RuntimeError(f"{label}: the replayed torques did not end where the run did")
    return seconds


def friction_only(args: argparse.Namespace) -> int:
    """``--friction-only``: the friction circle and the weld circle, alternated, one run."""
    results.check_own_file(args.output, is_bench_output)  # before minutes of measuring
    if args.quick:
        args.repeats, args.duration = 1, 1.0
    weld, friction, weld_plant, friction_plant = [], [], [], []
    for k in range(args.repeats):
        print(f"[{k + 1}/{args.repeats}] weld and friction circles, {args.duration:g} s, and "
              "each grasp's plant alone on its run's torques", file=sys.stderr, flush=True)
        for runs, plants, file in ((weld, weld_plant, CIRCLE),
                                   (friction, friction_plant, FRICTION)):
            seconds, plant_s = grasp_runs(file, args.duration)
            runs.append(seconds)
            plants.append(plant_s)
    ratio = lambda a, b: stats([x / y for x, y in zip(a, b, strict=True)])  # noqa: E731
    result = {"clock": args.clock, "msmic_circle_s": stats(weld),
              "friction_circle_s": stats(friction),
              "friction_over_weld": ratio(friction, weld),
              "weld_plant_s": stats(weld_plant), "friction_plant_s": stats(friction_plant),
              "friction_plant_over_weld_plant": ratio(friction_plant, weld_plant),
              "simulated_s": args.duration}
    write_result(args.output, result)
    for key in ("msmic_circle_s", "friction_circle_s", "friction_over_weld", "weld_plant_s",
                "friction_plant_s", "friction_plant_over_weld_plant"):
        v = result[key]
        print(f"{key:20s} {v['min']:8.3f} {v['median']:8.3f} {v['max']:8.3f}")
    print(f"wrote {args.output}")
    return 0


def pieces(duration: float, controller_path: str = "blocks") -> dict[str, float]:
    """Exclusive in-simulation microseconds per tick of each per-tick piece (``PIECES`` on
    the block path, ``FUSED_PIECES`` on the fused one) of the msmic_tanh circle, and
    ``wall``: the whole run's microseconds per tick.

    Each piece is timed by wrapping its method; time spent in a nested piece (the law's
    update evaluates the references, which evaluate the model) counts for the nested one.
    What no piece covers (the plant step, Drake's framework, the port callbacks that slice
    a bundle, the loggers) is ``wall`` less their sum.
    """
    import importlib


    spent: dict[str, float] = {}
    stack: list[float] = []
    patched = []

    def wrap(name, fn):
        def timed(*args, **kwargs):
            t0 = _clock()
            stack.append(0.0)
            try:
                return fn(*args, **kwargs)
            finally:
                child = stack.pop()
                dt = _clock() - t0
                spent[name] = spent.get(name, 0.0) + dt - child
                if stack:
                    stack[-1] += dt

        return timed

    table = PIECES if controller_path == "blocks" else FUSED_PIECES
    for name, module, cls_name, attr in table:
        cls = importlib.import_module(module)
        cls = cls if cls_name is None else getattr(cls, cls_name)
        patched.append((cls, attr, getattr(cls, attr)))
        setattr(cls, attr, wrap(name, getattr(cls, attr)))
    try:
        scenario = load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {duration}}}")
        logs = simulate(scenario, controller_path=controller_path)
    finally:
        for cls, attr, original in patched:
            setattr(cls, attr, original)
    if logs.controller_path != controller_path:
        raise RuntimeError(f"pieces: the circle ran {logs.controller_path}")
    ticks = duration / scenario.control_period
    out = {name: spent.get(name, 0.0) / ticks * 1e6 for name, *_ in table}
    out["wall"] = run_seconds(logs) / ticks * 1e6
    return out


PAIRED = {
    "plant_only_s": (plant_only_s, {}),
    "msmic_circle_s": (msmic_circle, {}),
    "blocks_circle_s": (msmic_circle, {"controller_path": "blocks"}),
    "floor_wrist_s": (floor_s, {"wrist": True}),
}
"""The figures measured in turn, once per repeat, so each ratio is of one repeat's set: the
plant alone, the circle as ``dualarm run`` runs it (fused) and on the block path, and the
floor of one Python callback a tick that reads the state and both wrist reactions."""


def compile_times() -> dict[str, float]:
    """Seconds to get every kernel ready in a fresh process (``kernels.warm_up``): with an
    empty numba cache (first run on a machine: compiling) and with that cache filled (every
    later process: loading), plus the import of numba and the kernels module."""
    code = ("import time; t = time.perf_counter(); from dualarm_drake.control import kernels; "
            "i = time.perf_counter() - t; w = kernels.warm_up(); print(i, w)")
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("first_run", "cached"):
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 check=True, env=env)
            imp, warm = map(float, res.stdout.split())
            out[f"{label}_s"] = warm
            out[f"{label}_import_s"] = imp
    return out


def peak_rss_of_one_run(duration: float) -> float:
    """Peak RSS [MB] of a fresh process that runs the msmic_tanh circle once."""
    code = (
        "import resource; from dualarm_drake.model.feasibility import load_scenario;"
        "from dualarm_drake.simulation.simulate import simulate;"
        f"simulate(load_scenario(r'{CIRCLE}', 'msmic_tanh', '{{duration: {duration}}}'));"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _sweep_jobs(n: int, duration: float, figures: bool = False) -> list:

    text = dump_scenario(load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {duration}}}"))
    return [Job(f"run{k:03d}", text, {"k": k}, figures=figures) for k in range(n)]


def sweep_sequential(n: int, duration: float, figures: bool = False) -> float:
    """Wall time of ``n`` circle runs one after another in this process (no Dask)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        for job in _sweep_jobs(n, duration, figures):
            _run_one(job.scenario_text, str(Path(tmp) / job.name), figures)
        return time.perf_counter() - start


def sweep_parallel(n: int, duration: float, workers: int, figures: bool = False) -> float:
    """Wall time of ``n`` circle runs through ``run_many`` with ``workers`` at once, the run
    processes' start included (what ``dualarm sweep`` costs)."""

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        rows = run_many(_sweep_jobs(n, duration, figures), Path(tmp) / "out", workers=workers,
                        progress=False)
        wall = time.perf_counter() - start
    failed = [r["name"] for r in rows if r["status"] != "complete"]
    if failed:
        raise RuntimeError(f"sweep runs failed: {failed}")
    return wall


def _run_one(scenario_text: str, folder: str, figures: bool) -> None:
    """One sweep job by ``run_to_folder`` (in this process or a pool's process)."""

    run_to_folder(load_scenario(None, None, scenario_text), folder, progress=False,
                  figures=figures, force=True)


ZYGOTE_COMMIT = "68a6a2e"
"""The last commit whose runner forked every local run from a zygote of the command, over a
Unix socket, with Dask's LocalCluster in front (``runner_ab`` times it against this one)."""

_AB_CODE = """
import json, sys, tempfile, time
from pathlib import Path
from dualarm_drake.base.process import keep_single_threaded
keep_single_threaded()  # as the dualarm script does
import dualarm_drake
from dualarm_drake.app.runner import Job, run_many
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.loading import dump_scenario
n, duration, circle = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
text = dump_scenario(load_scenario(circle, "msmic_tanh", "{duration: %s}" % duration))
jobs = [Job(f"run{k:03d}", text, {"k": k}, figures=True) for k in range(n)]
with tempfile.TemporaryDirectory() as tmp:
    start = time.perf_counter()
    rows = run_many(jobs, Path(tmp) / "out", workers=2, progress=False)
    wall = time.perf_counter() - start
print(json.dumps({"wall_s": wall, "package": dualarm_drake.__file__,
                  "statuses": sorted({r["status"] for r in rows})}))
"""
"""What ``runner_ab`` times in a fresh process, as ``dualarm sweep`` runs them: the jobs made
(Drake imported), then ``run_many`` on 2 workers, its start included."""


def _tree_at(commit: str) -> Path | None:
    """A folder holding the package at ``commit`` (``git archive`` of this checkout), kept in
    the temporary folder for the next bench (numba caches its kernels beside their source);
    None without git or the commit."""
    import io
    import tarfile

    dest = Path(tempfile.gettempdir()) / f"dualarm-bench-{commit}"
    if (dest / "dualarm_drake").is_dir():
        return dest
    root = Path(__file__).resolve().parents[2]
    try:
        archive = subprocess.run(["git", "-C", str(root), "archive", commit, "dualarm_drake",
                                  "diagrams"], capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    tmp = Path(tempfile.mkdtemp(prefix=f"dualarm-bench-{commit}-"))
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(tmp, filter="data")
    try:
        tmp.rename(dest)
    except OSError:  # another bench extracted it meanwhile
        shutil.rmtree(tmp)
    return dest


def _timed_sweep(tree: Path, n: int, duration: float) -> float:
    """``_AB_CODE``'s wall time with the package of ``tree``, on the circle of that tree's own
    scenario file (an older package cannot read a newer file's form)."""
    circle = tree / "diagrams" / CIRCLE.name
    circle = circle if circle.exists() else CIRCLE
    done = subprocess.run([sys.executable, "-c", _AB_CODE, str(n), str(duration), str(circle)],
                          capture_output=True, text=True, cwd=tree,
                          env={**os.environ, "PYTHONPATH": str(tree)})
    if done.returncode != 0:
        raise RuntimeError(f"sweep with the package of {tree} failed: {done.stderr[-2000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if not out["package"].startswith(str(tree)) or out["statuses"] != ["complete"]:
        raise RuntimeError(f"sweep with the package of {tree}: {out}")
    return out["wall_s"]


def runner_ab(counts: tuple[int, ...], duration: float, pairs: int,
              say: Callable[[str], None]) -> dict:
    """This runner (a forkserver pool) against the zygote runner of ``ZYGOTE_COMMIT``:
    ``n`` circle runs of ``duration`` with figures on 2 workers, for each ``n`` of
    ``counts``, in fresh processes taken in turn (zygote, pool, zygote, pool, ...: on a
    shared machine only paired ratios mean anything). Empty without the older package."""
    old, here = _tree_at(ZYGOTE_COMMIT), Path(__file__).resolve().parents[2]
    if old is None:
        say(f"      no git checkout with {ZYGOTE_COMMIT}: the zygote runner is not timed")
        return {}
    for tree in (old, here):  # untimed: a first run in a tree may compile the kernels
        _timed_sweep(tree, 1, 0.01)
    out: dict = {"zygote_commit": ZYGOTE_COMMIT}
    for n in counts:
        zygote, pool = [], []
        for k in range(pairs):
            zygote.append(_timed_sweep(old, n, duration))
            pool.append(_timed_sweep(here, n, duration))
            say(f"      [{k + 1}/{pairs}] {n} runs of {duration:g} s: zygote {zygote[-1]:.1f} s,"
                f" pool {pool[-1]:.1f} s")
        out[f"zygote_{n}_runs_s"] = stats(zygote)
        out[f"pool_{n}_runs_s"] = stats(pool)
        out[f"pool_over_zygote_{n}_runs"] = stats([p / z for p, z in zip(pool, zygote,
                                                                       strict=True)])
    return out


def parallel_ceiling(duration: float, repeats: int) -> dict:
    """What two cores give: one figure run (the sweep's job) in a warm process, against two
    such runs at once in two. ``ceiling`` = 2 t_one / t_two is the best 2-worker sweep
    speedup this machine allows for these runs."""
    from concurrent.futures import ProcessPoolExecutor

    text = _sweep_jobs(1, duration, True)[0].scenario_text
    one, two = [], []
    # The runner's forkserver: its processes start warm (app.preload).
    with tempfile.TemporaryDirectory() as tmp, ProcessPoolExecutor(
            2, mp_context=forkserver_context()) as pool:
        list(pool.map(time.sleep, [0.5, 0.5]))  # both processes started

        def at_once(n: int) -> float:
            start = time.perf_counter()
            list(pool.map(_run_one, [text] * n, [str(Path(tmp) / f"r{k}") for k in range(n)],
                          [True] * n))
            return time.perf_counter() - start

        for _ in range(repeats):
            one.append(at_once(1))
            two.append(at_once(2))
    return {"one_run_s": stats(one), "two_at_once_s": stats(two),
            "ceiling": stats([2 * a / b for a, b in zip(one, two, strict=True)])}


def dask_costs(n: int, duration: float, memory_runs: int) -> dict:
    """On one warm Dask worker process (a cluster's, as with ``--scheduler``): the Dask
    overhead per run, worker RSS over ``memory_runs`` runs with a fresh process per run (the
    runner) and without (runs in the worker: leaks), and what restarting a worker costs (the
    alternative mitigation). ``fork_ipc_per_run_s``: a run's task time less its time in its
    own process (the hand-over to the worker's forkserver pool)."""

    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp, open_client(None, 1) as client:
        def batch(tag: str, jobs: list, isolate: bool) -> tuple[float, list[dict]]:
            results: list[dict] = []
            start = time.perf_counter()
            _run_many(jobs, Path(tmp) / tag, scheduler=None, workers=None, force=True,
                      progress=False, isolate=isolate, on_result=results.append,
                      client=client)
            return time.perf_counter() - start, results

        batch("warm", _sweep_jobs(1, duration), True)  # start the worker's forkserver
        wall, results = batch("fork", _sweep_jobs(n, duration), True)
        out["dask_n_runs"] = n
        out["dask_warm_1worker_s"] = wall
        out["fork_ipc_per_run_s"] = stats([r["task_wall_s"] - r["run_wall_s"]
                                           for r in results])
        for tag, isolate in (("fork", True), ("inline", False)):
            _, results = batch(f"mem_{tag}", _sweep_jobs(memory_runs, duration), isolate)
            rss = [r["worker_rss_mb"] for r in results]
            out[f"worker_rss_mb_{tag}"] = {"first": rss[0], "last": rss[-1],
                                           "max": max(rss), "runs": len(rss),
                                           "growth_per_run_mb": (rss[-1] - rss[0])
                                           / (len(rss) - 1)}
        # The alternative: a worker restarted (Dask's Nanny) every N runs, here measured as
        # the wall time of a restart plus its first run minus a warm run in the worker.
        warm, _ = batch("warm_inline", _sweep_jobs(1, duration), False)
        start = time.perf_counter()
        status = client.restart_workers(list(client.scheduler_info()["workers"]),
                                        timeout=120, raise_for_error=False)
        out["worker_restart_status"] = sorted(set(status.values()))
        if out["worker_restart_status"] == ["OK"]:
            batch("cold_inline", _sweep_jobs(1, duration), False)
            out["worker_restart_s"] = time.perf_counter() - start - warm
        else:  # a worker that has imported Drake may not close in time: Nanny kills it
            out["worker_restart_s"] = None
    return out


BENCH_MARKER = {"kind": "bench"}
"""``bench.json``'s ``results.MARKER_KEY`` entry: how ``dualarm bench`` recognises its own
output, the only file of that name it replaces."""


def is_bench_output(head: bytes) -> bool:
    """Whether a file starting with ``head`` is a ``bench.json`` this tool wrote."""
    try:
        data = json.loads(head)
    except ValueError:  # not JSON, or longer than what was read: not a bench.json
        return False
    return isinstance(data, dict) and data.get(results.MARKER_KEY) == BENCH_MARKER


def write_result(path: Path, result: dict) -> None:
    """Write ``result`` (with the marker) to ``path``, atomically, over nothing the tool did
    not write (``results.replace_own_file``)."""
    result = {results.MARKER_KEY: BENCH_MARKER, **result}
    results.replace_own_file(path, json.dumps(result, indent=2) + "\n", is_bench_output)


LOOP_FIGURES = (*PAIRED, "ratio", "floor_wrist_s_over_plant", "ratio_over_floor",
                "blocks_circle_s_over_plant", "fused_over_blocks", "friction_circle_s",
                "friction_over_weld", "friction_plant_over_weld_plant",
                "weld_loop_over_its_plant_us_per_tick", "friction_loop_over_its_plant_us_per_tick",
                "controller_us_per_tick", "blocks_controller_us_per_tick",
                "closed_loop_overhead_us_per_tick")
"""The closed loop's figures as ``dualarm bench`` prints them (``--loop-only``'s)."""


def print_loop(result: dict, more: tuple[str, ...] = ()) -> None:
    """Print ``LOOP_FIGURES`` and ``more`` of ``result`` (min, median, max, target) and the
    per-piece profile."""
    print(f"clock: {result['clock']}")
    print(f"{'quantity':34s} {'min':>10s} {'median':>10s} {'max':>10s}  target")
    for key in (*LOOP_FIGURES, *more):
        v = result[key]
        target = TARGETS.get(key, "")
        print(f"{key:34s} {v['min']:10.3f} {v['median']:10.3f} {v['max']:10.3f}  {target}")
    print("per tick in simulation [us] (medians), fused:", ", ".join(
        f"{k} {v:.1f}" for k, v in result["pieces_us_per_tick"].items()))
    print("per tick in simulation [us] (medians), blocks:", ", ".join(
        f"{k} {v:.1f}" for k, v in result["blocks_pieces_us_per_tick"].items()))


def main(argv: list[str] | None = None) -> int:
    """Run every benchmark and write ``--output`` (bench.json); ``argv`` as for
    ``dualarm bench``."""
    parser = argparse.ArgumentParser(prog="dualarm bench", description=__doc__.splitlines()[0])
    return run(add_arguments(parser).parse_args(argv))


def lcm_and_drake_ends(args: argparse.Namespace, say: Callable[[str], None]) -> dict:
    """``bench_lcm``'s entries: ``lcm`` (the answer time against the replay, the pinned
    pair) and ``drake_ends`` (both ends of the Drake range)."""
    quick = args.quick
    say("the LCM controller's answer time against dualarm replay (1 kHz), a core each")
    lcm = bench_lcm.lcm_bench(CIRCLE, 0.5 if quick else args.lcm_duration,
                              1 if quick else args.repeats, say)
    say("both ends of the Drake range: the circle ratio and the controller, in turn")
    ends = bench_lcm.drake_ends(CIRCLE, 1.0 if quick else args.duration,
                                1 if quick else args.repeats, say)
    return {"lcm": lcm, "drake_ends": ends}


def print_lcm_and_drake_ends(result: dict) -> None:
    """``lcm_and_drake_ends``' headline lines."""
    lcm, ends = result["lcm"], result["drake_ends"]
    if "skipped" in lcm:
        print(f"LCM: not measured ({lcm['skipped']})")
    else:
        p99, med, mx = (lcm[f"answer_{k}_ms"]["median"] for k in ("p99", "median", "max"))
        print(f"LCM answer time against the replay (medians of runs): median {med:.3f}, "
              f"p99 {p99:.3f} (target {TARGETS['answer_p99_ms']}), max {mx:.3f} ms")
        if "replay_fifo" in lcm:
            a = lcm["replay_fifo"]["control"]["answer_time"]
            print(f"  the controller at SCHED_FIFO: median {a['median_ms']:.3f}, p99 "
                  f"{a['p99_ms']:.3f}, max {a['max_ms']:.3f} ms")
        step = lcm["station_step_alone"]
        print(f"the station's step alone: median {step['median_ms']:.3f}, p99 "
              f"{step['p99_ms']:.3f} ms (the period: 1 ms)")
        for key, tag in (("pinned_pair", "normal priority"), ("pinned_pair_fifo", "FIFO")):
            if key not in lcm:
                continue
            pair = lcm[key]
            one = pair["runs"][0]
            if "failed" in one:
                print(f"pinned pair at rate 1, {tag}: failed ({one['failed'][:200]})")
                continue
            print(f"pinned pair at rate 1, {tag} (cores {pair['cores']}): "
                  f"{one['deadline_misses']} misses of {one['steps']} steps, pace "
                  f"{one['realtime_rate_achieved']:.3f}; fastest rate under "
                  f"{100 * pair['miss_limit']:g} % misses: {pair['fastest_rate_under_limit']}")
    for name in ("this", "newest"):
        if name in ends:
            e = ends[name]
            print(f"Drake {e['drake']} (Python {e['python']}): ratio "
                  f"{e['ratio']['median']:.3f} ({e['ratio']['min']:.3f}-"
                  f"{e['ratio']['max']:.3f}), controller "
                  f"{e['controller_us_per_tick']['median']:.1f} us a tick")
    if "newest_missing" in ends:
        print(ends["newest_missing"])
    elif "newest_over_this_circle" in ends:
        print(f"newest over this end, circle wall time: "
              f"{ends['newest_over_this_circle']['median']:.3f}")


def lcm_only(args: argparse.Namespace) -> int:
    """``--lcm-only``: the LCM controller's timings and both Drake ends, one run."""
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    result = {**lcm_and_drake_ends(args, say), "targets": TARGETS}
    write_result(args.output, result)
    print_lcm_and_drake_ends(result)
    print(f"wrote {args.output}")
    return 0


MAX_REPEATS = 100
"""The most ``--repeats`` (each repeat of the full suite takes minutes)."""
MAX_MEMORY_RUNS = 10_000
"""The most ``--memory-runs`` (a run takes about a second)."""


def check_args(args: argparse.Namespace) -> None:
    """Every flag bounded, and ``--output`` writable (its folder exists and takes a new
    file), before minutes of measuring: one line naming the flag otherwise (ScenarioError,
    exit 2)."""
    import math

    from dualarm_drake.scenario.checks import MAX_DURATION_S

    for flag, value, low, high in (("--repeats", args.repeats, 1, MAX_REPEATS),
                                   ("--memory-runs", args.memory_runs, 1, MAX_MEMORY_RUNS)):
        if not low <= value <= high:
            raise ScenarioError(f"{flag}: must be in {low}..{high}, got {value}")
    for flag, value in (("--duration", args.duration),
                        ("--sweep-duration", args.sweep_duration)):
        if not (math.isfinite(value) and 0 < value <= MAX_DURATION_S):
            raise ScenarioError(f"{flag}: must be in (0, {MAX_DURATION_S:g}] s, got {value:g}")
    out = Path(args.output)
    parent = out.parent if str(out.parent) else Path(".")
    if out.is_dir():
        raise ScenarioError(f"--output {out}: is a folder; give the file to write (bench.json)")
    if not parent.is_dir():
        what = "does not exist" if not parent.exists() else "is not a folder"
        raise ScenarioError(f"--output {out}: its folder {parent} {what} (create it first)")
    # A file made and removed there is the only test that holds for root, /proc and
    # read-only mounts alike (os.access says yes to root everywhere).
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".dualarm-bench-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ScenarioError(f"--output {out}: its folder {parent} is not writable "
                            f"({err.strerror})") from err


def run(args: argparse.Namespace) -> int:
    """``main`` on parsed arguments (``add_arguments``'s flags)."""
    check_args(args)  # before minutes of measuring
    results.check_own_file(args.output, is_bench_output)
    set_clock(args.clock)
    if args.friction_only:
        return friction_only(args)
    if args.lcm_only:
        return lcm_only(args)
    if args.quick:
        args.repeats, args.duration, args.sweep_duration, args.memory_runs = 1, 1.0, 0.3, 4
    r = args.repeats
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731

    kernels.warm_up()
    runs: dict[str, list[float]] = {key: [] for key in PAIRED}
    for k in range(r):
        say(f"[{k + 1}/{r}] the plant alone, the msmic_tanh circle (fused, blocks), the floor, "
            f"{args.duration:g} s")
        for key, (fn, kwargs) in PAIRED.items():
            runs[key].append(fn(args.duration, **kwargs))
        say("      " + ", ".join(f"{key} {v[-1]:.3f} s" for key, v in runs.items()))
    plant, circle = runs["plant_only_s"], runs["msmic_circle_s"]
    ratios = [c / p for c, p in zip(circle, plant, strict=True)]
    friction, replays = [], {"weld": [], "friction": [], "weld_loop": []}
    for k in range(r):
        say(f"[{k + 1}/{r}] msmic_tanh circle on the friction grasp; each grasp's plant alone "
            "on its run's torques")
        seconds, plant_s = grasp_runs(FRICTION, args.duration)
        friction.append(seconds)
        replays["friction"].append(plant_s)
        seconds, plant_s = grasp_runs(CIRCLE, args.duration)
        replays["weld_loop"].append(seconds)
        replays["weld"].append(plant_s)
    ticks = args.duration / 1e-3
    say("per-piece profile (fused and block paths) and plant alone, same durations")
    prof, prof_blocks, plant_prof = [], [], []
    for _ in range(r):
        plant_prof.append(plant_only_s(args.duration) / (args.duration / 1e-3) * 1e6)
        prof.append(pieces(args.duration, "fused"))
        prof_blocks.append(pieces(args.duration, "blocks"))
        say("      fused: " + ", ".join(f"{k} {v:.1f}" for k, v in prof[-1].items())
            + " us/tick; blocks: " + ", ".join(f"{k} {v:.1f}" for k, v in
                                             prof_blocks[-1].items()) + " us/tick")
    ctrl = [p["controller"] + p["finish"] for p in prof]  # the update, its last pass included
    ctrl_blocks = [sum(p[name] for name in CONTROLLER_PIECES) for p in prof_blocks]
    profile = {name: statistics.median(p[name] for p in prof) for name in prof[0]}
    profile["plant_alone"] = statistics.median(plant_prof)
    profile["unprofiled"] = profile["wall"] - sum(
        profile[name] for name, *_ in FUSED_PIECES) - profile["plant_alone"]
    profile_blocks = {name: statistics.median(p[name] for p in prof_blocks)
                      for name in prof_blocks[0]}
    loop = {
        **{key: stats(v) for key, v in runs.items()},
        "ratio": stats(ratios),
        "ratio_over_floor": stats([(c - f) / p for c, f, p in zip(
            circle, runs["floor_wrist_s"], plant, strict=True)]),
        **{f"{key}_over_plant": stats([a / p for a, p in zip(v, plant, strict=True)])
           for key, v in runs.items() if key != "plant_only_s"},
        "fused_over_blocks": stats([f / b for f, b in zip(
            circle, runs["blocks_circle_s"], strict=True)]),
        "friction_circle_s": stats(friction),
        "friction_over_weld": stats([f / c for f, c in zip(friction, circle, strict=True)]),
        "friction_plant_over_weld_plant": stats([f / w for f, w in zip(
            replays["friction"], replays["weld"], strict=True)]),
        "weld_loop_over_its_plant_us_per_tick": stats([(c - p) / ticks * 1e6 for c, p in zip(
            replays["weld_loop"], replays["weld"], strict=True)]),
        "friction_loop_over_its_plant_us_per_tick": stats([(c - p) / ticks * 1e6 for c, p in zip(
            friction, replays["friction"], strict=True)]),
        "controller_us_per_tick": stats(ctrl),
        "blocks_controller_us_per_tick": stats(ctrl_blocks),
        "controller_pieces": list(CONTROLLER_PIECES),
        "blocks_pieces_us_per_tick": profile_blocks,
        "closed_loop_overhead_us_per_tick": stats(
            [(c - p) / (args.duration / 1e-3) * 1e6 for c, p in zip(circle, plant, strict=True)]
        ),
        "pieces_us_per_tick": profile,
        "clock": args.clock,
        "simulated_s": args.duration,
        "targets": TARGETS,
    }
    if args.loop_only:
        write_result(args.output, loop)
        print_loop(loop)
        print(f"wrote {args.output}")
        return 0
    say("kernel compile time (empty numba cache) and load time (cached)")
    compile_s = compile_times()
    say(f"      {compile_s}")
    say("peak RSS of one run")
    rss_one = peak_rss_of_one_run(args.duration)
    seq, par = [], []
    for k in range(r):
        say(f"[{k + 1}/{r}] sweep: 8 runs with figures, in one process vs the runner, 2 workers")
        seq.append(sweep_sequential(8, args.sweep_duration, figures=True))
        par.append(sweep_parallel(8, args.sweep_duration, workers=2, figures=True))
        say(f"      one process {seq[-1]:.2f} s, runner {par[-1]:.2f} s")
    say(f"the runner against the zygote runner of {ZYGOTE_COMMIT}, in turn, fresh processes")
    ab = runner_ab((8,) if args.quick else (8, 40), args.sweep_duration, r, say)
    say("parallel ceiling: one run in a warm process against two at once")
    ceiling = parallel_ceiling(args.sweep_duration, r)
    say(f"dask: overhead per run, worker memory over {args.memory_runs} runs, restart cost")
    costs = dask_costs(8, args.sweep_duration, args.memory_runs)
    one = sweep_sequential(8, args.sweep_duration)  # beside the warm 1-worker figure
    costs["dask_overhead_per_run_s"] = (costs["dask_warm_1worker_s"] - one) / 8
    parent_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lcm_ends = lcm_and_drake_ends(args, say)
    result = {
        **loop,
        "compile_s": compile_s,
        "peak_rss_mb": rss_one,
        "sweep_sequential_s": stats(seq),
        "sweep_parallel_s": stats(par),
        "sweep_speedup": stats([s / p for s, p in zip(seq, par, strict=True)]),
        "runner_ab": ab,
        "parallel_ceiling": ceiling,
        "memory_runs": args.memory_runs,
        **costs,
        "bench_process_peak_rss_mb": parent_rss,
        **lcm_ends,
    }
    write_result(args.output, result)
    print_loop(result, ("sweep_sequential_s", "sweep_parallel_s", "sweep_speedup",
                        "fork_ipc_per_run_s"))
    c = ceiling["ceiling"]
    print(f"parallel ceiling (2 runs at once vs 1): {c['min']:.2f} / "
          f"{c['median']:.2f} / {c['max']:.2f}")
    for n in (8, 40):
        if f"pool_over_zygote_{n}_runs" in ab:
            z, p, q = (ab[f"{key}"]["median"] for key in (
                f"zygote_{n}_runs_s", f"pool_{n}_runs_s", f"pool_over_zygote_{n}_runs"))
            print(f"{n} runs with figures, 2 workers: zygote runner ({ab['zygote_commit']}) "
                  f"{z:.1f} s, this runner {p:.1f} s, ratio {q:.3f} (medians)")
    print(f"kernels: compile {compile_s['first_run_s']:.1f} s on a first run, "
          f"load {compile_s['cached_s']:.2f} s from the cache "
          f"(+ import {compile_s['cached_import_s']:.2f} s)")
    print(f"peak_rss_mb (one run, fresh process): {rss_one:.0f}")
    print(f"dask overhead per run (warm cluster worker vs in-process): "
          f"{costs['dask_overhead_per_run_s'] * 1e3:.0f} ms; worker restart "
          + ("not timed" if costs["worker_restart_s"] is None
             else f"{costs['worker_restart_s']:.1f} s")
          + f" ({', '.join(map(str, costs['worker_restart_status']))})")
    for tag in ("fork", "inline"):
        m = costs[f"worker_rss_mb_{tag}"]
        print(f"worker RSS, {m['runs']} runs, {tag:6s}: {m['first']:.0f} -> {m['last']:.0f} MB"
              f" ({m['growth_per_run_mb']:+.2f} MB per run)")
    print_lcm_and_drake_ends(result)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
