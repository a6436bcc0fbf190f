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
    assert len(rows) == 15
    for row in rows:
        assert row["measured"].strip() and row["verdict"] in VERDICTS
        assert row["rule"].count(";") >= 1 and "(" in row["rule"], row["rule"]
    text = (out / "RESULTS.md").read_text()
    assert text.count("\n| §") == 15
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
    assert R.claim_fig8(None, 2.7).verdict == "agree"
    assert R.claim_fig8(None, 8.0).verdict == "differs"
    assert R.claim_fig8(3.0, 2.7).verdict == "differs"
    assert R.claim_fig8(None, 2.7).reason != R.claim_fig8(3.0, 2.7).reason


def test_rule_fig9():
    assert R.claim_fig9(50.0, 0.04, 0.9, 1e-8).verdict == "agree"
    assert R.claim_fig9(3.0, 0.04, 0.9, 1e-8).verdict == "differs"  # < 100x
    assert R.claim_fig9(0.5, 0.001, 0.9, 1e-8).verdict == "differs"  # below 1 N m


def test_rule_figs11_12():
    assert R.claim_figs11_12(0.06, 3.0).verdict == "agree"
    assert R.claim_figs11_12(0.04, 3.0).verdict == "differs"
    assert "Cartesian" in R.claim_figs11_12(0.06, 3.0).measured


def test_rule_figs13_14():
    assert R.claim_figs13_14(0.005, 0.03).verdict == "differs (better)"
    assert R.claim_figs13_14(0.12, 0.03).verdict == "agree"
    assert R.claim_figs13_14(0.6, 0.03).verdict == "differs (worse)"
    assert R.claim_figs13_14(None, 0.03).verdict == "differs (worse)"
    assert "no start transient" in R.claim_figs13_14(0.005, 0.03).reason
    assert "no start transient" not in R.claim_figs13_14(0.12, 0.03).reason


def test_rule_fig15():
    assert R.claim_fig15(1.9e-3, 3e-3, 9e-3).verdict == "agree"
    assert R.claim_fig15(2.1e-3, 3e-3, 9e-3).verdict == "differs"


def test_rule_fig16():
    better = R.claim_fig16(0.005, 0.04, 0.34)
    assert better.verdict == "differs (better)" and "feed-forward" in better.reason
    assert R.claim_fig16(1.0, 0.04, 0.34).verdict == "agree"
    assert R.claim_fig16(6.0, 0.04, 0.34).verdict == "differs (worse)"
    assert R.claim_fig16(None, None, None).verdict == "differs (worse)"


def test_rule_fig17a():
    for claim in (lambda a, b: R.claim_fig17a_same_k(a, b, 5.0),
                  lambda a, b: R.claim_fig17a_own_tuning(a, b, 9.0, 1.0)):
        assert claim(0.5, 0.002).verdict == "agree"  # ratio 250
        assert claim(0.0051, 0.001).verdict == "agree" and claim(0.0049, 0.001).verdict == (
            "partly")  # the printed threshold, 5
        assert claim(7e-5, 2e-3).verdict == "differs"  # ratio 1/29
        assert claim(3e-3, 2e-3).verdict == "partly"
    assert "not only in sgn/tanh" in R.claim_fig17a_same_k(0.5, 0.002, 5.0).measured
    assert "225 N·m" in R.claim_fig17a_own_tuning(7e-5, 2e-3, 225.0, 2.0).reason


def test_fig17a_same_k_row_compares_equal_gains():
    """The same-k row's two scenarios really share one k (read from disturbance.yaml)."""
    assert R._common_gain("smic_sgn_k5", "msmic_tanh") == 5.0
    with pytest.raises(ValueError, match="do not share one switching gain"):
        R._common_gain("smic_sgn", "msmic_tanh")


def test_rule_fig17b():
    assert R.claim_fig17b(0.009, 0.02).verdict == "agree"
    assert R.claim_fig17b(0.011, 0.02).verdict == "differs"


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
    assert R.claim_all_joints(_joints({"A2": 0.009}, 0.009), smic).verdict == "agree"
    partly = R.claim_all_joints(_joints({"A6": 0.04}, 0.002), smic)
    assert partly.verdict == "partly" and "A6" in partly.reason
    assert R.claim_all_joints(_joints({"A2": 0.02}, 0.02), smic).verdict == "differs"


def test_rule_fig18():
    assert R.claim_fig18(0.03, 0.004).verdict == "agree"
    assert R.claim_fig18(0.007, 0.004).verdict == "differs"


def test_rule_fig19():
    def d(p2p):
        return {"tau_hf_p2p_Nm": p2p, "dtau_max_Nm": p2p, "tau_hf_frac": 0.5}

    assert R.claim_fig19(d(250.0), d(0.05)).verdict == "agree"
    assert R.claim_fig19(d(41.0), d(4.0)).verdict == "agree"  # > 40 N m, MSMIC < 10 %
    assert R.claim_fig19(d(41.0), d(4.2)).verdict == "differs"  # MSMIC above 10 % of SMIC
    assert R.claim_fig19(d(39.0), d(0.05)).verdict == "partly"  # below the paper's 40 N m
    assert R.claim_fig19(d(11.0), d(2.0)).verdict == "differs"


def test_rule_theorem1():
    assert R.claim_theorem1(0.278465, 0.6392).verdict == "agree"
    assert R.claim_theorem1(0.2780, 0.6392).verdict == "differs"


def _lyap(frac=0.25, checked=0.25, viol=0, V=7.0, limit=0.7):
    return {"lyapunov_assumption_holds_fraction": frac, "lyapunov_bound_checked_fraction": checked,
            "lyapunov_bound_violations_where_assumption_holds": viol,
            "lyapunov_bound_max_ratio_after_restart": 0.9,
            "lyapunov_V_final": V, "lyapunov_V_limit_rho_eps_over_2eta": limit}


def test_rule_eq37():
    assert R.claim_eq37_bound(_lyap(frac=1.0, checked=1.0)).verdict == "agree"
    assert R.claim_eq37_bound(_lyap()).verdict == "partly"
    # The rule's thresholds as printed: >= 10 % of the run checked is "partly", less "differs".
    assert R.claim_eq37_bound(_lyap(checked=0.11)).verdict == "partly"
    assert R.claim_eq37_bound(_lyap(checked=0.09)).verdict == "differs"
    assert "≥ 10 %" in R.claim_eq37_bound(_lyap()).rule
    assert R.claim_eq37_bound(_lyap(viol=3)).verdict == "differs"
    assert R.claim_eq37_limit(_lyap(V=0.5)).verdict == "agree"
    above = R.claim_eq37_limit(_lyap(V=7.0))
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
