"""The ``!Pareto`` study: SMIC(sgn) and MSMIC(tanh) at matched switching amplitude.

The same k gives about the same switching torque (``laws.sliding_mode``), across the switching
gain k and, for MSMIC, the tanh boundary epsilon; chattering (largest torque step, share of
torque power above 10 Hz) against tracking error, one Pareto front per law. SMIC's sgn has no
epsilon (eq. 26), so it gets its own, denser k axis. ``axes`` picks the tracking metric: the
object path on the circle, or joint 2 under the disturbance (``pareto_disturbance``).
"""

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
    check_controllers,
    check_positive,
    completed,
    default_controllers,
    resolve,
)
from dualarm_drake.laws.registry import IMPEDANCE_LAWS, LAWS, law_named
from dualarm_drake.laws.registry import label as law_label
from dualarm_drake.laws.sliding_mode import (
    TANH_SWITCHING_LIMIT,
    SlidingModeLaw,
    tanh_switching_ratio,
)
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.report import study_report
from dualarm_drake.scenario.loading import dump_scenario

KIND = "pareto"
"""The kind's name in ``study.json`` and its summary."""

PARETO_AXES = {
    "circle": (("pos_err_rms_m", 1e3, "object path error RMS [mm]"),
               (("dtau_max_Nm_max", "largest torque step [N m]"),
                ("tau_hf_frac_max", "torque power above 10 Hz"))),
    "disturbance": (("q_err_rms_after_rad", 1.0, "joint-2 RMS error after 2.5 s [rad]"),
                    (("dtau_max_Nm", "largest joint-2 torque step [N m]"),
                     ("tau_hf_p2p_Nm", "joint-2 torque above 10 Hz, peak-to-peak [N m]"))),
}
"""Per ``Pareto.axes``: the tracking metric (key, scale, label) and the two chattering
metrics (key, label) a pareto study plots against it."""
CHATTER_STEP_FRACTION = 0.5
"""The measured side of the Pareto study's check of ``tanh_switching_ratio``: a run switches
like sgn when its largest tick-to-tick torque step exceeds this fraction of the largest
switching amplitude max_i K_i (sgn-like switching flips K_i tanh(.) between -K_i and K_i,
steps up to 2 K_i; a smooth tanh law's steps are what the reference asks, orders smaller)."""
FIGURES = {"pareto.png": study_report.pareto_figure}
"""The figures this kind draws, each with its drawing function."""


@dc.dataclass
class Pareto(StudyBase):
    """A ``!Pareto`` study of ``diagrams/studies.yaml``."""

    controllers: list[str] = dc.field(default_factory=default_controllers)
    """Sliding-mode laws with the impedance; each replaces the base scenario's."""
    switching_gain: list[float] = dc.field(default_factory=list)
    """MSMIC's k axis [rad/s^2] (the same k on every joint)."""
    epsilon: list[float] = dc.field(default_factory=list)
    """MSMIC's tanh boundary axis."""
    smic_switching_gain: list[float] = dc.field(default_factory=list)
    """SMIC's k axis (sgn has no epsilon)."""
    axes: str = "circle"
    """Which metrics a pareto study plots (``PARETO_AXES``): ``circle`` (object path error
    against chattering) or ``disturbance`` (joint-2 error under f_d against chattering)."""


def _sliding(name: str) -> bool:
    return isinstance(LAWS.get(name), SlidingModeLaw)


def _outer_switching(law) -> bool:
    """A sliding-mode law whose switching is outside M (``K f(K M^-1 s / epsilon)``): its
    Pareto grid is (k, epsilon); an inner one's (sgn, k in rad/s^2) is k alone."""
    return isinstance(law, SlidingModeLaw) and law.outer is not None


def _tanh_law(name: str) -> bool:
    """A law whose switching is eq. 29's outer tanh (``tanh_switching_ratio`` applies)."""
    law = LAWS.get(name)
    return isinstance(law, SlidingModeLaw) and law.outer == "tanh"


