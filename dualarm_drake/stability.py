"""Paper section 4.3: the Lyapunov function V = 1/2 s^T s (eq. 33), the bound of eq. 37, the
assumption under eq. 36, and Theorem 1's constant rho."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

RHO = 0.2785
"""Theorem 1 (eq. 30): |x| - x tanh(x / eps) <= rho eps."""


def theorem1_constant(epsilon: float, n: int = 200001) -> float:
    """max_x (|x| - x tanh(x / eps)) / eps, found on a grid refined around the maximum.

    Analytically the maximiser solves tanh(u) + u (1 - tanh(u)^2) = 1 with u = x / eps,
    u* = 1.19967864, giving 0.27846454; the paper rounds it to 0.2785.
    """
    if not epsilon > 0:
        raise ValueError(f"epsilon must be positive, got {epsilon}")
    x = np.linspace(0.0, 10.0 * epsilon, n)
    f = np.abs(x) - x * np.tanh(x / epsilon)
    k = int(np.argmax(f))
    lo, hi = x[max(k - 1, 0)], x[min(k + 1, n - 1)]
    x = np.linspace(lo, hi, 20001)
    return float(np.max(np.abs(x) - x * np.tanh(x / epsilon)) / epsilon)


def lyapunov(s: np.ndarray) -> np.ndarray:
    """Eq. 33: V = 1/2 s^T s per sample, s (N, 14)."""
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

    The proof needs it <= 0. ``Minv`` (N, 14, 14), ``K`` (14,) diagonal, ``tau_star`` (N, 14).
    """
    sM = np.einsum("ni,nij->nj", s, Minv)
    return -np.linalg.norm(sM * K, axis=1) + np.einsum("ni,ni->n", sM, tau_star)


def check_bound(
    arrays: Mapping[str, np.ndarray], eta: float, epsilon: float, t0: float = 0.0
) -> dict:
    """Compare the logged V with the eq. 37 bound started at ``t0``.

    Returns the largest V / bound ratio and the times where V exceeds the bound.
    """
    t = np.asarray(arrays["t"], float)
    V = lyapunov(arrays["s"])
    k0 = int(np.searchsorted(t, t0))
    bound = lyapunov_bound(t[k0:], V[k0], eta, epsilon, t[k0])
    ratio = V[k0:] / np.maximum(bound, 1e-300)
    over = t[k0:][V[k0:] > bound * (1 + 1e-9)]
    return {
        "V0": float(V[k0]),
        "V_final": float(V[-1]),
        "bound_limit": RHO * epsilon / (2 * eta),
        "max_ratio": float(ratio.max()),
        "fraction_over_bound": float(len(over) / max(len(t) - k0, 1)),
        "first_time_over_bound_s": float(over[0]) if len(over) else None,
    }
