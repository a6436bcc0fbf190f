"""The flags of ``dualarm bench``, apart from the benchmarks: building the CLI's parser (and
so ``dualarm --help``) must not import Drake."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The benchmark's flags (``dualarm bench --help``); returns ``parser``."""
    parser.add_argument("--output", type=Path, default=Path("bench.json"),
                        help="where to write the results (default: ./bench.json); an existing "
                        "file is replaced only if dualarm bench wrote it")
    parser.add_argument("--repeats", type=int, default=3, help="repetitions of each figure")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--sweep-duration", type=float, default=2.0,
                        help="simulated seconds of each sweep run")
    parser.add_argument("--memory-runs", type=int, default=50,
                        help="runs of the worker memory measurement")
    parser.add_argument("--quick", action="store_true", help="1 repeat, short runs (smoke)")
    parser.add_argument("--friction-only", action="store_true",
                        help="only friction_circle_s against msmic_circle_s (the weld grasp)")
    parser.add_argument("--lcm-only", action="store_true",
                        help="only the LCM controller's answer time (against dualarm replay), "
                        "the pinned station-controller pair, and both ends of the Drake range")
    parser.add_argument("--lcm-duration", type=float, default=2.0,
                        help="simulated seconds of each LCM run")
    parser.add_argument("--loop-only", action="store_true",
                        help="only the closed loop: the plant, the circles, the floor, the "
                        "friction circle and the per-piece profile (no compile, memory or "
                        "sweep figures)")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="what the simulation figures time: wall seconds (default) or "
                        "the simulating thread's CPU seconds, which a loaded machine "
                        "inflates less")
    return parser
