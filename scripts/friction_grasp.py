"""The friction grasp under the three controllers: runs the circle with
MSMIC(tanh), SMIC(sgn) and IFC on ``diagrams/friction_grasp.yaml`` (plus the static hold
and the squeeze below the threshold), writes each run's folder (with its ``grasp_slip.png``)
and the comparison figure ``comparison.png`` and ``friction_summary.json`` (beside the
runner's ``summary.csv``).

    python scripts/friction_grasp.py --output results/friction [--duration 10] [--force]

A run that loses the cube is kept as a partial result (``complete: false``); the exit code
is then 3, as for ``dualarm sweep``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "diagrams" / "friction_grasp.yaml"
CIRCLES = ("msmic_tanh", "smic_sgn", "ifc")
OTHERS = ("hold", "below_threshold")
OWN_FILES = ("friction_summary.json", "comparison.png")
"""What this script writes beside the runner's summary."""


def main(argv: list[str] | None = None) -> int:
    """Run the scenarios (``runner.run_many``), then draw the comparison."""
    from dualarm_drake.app.runner import SUMMARY_FILES, Job, run_many
    from dualarm_drake.base import reading, results
    from dualarm_drake.laws.registry import label
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.report import plotting
    from dualarm_drake.scenario.loading import dump_scenario

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=ROOT / "results" / "friction")
    parser.add_argument("--duration", type=float, default=None,
                        help="shorten the circles (simulated seconds)")
    parser.add_argument("--workers", type=int, default=None,
                        help="runs at once on this machine (default: one per core)")
    parser.add_argument("--scheduler", default=None, help="an existing Dask cluster")
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args(argv)
    text = "{}" if args.duration is None else f"{{duration: {args.duration}}}"
    scenarios = {n: load_scenario(FILE, n, text if n in CIRCLES else "{}")
                 for n in CIRCLES + OTHERS}
    jobs = [Job(n, dump_scenario(s), {"scenario": n}, figures=True)
            for n, s in scenarios.items()]
    # The sweep folder is claimed with the two files written beside the runs, so a rerun
    # finds them listed in its marker (results.claim_folder).
    with results.claim_folder(args.output, "sweep", names=SUMMARY_FILES + OWN_FILES):
        rows = run_many(jobs, args.output, scheduler=args.scheduler, workers=args.workers,
                        force=args.force)
        failed = [r["name"] for r in rows if r["status"] not in ("complete", "stopped")]
        if failed:
            print(f"failed: {failed}", file=sys.stderr)
            return 3
        out = args.output
        summary = {n: json.loads((out / n / "metrics.json").read_text()) for n in scenarios}
        results.save_json(out / "friction_summary.json", summary)
        runs = {label(n): reading.load_logs(out / n / "log.npz") for n in CIRCLES}
        mu = scenarios["msmic_tanh"].station.friction.mu_dynamic
        plotting.save(plotting.grasp_comparison(
            runs, mu, "Friction grasp, circle: MSMIC(tanh) vs SMIC(sgn) vs IFC"),
            out / "comparison.png")
    keys = ("complete", "stop_reason", "slip_tangential_max_mm", "slip_rot_max_mrad_A",
            "friction_ratio_max_A", "friction_ratio_max_B", "squeeze_deviation_after_1s",
            "cube_lost_s", "wall_time_s")
    for name, m in summary.items():
        print(name, json.dumps({k: m.get(k) for k in keys}))
    incomplete = [n for n, m in summary.items() if not m["complete"]]
    print(f"wrote {args.output}; {len(incomplete)} run(s) stopped early: {incomplete}")
    return 3 if incomplete else 0


if __name__ == "__main__":
    sys.exit(main())
