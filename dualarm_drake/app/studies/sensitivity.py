"""The ``!Sensitivity`` study: internal-force settling time and path error against K_eId,
M_m and B_m on the squeeze axis, one at a time and as a K_eId x M_m map, with the stability
boundary found and compared with the project's stability rule
(``model.feasibility.SQUEEZE_RATIO_LIMIT``): M_m > K_eId x the arm's task-space mass along
the squeeze / the limit."""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field types.

import dataclasses as dc
import math
from pathlib import Path

import numpy as np

from dualarm_drake.analysis.study_stats import as_float, short
from dualarm_drake.app.studies.common import (
    Analysis,
    Fail,
    PlannedRun,
    StudyBase,
    completed,
    resolve,
    squeeze_vector,
)
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.model.feasibility import SQUEEZE_RATIO_LIMIT, load_scenario
from dualarm_drake.report import study_report
from dualarm_drake.scenario.loading import dump_scenario

KIND = "sensitivity"
"""The kind's name in ``study.json`` and its summary."""
STABLE_FORCE_ERROR = 0.5
"""A sensitivity run is stable when it completes (no guard: an unstable squeeze loop trips
the 200 N internal-force guard within tens of ms) and ends with its squeeze within this
fraction of the target (a slow loop that has not settled yet is still stable)."""
FIGURES = {"sensitivity_oat.png": study_report.sensitivity_oat_figure,
           "sensitivity_map.png": study_report.sensitivity_map_figure}
"""The figures this kind may draw (the one-at-a-time curves, the map), each with its
drawing function."""


@dc.dataclass
class Sensitivity(StudyBase):
    """A ``!Sensitivity`` study of ``diagrams/studies.yaml``: the squeeze axis of both arms
    (the others keep the base scenario's values), with the base scenario's controller."""

    K_eId: list[float] = dc.field(default_factory=list)
    M_m: list[float] = dc.field(default_factory=list)
    B_m: list[float] = dc.field(default_factory=list)
    nominal: list[float] = dc.field(default_factory=lambda: [5.0, 100.0, 100.0])
    """(K_eId, M_m, B_m) held while another is varied."""
    map_K_eId: list[float] = dc.field(default_factory=list)
    map_M_m: list[float] = dc.field(default_factory=list)


def check(s: Sensitivity, fail: Fail) -> None:
    """The fields' values (``kinds.load_study`` has checked the keys)."""
    for field in ("K_eId", "M_m", "B_m", "map_K_eId", "map_M_m"):
        values = getattr(s, field)
        if any(not (math.isfinite(v) and v >= 0) for v in values):
            fail(field, "every value must be >= 0")
        if field in ("M_m", "map_M_m") and any(v <= 0 for v in values):
            fail(field, "M_m must be positive (eq. 21 divides by it)")
    if len(s.nominal) != 3 or s.nominal[1] <= 0:
        fail("nominal", "must be [K_eId, M_m, B_m] with M_m > 0")
    if not (s.K_eId or s.M_m or s.B_m or (s.map_K_eId and s.map_M_m)):
        fail("K_eId", "give at least one axis (K_eId, M_m, B_m) or the map axes")


def plan(study: Sensitivity, scenario_text: str = "{}") -> list[PlannedRun]:
    """K_eId, M_m, B_m one at a time around ``nominal``, then the K_eId x M_m map; every
    run may cross the squeeze loop's stability boundary (``allow_unstable``)."""
    base = resolve(study, "base", scenario_text=scenario_text, allow_unstable=True)
    imp = base.impedance
    K0, M0, B0 = study.nominal
    runs: list[PlannedRun] = []

    def point(group: str, i: int, K: float, M: float, B: float) -> None:
        imp_over = {"K_eId": squeeze_vector(imp.K_eId, K),
                    "M_m": squeeze_vector(imp.M_m, M), "B_m": squeeze_vector(imp.B_m, B)}
        name = f"{group}_{i:03d}"
        s = resolve(study, name, {"impedance": imp_over}, scenario_text=scenario_text,
                    allow_unstable=True)
        runs.append(PlannedRun(name, {"group": group, "K_eId": K, "M_m": M, "B_m": B},
                               dump_scenario(s), allow_unstable=True))

    for i, K in enumerate(study.K_eId):
        point("K_eId", i, K, M0, B0)
    for i, M in enumerate(study.M_m):
        point("M_m", i, K0, M, B0)
    for i, B in enumerate(study.B_m):
        point("B_m", i, K0, M0, B)
    grid = [(K, M) for K in study.map_K_eId for M in study.map_M_m]
    for i, (K, M) in enumerate(grid):
        point("map", i, K, M, B0)
    return runs


def force_settling(m: dict) -> float:
    """The squeeze's settling time [s]: the true force's when the sensor is noisy; inf when
    it never settles or the run did not complete."""
    key = "true_fI_settling_time_s" if "true_fI_settling_time_s" in m else "fI_settling_time_s"
    value = m.get(key)
    return math.inf if value is None or not m.get("complete") else float(value)


