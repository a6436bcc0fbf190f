"""The ``!Sensitivity`` study: internal-force settling time and path error against K_eId,
M_m and B_m on the squeeze axis, one at a time and as a K_eId x M_m map, and the stability
boundary in M_m bracketed by bisection at each of its ``boundaries``' K_eId values and
compared with the derived limit M_m* (``model.squeeze_loop.critical_mass``: the one-tick
map at the runs' own control period and plant step, docs/DESIGN.md §6).

The bisection is in stages (``plan_next``): each K_eId's series runs one M_m at a time, the
series of different K_eId side by side; a series ends when its bracket (the largest unstable
M_m, the smallest stable one above it) is within +-``boundary_tolerance``."""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field types.

import dataclasses as dc
import math
from pathlib import Path

import numpy as np

from dualarm_drake.analysis.study_stats import as_float, short
from dualarm_drake.app.studies.common import (
    SQUEEZE_AXES,
    Analysis,
    Fail,
    PlannedRun,
    StudyBase,
    completed,
    override,
    resolve,
    squeeze_vector,
)
from dualarm_drake.model import squeeze_loop as SL
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.report import study_report
from dualarm_drake.scenario.loading import dump_scenario

KIND = "sensitivity"
"""The kind's name in ``study.json`` and its summary."""
STABLE_FORCE_ERROR = 0.5
"""A sensitivity run is stable when it completes (no guard: an unstable squeeze loop trips
the 200 N internal-force guard within tens of ms) and ends with its squeeze within this
fraction of the target (a slow loop that has not settled yet is still stable)."""
FIGURES = {"sensitivity_oat.png": study_report.sensitivity_oat_figure,
           "sensitivity_map.png": study_report.sensitivity_map_figure,
           "sensitivity_boundary.png": study_report.sensitivity_boundary_figure}
"""The figures this kind may draw (the one-at-a-time curves, the map, the bisection
brackets), each with its drawing function."""


BOUNDARY_START = 0.1
"""A bisection series starts at M_m* x (1 -+ this), the derived limit's two sides."""
BOUNDARY_EXPAND = 1.25
"""A series with no unstable (no stable) point yet steps down (up) by this factor."""


@dc.dataclass
class Boundary:
    """Bisection series for the stability boundary in M_m: one per K_eId, all under
    ``scenario_text`` (over the study's), labelled ``label`` (e.g. the control period)."""

    label: str = ""
    K_eId: list[float] = dc.field(default_factory=list)
    scenario_text: str = "{}"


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
    boundaries: list[Boundary] = dc.field(default_factory=list)
    boundary_tolerance: float = 0.02
    """A bracket [lo, hi] is closed when (hi - lo) / (hi + lo) <= this (+-2 % about its
    middle)."""
    boundary_max_runs: int = 12
    """A series stops after this many runs, closed or not."""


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
    if not (s.K_eId or s.M_m or s.B_m or (s.map_K_eId and s.map_M_m) or s.boundaries):
        fail("K_eId", "give at least one axis (K_eId, M_m, B_m), the map axes or boundaries")
    for b in s.boundaries:
        if not b.K_eId or any(not (math.isfinite(v) and v > 0) for v in b.K_eId):
            fail("boundaries", f"{b.label or 'a boundary'}: K_eId needs positive values")
    if len({b.label for b in s.boundaries}) != len(s.boundaries):
        fail("boundaries", "each boundary needs its own label")
    if not 0 < s.boundary_tolerance < 0.5:
        fail("boundary_tolerance", "must be in (0, 0.5)")
    if s.boundary_max_runs < 2:
        fail("boundary_max_runs", "must be at least 2 (one run each side)")


def plan(study: Sensitivity, scenario_text: str = "{}") -> list[PlannedRun]:
    """K_eId, M_m, B_m one at a time around ``nominal``, the K_eId x M_m map, and the first
    two runs of each bisection series (``Series.start``; ``plan_next`` plans the rest); every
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
    for series in boundary_series(study, scenario_text):
        for n, M in enumerate(series.start()):
            runs.append(series.run(study, n, M, scenario_text))
    return runs


@dc.dataclass
class Series:
    """One bisection series: a boundary's K_eId, its derived limit and how to plan a run."""

    boundary: int
    label: str
    K_eId: float
    B_m: float
    M_m_star: float
    """The derived limit [kg] (inf: no M_m is stable; the series is not run)."""
    r_c: float
    """K_eId M_X / M_m* on arm A's squeeze axis."""
    text: str

    @property
    def key(self) -> str:
        return f"b{self.boundary}_K{short(self.K_eId)}"

    def start(self) -> list[float]:
        """The first two M_m: either side of M_m* (none when M_m* is inf)."""
        if not math.isfinite(self.M_m_star):
            return []
        return [self.M_m_star * (1 - BOUNDARY_START), self.M_m_star * (1 + BOUNDARY_START)]

    def run(self, study: "Sensitivity", n: int, M: float, scenario_text: str) -> PlannedRun:
        base = resolve(study, self.key, self.text, scenario_text=scenario_text,
                       allow_unstable=True)
        imp = base.impedance
        over = {"impedance": {"K_eId": squeeze_vector(imp.K_eId, self.K_eId),
                              "M_m": squeeze_vector(imp.M_m, M)}}
        name = f"bnd_{self.key}_{n:02d}"
        s = resolve(study, name, self.text, over, scenario_text=scenario_text,
                    allow_unstable=True)
        params = {"group": "boundary", "boundary": self.label, "K_eId": self.K_eId,
                  "M_m": float(M), "B_m": self.B_m, "M_m_star": self.M_m_star,
                  "r_c": self.r_c, "series": self.key, "probe": n}
        return PlannedRun(name, params, dump_scenario(s), allow_unstable=True)


