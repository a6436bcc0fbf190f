"""RESULTS.md's rows regenerated from synthetic logs: a log that behaves as the paper says
passes every testable row; a log that breaks one claim fails that row.

The logs are small arrays with the keys and shapes ``analysis.logs`` writes, scored by the same
functions a run uses (``metrics.circle_metrics``, ``metrics.disturbance_metrics``,
``stability.analyze``) and turned into rows by ``reproduce.claims``.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from dualarm_drake.analysis import metrics, stability
from dualarm_drake.app import reproduce as R
from dualarm_drake.robot.layouts import N_Q, N_WRENCH

DT = 1e-3
ETA, EPS, K = 2.0, 10.0, 5.0
TESTABLE = ("agree", "partly", "differs (better)", "differs (worse)", "differs")


def _square(n: int, amplitude: float) -> np.ndarray:
    """A wave that flips sign every tick: sgn switching at the control rate."""
    return amplitude * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)


def circle_log(duration=3.0, chatter_Nm=0.0, v_ripple=0.0, path_err_m=1e-3,
               settle_s: float | None = 0.005, force_N=15.0, q_amp=0.3) -> dict:
    """A circle-transport log: smooth joint motion tracked exactly, the object a constant
    ``path_err_m`` off its circle, the squeeze reaching ``force_N`` (+-1 %) at ``settle_s``
    (None: it stays 15-25 % short of it), torques smooth plus a tick-rate
    square wave of ``chatter_Nm`` on every joint."""
    t = np.arange(0.0, duration, DT)
    n = len(t)
    w = 2 * np.pi / 10.0
    q_d = q_amp * np.sin(w * t)[:, None] * np.ones(N_Q)
    v_d = q_amp * w * np.cos(w * t)[:, None] * np.ones(N_Q)
    v = v_d + _square(n, v_ripple)[:, None]
    tau = 20.0 + 5.0 * np.sin(w * t)[:, None] * np.ones(N_Q) + _square(n, chatter_Nm)[:, None]
    circle = np.column_stack([0.2 * np.cos(w * t), 0.2 * np.sin(w * t), 0.8 + 0 * t])
    p_obj = circle + np.array([path_err_m, 0.0, 0.0])
    F_eId = np.zeros((n, N_WRENCH))
    F_eId[:, 1], F_eId[:, 7] = 15.0, -15.0
    F_eI = np.zeros((n, N_WRENCH))
    if settle_s is None:
        F_eI[:, 1] = force_N * (0.8 + 0.05 * np.sin(2 * np.pi * t))
    else:  # far off the band until settle_s, then inside +-1 % of force_N
        F_eI[:, 1] = np.where(t < settle_s, 0.5 * force_N, force_N * (1 + 0.01 * np.sin(t)))
    F_eI[:, 7] = -F_eI[:, 1]
    return {"t": t, "q": q_d.copy(), "v": v, "tau": tau, "q_d": q_d, "v_d": v_d,
            "p_obj": p_obj, "p_obj_d": circle, "F_eI": F_eI, "F_eId": F_eId}


def disturbance_log(duration=5.0, q_err=2e-3, v_err=2e-3, chatter_Nm=0.02, wrist_err=0.0,
                    v_growth=-2 * ETA, v_final: float | None = None) -> dict:
    """A disturbance-test log: joint A2 tracks sin t with an error ``q_err`` sin t (velocity
    error ``v_err`` cos t), the other joints hold 0 (A6 off by ``wrist_err`` sin t), a
    tick-rate square wave of ``chatter_Nm`` on A2's torque. V = 1/2 s^T s grows at
    ``v_growth`` per second (-2 eta: the decay eq. 37 allows) from 7600 and levels off at
    ``v_final`` (default: under eq. 37's limit rho eps / (2 eta)); the law's torque equals the
    model's M qdd + h of the unit-mass model (``unit_model``), so tau* = 0 and the eq. 36
    assumption holds throughout."""
    t = np.arange(0.0, duration, DT)
    n = len(t)
    q_d, v_d = np.zeros((n, N_Q)), np.zeros((n, N_Q))
    q_d[:, 1], v_d[:, 1] = np.sin(t), np.cos(t)
    q, v = q_d.copy(), v_d.copy()
    q[:, 1] -= q_err * np.sin(t)
    v[:, 1] -= v_err * np.cos(t)
    q[:, 5] -= wrist_err * np.sin(t)
    tau = np.zeros((n, N_Q))
    tau[:, 1] = 60.0 * np.cos(t) + _square(n, chatter_Nm)
    tau_law = np.zeros((n, N_Q))
    tau_law[:-1] = np.diff(v, axis=0) / DT
    floor = 0.1 * stability.RHO * EPS / (2 * ETA) if v_final is None else v_final
    V = np.maximum(7600.0 * np.exp(v_growth * t), floor)
    V[0] = 0.0  # the law block's initial state, before its first update
    s = np.zeros((n, N_Q))
    s[:, 1] = np.sqrt(2 * V)
    return {"t": t, "q": q, "v": v, "tau": tau, "tau_law": tau_law, "q_d": q_d, "v_d": v_d,
            "s": s, "V": V, "f_d": np.zeros((n, 3))}


def unit_model():
    """A model with M = I and h = 0 (what ``stability.unmodelled_torque`` evaluates)."""
    ev = types.SimpleNamespace(M=np.eye(N_Q), h=np.zeros(N_Q))
    return types.SimpleNamespace(evaluate=lambda q, v, split=False: ev)


def score(name: str, log: dict) -> dict:
    """The metrics a run of ``name`` writes (app.run), from ``log``."""
    if name.startswith("circle_"):
        return metrics.circle_metrics(log, after=0.5, transient=0.2)
    m = metrics.disturbance_metrics(log, joint=1, after=2.5)
    if "msmic" in name:
        summary, _ = stability.analyze(unit_model(), log, np.full(N_Q, K), ETA, EPS, DT)
        m.update({f"lyapunov_{k}": v for k, v in summary.items()})
    return m


def paper_like() -> dict[str, dict]:
    """Every run behaving as the paper says it does."""
    smic_dist = dict(q_err=0.3, v_err=0.03, chatter_Nm=120.0)
    return {
        "circle_ifc": circle_log(force_N=2.0, settle_s=None),
        "circle_smic_sgn": circle_log(chatter_Nm=25.0, v_ripple=0.05, path_err_m=9e-3),
        "circle_msmic_tanh": circle_log(),
        "circle_msmic_tanh_no_ff": circle_log(settle_s=1.5),
        "disturbance_smic_sgn_k5": disturbance_log(**smic_dist),
        "disturbance_msmic_tanh": disturbance_log(),
        "disturbance_smic_sgn": disturbance_log(**smic_dist),
        "disturbance_msmic_tanh_eq36": disturbance_log(),
    }


def rows(logs: dict[str, dict], scores: dict[str, dict] | None = None) -> dict[str, R.Claim]:
    """The report's rows from ``logs``; ``scores``: metrics already computed for some runs."""
    m = {name: (scores or {}).get(name) or score(name, log) for name, log in logs.items()}
    return {c.where: c for c in R.claims(m, logs)}


@pytest.fixture(scope="module")
def paper_scores() -> dict[str, dict]:
    return {name: score(name, log) for name, log in paper_like().items()}


@pytest.fixture(scope="module")
def paper_rows(paper_scores) -> dict[str, R.Claim]:
    return rows(paper_like(), paper_scores)


def test_paper_like_logs_pass_every_testable_row(paper_rows):
    assert len(paper_rows) == 22
    for where, c in paper_rows.items():
        if c.verdict == R.NOT_TESTABLE:
            assert where in ("§5, Fig. 8", "§5, Figs. 13-14 (start)"), where
        else:
            assert c.verdict == "agree", (where, c.verdict, c.reason, c.measured)
    assert "match the *same k* pairing" not in R.pairing_summary(list(paper_rows.values()))
    assert "Neither pairing" in R.pairing_summary(list(paper_rows.values()))


# (row, run to replace, the wrong run, the verdict it must get)
WRONG = [
    ("§5, Fig. 8", "circle_ifc", dict(force_N=15.0, settle_s=0.3), "differs"),
    ("§5, Fig. 9", "circle_smic_sgn", dict(path_err_m=9e-3), "differs"),
    ("§5, Figs. 11-12", "circle_msmic_tanh", dict(v_ripple=0.05), "differs"),
    ("§5, Figs. 11-12", "circle_msmic_tanh", dict(q_amp=2.08), "differs"),
    ("§5, Figs. 13-14 (steady)", "circle_msmic_tanh", dict(chatter_Nm=1.5), "differs (worse)"),
    ("§5, Fig. 15", "circle_msmic_tanh", dict(path_err_m=5e-3), "differs"),
    ("§5, Fig. 16", "circle_msmic_tanh_no_ff", dict(settle_s=None), "differs (worse)"),
    ("§5, Fig. 16", "circle_msmic_tanh_no_ff", dict(settle_s=0.2), "differs (better)"),
    ("§5, Fig. 17a (same k)", "disturbance_smic_sgn_k5",
     dict(q_err=5e-3, v_err=0.03, chatter_Nm=120.0), "partly"),
    ("§5, Fig. 17a (own tuning)", "disturbance_smic_sgn",
     dict(q_err=1e-4, v_err=0.03, chatter_Nm=120.0), "differs"),
    ("§5, Fig. 17b (same k)", "disturbance_msmic_tanh", dict(q_err=0.05), "differs"),
    ("§5, Figs. 17-18, all joints (own tuning)", "disturbance_msmic_tanh_eq36",
     dict(wrist_err=0.06), "partly"),
    ("§5, Fig. 18 (same k)", "disturbance_smic_sgn_k5",
     dict(q_err=0.3, v_err=2e-3, chatter_Nm=120.0), "differs"),
    ("§5, Fig. 19 (same k)", "disturbance_smic_sgn_k5",
     dict(q_err=0.3, v_err=0.03, chatter_Nm=0.02), "differs"),
    ("§5, Fig. 19 (own tuning)", "disturbance_smic_sgn",
     dict(q_err=0.3, v_err=0.03, chatter_Nm=6.0), "partly"),
    ("§4.3, eq. 37 (bound, MSMIC at k = 5)", "disturbance_msmic_tanh",
     dict(v_growth=-ETA), "differs"),
    ("§4.3, eq. 37 (limit, MSMIC at its eq. 36 gains)", "disturbance_msmic_tanh_eq36",
     dict(v_final=7.0), "differs"),
]


@pytest.mark.parametrize("where, run, wrong, verdict", WRONG,
                         ids=[f"{w[0]}:{w[2]}" for w in WRONG])
def test_a_wrong_log_fails_its_row(paper_scores, paper_rows, where, run, wrong, verdict):
    """Each wrong log fails its row, and changes no row of the other pairing."""
    logs = paper_like()
    logs[run] = (circle_log if run.startswith("circle_") else disturbance_log)(**wrong)
    new = rows(logs, {name: m for name, m in paper_scores.items() if name != run})
    assert new[where].verdict == verdict, (new[where].measured, new[where].reason)
    assert new[where].reason != paper_rows[where].reason
    for p in R.PAIRINGS:  # a disturbance run belongs to one pairing: the other's rows hold
        if run not in (p.smic, p.msmic):
            for w, c in new.items():
                if w.endswith(f"({p.label})"):
                    assert c.verdict == paper_rows[w].verdict, w


def test_summary_names_the_pairing_that_matches(paper_scores):
    logs = paper_like()
    logs["disturbance_smic_sgn"] = disturbance_log(q_err=1e-4, v_err=0.03, chatter_Nm=120.0)
    scores = {name: m for name, m in paper_scores.items() if name != "disturbance_smic_sgn"}
    text = R.pairing_summary(list(rows(logs, scores).values()))
    assert "match the *same k* pairing in full" in text
    assert "Fig. 17a: differs" in text  # own tuning's verdicts are listed


def test_eq37_bound_is_checked_from_the_start_not_only_restarted():
    """V decaying at half the rate eq. 37 allows, with the eq. 36 assumption holding
    throughout, breaks the bound from the first sample on; V decaying at the allowed rate
    does not."""
    log = disturbance_log(v_growth=-ETA)
    summary, _ = stability.analyze(unit_model(), log, np.full(N_Q, K), ETA, EPS, DT)
    assert summary["assumption_holds_fraction"] == 1.0
    assert summary["bound_from_start_first_violation_s"] == pytest.approx(DT, abs=1.5 * DT)
    assert summary["bound_from_start_max_ratio"] > 10
    good, _ = stability.analyze(unit_model(), disturbance_log(), np.full(N_Q, K), ETA, EPS, DT)
    assert good["bound_from_start_first_violation_s"] is None
    assert good["bound_from_start_max_ratio"] <= 1.0 + 1e-6
