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
from dualarm_drake.app.studies.common import (
    SQUEEZE_AXES,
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
from dualarm_drake.app.studies.comparison import TuningRule, config_text, joint_count
from dualarm_drake.base import reading
from dualarm_drake.laws.registry import label as law_label
from dualarm_drake.laws.registry import law_named
from dualarm_drake.report import study_report
from dualarm_drake.robot.layouts import N_TWIST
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
    ("path_rms_after_mm", "object path error RMS after 0.5 s [mm]"),
    ("squeeze_err_N", "largest squeeze error after force_after_s (true force) [N]"),
    ("torque_step_Nm", "largest torque step [N m]"),
    ("torque_hf_frac", "torque power above 10 Hz"),
)
"""The outcomes (a point's ``outcomes`` keys) whose empirical CDFs the figure shows."""
LOG_SCALE = ("torque_step_Nm", "path_rms_after_mm", "squeeze_err_N")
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
    """Draw i uses seed + i (``--seed`` replaces it)."""
    nominal_seed: typing.Optional[int] = None  # noqa: UP045 (Drake reads it)
    """The nominal runs' ``random_seed`` (their sensor noise), the same for every controller
    (so their nominals read the same noise); a seed no draw has. None: seed + samples."""
    success: SuccessConfig = dc.field(default_factory=SuccessConfig)
    uncertain: list[str] = dc.field(default_factory=lambda: list(UNCERTAIN_KEYS))
    """The scenario_text keys that hold the uncertainty: the nominal run of each controller
    (its own reference for the degradation scores) is the study without them, except
    ``nominal_keeps``."""
    nominal_keeps: list[str] = dc.field(default_factory=lambda: list(NOMINAL_KEEPS))
    """Dotted scenario keys of the uncertainty the nominal run keeps: the sensor's white
    noise, so a draw is compared with a nominal that reads the same kind of sensor."""


MAX_SAMPLES = 10_000
"""The most draws per controller: each is a run (seconds to minutes), validated before the
first starts (about 0.1 s each)."""


def check(s: MonteCarlo, fail: Fail) -> None:
    """The fields' values (``kinds.load_study`` has checked the keys)."""
    check_controllers(s.controllers, fail)
    if s.samples < 1:
        fail("samples", f"must be positive, got {s.samples}")
    if s.samples > MAX_SAMPLES:
        fail("samples", f"at most {MAX_SAMPLES} draws per controller, got {s.samples}")
    if not 0 <= s.seed <= 2**32 - s.samples:  # sample i uses seed + i, a random_seed
        fail("seed", f"must be in 0..{2**32 - s.samples} (seed + samples - 1 is a "
             f"random_seed, at most {2**32 - 1}), got {s.seed}")
    if s.nominal_seed is not None and (not 0 <= s.nominal_seed < 2**32
                                       or s.seed <= s.nominal_seed < s.seed + s.samples):
        fail("nominal_seed", f"must be in 0..{2**32 - 1} and none of the draws' seeds "
             f"({s.seed}..{s.seed + s.samples - 1}), got {s.nominal_seed}")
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
    """The nominal runs' ``random_seed`` (their sensor noise): ``nominal_seed``, or seed +
    samples, the seed after the draws'."""
    return study.seed + study.samples if study.nominal_seed is None else study.nominal_seed


def plan(study: MonteCarlo, scenario_text: str = "{}") -> list[PlannedRun]:
    """Per controller at its operating point (``gains``): its nominal run (the uncertainty
    off but ``nominal_keeps``, seed ``nominal_seed``) and its ideal run (no uncertainty at
    all); then draw by draw (seed + i) every controller's: a study stopped part way has the
    same draws of every controller, paired."""
    runs: list[PlannedRun] = []
    draws: list[list[PlannedRun]] = []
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
        mine = []
        for i, (seed_i, resolved, drawn) in enumerate(draw_scenarios(base, study.samples,
                                                                     study.seed)):
            row = {**params, "random_seed": seed_i}
            row.update({f"drawn.{k}": _compact(v) for k, v in drawn.items()})
            mine.append(PlannedRun(f"{law}_{i:04d}", row, dump_scenario(resolved)))
        draws.append(mine)
    return runs + [run for same_draw in zip(*draws, strict=True) for run in same_draw]


