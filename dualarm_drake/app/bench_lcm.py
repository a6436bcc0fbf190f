"""The benchmarks of the controller on real arms and of the Drake range (``dualarm bench``'s
``lcm`` and ``drake_ends`` entries; docs/performance.md, docs/lcm.md).

- ``replay_answer_time``: the LCM controller's answer time (a status's arrival to its
  command's publish) against ``dualarm replay`` of a recorded station log at 1 kHz, each
  process on a core of its own: the controller's share without the station's step.
- ``pinned_pair``: ``dualarm station`` and ``dualarm control`` on a core each, paced at a
  rate; ``pair_rates`` finds the fastest rate at which the pair keeps under 1 % deadline
  misses.
- ``drake_ends``: the circle over the plant alone and the fused controller's microseconds a
  tick on this interpreter's Drake and on the newest one's (``.venv-newest``, ``make
  test-newest``), in fresh processes taken in turn.

Every LCM process runs inside a network namespace of its own (``unshare -n``, loopback only,
multicast routed on lo): nothing leaves the machine.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Callable
from pathlib import Path

TREE = Path(__file__).resolve().parents[2]
"""The tree this module runs from (a source checkout holds diagrams/ beside the package)."""
NEWEST_VENV = TREE / ".venv-newest"
"""The newest end's interpreter (``make test-newest`` creates it)."""
RT_PRIORITY = 50
"""The controller's SCHED_FIFO priority in the runs that use one (where allowed)."""
MISS_LIMIT = 0.01
"""The deadline misses a pace may cost (``pair_rates``): under 1 % of the steps."""
PAIR_RATES = (1.0, 0.7, 0.5, 0.35, 0.25, 0.18, 0.125, 0.09, 0.0625)
"""The paces ``pair_rates`` tries, fastest first, until one keeps under ``MISS_LIMIT``."""

Say = Callable[[str], None]


def stats(values: list[float]) -> dict:
    """min / median / max of repeated measurements (every figure of ``bench.json``)."""
    return {"min": min(values), "median": statistics.median(values), "max": max(values),
            "n": len(values)}

_NETNS = textwrap.dedent("""
    import json, subprocess, sys
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    subprocess.run(["ip", "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)
    commands = json.loads(sys.argv[1])
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for c in commands]
    outs = [p.communicate(timeout=1800) for p in procs]
    print(json.dumps([[p.returncode, o, e] for p, (o, e) in zip(procs, outs)]))
""")


