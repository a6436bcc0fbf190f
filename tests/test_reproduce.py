"""`dualarm reproduce` on shortened runs writes every expected file and claim row."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from dualarm_drake.app import reproduce as R
from dualarm_drake.app.cli import main
from dualarm_drake.app.reproduce import HEADLINE, RUNS, VERDICTS
from dualarm_drake.robot.iiwa import JOINT_NAMES
from tests.conftest import ROOT

RUN_FILES = ("log.npz", "metrics.json", "scenario.yaml", "versions.json", "diagram.dot",
             "lyapunov.png")


def test_reproduce_short(tmp_path):
    out, docs = tmp_path / "rep", tmp_path / "docs"
    rc = main(["reproduce", "--output", str(out), "--duration", "0.6", "--docs", str(docs)])
    assert rc == 0
    for name, _, _ in RUNS:
        for f in RUN_FILES:
            if f == "lyapunov.png" and "smic" in name:
                continue  # eq. 32-37 are derived for the tanh law only
            assert (out / name / f).exists(), (name, f)
    rows = json.loads((out / "claims.json").read_text())["claims"]
    assert len(rows) == 22
    for row in rows:
        assert row["measured"].strip() and row["verdict"] in VERDICTS
        assert row["rule"].count(";") >= 1 and "(" in row["rule"], row["rule"]
    text = (out / "RESULTS.md").read_text()
    assert text.count("\n| §") == 22
    assert "**Figs. 17-19, both pairings.**" in text
    for rel in ("circle_msmic_tanh/object_path.png", "fig17_19_disturbance.png"):
        assert f"]({rel})" in text and (out / rel).exists()
    assert "drake" in text and "dualarm reproduce" in text
    for name in HEADLINE:  # what `make figures` puts under docs/ for the README
        assert (docs / name).stat().st_size > 10_000, name
        assert f"]({name})" in (docs / "RESULTS.md").read_text()
    for name in ("fig10_msmic_snapshots.png", "fig10_msmic_animation.gif"):  # rendered
        assert (docs / name).stat().st_size > 10_000, name
    assert (out / "circle_ifc" / "snapshots.png").exists()
    # A rerun reuses the finished runs; other runs into the same folder are refused.
    stamp = (out / "circle_ifc" / "log.npz").stat().st_mtime_ns
    assert main(["reproduce", "--output", str(out), "--duration", "0.6"]) == 0
    assert (out / "circle_ifc" / "log.npz").stat().st_mtime_ns == stamp
    # A run folder deleted since is run again (the summary recorded its files), not
    # trusted as finished.
    shutil.rmtree(out / "disturbance_smic_sgn")
    assert main(["reproduce", "--output", str(out), "--duration", "0.6"]) == 0
    assert (out / "disturbance_smic_sgn" / "log.npz").is_file()
    assert (out / "circle_ifc" / "log.npz").stat().st_mtime_ns == stamp
    rows = {r["name"]: r for r in json.loads((out / "summary.json").read_text())["rows"]}
    assert "disturbance_smic_sgn/ is missing" in rows["disturbance_smic_sgn"]["rerun"]
    assert main(["reproduce", "--output", str(out), "--duration", "0.5"]) == 2


@pytest.mark.experiment
def test_committed_docs_are_current(tmp_path):
    """docs/ (the README's figures and report) equals what `make figures` writes now."""
    committed = json.loads((ROOT / "docs" / "claims.json").read_text())
    out = tmp_path / "rep"
    assert main(["reproduce", "--output", str(out)]) == 0
    fresh = json.loads((out / "claims.json").read_text())["claims"]
    number = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
    for old, new in zip(committed["claims"], fresh, strict=True):
        assert old["verdict"] == new["verdict"], ("docs/ is stale: run make figures", new)
        a, b = number.findall(old["measured"]), number.findall(new["measured"])
        assert len(a) == len(b), ("docs/ is stale: run make figures", new["measured"])
        # Printed to 3 digits; round-off-level numbers (1e-9 N m) may differ across BLAS.
        for x, y in zip(map(float, a), map(float, b), strict=True):
            assert abs(x - y) <= max(0.02 * abs(y), 1e-6), (old["measured"], new["measured"])


# --- every verdict rule on both sides of its threshold (synthetic numbers) -------------------


def test_two_sided_time():
    assert R.two_sided_time(1.74, 1.74) == "agree"
    assert R.two_sided_time(0.59, 1.74) == "agree" and R.two_sided_time(5.2, 1.74) == "agree"
    assert R.two_sided_time(0.57, 1.74) == "differs (better)"
    assert R.two_sided_time(5.3, 1.74) == "differs (worse)"
    assert R.two_sided_time(None, 1.74) == "differs (worse)"


def test_rule_fig8():
    """IFC has no force target: it cannot track 15 N by design (not testable); a squeeze of
    its own is a fault of the reproduction (differs)."""
    assert R.claim_fig8(None, 2.7).verdict == R.NOT_TESTABLE
    assert R.claim_fig8(None, 8.0).verdict == "differs"
    assert R.claim_fig8(3.0, 2.7).verdict == "differs"
    assert R.claim_fig8(None, 2.7).reason != R.claim_fig8(3.0, 2.7).reason


def test_rule_fig9():
    assert R.claim_fig9(50.0, 0.04, 0.9, 1e-8).verdict == "agree"
    assert R.claim_fig9(3.0, 0.04, 0.9, 1e-8).verdict == "differs"  # < 100x
    assert R.claim_fig9(0.5, 0.001, 0.9, 1e-8).verdict == "differs"  # below 1 N m


def test_rule_figs11_12():
    # ripple threshold: 1 % of the largest reference speed (1.6 rad/s here)
    assert R.claim_figs11_12(0.06, 3.0, 7.5e-5, 1.6, 0.2).verdict == "agree"
    assert R.claim_figs11_12(0.04, 3.0, 7.5e-5, 1.6, 0.2).verdict == "differs"
    chatter = R.claim_figs11_12(0.06, 3.0, 0.017, 1.6, 0.2)
    assert chatter.verdict == "differs" and "chatter" in chatter.reason
    assert R.claim_figs11_12(0.06, 3.0, 0.015, 1.6, 0.2).verdict == "agree"
    assert "Cartesian" in R.claim_figs11_12(0.06, 3.0, 7.5e-5, 1.6, 0.2).measured


def test_rule_figs13_14():
    start = R.claim_figs13_14_start(9.7, 0.06)
    assert start.verdict == R.NOT_TESTABLE and "gravity torque" in start.reason
    assert R.claim_figs13_14_steady(0.002, 0.03).verdict == "agree"
    assert R.claim_figs13_14_steady(0.44, 0.03).verdict == "agree"
    assert R.claim_figs13_14_steady(0.46, 0.03).verdict == "differs (worse)"
    assert R.claim_figs13_14_steady(None, 3.0).verdict == "differs (worse)"


def test_rule_fig15():
    assert R.claim_fig15(1.9e-3, 3e-3, 9e-3, 5.0).verdict == "agree"
    assert R.claim_fig15(2.1e-3, 3e-3, 9e-3, 5.0).verdict == "differs"
    # "better than SMIC" is qualified by the k it holds at, and by SMIC's best point.
    plain = R.claim_fig15(1.1e-3, 3e-3, 8.75e-3, 5.0)
    assert "at the same k = 5" in plain.reason and "not at every k" not in plain.reason
    best = R.claim_fig15(1.1e-3, 3e-3, 8.75e-3, 5.0, (12.4, 2.1e-5), (5.0, 2.1e-4))
    assert "not at every k" in best.reason and "k = 12.4" in best.reason


def test_rule_fig16():
    """Judged on eq. 29 as printed (no feed-forward); the feed-forward run is reported."""
    better = R.claim_fig16(0.34, 0.1, 0.005)
    assert better.verdict == "differs (better)" and "eq. 29" in better.measured
    assert "feed-forward, which eq. 29 does not have" in better.measured
    assert R.claim_fig16(1.0, 0.04, 0.005).verdict == "agree"
    assert R.claim_fig16(6.0, 0.04, 0.005).verdict == "differs (worse)"
    assert R.claim_fig16(None, None, 0.005).verdict == "differs (worse)"


SAME_K, OWN = R.PAIRINGS


def _d(q=None, v=None, hf=None, step=None) -> dict:
    return {"q_err_rms_after_rad": q, "q_err_max_after_rad": q, "v_err_rms_after_rad_s": v,
            "tau_hf_p2p_Nm": hf, "dtau_max_Nm": step if step is not None else hf,
            "tau_hf_frac": 0.5}


def test_rule_fig17a():
    for p in R.PAIRINGS:
        def claim(a, b, p=p):
            return R.claim_fig17a(p, "gains", _d(a, step=225.0), _d(b, step=2.0))
        assert claim(0.5, 0.002).verdict == "agree"  # ratio 250
        assert claim(0.0051, 0.001).verdict == "agree" and claim(0.0049, 0.001).verdict == (
            "partly")  # the printed threshold, 5
        assert claim(7e-5, 2e-3).verdict == "differs"  # ratio 1/29
        assert claim(3e-3, 2e-3).verdict == "partly"
        assert claim(0.5, 0.002).where.endswith(f"({p.label})")
    assert "225 N·m" in R.claim_fig17a(OWN, "g", _d(7e-5, step=225.0), _d(2e-3)).reason


def test_pairings_compare_what_they_say():
    """The same-k pairing's two scenarios share one k on every joint; the own-tuning pairing's
    SMIC has the reaching-condition gain on A2 and its MSMIC does not need it
    (diagrams/disturbance.yaml)."""
    assert R._common_gain(*(r.removeprefix("disturbance_") for r in (SAME_K.smic,
                                                                      SAME_K.msmic))) == 5.0
    with pytest.raises(ValueError, match="do not share one switching gain"):
        R._common_gain(OWN.smic.removeprefix("disturbance_"), OWN.msmic.removeprefix(
            "disturbance_"))
    assert R._gains(OWN.smic)[1] == 55.0 and R._gains(OWN.msmic)[1] == 5.0
    assert "the same k = 5" in R.pairing_gains(SAME_K)
    assert "[5, 55, 8, 8, 70, 87, 53]" in R.pairing_gains(OWN)
    assert {SAME_K.smic, SAME_K.msmic, OWN.smic, OWN.msmic} <= {name for name, _, _ in RUNS}


def test_rule_fig17b():
    assert R.claim_fig17b(SAME_K, _d(0.009)).verdict == "agree"
    assert R.claim_fig17b(OWN, _d(0.011)).verdict == "differs"


def _joints(rms: dict[str, float], j2: float) -> dict:
    m = {f"q_err_rms_after_rad_{n}": 1e-4 for n in JOINT_NAMES}
    m.update({f"q_err_max_after_rad_{n}": 2e-4 for n in JOINT_NAMES})
    for name, value in rms.items():
        m[f"q_err_rms_after_rad_{name}"] = value
    worst = max(JOINT_NAMES, key=lambda n: m[f"q_err_rms_after_rad_{n}"])
    m["q_err_worst_index"] = JOINT_NAMES.index(worst)
    m["q_err_rms_after_rad"] = j2
    return m


def test_rule_all_joints():
    smic = _joints({}, 1e-4)
    assert R.claim_all_joints(SAME_K, smic, _joints({"A2": 0.009}, 0.009)).verdict == "agree"
    partly = R.claim_all_joints(SAME_K, smic, _joints({"A6": 0.04}, 0.002))
    assert partly.verdict == "partly" and "A6" in partly.reason
    assert R.claim_all_joints(OWN, smic, _joints({"A2": 0.02}, 0.02)).verdict == "differs"


def test_rule_fig18():
    assert R.claim_fig18(SAME_K, _d(v=0.03), _d(v=0.004)).verdict == "agree"
    assert R.claim_fig18(OWN, _d(v=0.007), _d(v=0.004)).verdict == "differs"


def test_rule_fig19():
    for p in R.PAIRINGS:
        def verdict(a, b, p=p):
            return R.claim_fig19(p, _d(hf=a), _d(hf=b)).verdict
        assert verdict(250.0, 0.05) == "agree"
        assert verdict(41.0, 4.0) == "agree"  # > 40 N m, MSMIC < 10 %
        assert verdict(41.0, 4.2) == "differs"  # MSMIC above 10 % of SMIC
        assert verdict(39.0, 0.05) == "partly"  # below the paper's 40 N m
        assert verdict(11.3, 0.045) == "partly"  # the same-k run's numbers
        assert verdict(11.0, 2.0) == "differs"


def test_rule_theorem1():
    assert R.claim_theorem1(0.278465, 0.6392).verdict == "agree"
    assert R.claim_theorem1(0.2780, 0.6392).verdict == "differs"


def _lyap(frac=0.25, checked=0.25, viol=0, V=7.0, limit=0.7, ratio=1.0, first=None,
          last=None):
    return {"lyapunov_assumption_holds_fraction": frac, "lyapunov_bound_checked_fraction": checked,
            "lyapunov_bound_violations_where_assumption_holds": viol,
            "lyapunov_bound_max_ratio_after_restart": 0.9,
            "lyapunov_assumption_first_failure_s": 0.001,
            "lyapunov_bound_from_start_max_ratio": ratio,
            "lyapunov_bound_from_start_first_violation_s": first,
            "lyapunov_bound_from_start_last_violation_s": last,
            "lyapunov_bound_from_start_violation_fraction": 0.0 if first is None else 0.5,
            "lyapunov_V_final": V, "lyapunov_V_limit_rho_eps_over_2eta": limit}


def test_rule_eq37():
    """The bound as the paper states it, from t = 0: any excess fails it, however little of
    the run was checked after restarts (which cannot fail: V/bound is 1 at each)."""
    assert R.claim_eq37_bound("x", _lyap(frac=1.0, checked=1.0)).verdict == "agree"
    assert R.claim_eq37_bound("x", _lyap(checked=0.05)).verdict == "agree"
    bad = R.claim_eq37_bound("x", _lyap(ratio=1.02, first=0.002, last=0.009))
    assert bad.verdict == "differs" and "0.002 and 0.009 s" in bad.reason
    assert "restarted there" in bad.reason
    assert "restarted there" not in R.claim_eq37_bound("x", _lyap(ratio=9.0, first=0.002,
                                                                  last=5.0, viol=3)).reason
    assert R.claim_eq37_limit("x", _lyap(V=0.5)).verdict == "agree"
    above = R.claim_eq37_limit("x", _lyap(V=7.0))
    assert above.verdict == "differs" and "10x" in above.reason


def test_theorem1_maximiser_is_where_the_derivative_vanishes():
    """d/du (u - u tanh u) = 1 - tanh u - u (1 - tanh^2 u) = 0 at u*, and the value there is
    the constant (the paper's 0.2785), for any epsilon."""
    from dualarm_drake.analysis import stability
    for eps in (1.0, 10.0):
        u = stability.theorem1_maximiser(eps)
        assert abs(1 - np.tanh(u) - u * (1 - np.tanh(u) ** 2)) < 1e-4
        assert u - u * np.tanh(u) == pytest.approx(stability.theorem1_constant(eps), abs=1e-9)
        assert u == pytest.approx(0.6392, abs=1e-3)
