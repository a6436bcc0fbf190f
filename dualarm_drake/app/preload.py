"""The run processes' warm start: importing this module runs the whole run path once.

``dualarm bench``'s forkserver pool (the standard library's alternative that the runner's
zygote is measured against, ``app.bench.sweep_pool``) imports it in each of its processes, so
every run finds the compiled kernels loaded and matplotlib ready: a fresh process spends
seconds loading numba's cached machine code on its first simulation, and matplotlib builds
its font cache and mathtext parser on its first figure. Costs one leaked diagram, once per
process. Nothing else should import it.
"""

from __future__ import annotations

import gc
import sys
import tempfile
from pathlib import Path

from dualarm_drake.app.run import run_to_folder
from dualarm_drake.base.resources import diagrams_dir
from dualarm_drake.model.feasibility import load_scenario


def warm_up() -> None:
    """A 0.01 s hold and a 0.01 s circle with their figures (``make_diagram`` loads every
    kernel, whichever controller the later runs use); then ``gc.freeze`` so the forked
    children's collector leaves the shared pages alone (fewer copies)."""
    circle = diagrams_dir() / "circle_transport.yaml"
    with tempfile.TemporaryDirectory(prefix="dualarm-warm-") as tmp:
        try:  # the whole run path: simulation, metrics, stability analysis, figures
            for k, scenario in enumerate((load_scenario(None, None, "{duration: 0.01}"),
                                          load_scenario(circle, "msmic_tanh",
                                                        "{duration: 0.01}"))):
                run_to_folder(scenario, Path(tmp) / f"warm{k}", progress=False, figures=True)
        except Exception as err:  # a warm-up problem only makes the run processes slower
            print(f"run forkserver: warm-up failed: {err}", file=sys.stderr)
    gc.freeze()


warm_up()