def has_squeeze(law: str) -> bool:
    """Whether ``law`` regulates the squeeze (IFC has no impedance model, by design)."""
    return law_named(law).squeezes


CRITERIA = ("completes", "path_ok", "squeeze_ok", "torque_step_ok", "no_saturation")
"""The absolute criteria of a draw, each applied to every law alike; ``success`` is all."""
KEEPS = ("keeps_path", "keeps_squeeze", "keeps_step")
"""The relative criteria against the law's nominal run; ``keeps_nominal`` is all (and the
run completing)."""
NO_SQUEEZE_NOTE = ("has no squeeze by design (no impedance model: nothing regulates the "
                   "internal force), so it fails the squeeze criterion")
"""The table's note for a law without a squeeze."""


def success_flags(point: dict, crit: SuccessConfig) -> dict[str, bool]:
    """Each absolute success criterion of one run's point (``outcomes``), and ``success``,
    their conjunction. The same for every law: a law without a squeeze of its own (IFC) is
    judged on the squeeze too, and fails it. A run that did not complete fails every
    criterion it has no value for (nan compares false)."""
    o = point["outcomes"]
    target = abs(as_float(o.get("squeeze_target_N")))
    flags = {
        "completes": bool(point["complete"]),
        "path_ok": as_float(o.get("path_rms_after_mm")) <= crit.path_rms_max_m * 1e3,
        "squeeze_ok": as_float(o.get("squeeze_err_N")) <= crit.force_band * target,
        "torque_step_ok": as_float(o.get("torque_step_Nm")) <= crit.torque_step_max_Nm,
        "no_saturation": as_float(o.get("saturation_s")) <= crit.max_saturation_s,
    }
    flags = {k: bool(v) for k, v in flags.items()}
    flags["success"] = all(flags.values())
    return flags


def keeps_nominal(point: dict, nominal: dict, crit: SuccessConfig) -> dict[str, bool]:
    """The relative criteria of one run against its law's nominal run (both points): path
    error and largest torque step at most ``degradation_max`` times the nominal's, squeeze
    error at most the nominal's plus ``force_band`` F_eId; ``keeps_nominal`` is all of them
    and the run completing. A nominal that did not complete keeps nothing to compare with:
    every criterion fails."""
    o, n = point["outcomes"], nominal["outcomes"]
    target = abs(as_float(n.get("squeeze_target_N")))

    def ratio(key: str) -> float:
        return as_float(o.get(key)) / as_float(n.get(key))

    ok = bool(point["complete"] and nominal["complete"])
    flags = {
        "keeps_path": ok and ratio("path_rms_after_mm") <= crit.degradation_max,
        "keeps_squeeze": ok and (as_float(o.get("squeeze_err_N"))
                                 - as_float(n.get("squeeze_err_N"))
                                 <= crit.force_band * target),
        "keeps_step": ok and ratio("torque_step_Nm") <= crit.degradation_max,
    }
    flags = {k: bool(v) for k, v in flags.items()}
    flags["keeps_nominal"] = ok and all(flags.values())
    return flags


def _bias_seen(folder: Path, row: dict) -> list[float] | None:
    """The sensor error the law reads on its internal force, arm A's N_WRENCH/2 entries: the
    time mean of F_eI - F_eI_true over the run (the drawn bias through the sensors' frames
    and the force split; the white noise averages out to ~ 0.3 N / sqrt(ticks)). None
    without a noisy sensor or a log."""
    path = folder / "runs" / row["name"] / "log.npz"
    if not completed(row) or not path.exists():
        return None
    logs = reading.read_logs(path, ("F_eI", "F_eI_true"))
    if "F_eI_true" not in logs:
        return None
    d = np.mean(np.asarray(logs["F_eI"]) - np.asarray(logs["F_eI_true"]), axis=0)
    return [float(x) for x in d[:N_TWIST]]


