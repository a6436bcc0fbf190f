"""Disturbance test (paper Figs. 17-19): the same flags and code path as `dualarm run`.

    python scripts/disturbance_test.py --scenario_name msmic_tanh --output results/disturbance_msmic
"""

import sys
from pathlib import Path

from dualarm_drake.app.cli import run_script

if __name__ == "__main__":
    sys.exit(run_script(Path(__file__).resolve().parents[1] / "diagrams" / "disturbance.yaml"))
