"""Profile and time the friction-grasp circle against the weld circle.

``pairs``: weld circle then friction circle, alternated in one process; prints each pair's
wall times and the min/median/max of the friction/weld ratio. ``--set`` overrides the
friction scenario (YAML flow text merged into ``msmic_tanh``), to time a candidate setting.

``--pad MODE`` (repeatable) adds a candidate: the friction scenario as it is, with its pad
contact sensing (``station/pads.py::PadContactSensing``) doing ``results`` (Drake's contact
results evaluated, nothing read from them: zeros logged) or ``none`` (zeros logged, the
contact results not evaluated): an experiment that splits the sensing's cost. ``--clock
cpu``: the simulating thread's CPU seconds instead of wall seconds.

``perf``: builds the friction circle, writes the pid to ``--pid-file``, sleeps ``--wait``
seconds (attach ``perf record -F 999 -g -p PID`` then) and runs the AdvanceTo only.

    python scripts/profile_friction.py pairs --duration 2 --repeats 4
    python scripts/profile_friction.py pairs --set "{station: {plant_config: \\
        {contact_surface_representation: triangle}}}"
    python scripts/profile_friction.py pairs --duration 10 --repeats 2 --clock cpu \\
        --pad results --pad none
    python scripts/profile_friction.py perf --pid-file /tmp/fr.pid --wait 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from dualarm_drake.app import bench
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.simulation.simulate import simulate
from dualarm_drake.station import pads

ROOT = Path(__file__).resolve().parents[1]
CIRCLE = ROOT / "diagrams" / "circle_transport.yaml"
FRICTION = ROOT / "diagrams" / "friction_grasp.yaml"
"""The scenario files of the tree this script is in (``bench.CIRCLE`` and ``bench.FRICTION``
are those of the tree the imported package runs from)."""


def friction_scenario(duration: float, overrides: str | None, name: str = "msmic_tanh"):
    text = f"{{duration: {duration}}}"
    return load_scenario(FRICTION, name, _merge(text, overrides) if overrides else text)


def _merge(a: str, b: str) -> str:
    """Two YAML flow mappings as one (the second's keys win at the top level only)."""
    return "{" + a.strip()[1:-1] + ", " + b.strip()[1:-1] + "}"


def use_cube_shape(cube: str) -> None:
    """An experiment: the cube's collision box as a rigid ``convex`` hull of it, or ``faces``,
    a rigid mesh of only the two faces the pads press (station and placement probe alike);
    ``box`` leaves the station as it is."""
    if cube == "box":
        return
    import dualarm_drake.station.station as station_module

    box = pads.Box
    current = {}

    def shape(*size):
        side = current.get("side")
        if side is not None and list(map(float, size)) == [side] * 3:
            return cube_shape(cube, side)
        return box(*size)

    original_probe = pads.hydroelastic_normal_force

    def probe(cfg, side, depth):
        current["side"] = float(side)
        return original_probe(cfg, side, depth)

    original = station_module.add_pads

    def add_pads(plant, config, *args, **kwargs):
        current["side"] = float(config.object_side)
        return original(plant, config, *args, **kwargs)

    station_module.Box = pads.Box = shape
    station_module.add_pads = add_pads
    pads.hydroelastic_normal_force = probe


def cube_shape(kind: str, side: float):
    from pydrake.common import MemoryFile
    from pydrake.geometry import Convex, InMemoryMesh, Mesh

    h = 0.5 * side
    if kind == "convex":
        obj = "".join(f"v {sx * h!r} {sy * h!r} {sz * h!r}\n"
                      for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1))
        return Convex(InMemoryMesh(mesh_file=MemoryFile(obj, ".obj", "cube.obj")))
    if kind == "faces":  # the two faces normal to y (the squeeze axis), outward normals
        v, f = [], []
        for sy in (-1, 1):
            b = len(v) + 1
            v += [(-h, sy * h, -h), (h, sy * h, -h), (h, sy * h, h), (-h, sy * h, h)]
            tris = [(b, b + 1, b + 2), (b, b + 2, b + 3)]
            f += tris if sy < 0 else [(a, c, bb) for a, bb, c in tris]
        obj = ("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in v)
               + "".join(f"f {a} {b} {c}\n" for a, b, c in f))
        return Mesh(InMemoryMesh(mesh_file=MemoryFile(obj, ".obj", "faces.obj")))
    raise ValueError(f"--cube: {kind}")