def _point(folder: Path, row: dict, crit: SuccessConfig) -> dict:
    """One run's record in ``study.json``: who ran, every drawn factor, every outcome the
    tables are made of (the tables are ``tables`` of these records alone)."""
    m = row["metrics"]
    role = "nominal" if row.get("nominal") else "ideal" if row.get("ideal") else "draw"
    err, target = squeeze_error(folder, row, crit.force_after_s)
    factors = {k.removeprefix("drawn."): (json.loads(v) if isinstance(v, str) else v)
               for k, v in row.items() if k.startswith("drawn.")}
    seen = _bias_seen(folder, row)
    if seen is not None:
        factors["bias_seen_squeeze_N"] = seen[SQUEEZE_AXES[0]]
        factors["bias_seen_other"] = [x for i, x in enumerate(seen) if i != SQUEEZE_AXES[0]]
    return {
        "name": row["name"], "controller": row["controller"], "role": role,
        "random_seed": row.get("random_seed"),
        "gains": {k.removeprefix("gain."): v for k, v in row.items()
                  if k.startswith("gain.")},
        "status": row.get("status"), "complete": completed(row),
        "stopped_by": m.get("stopped_by"),
        "factors": factors,
        "outcomes": {
            "path_rms_after_mm": _json_num(as_float(m.get("pos_err_rms_after_m")) * 1e3),
            "squeeze_err_N": _json_num(err), "squeeze_target_N": _json_num(target),
            "torque_step_Nm": _json_num(m.get("dtau_max_Nm_max")),
            "saturation_s": _json_num(m.get("sat_time_total_s")),
            "torque_hf_frac": _json_num(m.get("tau_hf_frac_max")),
        },
    }


def _factor_columns(points: list[dict]) -> dict[str, np.ndarray]:
    """The attribution's factors of ``points`` (one law's draws), each a scalar per draw: the
    drawn scalars, the size of the squeeze-axis bias as the law reads it (the one part of
    the bias the squeeze answers to), the size of the rest of the bias it reads, the initial
    offsets' sizes, and a random column no run depends on (its index is the estimator's
    noise floor)."""
    out: dict[str, np.ndarray] = {}
    # Every key any draw has (a run that stopped has no bias read from its log), sorted: the
    # estimator's bootstrap draws factor after factor, so its numbers depend on their order,
    # which must not depend on how the points were stored.
    keys = sorted({k for p in points for k in p["factors"]})
    for key in keys:
        if key == "sensor_noise.bias":
            continue  # read through the sensors' frames: bias_seen_* instead
        values = [p["factors"].get(key) for p in points]
        if all(v is None or isinstance(v, int | float) for v in values):
            out[key] = np.array([as_float(v) for v in values])
        else:  # a vector: by its size
            out[f"|{key}|"] = np.array([float(np.linalg.norm(v)) if v is not None
                                        else math.nan for v in values])
    if "bias_seen_squeeze_N" in out:  # its size: the squeeze error is one (either sign)
        out["|bias_seen_squeeze_N|"] = np.abs(out.pop("bias_seen_squeeze_N"))
    out["(random column)"] = np.random.default_rng(12345).uniform(size=len(points))
    return out


def _spread_text(x: np.ndarray) -> str:
    """Median / 95th percentile of the finite values, "–" without any."""
    x = x[np.isfinite(x)]
    return f"{short(np.median(x))} / {short(np.percentile(x, 95))}" if len(x) else "–"


def _json_num(x) -> float | None:
    x = as_float(x)
    return x if math.isfinite(x) else None


def _outcome(points: list[dict], key: str) -> np.ndarray:
    """One outcome of every point, nan where it has none."""
    return np.array([as_float(p["outcomes"].get(key)) for p in points])


PAIRED_OUTCOMES = (("path_rms_after_mm", "path RMS after 0.5 s [mm]"),
                   ("squeeze_err_N", "squeeze error from force_after_s [N]"),
                   ("torque_step_Nm", "largest torque step [N m]"))
"""The continuous outcomes the paired tests compare (Wilcoxon signed-rank): (key, label)."""


