"""Visual geometry vs simulation speed, and the render time per image, in one run.

1. The plant-only station (10 s at 1 ms, zero torque, as in `dualarm bench`) with the
   committed URDF and with the same URDF stripped of its ``<visual>`` elements, alternated
   (and without the cube's box) ``--reps`` times: the ratio of medians shows what the
   visual geometry costs the simulation (its plant has a SceneGraph, so the visuals are
   registered there too; nothing in the loop queries them).
2. ``render_run`` of a run folder (``--run``, e.g. results/msmic_tanh): wall and CPU time per
   Drake color image at the scenario's camera sizes, and the sizes of the files written.

    python scripts/bench_render.py --run results/msmic_tanh
"""

from __future__ import annotations

import argparse
import re
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))


def plant_only_ratio(reps: int, duration: float) -> dict:
    """Median plant-only wall time with visuals / without, alternating the two models."""
    from bench import plant_only_s

    from dualarm_drake.robot import iiwa as P
    from dualarm_drake.station import station

    with_visuals = P.IIWA_URDF
    text = re.sub(r"\s*<visual .*?</visual>", "", with_visuals.read_text(), flags=re.S)
    assert "<visual" not in text
    times: dict[str, list[float]] = {"visuals": [], "no_visuals": []}
    with tempfile.TemporaryDirectory() as tmp:
        bare = Path(tmp) / "iiwa14_no_visuals.urdf"
        bare.write_text(text)
        cube_visual = station.add_cube_visual
        for _ in range(reps):
            for name, path in (("visuals", with_visuals), ("no_visuals", bare)):
                P.IIWA_URDF = path  # add_iiwa_arms reads it at call time
                if path is bare:
                    station.add_cube_visual = lambda *args: None
                try:
                    times[name].append(plant_only_s(duration))
                finally:
                    P.IIWA_URDF = with_visuals
                    station.add_cube_visual = cube_visual
    med = {k: statistics.median(v) for k, v in times.items()}
    return {"plant_only_s_visuals": med["visuals"], "plant_only_s_no_visuals": med["no_visuals"],
            "ratio": med["visuals"] / med["no_visuals"], "reps": reps}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, help="a run folder to render (strip and GIF)")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args(argv)
    r = plant_only_ratio(args.reps, args.duration)
    print(f"plant only, {args.duration:g} s: with visuals {r['plant_only_s_visuals']:.3f} s, "
          f"without {r['plant_only_s_no_visuals']:.3f} s, ratio {r['ratio']:.3f} "
          f"(medians of {r['reps']})")
    if args.run is not None:
        from dualarm_drake.report.render import render_run

        rep = render_run(args.run, gif=True)
        print(f"render: {rep.frames} images, {1e3 * rep.render_s_per_frame:.1f} ms wall, "
              f"{1e3 * rep.render_cpu_s_per_frame:.1f} ms CPU per image; "
              f"set-up {rep.setup_s:.2f} s")
        for path in rep.paths:
            print(f"  {path}: {path.stat().st_size / 1e3:.0f} kB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