def boundary_series(study: "Sensitivity", scenario_text: str = "{}") -> list[Series]:
    """Every boundary's series, each with M_m* from the one-tick map of its scenario."""
    out = []
    for b, boundary in enumerate(study.boundaries):
        for K in boundary.K_eId:
            base = resolve(study, f"boundary {boundary.label}", boundary.scenario_text,
                           scenario_text=scenario_text, allow_unstable=True)
            over = {"impedance": {"K_eId": squeeze_vector(base.impedance.K_eId, K)}}
            s = resolve(study, f"boundary {boundary.label}", boundary.scenario_text, over,
                        scenario_text=scenario_text, allow_unstable=True)
            loop = SL.squeeze_loop(s)
            M_star = SL.critical_mass(loop)
            B = float(s.impedance.B_m[SQUEEZE_AXES[0]])
            r_c = K * float(loop.M_X[SQUEEZE_AXES[0]]) / M_star
            out.append(Series(b, boundary.label, float(K), B, M_star, r_c,
                              override(boundary.scenario_text)))
    return out


def next_probe(points: list[tuple[float, bool]], tolerance: float,
               max_runs: int) -> float | None:
    """The next M_m of a bisection series from its (M_m, stable) points so far, or None
    when it is done: closed (``bracket``) or at ``max_runs``. Below every stable point
    when none is unstable yet (and above every unstable one when none is stable), by
    ``BOUNDARY_EXPAND``; else the geometric middle of the bracket."""
    if not points or len(points) >= max_runs:
        return None
    lo, hi, _ = bracket(points)
    if lo is None:
        return min(M for M, _ in points) / BOUNDARY_EXPAND
    if hi is None:
        return max(M for M, _ in points) * BOUNDARY_EXPAND
    if (hi - lo) / (hi + lo) <= tolerance:
        return None
    return math.sqrt(lo * hi)


def bracket(points: list[tuple[float, bool]]) -> tuple[float | None, float | None, bool]:
    """(the largest unstable M_m, the smallest stable M_m above it, whether a stable point
    lies below an unstable one): the observed boundary; None for a side not observed."""
    unstable = [M for M, ok in points if not ok]
    lo = max(unstable, default=None)
    hi = min((M for M, ok in points if ok and (lo is None or M > lo)), default=None)
    inconsistent = lo is not None and any(ok and M < lo for M, ok in points)
    return lo, hi, inconsistent


def _series_of(study: "Sensitivity", params: dict) -> Series:
    """The series a boundary run's ``params`` belong to (its M_m* as planned)."""
    b = next(i for i, x in enumerate(study.boundaries) if x.label == params["boundary"])
    return Series(b, params["boundary"], params["K_eId"], params["B_m"], params["M_m_star"],
                  params["r_c"], override(study.boundaries[b].scenario_text))


def plan_next(study: "Sensitivity", rows: list[dict], runs: list[PlannedRun], folder: Path,
              scenario_text: str = "{}") -> list[PlannedRun]:
    """The next probe of every bisection series whose runs are all in (``rows`` with their
    metrics): one run per unfinished series, the series side by side."""
    finished = {r["name"]: r for r in rows if r.get("metrics")}
    by_series: dict[str, list[PlannedRun]] = {}
    for r in runs:
        if r.params.get("group") == "boundary":
            by_series.setdefault(r.params["series"], []).append(r)
    out = []
    for mine in by_series.values():
        if not all(r.name in finished for r in mine):
            continue
        points = [(r.params["M_m"], _stable(finished[r.name])) for r in mine]
        M = next_probe(points, study.boundary_tolerance, study.boundary_max_runs)
        if M is not None:
            out.append(_series_of(study, mine[0].params).run(study, len(mine), M,
                                                           scenario_text))
    return out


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


