"""The ``!Comparison`` study: every law fairly tuned by one rule, then judged side by side.

Stage 1 (``plan``) sweeps each law's own gains on the circle (``LawGrid``: the config fields
the law's module names as its gains, each value on every joint for a per-joint field). One
rule (``TuningRule``) picks each law's operating point from its own runs: the least object
path RMS among the runs that complete, keep the largest tick-to-tick torque step after the
start transient at most ``max_torque_step_Nm`` and keep the squeeze within ``squeeze_band``
of its target from ``squeeze_after_s`` on. A law that no run of which meets the rule is
reported as such (a law without a squeeze fails the squeeze criterion by design), and its
point is the least path RMS among the runs that meet what it can (none: all its completed
runs). Stage 2 (``plan_next``) runs that tuning unchanged in the disturbance test (joint 2
under f_d, Figs. 17-19) and on ``samples`` shared robustness draws (the same seeds for every
law, so the comparisons are paired). ``analyze`` returns one row per law, the paired tests
against the reference law and the figures' data (every Pareto front, each law's chatter
spectrum).
"""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field types.

import dataclasses as dc
import itertools
import math
from pathlib import Path

import numpy as np

from dualarm_drake.analysis import study_stats
from dualarm_drake.analysis.metrics import CHATTER_STEP_NM
from dualarm_drake.analysis.study_stats import as_float, short
from dualarm_drake.app.studies.common import (
    Analysis,
    Fail,
    PlannedRun,
    StudyBase,
    completed,
    resolve,
    squeeze_error,
)
from dualarm_drake.base import reading
from dualarm_drake.laws.registry import LAWS, law_named
from dualarm_drake.laws.registry import label as law_label
from dualarm_drake.report import study_report
from dualarm_drake.robot.layouts import N_Q
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.scenario.stochastic import draw_scenarios

KIND = "comparison"
"""The kind's name in ``study.json`` and its summary."""
FIGURES = {"comparison.png": study_report.comparison_figure}
"""The figures this kind draws, each with its drawing function."""
SPECTRUM_JOINT = 1
"""The joint whose torque spectrum the figure shows (A2, the paper's Figs. 13 and 17-19)."""


@dc.dataclass
class LawGrid:
    """One law and its own gains to sweep."""

    law: str = "msmic_tanh"
    gains: dict[str, list[float]] = dc.field(default_factory=dict)
    """Config field -> values; a per-joint field gets each value on every joint. The grid is
    the product of the fields' values (an empty mapping: the law's scenario values alone)."""


@dc.dataclass
class TuningRule:
    """The one rule that picks every law's operating point, and the success criterion of the
    robustness draws (the same thresholds)."""

    max_torque_step_Nm: float = CHATTER_STEP_NM
    """Largest tick-to-tick torque step after the start transient (metrics' 0.2 s): the
    report's chatter line (``analysis.metrics.CHATTER_STEP_NM``)."""
    squeeze_band: float = 0.05
    """The squeeze stays within this fraction of its target ..."""
    squeeze_after_s: float = 1.0
    """... from this time on."""
    path_rms_max_m: float = 0.002
    """A robustness draw succeeds with its object path RMS after 0.5 s at most this (and the
    two criteria above, and completing)."""


@dc.dataclass
class Ablation:
    """One term of a law, judged by the two laws that differ in it alone."""

    term: str = ""
    with_law: str = "msmic_tanh"
    """The law with the term ..."""
    without_law: str = "msmic_no_eta"
    """... and the law without it (everything else the same)."""


