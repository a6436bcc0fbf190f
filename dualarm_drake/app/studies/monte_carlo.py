"""The ``!MonteCarlo`` study (``robustness``): seeded draws of the scenario's uncertainty
(``scenario.stochastic``) per controller, each controller's own nominal run, the success
rates and the degradation against the nominal with their intervals, the attribution of the
outcomes to the drawn factors, and the empirical CDFs of the metrics."""

# No "from __future__ import annotations": Drake's yaml_load_typed reads the field types.

import dataclasses as dc
import json
import math
import typing
from pathlib import Path

import numpy as np

from dualarm_drake.analysis import study_stats
from dualarm_drake.analysis.study_stats import as_float, short
from dualarm_drake.app.studies.comparison import TuningRule, config_text, joint_count
from dualarm_drake.app.studies.common import (
    Analysis,
    Fail,
    PlannedRun,
    StudyBase,
    check_controllers,
    completed,
    default_controllers,
    resolve,
    squeeze_error,
)
from dualarm_drake.laws.registry import label as law_label
from dualarm_drake.laws.registry import law_named
from dualarm_drake.report import study_report
from dualarm_drake.scenario.loading import dump_scenario, parse_yaml
from dualarm_drake.scenario.schema import Scenario
from dualarm_drake.scenario.stochastic import draw_scenarios

KIND = "monte_carlo"
"""The kind's name in ``study.json`` and its summary."""
UNCERTAIN_KEYS = ("model_error", "sensor_noise", "control_delay_ticks", "initial_offset")
"""Scenario keys a Monte Carlo study's uncertainty lives in (``MonteCarlo.uncertain``)."""
NOMINAL_KEEPS = ("sensor_noise.stddev",)
"""What of the uncertainty a nominal run keeps (``MonteCarlo.nominal_keeps``): the white
noise is how the sensor reads, not an error of the model, the delay, the start or the
sensor's calibration (its bias)."""
CDF_METRICS = (
    ("pos_err_rms_after_m", 1e3, "object path error RMS after 0.5 s [mm]"),
    ("squeeze_err_N", 1.0, "largest squeeze error after force_after_s (true force) [N]"),
    ("dtau_max_Nm_max", 1.0, "largest torque step [N m]"),
    ("tau_hf_frac_max", 1.0, "torque power above 10 Hz"),
)
"""The metrics whose empirical CDFs the figure shows: (key, scale, label)."""
LOG_SCALE = ("dtau_max_Nm_max", "pos_err_rms_after_m", "squeeze_err_N")
"""The CDFs drawn on a log axis."""
FIGURES = {"robustness_cdf.png": study_report.robustness_figure}
"""The figures this kind draws, each with its drawing function."""


@dc.dataclass
class SuccessConfig:
    """When a Monte Carlo run counts as a success: every criterion, the same for every law
    (the comparison study's tuning rule, ``comparison.TuningRule``, gives the thresholds)."""

    path_rms_max_m: float = TuningRule.path_rms_max_m
    """Object path error RMS after the start transient (metrics ``pos_err_rms_after_m``)."""
    force_band: float = TuningRule.squeeze_band
    """The squeeze (true, not the noisy reading) stays within this fraction of F_eId ..."""
    force_after_s: float = TuningRule.squeeze_after_s
    """... from this time to the end (its settling time is at most this). A law with no
    squeeze of its own (IFC) fails this criterion."""
    torque_step_max_Nm: float = TuningRule.max_torque_step_Nm
    """Largest tick-to-tick torque step after the start transient (metrics
    ``dtau_max_Nm_max``): the report's chatter line."""
    max_saturation_s: float = 0.0
    """Seconds any joint may spend at its effort limit (0: none)."""
    degradation_max: float = 2.0
    """Relative score: a run keeps its controller's nominal performance when its path error
    and its largest torque step are at most this many times the nominal run's, and its
    squeeze error after ``force_after_s`` at most the nominal's plus ``force_band`` F_eId."""


