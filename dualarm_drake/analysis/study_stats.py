"""Statistics of the studies beyond the paper: intervals on rates, scores against a nominal
run, the attribution of outcomes to the uncertain factors (``app.studies``), and the short
number text of their tables and figures."""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Mapping

import numpy as np

WILSON_Z = 1.959963984540054
"""The normal quantile of a two-sided 95 % interval."""


def as_float(x) -> float:
    """A metric as a float (None, missing or not a number -> nan)."""
    try:
        return float(x) if x is not None else math.nan
    except (TypeError, ValueError):
        return math.nan


def short(x, digits: int = 3) -> str:
    """A number for a table cell or a label: ``digits`` significant digits, "–" for nan (or
    None), "never" for inf (a settling time that never came)."""
    x = as_float(x)
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "never"
    return f"{x:.{digits}g}"


def wilson_interval(successes: int, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / n`` (95 % by default):
    unlike the normal interval it stays inside [0, 1] and is not empty at 0 or n."""
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def rate_text(successes: int, n: int) -> str:
    """``"87.0 % [82.0, 91.0]"``: the rate and its Wilson 95 % interval, in per cent."""
    if n <= 0:
        return "–"
    lo, hi = wilson_interval(successes, n)
    return f"{100 * successes / n:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def squeeze_error_after(t: np.ndarray, F: np.ndarray, F_d: np.ndarray, axes: tuple[int, ...],
                        after: float) -> float:
    """Largest |F - F_d| on the squeeze ``axes`` of the N_WRENCH-vectors from ``after`` on [N]
    (inf when no sample is that late, or a sample is not finite)."""
    mask = np.asarray(t) >= after - 1e-12
    if not mask.any():
        return math.inf
    e = np.abs(np.asarray(F)[mask][:, axes] - np.asarray(F_d)[mask][:, axes])
    return float(e.max()) if np.all(np.isfinite(e)) else math.inf


def first_order_indices(factors: Mapping[str, np.ndarray], y: np.ndarray,
                        seed: int = 0) -> dict[str, tuple[float, float]]:
    """Variance-based first-order sensitivity index S1 of ``y`` to each scalar factor, from
    given random draws (no special design): SALib's moment-independent ``delta`` analysis,
    which also estimates S1 = Var(E[y | x_i]) / Var(y) with a bootstrap 95 % half-width.
    Returns {factor: (S1, half-width)}; all nan when ``y`` does not vary."""
    from SALib.analyze import delta

    names = list(factors)
    X = np.column_stack([np.asarray(factors[n], float) for n in names])
    y = np.asarray(y, float)
    if len(y) < 10 or np.ptp(y) == 0:
        return {n: (math.nan, math.nan) for n in names}
    problem = {"num_vars": len(names), "names": names,
               "bounds": [[float(X[:, i].min()), float(X[:, i].max())]
                          for i in range(len(names))]}
    # SALib prints its binning notes (and some of its own errors) instead of raising: they
    # are kept out of the study's output; an estimate it cannot make is nan.
    # Part of SALib's estimate draws from numpy's global generator whatever ``seed`` says:
    # seeded here (and restored), the indices no longer depend on what ran before.
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(
                io.StringIO()):
            res = delta.analyze(problem, X, y, num_resamples=200, conf_level=0.95, seed=seed,
                                print_to_console=False)
    except (ValueError, ZeroDivisionError, np.linalg.LinAlgError):
        return {n: (math.nan, math.nan) for n in names}
    finally:
        np.random.set_state(saved)
    return {n: (float(res["S1"][i]), float(res["S1_conf"][i])) for i, n in enumerate(names)}


def _binomial_two_sided(k: int, n: int) -> float:
    """The exact two-sided p-value of k successes in n fair coin flips."""
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(0, min(k, n - k) + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def mcnemar_exact(a: np.ndarray, b: np.ndarray) -> float:
    """McNemar's exact test of paired binary outcomes ``a`` and ``b`` (the same draws): the
    two-sided binomial p-value of the discordant pairs (1 when there are none)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    return _binomial_two_sided(only_a, only_a + only_b)


def sign_test(a: np.ndarray, b: np.ndarray) -> float:
    """The exact two-sided sign test of paired continuous outcomes (pairs where either is
    not finite count as b worse when only b is, a worse when only a is; ties drop out)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    a = np.where(np.isfinite(a), a, np.inf)
    b = np.where(np.isfinite(b), b, np.inf)
    both = ~((a == np.inf) & (b == np.inf))
    d = b[both] - a[both]
    d = np.where(np.isnan(d), 0.0, d)
    plus, minus = int(np.sum(d > 0)), int(np.sum(d < 0))
    return _binomial_two_sided(plus, plus + minus)


def wilcoxon_signed_rank(a: np.ndarray, b: np.ndarray) -> float:
    """Wilcoxon's two-sided signed-rank test of paired continuous outcomes ``a`` and ``b``
    (the same draws; scipy's, exact for small samples without ties, else the normal
    approximation with the tie correction). A pair where only one is not finite (a run that
    stopped) counts as that one worse, by more than any finite difference; pairs with both
    not finite and zero differences drop out (Wilcoxon's own rule). 1 with no pair left."""
    from scipy import stats

    a = np.where(np.isfinite(np.asarray(a, float)), a, np.inf)
    b = np.where(np.isfinite(np.asarray(b, float)), b, np.inf)
    both = ~(np.isinf(a) & np.isinf(b))
    a, b = a[both], b[both]
    d = b - a
    finite = np.isfinite(d)
    big = 2.0 * (np.abs(d[finite]).max() if finite.any() else 1.0) + 1.0
    d = np.where(finite, d, np.sign(d) * big)  # ranks only: past every finite difference
    d = d[d != 0]
    if len(d) == 0:
        return 1.0
    return float(stats.wilcoxon(d, zero_method="wilcox").pvalue)


def holm_adjusted(p: list[float]) -> list[float]:
    """Holm's step-down adjustment of ``p`` (a family of tests): the i-th smallest times
    (m - i), kept monotone and at most 1; it holds the family-wise error rate at the level
    a single test's would be."""
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    out = [1.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out
