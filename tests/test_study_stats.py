"""The studies' statistics and the MSMIC switching prediction, on cases whose answer is known
independently of the code under test."""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_drake.analysis.study_stats import (
    as_float,
    first_order_indices,
    holm_adjusted,
    short,
    wilcoxon_signed_rank,
    wilson_interval,
)
from dualarm_drake.app.studies.monte_carlo import (
    MonteCarlo,
    SuccessConfig,
    keeps_nominal,
    success_flags,
    tables,
)
from dualarm_drake.laws.sliding_mode import TANH_SWITCHING_LIMIT, tanh_switching_ratio


def test_wilson_interval_textbook_values():
    # Wilson 95 % intervals as tabulated (Newcombe 1998, Table I): 0/10, 5/10, 81/263.
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=5e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=5e-4)
    assert wilson_interval(81, 263) == pytest.approx((0.2553, 0.3662), abs=5e-4)


def test_first_order_indices_of_an_additive_model():
    # y = a + 0.3 b with a, b uniform and independent: S1(a) = 1 / 1.09 = 0.917,
    # S1(b) = 0.09 / 1.09 = 0.083, and a factor y does not depend on: 0.
    rng = np.random.default_rng(7)
    a, b, c = rng.uniform(size=(3, 400))
    idx = first_order_indices({"a": a, "b": b, "c": c}, a + 0.3 * b)
    assert idx["a"][0] == pytest.approx(0.917, abs=0.06)
    assert idx["b"][0] == pytest.approx(0.083, abs=0.06)
    assert abs(idx["c"][0]) < 0.06


def _tanh_loop(M, K, eps, eta, h, ticks=400):
    """The discrete MSMIC surface dynamics itself (not linearised): s+ = s - h (eta s +
    M^-1 K tanh(K M^-1 s / eps)), held over each tick."""
    s = np.full(len(K), 1e-3)
    trace = []
    for _ in range(ticks):
        Ms = np.linalg.solve(M, s)
        s = s - h * (eta * s + np.linalg.solve(M, K * np.tanh(K * Ms / eps)))
        trace.append(s.copy())
    return np.array(trace)


@pytest.mark.parametrize("target", [1.6, 2.6])
def test_tanh_switching_ratio_predicts_the_discrete_loop(target):
    rng = np.random.default_rng(3)
    B = rng.normal(size=(7, 7))
    M = B @ B.T + 0.05 * np.eye(7)  # a mass matrix with a light direction, like a wrist
    K0 = np.diag(M).copy()
    h, eta, eps = 1e-3, 2.0, 10.0
    # Scale K so that the predicted ratio is the target (it grows as K^2).
    base = tanh_switching_ratio(M, K0, eps, 0.0, h)
    K = K0 * np.sqrt(target / base)
    ratio = tanh_switching_ratio(M, K, eps, eta, h)
    trace = _tanh_loop(M, K, eps, eta, h)
    flips = np.mean(np.sign(trace[-50:-1]) != np.sign(trace[-49:]))
    if ratio < TANH_SWITCHING_LIMIT:
        # Contracts: the fast modes die out (|1 - r| < 1), the rest decay at eta's rate.
        assert flips < 0.02 and np.abs(trace[-1]).max() < 0.7 * np.abs(trace[0]).max()
    else:
        # s overshoots every tick: some component flips sign tick after tick, as under sgn,
        # and does not decay (the tanh saturates instead).
        assert flips > 0.1 and np.abs(trace[-1]).max() > 1e-4


def _point(law="msmic_tanh", complete=True, path_mm=1.0, squeeze=0.1, step=0.3, sat=0.0,
           seed=1, role="draw", **factors):
    """A run's point as ``monte_carlo._point`` writes it (target squeeze 15 N)."""
    return {"name": f"{law}_{seed}", "controller": law, "role": role, "random_seed": seed,
            "gains": {}, "complete": complete, "factors": factors,
            "outcomes": {"path_rms_after_mm": path_mm, "squeeze_err_N": squeeze,
                         "squeeze_target_N": 15.0, "torque_step_Nm": step,
                         "saturation_s": sat}}