def boundary_records(rows: list[dict]) -> list[dict]:
    """The bisection runs of ``rows`` as plain records (the runs' params and whether each
    was stable): what ``boundary_table`` reads, and what study.json's points keep of them."""
    keys = ("boundary", "series", "probe", "K_eId", "B_m", "M_m", "M_m_star", "r_c")
    return [{**{k: r[k] for k in keys}, "stable": _stable(r)}
            for r in rows if r.get("group") == "boundary"]


def boundary_table(study: Sensitivity, records: list[dict]) -> list[dict]:
    """Each bisection series against its derived limit, in numbers (``boundary_records``:
    from the runs' params and stability alone): the bracket, its half-width, whether both
    sides were observed and whether the bracket holds M_m* (``agrees``: lo < M_m* <= hi,
    both sides observed, no stable run below an unstable one)."""
    out = []
    series: dict[str, list[dict]] = {}
    for r in records:
        series.setdefault(r["series"], []).append(r)
    for mine in series.values():
        mine = sorted(mine, key=lambda r: r["probe"])
        points = [(float(r["M_m"]), bool(r["stable"])) for r in mine]
        lo, hi, inconsistent = bracket(points)
        M_star = float(mine[0]["M_m_star"])
        both = lo is not None and hi is not None
        half = (hi - lo) / (hi + lo) if both else None
        out.append({
            "boundary": mine[0]["boundary"], "K_eId": float(mine[0]["K_eId"]),
            "B_m": float(mine[0]["B_m"]), "M_m_star_kg": M_star,
            "r_c": float(mine[0]["r_c"]), "largest_unstable_M_m": lo,
            "smallest_stable_M_m": hi, "half_width": half, "runs": len(points),
            "both_sides": both, "closed": both and half <= study.boundary_tolerance,
            "inconsistent": inconsistent,
            "agrees": bool(both and lo < M_star <= hi and not inconsistent),
            "points": [[M, ok] for M, ok in points]})
    return out


def _boundary_headline(b: dict) -> dict:
    verdict = "yes" if b["agrees"] else "no"
    if not b["both_sides"]:
        verdict += " (one side not observed)"
    elif not b["closed"]:
        verdict += " (not closed)"
    if b["inconsistent"]:
        verdict += " (stable below an unstable point)"
    return {"period": b["boundary"], "K_eId": short(b["K_eId"]),
            "derived M_m* [kg]": short(b["M_m_star_kg"], 4), "r_c": short(b["r_c"]),
            "largest unstable M_m": short(b["largest_unstable_M_m"], 4),
            "smallest stable M_m": short(b["smallest_stable_M_m"], 4),
            "bracket +- [%]": short(None if b["half_width"] is None else 100 * b["half_width"]),
            "runs": str(b["runs"]),
            "agrees": verdict}


def analyze(study: Sensitivity, rows: list[dict], runs: list[PlannedRun],
            folder: Path) -> Analysis:
    """One-at-a-time curves, the K_eId x M_m map and the bisection brackets against the
    derived limit M_m* (``boundary_table``; docs/DESIGN.md §6), m the task-space mass of
    the first run's scenario (``task_space_mass``)."""

    mass = task_space_mass(runs[0].scenario_text)
    m = mass["held"]
    records = boundary_records(rows)
    boundaries = boundary_table(study, records)
    first = [b["r_c"] for b in boundaries if b["boundary"] == study.boundaries[0].label] \
        if boundaries else []
    limit = float(np.mean(first)) if first else math.nan
    rule = f"K_eId m / {limit:.3g} (derived)"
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
    for r, record in zip([r for r in rows if r["group"] == "boundary"], records, strict=True):
        # The record beside the cells: the boundary table is remade from the points alone.
        headline.append({"varied": f"boundary {r['boundary']}", "K_eId": short(r["K_eId"]),
                         "M_m": short(r["M_m"], 4), "B_m": short(r["B_m"]),
                         "stable": "yes" if record["stable"] else "no",
                         "settling [s]": short(force_settling(r["metrics"])),
                         "path RMS [mm]": short(_path_mm(r)), "record": record})
    if boundaries:
        figures["sensitivity_boundary.png"] = {"boundaries": boundaries}
    data = {"points": headline, "task_space_mass_kg": mass}
    return Analysis(rows, {**tables(study, data), **data, "figures": list(figures)}, figures)


def tables(study: Sensitivity, data: dict) -> dict:
    """The headline and the boundaries from the study's points alone: the bisection brackets
    against the derived M_m* (``boundary_table``) from the records the boundary points
    carry; without a bisection, the points themselves."""
    records = [p["record"] for p in data["points"] if "record" in p]
    boundaries = boundary_table(study, records)
    table = [_boundary_headline(b) for b in boundaries]
    return {"headline": table or data["points"], "boundaries": boundaries}