def _paired(study: MonteCarlo, draws: dict[str, list[dict]]) -> list[dict]:
    """Every pair of laws on their shared draws (the same ``random_seed``): McNemar's exact
    test on success and on the criteria the laws can differ in, Wilcoxon's signed-rank
    test on each continuous outcome; Holm's step-down adjustment over the whole table."""
    out = []
    laws = [law for law in study.controllers if draws.get(law)]
    for i, a in enumerate(laws):
        for b in laws[i + 1:]:
            pa = {p["random_seed"]: p for p in draws[a]}
            pb = {p["random_seed"]: p for p in draws[b]}
            seeds = sorted(set(pa) & set(pb))
            if not seeds:
                continue
            A, B = [pa[s] for s in seeds], [pb[s] for s in seeds]
            pair = {"laws (A / B)": f"{law_label(a)} / {law_label(b)}", "draws": len(seeds)}
            for key in ("success", "path_ok", "squeeze_ok", "torque_step_ok"):
                fa = np.array([p["flags"][key] for p in A], bool)
                fb = np.array([p["flags"][key] for p in B], bool)
                out.append({**pair, "outcome": key, "test": "McNemar (exact)",
                            "A / B pass": f"{int(fa.sum())} / {int(fb.sum())}",
                            "only A / only B": f"{int(np.sum(fa & ~fb))} / "
                                               f"{int(np.sum(~fa & fb))}",
                            "median B - A": "–",
                            "p": study_stats.mcnemar_exact(fa, fb)})
            for key, label in PAIRED_OUTCOMES:
                xa, xb = _outcome(A, key), _outcome(B, key)
                d = xb - xa
                out.append({**pair, "outcome": label, "test": "Wilcoxon signed-rank",
                            "A / B pass": "–",
                            "only A / only B": f"{int(np.sum(xa < xb))} lower / "
                                               f"{int(np.sum(xb < xa))} lower",
                            "median B - A": short(np.median(d[np.isfinite(d)]))
                            if np.isfinite(d).any() else "–",
                            "p": study_stats.wilcoxon_signed_rank(xa, xb)})
    holm = study_stats.holm_adjusted([r["p"] for r in out])
    for r, p_adj in zip(out, holm, strict=True):
        r["p"], r["Holm p"] = short(r["p"]), short(p_adj)
    return out


def score(study: MonteCarlo, points: list[dict]) -> None:
    """Each point gains its absolute ``flags`` and, a draw, its relative ones against its
    law's nominal point (``keeps``)."""
    crit = study.success
    nominal = {p["controller"]: p for p in points if p["role"] == "nominal"}
    for p in points:
        p["flags"] = success_flags(p, crit)
        if p["role"] == "draw" and p["controller"] in nominal:
            p["keeps"] = keeps_nominal(p, nominal[p["controller"]], crit)