def task_space_mass(scenario_text: str) -> dict[str, float]:
    """Arm A's task-space mass along the squeeze (world y) at q_start, from the controller's
    model (which carries half the cube): Lambda_yy of Lambda = (J M^-1 J^T)^-1 (the force
    needed per unit acceleration with the other five directions held), and 1 / (J M^-1
    J^T)_yy (the other directions free)."""

    s = load_scenario(None, None, scenario_text, allow_unstable=True)  # any M_m: only M_X
    model = DualArmModel(s.station, s.model_error)
    q0 = np.concatenate([s.station.q_start_a, s.station.q_start_b])
    ev = model.evaluate(q0, np.zeros(len(q0)))
    J, M = ev.blocks[0], ev.M[:model.n_arm, :model.n_arm]
    inv_lambda = J @ np.linalg.solve(M, J.T)
    return {"held": float(np.linalg.inv(inv_lambda)[1, 1]), "free": float(1 / inv_lambda[1, 1])}


def _stable(row: dict) -> bool:
    m = row["metrics"]
    final, target = as_float(m.get("fI_final_N")), as_float(m.get("fI_target_N"))
    return completed(row) and abs(final - target) <= STABLE_FORCE_ERROR * abs(target)


def _path_mm(row: dict) -> float:
    return as_float(row["metrics"].get("pos_err_rms_m")) * 1e3 if completed(row) else np.nan


def analyze(study: Sensitivity, rows: list[dict], runs: list[PlannedRun],
            folder: Path) -> Analysis:
    """One-at-a-time curves, the K_eId x M_m map and the boundary against the project's
    stability rule r = K_eId m / M_m < ``SQUEEZE_RATIO_LIMIT`` (docs/DESIGN.md §6), m the
    task-space mass of the first run's scenario (``task_space_mass``)."""

    mass = task_space_mass(runs[0].scenario_text)
    m = mass["held"]
    limit = SQUEEZE_RATIO_LIMIT
    rule = f"K_eId m / {limit:g}"
    groups = [g for g in ("K_eId", "M_m", "B_m") if any(r["group"] == g for r in rows)]
    figures: dict[str, dict] = {}
    headline = []
    curves = []
    for g in groups:
        mine = sorted([r for r in rows if r["group"] == g], key=lambda r: r[g])
        settle = np.array([force_settling(r["metrics"]) for r in mine])
        err = np.array([_path_mm(r) for r in mine])
        stable = np.array([_stable(r) for r in mine])
        curves.append({"group": g, "x": np.array([r[g] for r in mine]), "settling": settle,
                       "path_mm": err, "stable": stable})
        for r, s_, e_, st in zip(mine, settle, err, stable, strict=True):
            headline.append({"varied": g, "K_eId": short(r["K_eId"]), "M_m": short(r["M_m"]),
                             "B_m": short(r["B_m"]), "stable": "yes" if st else "no",
                             "settling [s]": short(s_), "path RMS [mm]": short(e_)})
    if curves:
        figures["sensitivity_oat.png"] = {"curves": curves, "nominal": list(study.nominal),
                                          "mass_kg": m, "limit": limit, "rule": rule}
    maprows = [r for r in rows if r["group"] == "map"]
    if maprows:
        Ks = sorted({r["K_eId"] for r in maprows})
        Ms = sorted({r["M_m"] for r in maprows})
        Z = np.full((len(Ms), len(Ks)), np.nan)
        for r in maprows:
            s_ = force_settling(r["metrics"])
            Z[Ms.index(r["M_m"]), Ks.index(r["K_eId"])] = s_ if _stable(r) else np.nan
            headline.append({"varied": "map", "K_eId": short(r["K_eId"]), "M_m": short(r["M_m"]),
                             "B_m": short(r["B_m"]), "stable": "yes" if _stable(r) else "no",
                             "settling [s]": short(s_), "path RMS [mm]": short(_path_mm(r))})
        figures["sensitivity_map.png"] = {"K_eId": Ks, "M_m": Ms, "settling": Z,
                                          "mass_kg": m, "limit": limit}
    data = {"points": headline, "task_space_mass_kg": mass}
    return Analysis(rows, {**tables(study, data), **data, "figures": list(figures)}, figures)


def tables(study: Sensitivity, data: dict) -> dict:
    """The headline from the study's points alone (``data["points"]``, and the task-space
    mass it measured): per K_eId of the map the boundary (the largest unstable M_m, the
    smallest stable one above it) against the rule's predicted M_m > K_eId m / limit; without
    a map, the points themselves. The grid's values are read back from the points' text
    (exact for values of up to 3 significant digits, as the study file gives them)."""
    m, limit = data["task_space_mass_kg"]["held"], SQUEEZE_RATIO_LIMIT
    rule = f"K_eId m / {limit:g}"
    maprows = [p for p in data["points"] if p["varied"] == "map"]
    boundary = []
    for K in sorted({float(p["K_eId"]) for p in maprows}):
        col = {float(p["M_m"]): p["stable"] == "yes" for p in maprows
               if float(p["K_eId"]) == K}
        unstable = [M for M, ok in col.items() if not ok]
        stable = [M for M, ok in col.items() if ok]
        lo = max(unstable) if unstable else None
        hi = min([M for M in stable if lo is None or M > lo], default=None)
        inconsistent = any(ok for M, ok in col.items() if lo is not None and M < lo)
        boundary.append({
            "K_eId": short(K), f"predicted M_m > {rule}": short(K * m / limit),
            "largest unstable M_m": short(lo), "smallest stable M_m above it": short(hi),
            "agrees": ("yes" if (lo is None or lo <= K * m / limit * 1.0001) and
                       (hi is None or hi >= K * m / limit * 0.9999) else "no")
            + (" (stable below an unstable point)" if inconsistent else ""),
        })
    return {"headline": boundary or data["points"]}