@dc.dataclass
class Comparison(StudyBase):
    """A ``!Comparison`` study of ``diagrams/studies.yaml``."""

    laws: list[LawGrid] = dc.field(default_factory=list)
    """Every law compared, with its own grid; the first is the reference of the paired
    tests."""
    rule: TuningRule = dc.field(default_factory=TuningRule)
    disturbance_file: str = "disturbance.yaml"
    """The disturbance test (relative to the studies file's folder) ..."""
    disturbance_name: str = "msmic_tanh"
    """... and its scenario; each law's tuned gains replace its controller's."""
    robustness_text: str = "{}"
    """The uncertainty of the robustness draws (YAML with distributions), over the circle."""
    samples: int = 20
    """Robustness draws per law, the same draws for every law (``--samples`` replaces it)."""
    seed: int = 1
    """Draw i uses seed + i (``--seed`` replaces it)."""
    ablations: list[Ablation] = dc.field(default_factory=list)
    """The terms to attribute: each compares two of ``laws`` at their operating points."""


def check(s: Comparison, fail: Fail) -> None:
    """The fields' values (``kinds.load_study`` has checked the keys)."""
    if not s.laws:
        fail("laws", "needs at least one law")
    names = [g.law for g in s.laws]
    for grid in s.laws:
        if grid.law not in LAWS or not LAWS[grid.law].tracks:
            fail("laws", f"unknown or non-tracking law '{grid.law}' (known: "
                 f"{', '.join(n for n, law in LAWS.items() if law.tracks)})")
        fields = {f.name for f in dc.fields(LAWS[grid.law].config)}
        for key, values in grid.gains.items():
            if key not in fields:
                fail("laws", f"{grid.law}: '{key}' is not one of its parameters "
                     f"({', '.join(sorted(fields))})")
            if not values or not all(math.isfinite(v) for v in values):
                fail("laws", f"{grid.law}.{key}: needs finite values")
    if len(set(names)) != len(names):
        fail("laws", "a law is listed twice")
    for a in s.ablations:
        for law in (a.with_law, a.without_law):
            if law not in names:
                fail("ablations", f"{a.term}: '{law}' is not one of the study's laws")
    r = s.rule
    if not (r.max_torque_step_Nm > 0 and 0 < r.squeeze_band < 1 and r.squeeze_after_s >= 0
            and r.path_rms_max_m > 0):
        fail("rule", "thresholds must be positive (squeeze_band in (0, 1))")
    if s.samples < 1:
        fail("samples", f"must be positive, got {s.samples}")
    if not 0 <= s.seed < 2**32:
        fail("seed", f"must be in 0..{2**32 - 1}, got {s.seed}")


def _points(grid: LawGrid) -> list[dict[str, float]]:
    keys = list(grid.gains)
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(grid.gains[k] for k in keys))]


def config_text(law: str, point: dict[str, float], n_q: int) -> dict:
    """``{controller: {...}}`` setting ``point`` on ``law``'s config: a per-joint field gets
    the value on every joint (``n_q``), another list field on every entry, a flag is set by
    a non-zero value."""
    config = law_named(law).config()
    out: dict = {}
    for key, value in point.items():
        default = getattr(config, key)
        if isinstance(default, bool):
            out[key] = bool(value)
        elif isinstance(default, list):
            # A default sized for the pair of the default arm is per joint: the study's.
            out[key] = [float(value)] * (n_q if len(default) == N_Q else len(default))
        else:
            out[key] = float(value)
    return {"controller": out}


def joint_count(study: StudyBase, scenario_text: str) -> int:
    """The base scenario's joint count (both arms)."""
    base = resolve(study, "base", scenario_text=scenario_text)
    return len(base.station.q_start_a) + len(base.station.q_start_b)


def plan(study: Comparison, scenario_text: str = "{}") -> list[PlannedRun]:
    """Stage 1: each law's grid on the circle (``tune_<law>_<i>``)."""
    runs = []
    n_q = joint_count(study, scenario_text)
    for grid in study.laws:
        for i, point in enumerate(_points(grid)):
            name = f"tune_{grid.law}_{i:03d}"
            s = resolve(study, name, {"controller": grid.law},
                        config_text(grid.law, point, n_q), scenario_text=scenario_text)
            runs.append(PlannedRun(name, {"controller": grid.law, "stage": "tune", **point},
                                   dump_scenario(s)))
    return runs


def _tuning_rows(rows: list[dict], law: str) -> list[dict]:
    return [r for r in rows if r.get("stage") == "tune" and r["controller"] == law]