def netns_problem() -> str | None:
    """Why the LCM benchmarks cannot make a private network here (None: they can)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "needs unshare and ip (util-linux, iproute2)"
    probe = subprocess.run(["unshare", "-n", sys.executable, "-c", _NETNS, "[]"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        return f"cannot make a network namespace: {probe.stderr.strip()[:200]}"
    return None


def in_private_network(commands: list[list[str]]) -> list[tuple[int, str, str]]:
    """Run ``commands`` at once in one fresh network namespace; (code, stdout, stderr) of
    each."""
    done = subprocess.run(["unshare", "-n", sys.executable, "-c", _NETNS,
                           json.dumps(commands)], capture_output=True, text=True, timeout=3600)
    if done.returncode != 0:
        raise RuntimeError(f"private network: {done.stderr.strip()[-2000:]}")
    return [tuple(r) for r in json.loads(done.stdout.strip().splitlines()[-1])]


def two_cores() -> tuple[int, int] | None:
    """Two cores this process may use (the station's or replay's, the controller's)."""
    cores = sorted(os.sched_getaffinity(0))
    return (cores[0], cores[1]) if len(cores) >= 2 else None


def _dualarm() -> str:
    return str(Path(sys.executable).with_name("dualarm"))


def _cpu(core: int | None) -> list[str]:
    return [] if core is None else ["--cpu", str(core)]


def record_station(folder: Path, circle: Path, duration: float) -> dict:
    """A station folder (scenario.yaml, log.npz) of a lock-step run of the msmic_tanh circle
    over ``memq://`` in this process: what ``dualarm replay`` sends. Returns the station's
    step time there (``AdvanceTo`` of one control period, unpaced: the step alone) and the
    controller's answer time (in process, no network)."""
    from dualarm_drake.base import results
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.scenario.loading import dump_scenario
    from dualarm_drake.simulation.lcm_loops import lock_step, memq_loops

    scenario = load_scenario(circle, "msmic_tanh", f"{{duration: {duration}}}")
    lcm, station, controller = memq_loops(scenario)
    lock_step(station, controller, lcm)
    folder.mkdir(parents=True, exist_ok=True)
    results.write_text_atomic(folder / "scenario.yaml", dump_scenario(scenario))
    results.save_logs(folder / "log.npz", station.logs())
    return {"station_step": station.summary()["step_time"],
            "station_publish": station.summary()["publish_time"],
            "answer_time": controller.summary()["answer_time"]}


def _priority(rt_priority: int | None) -> list[str]:
    return [] if rt_priority is None else ["--rt-priority", str(rt_priority)]


def fifo_allowed() -> bool:
    """Whether this process may take SCHED_FIFO (``dualarm control --rt-priority``)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
    except (PermissionError, AttributeError):
        return False
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def replay_answer_time(recorded: Path, circle: Path, duration: float,
                       cores: tuple[int, int] | None, rt_priority: int | None = None) -> dict:
    """``dualarm control`` against ``dualarm replay`` of ``recorded`` at 1 kHz (the replay on
    ``cores[0]``, the controller on ``cores[1]``, both at ``rt_priority`` if given): the
    controller's ``lcm`` metrics and the replay's summary."""
    with tempfile.TemporaryDirectory() as tmp:
        control = [_dualarm(), "control", "--scenario_file", str(circle), "--scenario_name",
                   "msmic_tanh", "--scenario_text", f"{{duration: {duration}}}",
                   "--output", f"{tmp}/control", "--no-figures",
                   *_cpu(cores and cores[1]), *_priority(rt_priority)]
        replay = [_dualarm(), "replay", str(recorded), "--output", f"{tmp}/replay",
                  *_cpu(cores and cores[0]), *_priority(rt_priority)]
        (c_code, _, c_err), (r_code, _, r_err) = in_private_network([control, replay])
        if c_code != 0 or r_code not in (0, 3):
            raise RuntimeError(f"replay bench: control exit {c_code}: {c_err[-800:]}; "
                               f"replay exit {r_code}: {r_err[-800:]}")
        metrics = json.loads(Path(f"{tmp}/control/metrics.json").read_text())
        return {"control": metrics["lcm"],
                "replay": json.loads(Path(f"{tmp}/replay/replay.json").read_text())}


def pinned_pair(rate: float, circle: Path, duration: float,
                cores: tuple[int, int] | None, rt_priority: int | None = None) -> dict:
    """``dualarm station`` (on ``cores[0]``, paced at ``rate``) and ``dualarm control`` (on
    ``cores[1]``), both at ``rt_priority`` if given: the station's misses, pace and step
    time, the controller's answer time."""
    common = ["--scenario_file", str(circle), "--scenario_name", "msmic_tanh",
              "--scenario_text", f"{{duration: {duration}}}"]
    with tempfile.TemporaryDirectory() as tmp:
        station = [_dualarm(), "station", *common, "--output", f"{tmp}/station",
                   "--realtime_rate", str(rate), *_cpu(cores and cores[0]),
                   *_priority(rt_priority)]
        control = [_dualarm(), "control", *common, "--output", f"{tmp}/control",
                   "--no-figures", *_cpu(cores and cores[1]), *_priority(rt_priority)]
        (s_code, _, s_err), (c_code, _, c_err) = in_private_network([station, control])
        if s_code not in (0, 3) or c_code != 0:  # 3: the cabinets held (counted below)
            raise RuntimeError(f"pair at rate {rate}: station exit {s_code}: {s_err[-800:]}; "
                               f"control exit {c_code}: {c_err[-800:]}")
        st = json.loads(Path(f"{tmp}/station/station.json").read_text())
        lcm = json.loads(Path(f"{tmp}/control/metrics.json").read_text())["lcm"]
    return {"rate": rate, "rt_priority": rt_priority, "steps": st["steps"],
            "deadline_misses": st["deadline_misses"],
            "miss_fraction": st["deadline_misses"] / max(st["steps"], 1),
            "realtime_rate_achieved": st["realtime_rate_achieved"],
            "held_steps": st["held_steps"], "holds": len(st["hold_events"]) // 2 + len(
                st["hold_events"]) % 2,
            "step_time": st["step_time"], "round_trip": st["round_trip"],
            "publish_time": st["publish_time"], "budget": st["budget"],
            "behind_schedule_steps": st["behind_schedule_steps"],
            "answer_time": lcm["answer_time"], "statuses_skipped": lcm["statuses_skipped"],
            "one_way_latency": lcm["one_way_latency"]}