def tables(study: MonteCarlo, data: dict) -> dict:
    """The study's tables from its points alone (``data["points"]``, which hold
    every draw's factors and outcomes): per law the absolute success rate and each criterion
    with Wilson 95 % intervals, the same against the law's nominal run, the paired tests
    between the laws on the shared draws, and the attribution of the outcomes to the drawn
    factors (first-order variance-based indices, ``study_stats.first_order_indices``)."""
    crit, points = study.success, data["points"]
    score(study, points)
    headline, degradation, attribution = [], [], []
    draws: dict[str, list[dict]] = {}
    for law in study.controllers:
        mine = [p for p in points if p["controller"] == law and p["role"] == "draw"]
        draws[law] = mine
        n = len(mine)
        if not n:
            continue
        nominal = next((p for p in points if p["controller"] == law
                        and p["role"] == "nominal"), None)
        ideal = next((p for p in points if p["controller"] == law and p["role"] == "ideal"),
                     None)

        def rate(key: str, group: str = "flags", mine=mine, n=n) -> str:
            return study_stats.rate_text(sum(bool(p[group][key]) for p in mine), n)

        path = _outcome(mine, "path_rms_after_mm")
        headline.append({
            "controller": law_label(law),
            "operating point": ", ".join(f"{k} {short(v)}" for k, v in
                                         mine[0]["gains"].items()) or "the scenario's",
            "runs": n, "success [95 % CI]": rate("success"),
            "completes": rate("completes"),
            f"path RMS ≤ {crit.path_rms_max_m * 1e3:g} mm": rate("path_ok"),
            f"squeeze in ±{crit.force_band:.0%} from {crit.force_after_s:g} s":
                rate("squeeze_ok"),
            f"torque step ≤ {crit.torque_step_max_Nm:g} N m": rate("torque_step_ok"),
            "no saturation": rate("no_saturation"),
            "path RMS [mm] median / p95": _spread_text(path),
            "note": "" if has_squeeze(law) else NO_SQUEEZE_NOTE,
        })
        if nominal is not None and all("keeps" in p for p in mine):
            no = nominal["outcomes"]
            degradation.append({
                "controller": law_label(law),
                "nominal path RMS [mm]": short(no["path_rms_after_mm"]),
                f"nominal squeeze error from {crit.force_after_s:g} s [N]":
                    short(no["squeeze_err_N"]),
                "nominal largest step [N m]": short(no["torque_step_Nm"]),
                "without noise: largest step [N m]":
                    short(ideal["outcomes"]["torque_step_Nm"]) if ideal else "–",
                "keeps nominal [95 % CI]": rate("keeps_nominal", "keeps"),
                f"path ≤ {crit.degradation_max:g}x": rate("keeps_path", "keeps"),
                f"squeeze error ≤ nominal + {crit.force_band:.0%} F": rate("keeps_squeeze",
                                                                           "keeps"),
                f"step ≤ {crit.degradation_max:g}x": rate("keeps_step", "keeps"),
                "path ratio median / p95": _spread_text(
                    path / as_float(no["path_rms_after_mm"])),
                "squeeze error increase [N] median / p95": _spread_text(
                    _outcome(mine, "squeeze_err_N") - as_float(no["squeeze_err_N"])),
                "step ratio median / p95": _spread_text(
                    _outcome(mine, "torque_step_Nm") / as_float(no["torque_step_Nm"])),
            })
        outcomes = {"path RMS": path, "squeeze error": _outcome(mine, "squeeze_err_N"),
                    "failure": np.array([0.0 if p["flags"]["success"] else 1.0
                                         for p in mine])}
        done = np.array([p["complete"] for p in mine])
        factors = _factor_columns(mine) if mine[0]["factors"] else {}
        for what, y in outcomes.items():
            keep = done & np.isfinite(y)
            if not factors or keep.sum() < 10:
                continue
            cols = {k: v[keep] for k, v in factors.items() if np.isfinite(v[keep]).all()}
            idx = study_stats.first_order_indices(cols, y[keep])
            attribution.append({"controller": law_label(law), "outcome": what, **{
                f: "–" if math.isnan(s1) else f"{s1:.2f} ± {c:.2f}"
                for f, (s1, c) in idx.items()}})
    paired = _paired(study, draws)
    return {"headline": headline, "degradation": degradation, "attribution": attribution,
            "tables": [("Paired on the shared draws (A against B on the same seeds; p "
                        "two-sided, Holm's adjustment over the table)", paired)]}


def _figure(study: MonteCarlo, points: list[dict]) -> dict:
    """The empirical CDFs' data: each outcome's sorted values per law, nan (none, a run that
    stopped) as inf."""
    cdfs = []
    for law in study.controllers:
        mine = [p for p in points if p["controller"] == law and p["role"] == "draw"]
        cdfs.append({"label": law_label(law), "sorted": [
            np.sort(np.where(np.isnan(x), np.inf, x))
            for x in (_outcome(mine, key) for key, _ in CDF_METRICS)]})
    crit = study.success
    target = next((abs(p["outcomes"]["squeeze_target_N"]) for p in points
                   if p["outcomes"].get("squeeze_target_N") is not None), math.nan)
    limits = {"path_rms_after_mm": crit.path_rms_max_m * 1e3,
              "squeeze_err_N": crit.force_band * target,
              "torque_step_Nm": crit.torque_step_max_Nm}  # the success criteria's lines
    return {"metrics": [{"label": label, "log": key in LOG_SCALE, "limit": limits.get(key)}
                        for key, label in CDF_METRICS],
            "laws": cdfs, "draws": study.samples}


def analyze(study: MonteCarlo, rows: list[dict], runs: list[PlannedRun],
            folder: Path) -> Analysis:
    """Each run's point (its factors and outcomes, from its row and its log in
    ``folder``/runs), then the tables of those points alone (``tables``) and the CDFs."""
    points = [_point(folder, r, study.success) for r in rows]
    results = tables(study, {"points": points})
    by_name = {p["name"]: p for p in points}
    for r in rows:  # table.csv: each row with its outcomes and flags
        p = by_name[r["name"]]
        r.update({f"o.{k}": v for k, v in p["outcomes"].items()})
        r.update(p["flags"])
        r.update(p.get("keeps", {}))
    return Analysis(rows, {**results, "points": points, "figures": ["robustness_cdf.png"],
                           "samples": study.samples, "seed": study.seed,
                           "nominal_seed": nominal_seed(study)},
                    {"robustness_cdf.png": _figure(study, points)})
