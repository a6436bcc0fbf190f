"""Small dense linear algebra, compiled (numba), shared by every layer's per-tick kernels:
Cholesky, the smallest eigenvalue of a symmetric matrix, one arm's damped pseudo-inverse."""

from __future__ import annotations

import numba as nb
import numpy as np

from dualarm_drake.base.scratch import scratch


@nb.njit(cache=True)
def cholesky_factor(A: np.ndarray) -> bool:
    """The lower Cholesky factor of the symmetric A in place (its lower triangle); False,
    with A partly overwritten, when A is not positive definite."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if s <= 0.0:
            return False
        d = np.sqrt(s)
        A[j, j] = d
        # Column j below the diagonal, A[i, j] its own accumulator: each entry's sum in k
        # order as one at a time, the entries' sums side by side (independent, so the CPU
        # overlaps them; the same operations on the same values: the same bits).
        for k in range(j):
            a_jk = A[j, k]
            for i in range(j + 1, n):
                A[i, j] -= A[i, k] * a_jk
        for i in range(j + 1, n):
            A[i, j] = A[i, j] / d
    return True


@nb.njit(cache=True)
def cholesky_solve(A: np.ndarray, B: np.ndarray) -> None:
    """A X = B for symmetric positive definite A (n x n, overwritten by its factor), B in
    place (n x m)."""
    n = A.shape[0]
    if not cholesky_factor(A):
        raise ValueError("matrix is not positive definite")
    m = B.shape[1]
    # Every column's substitutions side by side, each entry's sum in k order as one column at
    # a time would take it (the columns are independent: the same bits, overlapped).
    for i in range(n):
        for k in range(i):
            a_ik = A[i, k]
            for col in range(m):
                B[i, col] -= a_ik * B[k, col]
        d = A[i, i]
        for col in range(m):
            B[i, col] = B[i, col] / d
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            a_ki = A[k, i]
            for col in range(m):
                B[i, col] -= a_ki * B[k, col]
        d = A[i, i]
        for col in range(m):
            B[i, col] = B[i, col] / d


@nb.njit(cache=True)
def _is_positive_definite(A: np.ndarray, shift: float, work: np.ndarray) -> bool:
    """Whether A - shift I is positive definite (a Cholesky attempt in ``work``)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = A[i, j]
        work[i, i] -= shift
    return cholesky_factor(work)


@nb.njit(cache=True)
def min_eigenvalue(A: np.ndarray) -> float:
    """Smallest eigenvalue of the symmetric A (cyclic Jacobi rotations, to rounding).

    Written out rather than numba's np.linalg.eigvalsh, which needs LAPACK through scipy and
    multiplies the compile time; it runs only where the damping is active.
    """
    n = A.shape[0]
    a = scratch(n * n).reshape((n, n))
    for i in range(n):
        for j in range(n):
            a[i, j] = A[i, j]
    scale = 0.0
    for i in range(n):
        for j in range(n):
            scale += a[i, j] * a[i, j]
    for _ in range(30):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += a[p, q] * a[p, q]
        if off <= 1e-32 * scale:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
    out = a[0, 0]
    for i in range(1, n):
        out = min(out, a[i, i])
    return out


@nb.njit(cache=True)
def damped_pinv_arm(Jb: np.ndarray, sigma0: float, lambda_max: float) -> np.ndarray:
    """One arm's damped least-squares pseudo-inverse J^T (J J^T + lambda^2 I)^-1 (eq. 7),
    lambda^2 = lambda_max^2 (1 - (s_min / sigma0)^2) below s_min = sigma0, else 0.

    s_min >= sigma0 exactly when J J^T - sigma0^2 I is positive definite, which a Cholesky
    attempt decides; only below it is the smallest eigenvalue computed. ``Jb`` is 6 x n.
    """
    out = np.empty((Jb.shape[1], 6))
    damped_pinv_arm_into(Jb, sigma0, lambda_max, out)
    return out


@nb.njit(cache=True)
def damped_pinv_arm_into(Jb: np.ndarray, sigma0: float, lambda_max: float,
                         out: np.ndarray) -> None:
    """``damped_pinv_arm`` into ``out`` (n x 6), its temporaries on the stack."""
    N_ARM = Jb.shape[1]
    A = scratch(36).reshape((6, 6))
    # J J^T's lower triangle, row by row, each entry's sum in k order from 0.0, the row's
    # entries side by side.
    for i in range(6):
        for j in range(i + 1):
            A[i, j] = 0.0
        for k in range(N_ARM):
            jik = Jb[i, k]
            for j in range(i + 1):
                A[i, j] += jik * Jb[j, k]
        for j in range(i):
            A[j, i] = A[i, j]
    work = scratch(36).reshape((6, 6))
    if not _is_positive_definite(A, sigma0 * sigma0, work):
        s_min_sq = max(min_eigenvalue(A), 0.0)
        if s_min_sq < sigma0 * sigma0:
            lam_sq = lambda_max * lambda_max * (1.0 - s_min_sq / (sigma0 * sigma0))
            for i in range(6):
                A[i, i] += lam_sq
    X = scratch(6 * N_ARM).reshape((6, N_ARM))
    for i in range(6):
        for j in range(N_ARM):
            X[i, j] = Jb[i, j]
    cholesky_solve(A, X)
    for i in range(N_ARM):
        for j in range(6):
            out[i, j] = X[j, i]


@nb.njit(cache=True)
def mat_mul_into(A: np.ndarray, B: np.ndarray, out: np.ndarray) -> None:
    """out = A B for small dense matrices, each entry summed in index order (the per-tick
    kernels' task-space-to-joint mappings, e.g. J^+ times [position, velocity, acceleration]
    columns)."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            out[i, j] = 0.0
        for a in range(A.shape[1]):
            aia = A[i, a]
            for j in range(B.shape[1]):
                out[i, j] += aia * B[a, j]


@nb.njit(cache=True)
def mat_vec_into(A: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """out = A x, each entry summed in index order."""
    for i in range(A.shape[0]):
        acc = 0.0
        for a in range(A.shape[1]):
            acc += A[i, a] * x[a]
        out[i] = acc