def pair_rates(circle: Path, duration: float, cores: tuple[int, int] | None,
               say: Say, rt_priority: int | None = None) -> dict:
    """The pinned pair at rate 1, then at each slower ``PAIR_RATES`` until one keeps the
    misses under ``MISS_LIMIT``: every run, and that fastest rate (None if none did)."""
    runs, fastest = [], None
    for rate in PAIR_RATES:
        try:
            runs.append(pinned_pair(rate, circle, duration, cores, rt_priority))
        except RuntimeError as err:  # counted as not under the limit
            runs.append({"rate": rate, "failed": " ".join(str(err).split())[:600]})
            say(f"      rate {rate:g}: failed: {runs[-1]['failed']}")
            continue
        r = runs[-1]
        say(f"      rate {rate:g}: {r['deadline_misses']} misses of {r['steps']} steps, "
            f"pace {r['realtime_rate_achieved']:.3f}, round trip median "
            f"{r['round_trip']['median_ms'] or 0:.3f} ms, controller answer p99 "
            f"{r['answer_time']['p99_ms'] or 0:.3f} ms")
        if r["miss_fraction"] < MISS_LIMIT:
            fastest = rate
            break
    return {"cores": list(cores) if cores else None, "rt_priority": rt_priority,
            "simulated_s": duration, "miss_limit": MISS_LIMIT, "runs": runs,
            "fastest_rate_under_limit": fastest}


def lcm_bench(circle: Path, duration: float, repeats: int, say: Say) -> dict:
    """The LCM entries of ``bench.json``: the answer time against the replay (``repeats``
    runs of ``duration``) and the pinned pair's misses and pace; ``{"skipped": why}`` where
    no private network can be made."""
    why = netns_problem()
    if why is not None:
        say(f"      LCM benchmarks skipped: {why}")
        return {"skipped": why}
    cores = two_cores()
    out: dict = {"cores": list(cores) if cores else None}
    with tempfile.TemporaryDirectory() as tmp:
        say(f"recording a {duration:g} s lock-step station log for the replay")
        recorded = record_station(Path(tmp) / "recorded", circle, duration)
        out["station_step_alone"] = recorded["station_step"]
        out["station_publish_alone"] = recorded["station_publish"]
        out["answer_time_in_process"] = recorded["answer_time"]
        say(f"      the station's step alone (lock-step, unpaced): median "
            f"{recorded['station_step']['median_ms']:.3f}, p99 "
            f"{recorded['station_step']['p99_ms']:.3f} ms a control period; its five messages "
            f"{recorded['station_publish']['median_ms']:.3f} ms")
        runs, failed = [], []
        for k in range(repeats):
            try:
                runs.append(replay_answer_time(Path(tmp) / "recorded", circle, duration,
                                               cores))
            except RuntimeError as err:  # on a loaded machine a run can lose its partner
                failed.append(" ".join(str(err).split())[:600])
                say(f"      [{k + 1}/{repeats}] failed: {failed[-1]}")
                continue
            _say_replay(runs[-1], f"[{k + 1}/{repeats}]", say)
        out["replay_failed"] = failed
        if not runs:
            raise RuntimeError(f"every replay run failed: {failed}")
        fifo = fifo_allowed()
        if fifo:
            say(f"      and once with both at SCHED_FIFO {RT_PRIORITY}")
            try:
                out["replay_fifo"] = replay_answer_time(Path(tmp) / "recorded", circle,
                                                        duration, cores, RT_PRIORITY)
                _say_replay(out["replay_fifo"], "FIFO", say)
            except RuntimeError as err:
                out["replay_fifo_failed"] = " ".join(str(err).split())[:600]
                say(f"      FIFO: failed: {out['replay_fifo_failed']}")
    out["replay_runs"] = runs
    for key in ("median_ms", "p99_ms", "max_ms"):
        out[f"answer_{key}"] = stats([r["control"]["answer_time"][key] for r in runs])
    out["answer_compute_median_ms"] = stats([r["control"]["compute_time"]["median_ms"]
                                             for r in runs])
    out["skipped_fraction"] = stats([r["control"]["statuses_skipped"] / (
        r["control"]["statuses_skipped"] + r["control"]["statuses_answered"]) for r in runs])
    say("the pair on a core each: station and controller at rate 1, then slower")
    out["pinned_pair"] = pair_rates(circle, duration, cores, say)
    if fifo:
        say(f"      and with both at SCHED_FIFO {RT_PRIORITY}")
        out["pinned_pair_fifo"] = pair_rates(circle, duration, cores, say, RT_PRIORITY)
    return out