def test_each_success_criterion_fails_a_run_that_misses_it():
    crit = SuccessConfig()  # 2 mm, 5 % of 15 N = 0.75 N from 1 s, 1 N m, no saturation
    assert success_flags(_point(), crit)["success"] is True
    bad = {"path_ok": dict(path_mm=2.5), "squeeze_ok": dict(squeeze=0.8),
           "torque_step_ok": dict(step=1.2), "no_saturation": dict(sat=0.002)}
    for criterion, change in bad.items():
        flags = success_flags(_point(**change), crit)
        assert flags[criterion] is False and flags["success"] is False, criterion
        assert sum(not v for k, v in flags.items() if k != "success") == 1, criterion
    # Just inside each threshold passes (the thresholds are the ones stated, not tighter).
    assert success_flags(_point(path_mm=1.99, squeeze=0.74, step=0.99), crit)["success"]
    # A run that stopped has no outcomes: it fails every criterion, not only "completes".
    stopped = _point(complete=False, path_mm=None, squeeze=None, step=None, sat=None)
    assert not any(success_flags(stopped, crit).values())
    # The band is the config's: 0.9 N is outside 5 % of 15 N and inside 10 %.
    assert not success_flags(_point(squeeze=0.9), SuccessConfig(force_band=0.05))["squeeze_ok"]
    assert success_flags(_point(squeeze=0.9), SuccessConfig(force_band=0.10))["squeeze_ok"]


def test_torque_step_threshold_is_the_reports_chatter_line():
    from dualarm_drake.analysis.metrics import CHATTER_STEP_NM
    from dualarm_drake.app.reproduce import claim_fig9
    from dualarm_drake.app.studies.comparison import TuningRule

    assert SuccessConfig().torque_step_max_Nm == TuningRule().max_torque_step_Nm == \
        CHATTER_STEP_NM
    # The report's Fig. 9 row draws its line at the same step: just under it is no chatter.
    assert claim_fig9(CHATTER_STEP_NM * 1.01, 1e-4, 0.9, 1e-9).verdict == "agree"
    assert claim_fig9(CHATTER_STEP_NM * 0.99, 1e-4, 0.9, 1e-9).verdict == "differs"


def test_a_law_without_a_squeeze_fails_the_squeeze_with_a_note():
    # IFC never regulates the internal force: its squeeze error is the whole 15 N target.
    crit = SuccessConfig()
    flags = success_flags(_point("ifc", squeeze=15.7, step=0.04), crit)
    assert flags["squeeze_ok"] is False and flags["success"] is False
    study = MonteCarlo(controllers=["msmic_tanh", "ifc"], samples=1)
    points = [_point("msmic_tanh", role="nominal"), _point("msmic_tanh"),
              _point("ifc", role="nominal", squeeze=15.7), _point("ifc", squeeze=15.7)]
    head = {r["controller"]: r for r in tables(study, {"points": points})["headline"]}
    assert head["IFC"]["success [95 % CI]"].startswith("0.0 %")
    assert "fails the squeeze" in head["IFC"]["note"] and head["MSMIC(tanh)"]["note"] == ""
    assert head["MSMIC(tanh)"]["success [95 % CI]"].startswith("100.0 %")


def test_keeps_nominal_is_judged_per_criterion_against_the_noisy_nominal():
    crit = SuccessConfig(degradation_max=2.0, force_band=0.05)
    # The nominal reads the same white noise: its torque step is the noisy one (0.32 N m).
    nominal = _point(role="nominal", path_mm=0.6, squeeze=0.14, step=0.32)
    keeps = keeps_nominal(_point(path_mm=1.1, squeeze=0.5, step=0.35), nominal, crit)
    assert keeps == {"keeps_path": True, "keeps_squeeze": True, "keeps_step": True,
                     "keeps_nominal": True}
    # Against a noise-free nominal (0.036 N m) the same draw's step would be 9.7x: failed.
    clean = _point(role="nominal", path_mm=0.6, squeeze=0.14, step=0.036)
    assert keeps_nominal(_point(path_mm=1.1, squeeze=0.5, step=0.35), clean,
                         crit)["keeps_step"] is False
    # Each criterion fails alone on the run that misses it.
    for key, change in {"keeps_path": dict(path_mm=1.3), "keeps_squeeze": dict(squeeze=0.9),
                        "keeps_step": dict(step=0.7)}.items():
        flags = keeps_nominal(_point(**change), nominal, crit)
        assert flags[key] is False and flags["keeps_nominal"] is False, key
        assert sum(not v for v in flags.values()) == 2, key  # it and the conjunction
    # A controller that misses the squeeze even nominally is judged against its own miss.
    poor = _point(role="nominal", squeeze=10.0)
    assert keeps_nominal(_point(squeeze=10.5), poor, crit)["keeps_squeeze"]
    assert not keeps_nominal(_point(squeeze=11.0), poor, crit)["keeps_squeeze"]
    assert not any(keeps_nominal(_point(complete=False), nominal, crit).values())