_READ = pads.PadContactSensing._calc
"""The pad contact sensing as the package has it (``--pad``'s ``read``)."""


def use_pad_sensing(mode: str) -> None:
    """The pad contact sensing as ``--pad`` ``mode`` says, from now on (``read``: as it is)."""
    def results(self, context, out) -> None:
        self._results_of(context).get_value()
        out.get_mutable_value()[:] = 0.0

    def none(self, context, out) -> None:
        out.get_mutable_value()[:] = 0.0

    pads.PadContactSensing._calc = {"read": _READ, "results": results, "none": none}[mode]


def timed(scenario) -> tuple[float, object]:
    """The run's seconds on the bench's clock in use (``--clock``: ``bench.set_clock``)."""
    logs = simulate(scenario)
    if not logs.complete:
        print(f"  (stopped: {logs.stop_reason})", flush=True)
    return bench.run_seconds(logs), logs


def pairs(args: argparse.Namespace) -> None:
    """Every candidate as its own pair: the weld circle, then the candidate's friction circle
    right after it (so a change in the machine's load hits both)."""
    weld_s = load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {args.duration}}}")
    cands = (([(None, "read")] if not args.no_base else [])
             + [(c, "read") for c in args.set or []] + [(None, m) for m in args.pad or []])
    name = {c: ("base" if c[0] is None else c[0][:40]) + ("" if c[1] == "read" else
                                                          f" pad {c[1]}") for c in cands}
    rows = {c: [] for c in cands}
    for k in range(args.repeats):
        line = [f"[{k + 1}]"]
        for c in cands:
            use_pad_sensing("read")
            w, _ = timed(weld_s)
            use_pad_sensing(c[1])
            f, _ = timed(friction_scenario(args.duration, c[0]))
            rows[c].append(f / w)
            line.append(f"{name[c]}: {w:5.2f} {f:5.2f} ({f / w:4.3f}x)")
        print("  ".join(line), flush=True)
    use_pad_sensing("read")
    for c, r in rows.items():
        print(f"{name[c]}: friction/weld min {min(r):.3f} median "
              f"{statistics.median(r):.3f} max {max(r):.3f} ({len(r)} pairs)")


def perf(args: argparse.Namespace) -> None:
    import numpy as np
    from pydrake.systems.analysis import Simulator

    from dualarm_drake.simulation.diagram import make_diagram
    from dualarm_drake.simulation.guards import GuardMonitor

    scenario = (load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {args.duration}}}")
                if args.weld else friction_scenario(args.duration, (args.set or [None])[0]))
    built = make_diagram(scenario)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.prepare_context(context)
    simulator.set_monitor(GuardMonitor(built, built.scenario, context))
    simulator.Initialize()
    with open(args.pid_file, "w") as f:
        f.write(str(os.getpid()))
    print(f"pid {os.getpid()}: sleeping {args.wait} s", file=sys.stderr, flush=True)
    time.sleep(args.wait)
    start = time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        simulator.AdvanceTo(args.duration)
    print(f"AdvanceTo({args.duration}) {time.perf_counter() - start:.2f} s", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("pairs", "perf"))
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=4)
    parser.add_argument("--set", action="append",
                        help="YAML flow overrides of the friction scenario (repeatable)")
    parser.add_argument("--cube", choices=("box", "convex", "faces"), default="box",
                        help="the cube's collision shape (an experiment, see cube_shape)")
    parser.add_argument("--pad", action="append", choices=("results", "none"),
                        help="pairs: a candidate whose pad contact sensing does only this "
                             "(repeatable; see use_pad_sensing)")
    parser.add_argument("--clock", choices=tuple(bench.CLOCKS), default="wall")
    parser.add_argument("--no-base", action="store_true",
                        help="pairs: only the --set candidates, not the scenario as it is")
    parser.add_argument("--weld", action="store_true", help="perf: the weld circle instead")
    parser.add_argument("--pid-file", default="/tmp/profile_friction.pid")
    parser.add_argument("--wait", type=float, default=5.0)
    args = parser.parse_args()
    use_cube_shape(args.cube)
    bench.set_clock(args.clock)
    pairs(args) if args.mode == "pairs" else perf(args)


if __name__ == "__main__":
    main()