def _say_replay(run: dict, tag: str, say: Say) -> None:
    a, c = run["control"]["answer_time"], run["control"]
    say(f"      {tag}: answer time median {a['median_ms']:.3f}, p99 {a['p99_ms']:.3f}, max "
        f"{a['max_ms']:.3f} ms; {c['statuses_skipped']} of "
        f"{c['statuses_skipped'] + c['statuses_answered']} statuses skipped")


_END_CODE = """
import json, sys
from dualarm_drake.base.process import keep_single_threaded
keep_single_threaded()  # as the dualarm script does
from importlib.metadata import version
import platform
import dualarm_drake
from dualarm_drake.app import bench
from dualarm_drake.control import kernels
kernels.warm_up()
duration = float(sys.argv[1])
bench.CIRCLE = bench.Path(sys.argv[2])
plant = bench.plant_only_s(duration)
circle = bench.msmic_circle(duration)
controller = bench.pieces(duration, "fused")["controller"]
print(json.dumps({"drake": version("drake"), "python": platform.python_version(),
                  "package": dualarm_drake.__file__, "plant_only_s": plant,
                  "msmic_circle_s": circle, "ratio": circle / plant,
                  "controller_us_per_tick": controller}))
"""
"""One end's figures in a fresh process: the plant alone, the circle (fused, as ``dualarm
run``) and the fused controller's microseconds a tick (``bench.pieces``), on the circle
file given (the tree's)."""


def _end(python: str, duration: float, circle: Path) -> dict:
    done = subprocess.run([python, "-c", _END_CODE, str(duration), str(circle)],
                          capture_output=True, text=True, cwd=TREE,
                          env={**os.environ, "PYTHONPATH": str(TREE)})
    if done.returncode != 0:
        raise RuntimeError(f"{python}: {done.stderr.strip()[-1500:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if not out["package"].startswith(str(TREE)):
        raise RuntimeError(f"{python} imported {out['package']}, not this tree's package")
    return out


def newest_python() -> str | None:
    """The newest end's interpreter, if ``.venv-newest`` exists."""
    python = NEWEST_VENV / "bin" / "python"
    return str(python) if python.exists() else None


def drake_ends(circle: Path, duration: float, repeats: int, say: Say) -> dict:
    """The circle ratio and the controller's microseconds a tick on this interpreter's Drake
    and on ``.venv-newest``'s, each ``repeats`` times in fresh processes taken in turn (so
    the two ends share the machine's moods). Without ``.venv-newest`` only this end, with
    ``how`` to create the other."""
    pythons = {"this": sys.executable}
    newest = newest_python()
    out: dict = {}
    if newest is None:
        out["newest_missing"] = (f"no {NEWEST_VENV}: create it with `make test-newest` (its "
                                 "first lines make the venv), then rerun `make bench`")
        say(f"      {out['newest_missing']}; measuring this end only")
    else:
        pythons["newest"] = newest
    for python in pythons.values():  # untimed: the kernels compile once per interpreter
        _end(python, 0.01, circle)
    runs: dict[str, list[dict]] = {name: [] for name in pythons}
    for k in range(repeats):
        for name, python in pythons.items():
            runs[name].append(_end(python, duration, circle))
            r = runs[name][-1]
            say(f"      [{k + 1}/{repeats}] Drake {r['drake']} (Python {r['python']}): "
                f"ratio {r['ratio']:.3f}, controller {r['controller_us_per_tick']:.1f} us")
    for name, rs in runs.items():
        out[name] = {"drake": rs[0]["drake"], "python": rs[0]["python"],
                     **{key: stats([r[key] for r in rs]) for key in (
                         "plant_only_s", "msmic_circle_s", "ratio",
                         "controller_us_per_tick")}}
    if "newest" in runs:
        out["newest_over_this_circle"] = stats([
            n["msmic_circle_s"] / t["msmic_circle_s"]
            for n, t in zip(runs["newest"], runs["this"], strict=True)])
    return out