@dc.dataclass
class MonteCarlo(StudyBase):
    """A ``!MonteCarlo`` study of ``diagrams/studies.yaml``."""

    controllers: list[str] = dc.field(default_factory=default_controllers)
    """Each replaces the base scenario's controller."""
    gains: dict[str, dict[str, float]] = dc.field(default_factory=dict)
    """Each controller's operating point: config field -> value (a per-joint field gets it
    on every joint, as the comparison study sets its grid). The shipped study states the
    points the comparison's tuning rule chose (a test checks they are
    docs/study_comparison.json's)."""
    samples: int = 200
    """Draws per controller (``--samples`` replaces it)."""
    seed: int = 0
    """Draw i uses seed + i (``--seed`` replaces it); the nominal runs use seed + samples,
    a seed no draw has, the same for every controller."""
    success: SuccessConfig = dc.field(default_factory=SuccessConfig)
    uncertain: list[str] = dc.field(default_factory=lambda: list(UNCERTAIN_KEYS))
    """The scenario_text keys that hold the uncertainty: the nominal run of each controller
    (its own reference for the degradation scores) is the study without them, except
    ``nominal_keeps``."""
    nominal_keeps: list[str] = dc.field(default_factory=lambda: list(NOMINAL_KEEPS))
    """Dotted scenario keys of the uncertainty the nominal run keeps: the sensor's white
    noise, so a draw is compared with a nominal that reads the same kind of sensor."""


def check(s: MonteCarlo, fail: Fail) -> None:
    """The fields' values (``kinds.load_study`` has checked the keys)."""
    check_controllers(s.controllers, fail)
    if s.samples < 1:
        fail("samples", f"must be positive, got {s.samples}")
    if not 0 <= s.seed < 2**32:
        fail("seed", f"must be in 0..{2**32 - 1}, got {s.seed}")
    if not s.success.path_rms_max_m > 0 or not 0 < s.success.force_band < 1:
        fail("success", "path_rms_max_m must be positive and force_band in (0, 1)")
    if not s.success.degradation_max >= 1:
        fail("success", "degradation_max must be at least 1")
    if not s.success.torque_step_max_Nm > 0:
        fail("success", "torque_step_max_Nm must be positive")
    for key in s.uncertain:
        if key not in typing.get_type_hints(Scenario):
            fail("uncertain", f"'{key}' is not a scenario key")
    for key in s.nominal_keeps:
        if key.split(".")[0] not in s.uncertain:
            fail("nominal_keeps", f"'{key}' is not under one of the uncertain keys")
    for law, point in s.gains.items():
        if law not in s.controllers:
            fail("gains", f"'{law}' is not one of the study's controllers")
        fields = {f.name for f in dc.fields(law_named(law).config)}
        for key, value in point.items():
            if key not in fields:
                fail("gains", f"{law}: '{key}' is not one of its parameters "
                     f"({', '.join(sorted(fields))})")
            if not math.isfinite(value):
                fail("gains", f"{law}.{key}: must be finite, got {value}")


def _compact(value):
    """A drawn value for a table cell: a float, or a list as a short JSON string."""
    if isinstance(value, list):
        return json.dumps([round(v, 6) for v in value])
    return value


def _kept(text: str, keys: list[str]) -> dict:
    """The entries of the YAML mapping ``text`` at the dotted ``keys`` (those it has), as a
    nested mapping."""
    root = parse_yaml(text, "scenario_text") or {}
    out: dict = {}
    for key in keys:
        *parents, leaf = key.split(".")
        node, dst = root, out
        for p in parents:
            node = node.get(p) if isinstance(node, dict) else None
            dst = dst.setdefault(p, {})
        if isinstance(node, dict) and leaf in node:
            dst[leaf] = node[leaf]
    return out


def nominal_seed(study: MonteCarlo) -> int:
    """The nominal runs' ``random_seed`` (their sensor noise): seed + samples, the seed after
    the draws', the same for every controller (so their nominals read the same noise)."""
    return study.seed + study.samples


def plan(study: MonteCarlo, scenario_text: str = "{}") -> list[PlannedRun]:
    """Per controller at its operating point (``gains``): its nominal run (the uncertainty
    off but ``nominal_keeps``, seed ``nominal_seed``), its ideal run (no uncertainty at all),
    then ``samples`` draws from seed ``seed``."""
    runs: list[PlannedRun] = []
    joints = joint_count(study, scenario_text)
    for law in study.controllers:
        point = study.gains.get(law, {})
        config = config_text(law, point, joints)
        base = resolve(study, law, {"controller": law}, config, scenario_text=scenario_text)
        kept = {"random_seed": nominal_seed(study),
                **_kept(study.scenario_text, study.nominal_keeps)}
        nominal = resolve(study, f"{law}_nominal", {"controller": law}, config, kept,
                          scenario_text=scenario_text, without=study.uncertain)
        ideal = resolve(study, f"{law}_ideal", {"controller": law}, config,
                        scenario_text=scenario_text, without=study.uncertain)
        params = {"controller": law, **{f"gain.{k}": v for k, v in point.items()}}
        runs.append(PlannedRun(f"{law}_nominal", {**params, "nominal": True,
                                                  "random_seed": nominal_seed(study)},
                               dump_scenario(nominal)))
        runs.append(PlannedRun(f"{law}_ideal", {**params, "ideal": True},
                               dump_scenario(ideal)))
        for i, (seed_i, resolved, drawn) in enumerate(draw_scenarios(base, study.samples,
                                                                     study.seed)):
            row = {**params, "random_seed": seed_i}
            row.update({f"drawn.{k}": _compact(v) for k, v in drawn.items()})
            runs.append(PlannedRun(f"{law}_{i:04d}", row, dump_scenario(resolved)))
    return runs