def check(s: Pareto, fail: Fail) -> None:
    """The fields' values (``kinds.load_study`` has checked the keys)."""
    check_controllers(s.controllers, fail)
    if s.axes not in PARETO_AXES:
        fail("axes", f"unknown axes '{s.axes}' (known: {', '.join(PARETO_AXES)})")
    laws = [law_named(c) for c in s.controllers]
    if any(not isinstance(law, SlidingModeLaw) or not law.uses_impedance for law in laws):
        fail("controllers", "a pareto study compares sliding-mode laws with the impedance "
             f"({', '.join(n for n in IMPEDANCE_LAWS if _sliding(n))})")
    if any(_outer_switching(law) for law in laws):
        check_positive("switching_gain", s.switching_gain, KIND, fail)
        check_positive("epsilon", s.epsilon, KIND, fail)
    if any(not _outer_switching(law) for law in laws):
        check_positive("smic_switching_gain", s.smic_switching_gain, KIND, fail)


def plan(study: Pareto, scenario_text: str = "{}") -> list[PlannedRun]:
    """Per law its grid: (k, epsilon) for an outer (tanh) law, k alone for sgn."""
    runs: list[PlannedRun] = []
    base = resolve(study, "base", scenario_text=scenario_text, allow_unstable=True).station
    n_q = len(base.q_start_a) + len(base.q_start_b)  # one switching gain per joint of the pair
    for law in study.controllers:
        if not _outer_switching(law_named(law)):
            grid = [(k, None) for k in study.smic_switching_gain]
        else:
            grid = [(k, e) for k in study.switching_gain for e in study.epsilon]
        for i, (k, eps) in enumerate(grid):
            sm: dict = {"switching_gain": [float(k)] * n_q}
            if eps is not None:
                sm["epsilon"] = float(eps)
            name = f"{law}_{i:03d}"
            s = resolve(study, name, {"controller": law}, {"controller": sm},
                        scenario_text=scenario_text)
            runs.append(PlannedRun(name, {"controller": law, "k": k, "epsilon": eps},
                                   dump_scenario(s)))
    return runs


