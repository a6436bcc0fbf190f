"""Paper section 4.3: the Lyapunov function V = 1/2 s^T s (eq. 33), the bound of eq. 37, the
assumption under eq. 36, and Theorem 1's constant rho.

The bound is checked as the paper states it. Note that applying Theorem 1 to each of the N_Q
components of x = K M^-1 s gives -sum x_i tanh(x_i / eps) <= -||x||_1 + N_Q rho eps, so a
rigorous eq. 35-37 would carry N_Q rho eps (limit N_Q rho eps / (2 eta)); the paper's single
rho eps is the stricter bound, and V staying under it where the assumption holds is the
stronger statement.

The derivation of eq. 32-37 writes s' = e'' + Lambda e' with e = q_d - q and qdd_d, qd_d the
derivatives of q_d. In the circle transport they are not: q_d = q + J^+ dX is re-made from the
measured q every tick while qd_d = J^+ Xd_c and qdd_d = J^+ (Xdd_c - Jdot qdot) come from the
Cartesian reference (``control.impedance``), so the s of the log is not the s of the proof and
the law really tracks the tools' Cartesian pose (docs/DESIGN.md §7). This module's check is
therefore applied to the disturbance test, whose joint references are the exact sin t, cos t,
-sin t (there qdd_d is the second derivative of q_d).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

RHO = 0.2785
"""Theorem 1 (eq. 30): |x| - x tanh(x / eps) <= rho eps."""


def theorem1_constant(epsilon: float, n: int = 200001) -> float:
    """max_x (|x| - x tanh(x / eps)) / eps, found on a grid refined around the maximum
    (``theorem1_maximiser`` is where).

    Analytically the maximiser solves tanh(u) + u (1 - tanh(u)^2) = 1 with u = x / eps
    (the derivative of u - u tanh(u) set to zero): u* = 0.63923, giving 0.27846454; the paper
    rounds it to 0.2785.
    """
    if not epsilon > 0:
        raise ValueError(f"epsilon must be positive, got {epsilon}")
    x = np.linspace(0.0, 10.0 * epsilon, n)
    f = np.abs(x) - x * np.tanh(x / epsilon)
    k = int(np.argmax(f))
    lo, hi = x[max(k - 1, 0)], x[min(k + 1, n - 1)]
    x = np.linspace(lo, hi, 20001)
    return float(np.max(np.abs(x) - x * np.tanh(x / epsilon)) / epsilon)


def theorem1_maximiser(epsilon: float, n: int = 200001) -> float:
    """u* = x* / eps, where |x| - x tanh(x / eps) is largest (the same for every eps)."""
    x = np.linspace(0.0, 10.0 * epsilon, n)
    k = int(np.argmax(x - x * np.tanh(x / epsilon)))
    x = np.linspace(x[max(k - 1, 0)], x[min(k + 1, n - 1)], 20001)
    return float(x[int(np.argmax(x - x * np.tanh(x / epsilon)))] / epsilon)


def lyapunov(s: np.ndarray) -> np.ndarray:
    """Eq. 33: V = 1/2 s^T s per sample, s (N, N_Q)."""
    s = np.asarray(s, float)
    return 0.5 * np.einsum("ij,ij->i", s, s)


def lyapunov_bound(
    t: np.ndarray, V0: float, eta: float, epsilon: float, t0: float = 0.0, rho: float = RHO
) -> np.ndarray:
    """Eq. 37: V(t) <= e^{-2 eta (t - t0)} V(t0) + rho eps / (2 eta) (1 - e^{-2 eta (t - t0)})."""
    decay = np.exp(-2.0 * eta * (np.asarray(t, float) - t0))
    return decay * V0 + rho * epsilon / (2.0 * eta) * (1.0 - decay)


def assumption_margin(
    s: np.ndarray, Minv: np.ndarray, K: np.ndarray, tau_star: np.ndarray
) -> np.ndarray:
    """Left side of the assumption under eq. 36, -||s^T M^-1 K|| + s^T M^-1 tau*, per sample.

    The proof needs it <= 0. ``Minv`` (N, N_Q, N_Q), ``K`` (N_Q,) diagonal, ``tau_star``
    (N, N_Q).
    """
    sM = np.einsum("ni,nij->nj", s, Minv)
    return -np.linalg.norm(sM * K, axis=1) + np.einsum("ni,ni->n", sM, tau_star)


def unmodelled_torque(
    model, arrays: Mapping[str, np.ndarray], period: float
) -> tuple[np.ndarray, np.ndarray]:
    """tau* of eq. 32 from a log: tau_law - (M qdd + C qdot + G) of the controller's model.

    Substituting the plant (eq. 8) into s' gives s' = -eta s - M^-1 K tanh(.) + M^-1 tau*
    with this tau*: the true tau_d + tau_end (eq. 8), less what the law did not apply as
    written (the internal-force feed-forward, torque saturation), plus any model error.
    Alignment: the logged ``tau_law[k]`` was computed from state k and is held over
    [t_k, t_k+1] (zero-order hold), so qdd[k] = (v[k+1] - v[k]) / h at state k.
    Returns (tau_star (N-1, N_Q), Minv (N-1, N_Q, N_Q)), N_Q the log's joint columns.
    """
    q, v, tau = (np.asarray(arrays[k], float) for k in ("q", "v", "tau_law"))
    n, n_q = len(q) - 1, q.shape[1]
    tau_star = np.empty((n, n_q))
    Minv = np.empty((n, n_q, n_q))
    for k in range(n):
        ev = model.evaluate(q[k], v[k], split=False)
        qdd = (v[k + 1] - v[k]) / period
        tau_star[k] = tau[k] - (ev.M @ qdd + ev.h)
        Minv[k] = np.linalg.inv(ev.M)
    return tau_star, Minv


def bound_from_start(t: np.ndarray, V: np.ndarray, eta: float, epsilon: float,
                     tol: float = 1e-6) -> dict:
    """Eq. 37 as the paper states it: V(t) against the bound from the run's start V(t_0).

    t_0 is the first sample with V > 0: a log's first sample is the law block's initial state
    (s = 0) before its first update. Returns ``max_ratio`` (largest V / bound over the run),
    ``first_violation_s`` (first t with V > (1 + tol) bound, None if none),
    ``last_violation_s`` (the last such t) and ``violation_fraction`` (share of the samples
    from t_0 above it). Unlike the restarted check of ``analyze`` this can fail wherever the
    eq. 36 assumption does.
    """
    t, V = np.asarray(t, float), np.asarray(V, float)
    live = np.flatnonzero(V > 0)
    if live.size == 0:
        return {"max_ratio": 0.0, "first_violation_s": None, "last_violation_s": None,
                "violation_fraction": 0.0}
    k0 = int(live[0])
    bound = lyapunov_bound(t[k0:], V[k0], eta, epsilon, t[k0])
    ratio = V[k0:] / np.maximum(bound, 1e-300)
    over = ratio > 1.0 + tol
    return {"max_ratio": float(ratio.max()),
            "first_violation_s": float(t[k0:][over][0]) if over.any() else None,
            "last_violation_s": float(t[k0:][over][-1]) if over.any() else None,
            "violation_fraction": float(np.mean(over))}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the runs of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def analyze(
    model,
    arrays: Mapping[str, np.ndarray],
    K: np.ndarray,
    eta: float,
    epsilon: float,
    period: float,
    min_run_s: float = 0.05,
) -> tuple[dict, dict]:
    """Section 4.3 along a logged run.

    The comparison lemma (Theorem 2) only applies on an interval where the differential
    inequality holds, so on every interval of at least ``min_run_s`` where the assumption
    under eq. 36 holds, the bound of eq. 37 is restarted at the interval's start and V is
    checked against it there (``bound_max_ratio_after_restart``: the largest V/bound after
    each interval's first sample, where it is 1 by construction): where the theorem applies.
    The paper's claim itself, the bound from the start (``bound_from_start``), is the
    ``bound_from_start_*`` keys. Returns (summary, series)
    where series has ``t``, ``V``, ``assumption_holds`` and ``margin`` per state (the last
    sample has no qdd, so N - 1).
    """
    t = np.asarray(arrays["t"], float)
    s = np.asarray(arrays["s"], float)
    tau_star, Minv = unmodelled_torque(model, arrays, period)
    n = min(len(s), len(tau_star))
    s, tau_star, Minv, tk = s[:n], tau_star[:n], Minv[:n], t[:n]
    margin = assumption_margin(s, Minv, np.asarray(K, float), tau_star)
    holds = margin <= 0.0
    V = lyapunov(s)
    worst = 0.0
    checked = 0
    violations = 0
    min_len = max(int(round(min_run_s / period)), 2)
    for a, b in _runs(holds):
        if b - a < min_len:
            continue
        bound = lyapunov_bound(tk[a:b], V[a], eta, epsilon, tk[a])
        ratio = V[a:b] / np.maximum(bound, 1e-300)
        # ratio[0] is 1 by construction (the bound restarts at V(t_a)): only later samples
        # can tell V's decay from the bound's.
        worst = max(worst, float(ratio[1:].max()))
        checked += b - a
        violations += int(np.count_nonzero(ratio > 1.0 + 1e-6))
    fails = tk[~holds]
    start = bound_from_start(tk, V, eta, epsilon)
    summary = {
        "assumption_holds_fraction": float(np.mean(holds)),
        "assumption_first_failure_s": float(fails[0]) if len(fails) else None,
        "assumption_max_margin": float(margin.max()),
        "bound_checked_fraction": checked / n,
        "bound_max_ratio_after_restart": worst,
        "bound_violations_where_assumption_holds": violations,
        "bound_from_start_max_ratio": start["max_ratio"],
        "bound_from_start_first_violation_s": start["first_violation_s"],
        "bound_from_start_last_violation_s": start["last_violation_s"],
        "bound_from_start_violation_fraction": start["violation_fraction"],
        "V_limit_rho_eps_over_2eta": RHO * epsilon / (2 * eta),
        "V_final": float(V[-1]),
    }
    return summary, {"t": tk, "V": V, "assumption_holds": holds, "margin": margin}