def has_squeeze(law: str) -> bool:
    """Whether ``law`` regulates the squeeze (IFC has no impedance model, by design)."""
    return law_named(law).squeezes


def success_flags(row: dict, crit: SuccessConfig, squeeze_err_N: float,
                  target_N: float) -> dict[str, bool | None]:
    """Each absolute success criterion of a Monte Carlo run, and their conjunction.
    ``squeeze_ok`` (the true squeeze within ``force_band`` of F_eId from ``force_after_s``,
    ``squeeze_err_N`` = its largest error there) is None for a law without a squeeze: what a
    controller lacks by design is not counted against it."""
    m = row["metrics"]
    flags: dict[str, bool | None] = {
        "completes": completed(row),
        "path_ok": as_float(m.get("pos_err_rms_after_m")) <= crit.path_rms_max_m,
        "squeeze_ok": (squeeze_err_N <= crit.force_band * abs(target_N)
                       if has_squeeze(row["controller"]) else None),
        "no_saturation": as_float(m.get("sat_time_total_s")) <= crit.max_saturation_s,
    }
    flags["success"] = all(v for v in flags.values() if v is not None)
    return flags


def keeps_nominal(row: dict, nominal: dict, crit: SuccessConfig, target_N: float) -> bool:
    """The relative score: the run completes and stays within ``degradation_max`` of its
    controller's own nominal run in path error and largest torque step, and (with a squeeze)
    within ``force_band`` F_eId of the nominal squeeze error."""
    if not completed(row):
        return False
    ok = (row["path_ratio"] <= crit.degradation_max
          and row["step_ratio"] <= crit.degradation_max)
    if has_squeeze(row["controller"]):
        ok = ok and (row["squeeze_err_N"] - nominal["squeeze_err_N"]
                     <= crit.force_band * abs(target_N))
    return bool(ok)


def _factors(rows: list[dict]) -> dict[str, np.ndarray]:
    """The drawn uncertain factors of ``rows`` as scalars (a drawn vector by its norm), and
    a random column that no run depends on: its index is the estimator's noise floor."""
    keys = sorted(k for k in rows[0] if k.startswith("drawn."))
    out = {}
    for k in keys:
        values = [json.loads(r[k]) if isinstance(r[k], str) else r[k] for r in rows]
        scalar = all(isinstance(v, int | float) for v in values)
        name = k.removeprefix("drawn.")
        out[name if scalar else f"|{name}|"] = np.array(
            [float(v) if scalar else float(np.linalg.norm(v)) for v in values])
    out["(random column)"] = np.random.default_rng(12345).uniform(size=len(rows))
    return out


def _ratio_text(x: np.ndarray) -> str:
    x = x[np.isfinite(x)]
    return f"{short(np.median(x))} / {short(np.percentile(x, 95))}" if len(x) else "–"


