"""Disturbance test (paper Figs. 17-19): the same flags and code path as `dualarm run`.

    python scripts/circle_transport.py --scenario_name msmic_tanh --output results/disturbance_msmic
"""

from __future__ import annotations

import sys
from pathlib import Path

from dualarm_drake.cli import main

DEFAULT_FILE = Path(__file__).resolve().parents[1] / "diagrams" / "disturbance.yaml"

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--scenario_file" not in args:
        args = ["--scenario_file", str(DEFAULT_FILE)] + args
    sys.exit(main(["run"] + args))
