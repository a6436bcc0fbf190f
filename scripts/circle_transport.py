"""Circle transport (paper Figs. 8-16): the same flags and code path as `dualarm run`.

    python scripts/circle_transport.py --scenario_name msmic_tanh --output results/msmic_tanh
"""

import sys
from pathlib import Path

from dualarm_drake.app.cli import run_script

if __name__ == "__main__":
    sys.exit(run_script(Path(__file__).resolve().parents[1] / "diagrams" / "circle_transport.yaml"))