def pareto_front(points: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points (minimising both columns), sorted by column 0."""
    finite = np.flatnonzero(np.all(np.isfinite(points), axis=1))
    front = [i for i in finite
             if not any(np.all(points[j] <= points[i]) and np.any(points[j] < points[i])
                        for j in finite)]
    return np.asarray(sorted(front, key=lambda i: points[i, 0]), dtype=int)


def switching_prediction(scenario_text: str) -> tuple[float, float]:
    """(``sliding_mode.tanh_switching_ratio``, the largest K_i [N m]) of an MSMIC run's
    scenario at q_start, the larger of the two arms' (the controller's model, the law's K,
    epsilon and eta, the control period)."""
    sc = load_scenario(None, None, scenario_text, validate=False)
    model = DualArmModel(sc.station, sc.model_error)
    M = model.evaluate(np.concatenate([sc.station.q_start_a, sc.station.q_start_b]),
                       np.zeros(2 * model.n_arm)).M
    K = sc.law.switching_gains(sc.controller, M)
    sm = sc.controller
    ratio = max(tanh_switching_ratio(M[b, b], K[b], sm.epsilon, sm.eta, sc.control_period)
                for b in (slice(0, model.n_arm), slice(model.n_arm, 2 * model.n_arm)))
    return ratio, float(np.max(K))


def _spread(x: list[float], scale: float = 1.0) -> str:
    return f"{short(min(x) * scale)} / {short(np.median(x) * scale)} / {short(max(x) * scale)}"


def analyze(study: Pareto, rows: list[dict], runs: list[PlannedRun], folder: Path) -> Analysis:
    """Pareto fronts per law, the headline table (min / median / max per law) and, for MSMIC
    on the circle, the predicted sgn-like switching (``switching_prediction``, from each run's
    scenario) against the measured switching (``CHATTER_STEP_FRACTION``)."""

    (err_key, err_scale, err_label), chatter = PARETO_AXES[study.axes]
    hf_key = chatter[1][0]
    # The prediction is about the whole arm (its largest eigen-direction is a wrist's), so it
    # is checked where the chattering metrics cover every joint: on the circle.
    scenarios = {r.name: r.scenario_text for r in runs} if study.axes == "circle" else None
    points = []
    # (h lambda_max(A), max K_i) of each MSMIC run, once: each needs the controller's model.
    predicted = {r["name"]: switching_prediction(scenarios[r["name"]]) for r in rows
                 if _tanh_law(r["controller"])} if scenarios is not None else {}
    laws = []
    for law in study.controllers:
        mine = [r for r in rows if r["controller"] == law]
        err = np.array([as_float(r["metrics"].get(err_key)) * err_scale for r in mine])
        ok = np.array([completed(r) for r in mine])
        fronts = []
        for key, _ in chatter:
            y = np.array([as_float(r["metrics"].get(key)) for r in mine])
            fronts.append({"values": y,
                           "front": pareto_front(np.column_stack([np.where(ok, err, np.nan),
                                                                  y]))})
        sgn_like = (np.array([predicted[r["name"]][0] > TANH_SWITCHING_LIMIT for r in mine])
                    if _tanh_law(law) and predicted else None)
        laws.append({"label": law_label(law), "tracking": err, "complete": ok,
                     "chatter": fronts, "predicted_sgn_like": sgn_like})
        for r in mine:
            m = r["metrics"]
            point = {
                "name": r["name"], "controller": law,
                "law": law_label(law), "k": short(r["k"]),
                "epsilon": "–" if r.get("epsilon") is None else short(r["epsilon"]),
                err_label: short(as_float(m.get(err_key)) * err_scale),
                chatter[0][1]: short(m.get(chatter[0][0])), chatter[1][1]: short(m.get(hf_key)),
                "run": "complete" if completed(r) else f"stopped: {m.get('stopped_by', '?')}",
                "complete": completed(r),
                # The measured values the tables are made of (``tables``), unrounded.
                "values": {key: _num(m.get(key)) for key in (err_key, *(k for k, _ in chatter))},
            }
            if _tanh_law(law) and predicted:
                ratio, k_max = predicted[r["name"]]
                point["h λmax(A) (eq. 29 linearised)"] = short(ratio)
                point["predicted sgn-like"] = "yes" if ratio > TANH_SWITCHING_LIMIT else "no"
                step = as_float(m.get(chatter[0][0]))
                point["switches like sgn"] = ("yes" if step > CHATTER_STEP_FRACTION * k_max
                                              else "no")
            points.append(point)
    figure = {"tracking_label": err_label, "chatter_labels": [label for _, label in chatter],
              "duration_s": as_float(rows[0]["metrics"].get("duration_s")), "laws": laws}
    return Analysis(rows, {**tables(study, {"points": points}), "points": points,
                           "figures": ["pareto.png"]}, {"pareto.png": figure})


def _num(x) -> float | None:
    """A metric for JSON: None where there is none (NaN is no JSON)."""
    x = as_float(x)
    return x if math.isfinite(x) else None


def tables(study: Pareto, data: dict) -> dict:
    """The headline (per law min / median / max over its complete runs: the worst points
    too) and the switching check, from the study's points alone (``data["points"]``)."""
    (err_key, err_scale, err_label), chatter = PARETO_AXES[study.axes]
    points = data["points"]
    best = []
    for law in study.controllers:
        all_mine = [p for p in points if p["controller"] == law]
        mine = [p for p in all_mine if p["complete"]]
        if not mine:
            best.append({"law": law_label(law), "complete runs": 0})
            continue
        row = {"law": law_label(law), "complete runs": f"{len(mine)} / {len(all_mine)}",
               f"{err_label} min / median / max": _spread(
                   [as_float(p["values"][err_key]) for p in mine], err_scale)}
        for key, label in chatter:
            row[f"{label} min / median / max"] = _spread(
                [as_float(p["values"][key]) for p in mine])
        best.append(row)
    check = None
    mm = [p for p in points if "predicted sgn-like" in p]
    if mm:
        pred = [p["predicted sgn-like"] == "yes" for p in mm]
        seen = [p["switches like sgn"] == "yes" for p in mm]
        check = {"points": len(mm),
                 "both": sum(a and b for a, b in zip(pred, seen, strict=True)),
                 "predicted only": sum(a and not b for a, b in zip(pred, seen, strict=True)),
                 "measured only": sum(b and not a for a, b in zip(pred, seen, strict=True)),
                 "limit": TANH_SWITCHING_LIMIT, "step_fraction": CHATTER_STEP_FRACTION}
    return {"headline": best, "switching_check": check}