def _json_num(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def analyze(study: MonteCarlo, rows: list[dict], runs: list[PlannedRun],
            folder: Path) -> Analysis:
    """Per controller: absolute success rates, the degradation against its own nominal run,
    each with a Wilson 95 % interval; the attribution of the outcomes to the uncertain
    factors (first-order variance-based indices, ``study_stats.first_order_indices``); the
    empirical CDFs of the metrics. Each row gains its squeeze error, its success flags and
    its scores (``table.csv``); the logs are read from ``folder``/runs."""

    crit = study.success
    headline, degradation, attribution, cdfs = [], [], [], []
    for r in rows:
        r["squeeze_err_N"], r["squeeze_target_N"] = squeeze_error(folder, r,
                                                                   crit.force_after_s)
    for law in study.controllers:
        nominal = next((r for r in rows if r["controller"] == law and r.get("nominal")), None)
        mine = [r for r in rows if r["controller"] == law and not r.get("nominal")]
        n = len(mine)
        target = next((r["squeeze_target_N"] for r in mine if math.isfinite(
            r["squeeze_target_N"])), math.nan)
        for r in mine:
            r.update(success_flags(r, crit, r["squeeze_err_N"], target))

        def share(key: str, mine=mine, n=n) -> str:
            if any(r[key] is None for r in mine):
                return "– (none by design)"
            return study_stats.rate_text(sum(bool(r[key]) for r in mine), n)

        err = np.array([as_float(r["metrics"].get("pos_err_rms_after_m")) for r in mine])
        headline.append({
            "controller": law_label(law), "runs": n, "success [95 % CI]": share("success"),
            "completes": share("completes"),
            f"path RMS ≤ {crit.path_rms_max_m * 1e3:g} mm": share("path_ok"),
            f"squeeze in ±{crit.force_band:.0%} from {crit.force_after_s:g} s":
                share("squeeze_ok"),
            "no saturation": share("no_saturation"),
            "path RMS [mm] median / p95": f"{short(np.nanmedian(err) * 1e3)} / "
            f"{short(np.nanpercentile(err, 95) * 1e3)}" if np.isfinite(err).any() else "–",
        })
        if nominal is not None and completed(nominal):
            nm = nominal["metrics"]
            n_path = as_float(nm.get("pos_err_rms_after_m"))
            n_step = as_float(nm.get("dtau_max_Nm_max"))
            for r in mine:
                m = r["metrics"]
                r["path_ratio"] = as_float(m.get("pos_err_rms_after_m")) / n_path
                r["step_ratio"] = as_float(m.get("dtau_max_Nm_max")) / n_step
                r["keeps_nominal"] = keeps_nominal(r, nominal, crit, target)
            squeeze_up = np.array([r["squeeze_err_N"] - nominal["squeeze_err_N"]
                                   for r in mine])
            degradation.append({
                "controller": law_label(law),
                "nominal path RMS [mm]": short(n_path * 1e3),
                f"nominal squeeze error from {crit.force_after_s:g} s [N]":
                    short(nominal["squeeze_err_N"]) if has_squeeze(law) else "– (none)",
                "nominal largest step [N m]": short(n_step),
                "keeps nominal [95 % CI]": study_stats.rate_text(
                    sum(r["keeps_nominal"] for r in mine), n),
                "path error ratio median / p95": _ratio_text(
                    np.array([r["path_ratio"] for r in mine])),
                "squeeze error increase [N] median / p95": _ratio_text(squeeze_up)
                if has_squeeze(law) else "–",
                "step ratio median / p95": _ratio_text(
                    np.array([r["step_ratio"] for r in mine])),
            })
        outcomes = {"path RMS": np.array([as_float(r["metrics"].get("pos_err_rms_after_m"))
                                          for r in mine])}
        if has_squeeze(law):
            outcomes["squeeze error"] = np.array([r["squeeze_err_N"] for r in mine])
        outcomes["failure"] = np.array([0.0 if r["success"] else 1.0 for r in mine])
        done = np.array([completed(r) for r in mine])
        factors = _factors(mine) if mine and any(k.startswith("drawn.") for k in mine[0]) \
            else {}
        for what, y in outcomes.items():
            keep = done & np.isfinite(y)
            if not factors or keep.sum() < 10:
                continue
            idx = study_stats.first_order_indices({k: v[keep] for k, v in factors.items()},
                                                  y[keep])
            attribution.append({"controller": law_label(law), "outcome": what, **{
                f: "–" if math.isnan(s1) else f"{s1:.2f} ± {c:.2f}"
                for f, (s1, c) in idx.items()}})
        # Each metric's sorted values, nan (none, a run that stopped) as inf: the CDFs.
        law_cdfs = []
        for key, scale, _ in CDF_METRICS:
            if key == "squeeze_err_N":
                x = np.array([r["squeeze_err_N"] for r in mine]) if has_squeeze(law) \
                    else np.full(n, np.nan)
            else:
                x = np.array([as_float(r["metrics"].get(key)) for r in mine]) * scale
            law_cdfs.append(np.sort(np.where(np.isnan(x), np.inf, x)))
        cdfs.append({"label": law_label(law), "sorted": law_cdfs})
    points = [{"name": r["name"], "controller": r["controller"],
               "nominal": bool(r.get("nominal")), "squeeze_err_N": _json_num(r["squeeze_err_N"]),
               **{k: r.get(k) for k in ("success", "keeps_nominal", "path_ratio", "step_ratio")
                  if k in r}} for r in rows]
    figure = {"metrics": [{"label": label, "log": key in LOG_SCALE}
                          for key, _, label in CDF_METRICS],
              "laws": cdfs, "path_limit_mm": crit.path_rms_max_m * 1e3,
              "draws": len(rows) // len(study.controllers) - 1}
    return Analysis(rows, {"headline": headline, "degradation": degradation,
                           "attribution": attribution, "points": points,
                           "figures": ["robustness_cdf.png"],
                           "samples": study.samples, "seed": study.seed},
                    {"robustness_cdf.png": figure})