def judge(study: Comparison, row: dict, folder: Path) -> dict[str, bool]:
    """The rule's criteria for one circle run (``TuningRule``), each True or False. The
    squeeze is the true one (``F_eI_true`` under sensor noise), from ``squeeze_after_s``."""
    rule, m = study.rule, row["metrics"]
    err, target = squeeze_error(folder, row, rule.squeeze_after_s)
    return {
        "completes": completed(row),
        "torque_step": as_float(m.get("dtau_max_Nm_max")) <= rule.max_torque_step_Nm,
        "squeeze": bool(err <= rule.squeeze_band * abs(target)),
        "path": as_float(m.get("pos_err_rms_after_m")) <= rule.path_rms_max_m,
    }


RULE_KEYS = ("torque_step", "squeeze")
"""The rule's criteria a tuning run can meet or not (beyond completing)."""


def _choose(judged: list[tuple[object, dict, float]]) -> tuple[object, list[str]]:
    """The rule's pick among completed runs, each (run, its criteria, its path RMS): the
    least path RMS among those meeting every criterion; failing that, among those meeting
    the most of them. Returns (the run, the criteria it fails)."""
    best = max(sum(j[k] for k in RULE_KEYS) for _, j, _ in judged)
    pool = [(r, j, e) for r, j, e in judged if sum(j[k] for k in RULE_KEYS) == best]
    run, j, _ = min(pool, key=lambda rje: rje[2])
    return run, [k for k in RULE_KEYS if not j[k]]


def operating_point(study: Comparison, rows: list[dict], law: str, folder: Path
                    ) -> tuple[dict | None, list[str]]:
    """The rule's pick among ``law``'s tuning runs (``_choose``): (its row, the criteria no
    run of the law meets)."""
    mine = [r for r in _tuning_rows(rows, law) if completed(r)]
    if not mine:
        return None, ["completes"]
    return _choose([(r, judge(study, r, folder), as_float(r["metrics"].get("pos_err_rms_m")))
                    for r in mine])


def _gains(row: dict, grid: LawGrid) -> dict[str, float]:
    return {k: float(row[k]) for k in grid.gains}


def plan_next(study: Comparison, rows: list[dict], runs: list[PlannedRun], folder: Path,
              scenario_text: str = "{}") -> list[PlannedRun]:
    """Stage 2 of each law whose tuning runs are all in (``rows`` with their metrics) and
    whose stage 2 is not among ``runs`` yet: the law at its operating point in the
    disturbance test (``dist_<law>``) and on the shared robustness draws (``rob_<law>_<i>``,
    seed + i for every law)."""
    planned = {r.name for r in runs}
    finished = {r["name"] for r in rows if r.get("metrics")}
    n_q = joint_count(study, scenario_text)
    disturbance = dc.replace(study, scenario_file=study.disturbance_file,
                             scenario_name=study.disturbance_name, scenario_text="{}")
    out = []
    for grid in study.laws:
        tuning = [r.name for r in runs if r.params.get("stage") == "tune"
                  and r.params["controller"] == grid.law]
        if f"rob_{grid.law}_000" in planned or not set(tuning) <= finished:
            continue
        row, _ = operating_point(study, rows, grid.law, folder)
        if row is None:
            continue
        point = _gains(row, grid)
        config = config_text(grid.law, point, n_q)
        params = {"controller": grid.law, **point}
        if not law_named(grid.law).object_level:  # the joint test has no cube to read
            s = resolve(disturbance, f"dist_{grid.law}", {"controller": grid.law}, config,
                        scenario_text=scenario_text)
            out.append(PlannedRun(f"dist_{grid.law}", {**params, "stage": "disturbance"},
                                  dump_scenario(s)))
        base = resolve(study, f"rob_{grid.law}", {"controller": grid.law}, config,
                       study.robustness_text, scenario_text=scenario_text)
        for i, (seed_i, resolved, _) in enumerate(draw_scenarios(base, study.samples,
                                                                 study.seed)):
            out.append(PlannedRun(f"rob_{grid.law}_{i:03d}",
                                  {**params, "stage": "robustness", "random_seed": seed_i},
                                  dump_scenario(resolved)))
    return out