def test_wilcoxon_signed_rank_on_known_cases():
    # b above a in all 20 pairs, distinct differences: the exact two-sided p is 2 / 2^20.
    a = np.arange(20.0)
    b = a + 1.0 + 0.01 * np.arange(20)
    assert wilcoxon_signed_rank(a, b) == pytest.approx(2 / 2**20, rel=1e-6)
    # Differences symmetric about 0: no evidence either way.
    d = np.array([1.0, -1.1, 2.0, -2.1, 3.0, -3.1, 4.0, -4.1])
    assert wilcoxon_signed_rank(np.zeros(8), d) > 0.8
    # A run that stopped (inf or nan) is worse than any finite one; two stopped drop out.
    b_stopped, b_far = b.copy(), b.copy()
    b_stopped[:5], b_far[:5] = np.nan, a[:5] + 1e9  # the same ranks: the five largest, tied
    assert wilcoxon_signed_rank(a, b_stopped) == wilcoxon_signed_rank(a, b_far) < 1e-4
    a_stopped = a.copy()
    a_stopped[:5] = np.inf  # now A is the worse in those five: no longer one-sided
    assert wilcoxon_signed_rank(a_stopped, b) > 1e-3
    assert wilcoxon_signed_rank(np.full(3, np.inf), np.full(3, np.nan)) == 1.0
    # Paired, not two-sample: a large common spread does not hide a consistent shift.
    rng = np.random.default_rng(0)
    base = rng.normal(scale=100.0, size=30)
    assert wilcoxon_signed_rank(base, base + rng.uniform(0.5, 1.5, 30)) < 1e-5


def test_holm_adjustment_textbook_example():
    # Holm (1979) step-down: sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1, kept monotone.
    assert holm_adjusted([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm_adjusted([0.5, 0.9]) == [1.0, 1.0]


def test_paired_tests_see_a_difference_on_the_shared_draws():
    # B misses the path on 12 draws where A meets it, never the other way: McNemar's exact
    # p is 2 / 2^12; their path errors differ by 1 mm on every draw: Wilcoxon's p < 1e-5.
    study = MonteCarlo(controllers=["msmic_tanh", "smic_sgn"], samples=30)
    points = []
    for seed in range(30):
        path_b = 2.5 + 0.01 * seed if seed < 12 else 1.5 + 0.01 * seed
        points += [_point("msmic_tanh", path_mm=path_b - 1.0, seed=seed),
                   _point("smic_sgn", path_mm=path_b, seed=seed)]
    rows = tables(study, {"points": points})["tables"][0][1]
    by = {r["outcome"]: r for r in rows}
    assert by["path_ok"]["only A / only B"] == "12 / 0"
    assert float(by["path_ok"]["p"]) == pytest.approx(2 / 2**12, rel=1e-2)
    assert float(by["path RMS after 0.5 s [mm]"]["p"]) < 1e-5
    assert by["path RMS after 0.5 s [mm]"]["median B - A"] == "1"
    assert float(by["torque_step_ok"]["p"]) == 1.0  # no discordant pair
    # Holm over the table never lowers a p-value.
    assert all(float(r["Holm p"]) >= float(r["p"]) for r in rows)


def test_attribution_finds_the_squeeze_axis_bias_and_not_the_rest():
    # The squeeze error answers to the squeeze-axis bias the law reads, not to the other
    # components (drawn larger) nor to the payload: the attribution must say so.
    rng = np.random.default_rng(5)
    study = MonteCarlo(controllers=["msmic_tanh"], samples=200)
    points = [_point(role="nominal")]
    for seed in range(200):
        b_sq = rng.normal(scale=0.5)
        other = list(rng.normal(scale=2.0, size=5))
        points.append(_point(seed=seed, squeeze=0.1 + abs(b_sq), path_mm=1.0,
                             payload_scale=rng.uniform(0.7, 1.3),
                             bias_seen_squeeze_N=b_sq, bias_seen_other=other,
                             **{"sensor_noise.bias": list(rng.normal(size=12))}))
    (row,) = [r for r in tables(study, {"points": points})["attribution"]
              if r["outcome"] == "squeeze error"]
    s1 = {k: float(v.split(" ± ")[0]) for k, v in row.items()
          if k not in ("controller", "outcome")}
    assert "|sensor_noise.bias|" not in s1  # the 12-vector's norm is not a factor
    assert s1["|bias_seen_squeeze_N|"] > 0.7
    assert s1["|bias_seen_other|"] < 0.1 and s1["payload_scale"] < 0.1


def test_short_numbers_of_the_tables():
    assert [short(x) for x in (0.123456, 1234.5, None, "x", float("nan"), float("inf"))] == [
        "0.123", "1.23e+03", "–", "–", "–", "never"]
    assert short(2.0) == "2" and short(0.123456, 2) == "0.12"
    assert as_float("2.5") == 2.5 and np.isnan(as_float(None)) and np.isnan(as_float([1]))