def _torque_spectrum(folder: Path, row: dict) -> tuple[list[float], list[float]] | None:
    """The one-sided power spectrum of joint ``SPECTRUM_JOINT``'s torque after the start
    transient, averaged over 1 s segments (Welch, Hann window): (frequencies [Hz], power
    [N^2 m^2 / Hz])."""
    path = folder / "runs" / row["name"] / "log.npz"
    if not completed(row) or not path.exists():
        return None
    logs = reading.read_logs(path, ("t", "tau"))
    t, tau = logs["t"], logs["tau"][:, SPECTRUM_JOINT]
    dt = float(t[1] - t[0])
    keep = t >= as_float(row["metrics"].get("transient_s"))
    x = tau[keep] - np.mean(tau[keep])
    n = int(round(1.0 / dt))
    if len(x) < n:
        return None
    window = np.hanning(n)
    segments = [x[k:k + n] * window for k in range(0, len(x) - n + 1, n // 2)]
    power = np.mean([np.abs(np.fft.rfft(s)) ** 2 for s in segments], axis=0)
    power *= 2.0 * dt / np.sum(window ** 2)
    f = np.fft.rfftfreq(n, dt)
    return [float(v) for v in f[1:]], [float(v) for v in power[1:]]


def _num(x) -> float | None:
    """A number for JSON: None where there is none (NaN is no JSON)."""
    x = as_float(x)
    return x if math.isfinite(x) else None


def _mm(x) -> str:
    return short(as_float(x) * 1e3)


def _wall_per_10s(row: dict) -> float | None:
    m = row["metrics"]
    return _num(as_float(m.get("wall_time_s")) * 10.0 / as_float(m.get("duration_s")))


def _point(study: Comparison, row: dict, grid: LawGrid, folder: Path) -> dict:
    """One run's record in ``study.json``: its law, stage, gains and every measured value the
    tables are made of (``tables``)."""
    m = row["metrics"]
    stage = row.get("stage")
    point = {"name": row["name"], "controller": row["controller"], "stage": stage,
             **_gains(row, grid), "status": row.get("status"), "complete": completed(row),
             "wall_per_10s_s": _wall_per_10s(row)}
    if stage == "disturbance":
        why = str(row.get("message", "")).split("make_controller: ")[-1]
        return {**point, "q_err_rms_after_rad": _num(m.get("q_err_rms_after_rad")),
                "why_not_run": why if row.get("status") == "failed" else None}
    j = judge(study, row, folder) if completed(row) or stage == "robustness" else {}
    err, _ = squeeze_error(folder, row, study.rule.squeeze_after_s)
    point.update({
        "path_rms_mm": _num(as_float(m.get("pos_err_rms_m")) * 1e3),
        "path_max_mm": _num(as_float(m.get("pos_err_max_m")) * 1e3),
        "path_rms_after_mm": _num(as_float(m.get("pos_err_rms_after_m")) * 1e3),
        "squeeze_err_N": _num(err), "settling_s": _num(m.get("fI_settling_time_s")),
        "torque_step_Nm": _num(m.get("dtau_max_Nm_max")),
        "torque_hf_frac": _num(m.get("tau_hf_frac_max")),
        **{f"meets_{k}": v for k, v in j.items()}})
    if stage == "robustness":
        point["random_seed"] = row.get("random_seed")
    return point


def analyze(study: Comparison, rows: list[dict], runs: list[PlannedRun],
            folder: Path) -> Analysis:
    """Every run's point (``_point``), the tables of those points alone (``tables``), every
    Pareto front and each law's chatter spectrum."""
    grids = {g.law: g for g in study.laws}
    points = [_point(study, r, grids[r["controller"]], folder) for r in rows
              if r["controller"] in grids and r.get("stage") in ("tune", "robustness",
                                                                  "disturbance")]
    fronts, spectra = [], []
    for grid in study.laws:
        law = grid.law
        tuning = _tuning_rows(rows, law)
        fronts.append({"label": law_label(law), "points": [
            (as_float(r["metrics"].get("dtau_max_Nm_max")),
             as_float(r["metrics"].get("pos_err_rms_m")) * 1e3)
            for r in tuning if completed(r)]})
        row, _ = operating_point(study, rows, law, folder)
        if row is None:
            continue
        fronts[-1]["chosen"] = (as_float(row["metrics"].get("dtau_max_Nm_max")),
                                as_float(row["metrics"].get("pos_err_rms_m")) * 1e3)
        spectrum = _torque_spectrum(folder, row)
        if spectrum is not None:
            spectra.append({"label": law_label(law), "f": spectrum[0], "power": spectrum[1]})
    return Analysis(rows, {**tables(study, {"points": points}), "points": points,
                           "figures": ["comparison.png"], "rule": dc.asdict(study.rule),
                           "samples": study.samples, "seed": study.seed},
                    {"comparison.png": {"fronts": fronts, "spectra": spectra,
                                        "step_limit": study.rule.max_torque_step_Nm}})


def _disturbance_text(law: str, dist: dict | None) -> str:
    """The joint-2 RMS [mrad] of a law's disturbance run, or why there is none (a law that
    needs the cube's sensing or the tools' targets cannot run the cube-less joint test)."""
    if law_named(law).object_level:
        return "not run: an object-level law, and the joint test has no cube"
    if dist is not None and dist["complete"]:
        return short(as_float(dist["q_err_rms_after_rad"]) * 1e3)
    if dist is not None and dist["status"] == "failed":
        return f"not run: {dist['why_not_run']}" if dist["why_not_run"] else "failed"
    return "–"


def tables(study: Comparison, data: dict) -> dict:
    """One row per law at its operating point (the rule's pick among its tuning points), the
    paired tests against the first law on the shared robustness draws and the ablations,
    from the study's points alone (``data["points"]``)."""
    points = data["points"]
    headline, paired = [], []
    reference = study.laws[0].law
    outcomes: dict[str, dict] = {}
    meets = ("completes", "torque_step", "squeeze", "path")
    for grid in study.laws:
        law = grid.law
        tuning = [p for p in points if p["controller"] == law and p["stage"] == "tune"
                  and p["complete"]]
        if not tuning:
            headline.append({"law": law_label(law), "operating point": "none completed"})
            continue
        chosen, fails = _choose([(p, {k: p[f"meets_{k}"] for k in RULE_KEYS},
                                  as_float(p["path_rms_mm"])) for p in tuning])
        dist = next((p for p in points if p["controller"] == law
                     and p["stage"] == "disturbance"), None)
        robust = [p for p in points if p["controller"] == law and p["stage"] == "robustness"]
        success = np.array([all(p[f"meets_{k}"] for k in meets) for p in robust], bool)
        outcomes[law] = {
            "success": success,
            "path": np.array([as_float(p["path_rms_after_mm"]) for p in robust]),
            "chosen": chosen,
            "disturbance": (as_float(dist["q_err_rms_after_rad"])
                            if dist is not None and dist["complete"] else math.nan)}
        note = ("meets the rule" if not fails else "fails the rule: " + ", ".join(fails)
                + (" (no squeeze by design)" if "squeeze" in fails
                   and not law_named(law).squeezes else ""))
        headline.append({
            "law": law_label(law),
            "operating point": ", ".join(f"{k} {short(chosen[k])}" for k in grid.gains)
            or "as the scenario",
            "rule": note,
            "path RMS / max [mm]": f"{short(chosen['path_rms_mm'])} / "
                                   f"{short(chosen['path_max_mm'])}",
            "squeeze error after 1 s [N]": short(chosen["squeeze_err_N"]),
            "settling [s]": short(chosen["settling_s"]),
            "torque step [N m]": short(chosen["torque_step_Nm"]),
            "power above 10 Hz": short(chosen["torque_hf_frac"]),
            "joint-2 RMS, disturbance [mrad]": _disturbance_text(law, dist),
            "robust success [95 % CI]": study_stats.rate_text(int(success.sum()),
                                                               len(success)),
            # The median over the law's runs at its point: one run's wall time is at the
            # mercy of whatever else the machine runs.
            "wall per 10 s [s]": short(float(np.nanmedian([
                as_float(p["wall_per_10s_s"]) for p in [chosen, *robust]]))),
        })
    attribution = _attribution(study, outcomes)
    ref = outcomes.get(reference)
    for law, out in outcomes.items():
        if law == reference or ref is None or len(out["success"]) != len(ref["success"]):
            continue
        p_success = study_stats.mcnemar_exact(ref["success"], out["success"])
        p_path = study_stats.sign_test(ref["path"], out["path"])
        paired.append({"law": law_label(law), "against": law_label(reference),
                       "draws": len(out["success"]),
                       "success: McNemar p": short(p_success),
                       "path RMS: sign test p": short(p_path),
                       "path RMS: median difference [mm]": short(float(np.nanmedian(
                           out["path"] - ref["path"])))})
    return {"headline": headline, "tables": [
        ("Paired on the shared robustness draws (two-sided exact tests)", paired),
        ("Which term does the work: the two laws that differ in it alone, each at its own "
         "operating point (with / without the term)", attribution)]}


def _effect(with_value: float, without_value: float, better: str, worse: str) -> str:
    """``with`` against ``without``: the ratio, and which way the term moves it (lower is
    better); "no clear effect" within a factor of 1.25."""
    if not (math.isfinite(with_value) and math.isfinite(without_value)) or \
            min(with_value, without_value) <= 0:
        return "–"
    ratio = without_value / with_value
    if 1 / 1.25 <= ratio <= 1.25:
        return f"no clear effect ({short(ratio)}x)"
    return f"{better} {short(ratio)}x" if ratio > 1 else f"{worse} {short(1 / ratio)}x"


def _attribution(study: Comparison, outcomes: dict) -> list[dict]:
    """Per ablation: the term's effect on tracking (circle path RMS, joint 2 under f_d),
    chatter (largest torque step, power above 10 Hz) and robustness (success, McNemar)."""
    out = []
    for a in study.ablations:
        w, wo = outcomes.get(a.with_law), outcomes.get(a.without_law)
        if w is None or wo is None:
            continue
        cw, cwo = w["chosen"], wo["chosen"]

        def pair(key: str, cw=cw, cwo=cwo) -> tuple[float, float]:
            return as_float(cw[key]), as_float(cwo[key])

        path, step = pair("path_rms_mm"), pair("torque_step_Nm")
        hf = pair("torque_hf_frac")
        out.append({
            "term": a.term, "with / without": f"{law_label(a.with_law)} / "
                                               f"{law_label(a.without_law)}",
            "circle path RMS [mm]": f"{short(path[0])} / {short(path[1])}",
            "tracking": _effect(path[0], path[1], "improves", "worsens"),
            "joint-2 RMS [mrad]": f"{short(w['disturbance'] * 1e3)} / "
                                  f"{short(wo['disturbance'] * 1e3)}",
            "tracking under f_d": _effect(w["disturbance"], wo["disturbance"], "improves",
                                          "worsens"),
            "torque step [N m]": f"{short(step[0])} / {short(step[1])}",
            "chatter (step)": _effect(step[0], step[1], "reduces", "raises"),
            "power above 10 Hz": f"{short(hf[0])} / {short(hf[1])}",
            "robust success": f"{int(w['success'].sum())}/{len(w['success'])} / "
                              f"{int(wo['success'].sum())}/{len(wo['success'])}",
            "McNemar p": (short(study_stats.mcnemar_exact(w["success"], wo["success"]))
                          if len(w["success"]) == len(wo["success"]) else "–"),
        })
    return out
