"""Compiled per-tick kernels (numba): the controller's model, sensing, impedance and laws.

Every kernel takes whole arrays and writes into a caller-owned output array: the slicing,
small allocations and copies that cost more than the arithmetic in numpy (a 7x7 numpy
operation costs ~1 us of overhead for ~50 ns of work) happen inside compiled code. The
systems in ``dualarm_drake/systems`` stay the paper's blocks with their ports; each calls one
kernel per tick.

The shared model evaluation travels between the blocks as one flat float64 array
(``MODEL_SIZE``; offsets below). ``dynamics.ModelEval.from_flat`` gives named views of it.

Compiled with ``cache=True``: the first process on a machine compiles (seconds, measured by
``make bench`` as ``compile_s``), later ones load the machine code from ``__pycache__``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

N_ARM = 7
N_Q = 14

# --- flat model layout (both arms, arm A first) -------------------------------------------
OFF_Q = 0  # q (14)
OFF_V = 14  # v (14)
OFF_M = 28  # M, the two 7x7 diagonal blocks (2, 7, 7); the off-diagonal blocks are zero
OFF_H = 126  # C qdot + G (14)
OFF_P = 140  # tool origins (2, 3)
OFF_R = 146  # tool orientations (2, 3, 3), row-major
OFF_J = 164  # each arm's 6x7 Jacobian block (2, 6, 7), rows [v; w] (eq. 5)
OFF_JDV = 248  # Jdot qdot (12), [a; alpha] per arm (eq. 6)
OFF_CV = 260  # C qdot (14), filled only by a split evaluation
OFF_G = 274  # G (14), filled only by a split evaluation
MODEL_SIZE = 288

# --- model parameter layout: (2 arms, 8 rows, PARAM_WIDTH) ----------------------------------
# Rows 0-6, joint i+1: R_PF (9, row-major) and p_PF (3), the joint frame in its parent body's
# frame (joint 1: in the world, the base folded in); the axis in that frame (3); the child
# body's mass (1), COM (3) and rotational inertia about the COM (9), in the child's frame.
# Link 7's inertia is that of everything welded to it (tool, payload).
# Row 7: R_7T (9), p_7T (3), the tool frame in link 7's frame; gravity (3).
PARAM_WIDTH = 28
_AXIS, _MASS, _COM, _INERTIA = 12, 15, 16, 19


@nb.njit(cache=True, fastmath=False)
def _rot_axis(axis: np.ndarray, angle: float, out: np.ndarray) -> None:
    """Rodrigues: the rotation by ``angle`` about the unit ``axis`` into ``out`` (3x3)."""
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    x, y, z = axis[0], axis[1], axis[2]
    out[0, 0] = t * x * x + c
    out[0, 1] = t * x * y - s * z
    out[0, 2] = t * x * z + s * y
    out[1, 0] = t * x * y + s * z
    out[1, 1] = t * y * y + c
    out[1, 2] = t * y * z - s * x
    out[2, 0] = t * x * z - s * y
    out[2, 1] = t * y * z + s * x
    out[2, 2] = t * z * z + c


@nb.njit(cache=True)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@nb.njit(cache=True)
def _arm(q: np.ndarray, v: np.ndarray, P: np.ndarray, split: bool, out: np.ndarray,
         k: int) -> None:
    """One arm: M (CRBA), C qdot + G (RNEA at qdd = 0), tool pose, J, Jdot qdot."""
    R = np.empty((N_ARM, 3, 3))  # body orientations (world)
    z = np.empty((N_ARM, 3))  # joint axes (world)
    o = np.empty((N_ARM, 3))  # joint origins (world)
    c = np.empty((N_ARM, 3))  # body COMs (world)
    Iw = np.empty((N_ARM, 3, 3))  # rotational inertias about the COMs (world)
    w = np.empty((N_ARM, 3))
    wd = np.empty((N_ARM, 3))
    ao = np.empty((N_ARM, 3))  # linear acceleration of the joint origins (gravity included)
    Rq = np.empty((3, 3))
    RF = np.empty((3, 3))
    Rp = np.eye(3)
    pp = np.zeros(3)
    g = P[7, 12:15]
    for i in range(N_ARM):
        row = P[i]
        # Joint frame F in the world, then the child body frame = F turned about the axis.
        for a in range(3):
            for b in range(3):
                RF[a, b] = (Rp[a, 0] * row[b] + Rp[a, 1] * row[3 + b] + Rp[a, 2] * row[6 + b])
            o[i, a] = pp[a] + Rp[a, 0] * row[9] + Rp[a, 1] * row[10] + Rp[a, 2] * row[11]
        ax = row[_AXIS:_AXIS + 3]
        for a in range(3):
            z[i, a] = RF[a, 0] * ax[0] + RF[a, 1] * ax[1] + RF[a, 2] * ax[2]
        _rot_axis(ax, q[i], Rq)
        for a in range(3):
            for b in range(3):
                R[i, a, b] = RF[a, 0] * Rq[0, b] + RF[a, 1] * Rq[1, b] + RF[a, 2] * Rq[2, b]
        # COM and inertia in the world.
        com = row[_COM:_COM + 3]
        for a in range(3):
            c[i, a] = o[i, a] + R[i, a, 0] * com[0] + R[i, a, 1] * com[1] + R[i, a, 2] * com[2]
        for a in range(3):
            for b in range(3):
                s = 0.0
                for m in range(3):
                    for n in range(3):
                        s += R[i, a, m] * row[_INERTIA + 3 * m + n] * R[i, b, n]
                Iw[i, a, b] = s
        # Velocities and accelerations at qdd = 0 (gravity as a base acceleration -g).
        if i == 0:
            for a in range(3):
                w[0, a] = z[0, a] * v[0]
                wd[0, a] = 0.0
                ao[0, a] = -g[a]
        else:
            d0, d1, d2 = o[i, 0] - o[i - 1, 0], o[i, 1] - o[i - 1, 1], o[i, 2] - o[i - 1, 2]
            w0, w1, w2 = w[i - 1, 0], w[i - 1, 1], w[i - 1, 2]
            x0, x1, x2 = _cross(wd[i - 1, 0], wd[i - 1, 1], wd[i - 1, 2], d0, d1, d2)
            y0, y1, y2 = _cross(w0, w1, w2, d0, d1, d2)
            u0, u1, u2 = _cross(w0, w1, w2, y0, y1, y2)
            ao[i, 0] = ao[i - 1, 0] + x0 + u0
            ao[i, 1] = ao[i - 1, 1] + x1 + u1
            ao[i, 2] = ao[i - 1, 2] + x2 + u2
            zv0, zv1, zv2 = z[i, 0] * v[i], z[i, 1] * v[i], z[i, 2] * v[i]
            e0, e1, e2 = _cross(w0, w1, w2, zv0, zv1, zv2)
            wd[i, 0] = wd[i - 1, 0] + e0
            wd[i, 1] = wd[i - 1, 1] + e1
            wd[i, 2] = wd[i - 1, 2] + e2
            w[i, 0] = w0 + zv0
            w[i, 1] = w1 + zv1
            w[i, 2] = w2 + zv2
        Rp = R[i]
        pp = o[i]
    # Backward pass: h_i = z_i . (N_i - o_i x F_i), F, N the force and the moment about the
    # world origin that bodies i..7 need (Newton-Euler).
    F0 = F1 = F2 = 0.0
    N0 = N1 = N2 = 0.0
    G0 = G1 = G2 = 0.0  # gravity only (split): force is -m g at each COM, no moment
    GN0 = GN1 = GN2 = 0.0
    oh = OFF_H + 7 * k
    for i in range(N_ARM - 1, -1, -1):
        m = P[i, _MASS]
        r0, r1, r2 = c[i, 0] - o[i, 0], c[i, 1] - o[i, 1], c[i, 2] - o[i, 2]
        w0, w1, w2 = w[i, 0], w[i, 1], w[i, 2]
        x0, x1, x2 = _cross(wd[i, 0], wd[i, 1], wd[i, 2], r0, r1, r2)
        y0, y1, y2 = _cross(w0, w1, w2, r0, r1, r2)
        u0, u1, u2 = _cross(w0, w1, w2, y0, y1, y2)
        f0, f1, f2 = m * (ao[i, 0] + x0 + u0), m * (ao[i, 1] + x1 + u1), m * (ao[i, 2] + x2 + u2)
        Iw0 = Iw[i, 0, 0] * w0 + Iw[i, 0, 1] * w1 + Iw[i, 0, 2] * w2
        Iw1 = Iw[i, 1, 0] * w0 + Iw[i, 1, 1] * w1 + Iw[i, 1, 2] * w2
        Iw2 = Iw[i, 2, 0] * w0 + Iw[i, 2, 1] * w1 + Iw[i, 2, 2] * w2
        g0, g1, g2 = _cross(w0, w1, w2, Iw0, Iw1, Iw2)
        a0, a1, a2 = wd[i, 0], wd[i, 1], wd[i, 2]
        n0 = Iw[i, 0, 0] * a0 + Iw[i, 0, 1] * a1 + Iw[i, 0, 2] * a2 + g0
        n1 = Iw[i, 1, 0] * a0 + Iw[i, 1, 1] * a1 + Iw[i, 1, 2] * a2 + g1
        n2 = Iw[i, 2, 0] * a0 + Iw[i, 2, 1] * a1 + Iw[i, 2, 2] * a2 + g2
        # Moments about the joint origin o_i directly (shorter levers than the world origin).
        F0, F1, F2 = F0 + f0, F1 + f1, F2 + f2
        # N is kept about o_i: shift the outboard moment from o_{i+1} to o_i, add this body's.
        if i < N_ARM - 1:
            d0, d1, d2 = o[i + 1, 0] - o[i, 0], o[i + 1, 1] - o[i, 1], o[i + 1, 2] - o[i, 2]
            # Outboard force (without this body's f) acts through o_{i+1}.
            t0, t1, t2 = _cross(d0, d1, d2, F0 - f0, F1 - f1, F2 - f2)
            N0, N1, N2 = N0 + t0, N1 + t1, N2 + t2
            if split:
                t0, t1, t2 = _cross(d0, d1, d2, G0, G1, G2)
                GN0, GN1, GN2 = GN0 + t0, GN1 + t1, GN2 + t2
        t0, t1, t2 = _cross(r0, r1, r2, f0, f1, f2)
        N0, N1, N2 = N0 + n0 + t0, N1 + n1 + t1, N2 + n2 + t2
        out[oh + i] = z[i, 0] * N0 + z[i, 1] * N1 + z[i, 2] * N2
        if split:
            gf0, gf1, gf2 = -m * g[0], -m * g[1], -m * g[2]
            t0, t1, t2 = _cross(r0, r1, r2, gf0, gf1, gf2)
            GN0, GN1, GN2 = GN0 + t0, GN1 + t1, GN2 + t2
            G0, G1, G2 = G0 + gf0, G1 + gf1, G2 + gf2
            gi = z[i, 0] * GN0 + z[i, 1] * GN1 + z[i, 2] * GN2
            out[OFF_G + 7 * k + i] = gi
            out[OFF_CV + 7 * k + i] = out[oh + i] - gi
    # CRBA: M_ij = z_i . (L_j + (o_j - o_i) x p_j) for i <= j, where L_j (about o_j) and p_j
    # are the angular and linear momentum of bodies j..7 turning at unit rate about axis j.
    om = OFF_M + 49 * k
    for j in range(N_ARM):
        L0 = L1 = L2 = 0.0
        p0 = p1 = p2 = 0.0
        zj0, zj1, zj2 = z[j, 0], z[j, 1], z[j, 2]
        for b in range(j, N_ARM):
            m = P[b, _MASS]
            d0, d1, d2 = c[b, 0] - o[j, 0], c[b, 1] - o[j, 1], c[b, 2] - o[j, 2]
            vc0, vc1, vc2 = _cross(zj0, zj1, zj2, d0, d1, d2)  # COM velocity
            p0, p1, p2 = p0 + m * vc0, p1 + m * vc1, p2 + m * vc2
            t0, t1, t2 = _cross(d0, d1, d2, vc0, vc1, vc2)
            L0 += Iw[b, 0, 0] * zj0 + Iw[b, 0, 1] * zj1 + Iw[b, 0, 2] * zj2 + m * t0
            L1 += Iw[b, 1, 0] * zj0 + Iw[b, 1, 1] * zj1 + Iw[b, 1, 2] * zj2 + m * t1
            L2 += Iw[b, 2, 0] * zj0 + Iw[b, 2, 1] * zj1 + Iw[b, 2, 2] * zj2 + m * t2
        for i in range(j + 1):
            d0, d1, d2 = o[j, 0] - o[i, 0], o[j, 1] - o[i, 1], o[j, 2] - o[i, 2]
            t0, t1, t2 = _cross(d0, d1, d2, p0, p1, p2)
            mij = z[i, 0] * (L0 + t0) + z[i, 1] * (L1 + t1) + z[i, 2] * (L2 + t2)
            out[om + 7 * i + j] = mij
            out[om + 7 * j + i] = mij
    # Tool pose, Jacobian (rows [v; w]) and Jdot qdot at the tool origin.
    T = P[7]
    op, orr = OFF_P + 3 * k, OFF_R + 9 * k
    R7 = R[6]
    for a in range(3):
        out[op + a] = o[6, a] + R7[a, 0] * T[9] + R7[a, 1] * T[10] + R7[a, 2] * T[11]
        for b in range(3):
            out[orr + 3 * a + b] = R7[a, 0] * T[b] + R7[a, 1] * T[3 + b] + R7[a, 2] * T[6 + b]
    pt0, pt1, pt2 = out[op], out[op + 1], out[op + 2]
    oj = OFF_J + 42 * k
    for i in range(N_ARM):
        v0, v1, v2 = _cross(z[i, 0], z[i, 1], z[i, 2], pt0 - o[i, 0], pt1 - o[i, 1],
                            pt2 - o[i, 2])
        out[oj + i] = v0
        out[oj + 7 + i] = v1
        out[oj + 14 + i] = v2
        out[oj + 21 + i] = z[i, 0]
        out[oj + 28 + i] = z[i, 1]
        out[oj + 35 + i] = z[i, 2]
    r0, r1, r2 = pt0 - o[6, 0], pt1 - o[6, 1], pt2 - o[6, 2]
    w0, w1, w2 = w[6, 0], w[6, 1], w[6, 2]
    x0, x1, x2 = _cross(wd[6, 0], wd[6, 1], wd[6, 2], r0, r1, r2)
    y0, y1, y2 = _cross(w0, w1, w2, r0, r1, r2)
    u0, u1, u2 = _cross(w0, w1, w2, y0, y1, y2)
    ojd = OFF_JDV + 6 * k
    # The base acceleration -g reaches every point: add g back for the bias acceleration.
    out[ojd] = ao[6, 0] + x0 + u0 + g[0]
    out[ojd + 1] = ao[6, 1] + x1 + u1 + g[1]
    out[ojd + 2] = ao[6, 2] + x2 + u2 + g[2]
    out[ojd + 3] = wd[6, 0]
    out[ojd + 4] = wd[6, 1]
    out[ojd + 5] = wd[6, 2]


@nb.njit(cache=True)
def model_eval(x: np.ndarray, index: np.ndarray, params: np.ndarray, split: bool,
               out: np.ndarray) -> None:
    """Eq. 5-8 for both arms into the flat ``out`` (MODEL_SIZE): q, v, M, C qdot + G, tool
    poses, J blocks, Jdot qdot (and C qdot, G when ``split``).

    ``x`` is the plant's whole state, ``index`` the 14 arm positions' then the 14 arm
    velocities' indices in it.
    """
    for i in range(N_Q):
        out[OFF_Q + i] = x[index[i]]
        out[OFF_V + i] = x[index[N_Q + i]]
    for k in range(2):
        _arm(out[OFF_Q + 7 * k:OFF_Q + 7 * k + 7], out[OFF_V + 7 * k:OFF_V + 7 * k + 7],
             params[k], split, out, k)
    if not split:
        for i in range(OFF_CV, MODEL_SIZE):
            out[i] = np.nan


# --- sensing (eq. 13-16) ----------------------------------------------------------------------
SENSING_SIZE = 27  # [F_A (6), F_B (6), F_eI (12), p_obj_est (3)]


@nb.njit(cache=True)
def sensing_eval(reaction: np.ndarray, model: np.ndarray, params: np.ndarray,
                 out: np.ndarray) -> None:
    """Wrist reactions -> [F_e (12, eq. 13-14), F_eI (12, eq. 16 with W = I), p_o (3)].

    ``reaction`` (12): each sensor joint's reaction [n; f] on the tool, in the tool frame
    (Drake's reaction-force port), arm A then B; an additive sensor-frame term (noise, a bias)
    is simply added to it before the call. ``params``: the COM in each tool frame (6), the
    tool mass, gravity (3). The tool's weight is removed; the COM is estimated from the tool
    poses and the rigid grasp (eq. 17), the wrenches referred to it (F_oA, F_oB).
    """
    po0 = po1 = po2 = 0.0
    for k in range(2):
        rr = OFF_R + 9 * k
        pk = OFF_P + 3 * k
        for a in range(3):
            s = model[pk + a]
            for b in range(3):
                s += model[rr + 3 * a + b] * params[3 * k + b]
            if a == 0:
                po0 += 0.5 * s
            elif a == 1:
                po1 += 0.5 * s
            else:
                po2 += 0.5 * s
    mt = params[6]
    for k in range(2):
        rr = OFF_R + 9 * k
        pk = OFF_P + 3 * k
        n = np.empty(3)
        f = np.empty(3)
        for a in range(3):
            sn = 0.0
            sf = 0.0
            for b in range(3):
                sn += model[rr + 3 * a + b] * reaction[6 * k + b]
                sf += model[rr + 3 * a + b] * reaction[6 * k + 3 + b]
            n[a] = sn
            f[a] = sf + mt * params[7 + a]
        t0, t1, t2 = _cross(model[pk] - po0, model[pk + 1] - po1, model[pk + 2] - po2,
                            f[0], f[1], f[2])
        o = 6 * k
        out[o], out[o + 1], out[o + 2] = f[0], f[1], f[2]
        out[o + 3], out[o + 4], out[o + 5] = n[0] + t0, n[1] + t1, n[2] + t2
    for i in range(6):
        half = 0.5 * (out[i] - out[6 + i])  # (I - G_o^+ G_o) F_e with G_o^+ = [I6; I6] / 2
        out[12 + i] = half
        out[18 + i] = -half
    out[24], out[25], out[26] = po0, po1, po2


# --- small dense helpers ----------------------------------------------------------------------
@nb.njit(cache=True)
def _cholesky_solve(A: np.ndarray, B: np.ndarray) -> None:
    """A X = B for symmetric positive definite A (n x n, overwritten by its factor), B in
    place (n x m)."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        if s <= 0.0:
            raise ValueError("matrix is not positive definite")
        d = np.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for col in range(B.shape[1]):
        for i in range(n):
            s = B[i, col]
            for k in range(i):
                s -= A[i, k] * B[k, col]
            B[i, col] = s / A[i, i]
        for i in range(n - 1, -1, -1):
            s = B[i, col]
            for k in range(i + 1, n):
                s -= A[k, i] * B[k, col]
            B[i, col] = s / A[i, i]


@nb.njit(cache=True)
def _is_positive_definite(A: np.ndarray, shift: float, work: np.ndarray) -> bool:
    """Whether A - shift I is positive definite (a Cholesky attempt in ``work``)."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = A[i, j]
        work[i, i] -= shift
    for j in range(n):
        s = work[j, j]
        for k in range(j):
            s -= work[j, k] * work[j, k]
        if s <= 0.0:
            return False
        d = np.sqrt(s)
        work[j, j] = d
        for i in range(j + 1, n):
            s = work[i, j]
            for k in range(j):
                s -= work[i, k] * work[j, k]
            work[i, j] = s / d
    return True


@nb.njit(cache=True)
def min_eigenvalue(A: np.ndarray) -> float:
    """Smallest eigenvalue of the symmetric A (cyclic Jacobi rotations, to rounding).

    Written out rather than numba's np.linalg.eigvalsh, which needs LAPACK through scipy and
    multiplies the compile time; it runs only where the damping is active.
    """
    n = A.shape[0]
    a = A.copy()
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
    attempt decides; only below it is the smallest eigenvalue computed.
    """
    A = np.empty((6, 6))
    for i in range(6):
        for j in range(i + 1):
            s = 0.0
            for k in range(7):
                s += Jb[i, k] * Jb[j, k]
            A[i, j] = s
            A[j, i] = s
    work = np.empty((6, 6))
    if not _is_positive_definite(A, sigma0 * sigma0, work):
        s_min_sq = max(min_eigenvalue(A), 0.0)
        if s_min_sq < sigma0 * sigma0:
            lam_sq = lambda_max * lambda_max * (1.0 - s_min_sq / (sigma0 * sigma0))
            for i in range(6):
                A[i, i] += lam_sq
    X = Jb.copy()
    _cholesky_solve(A, X)
    return X.T.copy()


@nb.njit(cache=True)
def _rotation_log(R: np.ndarray, out: np.ndarray) -> None:
    """Rotation vector of R into out (3): kinematics.rotation_log, compiled."""
    cos = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    cos = min(max(cos, -1.0), 1.0)
    w0 = 0.5 * (R[2, 1] - R[1, 2])
    w1 = 0.5 * (R[0, 2] - R[2, 0])
    w2 = 0.5 * (R[1, 0] - R[0, 1])
    sin = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    angle = np.arctan2(sin, cos)
    if angle < 1e-6:
        out[0], out[1], out[2] = w0, w1, w2
        return
    if cos < 0.0 and sin < 1e-3:
        # Near pi the skew part vanishes: the axis from the symmetric part, sign from w.
        best, kk = -1.0, 0
        for i in range(3):
            bii = R[i, i] - cos
            if bii > best:
                best, kk = bii, i
        a = np.empty(3)
        for i in range(3):
            a[i] = 0.5 * (R[i, kk] + R[kk, i]) - (cos if i == kk else 0.0)
        norm = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        sgn = 1.0 if a[0] * w0 + a[1] * w1 + a[2] * w2 >= 0.0 else -1.0
        for i in range(3):
            out[i] = sgn * angle * a[i] / norm
        return
    scale = angle / sin
    out[0], out[1], out[2] = scale * w0, scale * w1, scale * w2


@nb.njit(cache=True)
def _rotation_exp(w: np.ndarray, out: np.ndarray) -> None:
    """Rodrigues exp([w]x) into out (3x3): kinematics.rotation_exp, compiled."""
    angle = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if angle < 1e-12:
        out[0, 0], out[0, 1], out[0, 2] = 1.0, -w[2], w[1]
        out[1, 0], out[1, 1], out[1, 2] = w[2], 1.0, -w[0]
        out[2, 0], out[2, 1], out[2, 2] = -w[1], w[0], 1.0
        return
    _rot_axis(w / angle, angle, out)


# --- impedance (eq. 20-23) --------------------------------------------------------------------
# params: M_m, B_m, K_m, K_eId, F_eId (12 each), q_rest (14), null-space gain, sigma0,
# lambda_max, use_impedance, feedforward.
IMP_M, IMP_B, IMP_K, IMP_KE, IMP_FD, IMP_QR = 0, 12, 24, 36, 48, 60
IMP_GN, IMP_S0, IMP_LM, IMP_USE, IMP_FF = 74, 75, 76, 77, 78
IMP_SIZE = 79
REFS_SIZE = 56  # [q_d, v_d, a_d, tau_ff], 14 each


@nb.njit(cache=True)
def xi_ddot(xi: np.ndarray, F_eI: np.ndarray, F_d: np.ndarray, params: np.ndarray,
            out: np.ndarray) -> None:
    """Eq. 21 solved for xi'' (diagonal M_m): xi = [xi (12), xi' (12)] -> out (12)."""
    for i in range(12):
        force = params[IMP_KE + i] * (params[IMP_FD + i] - F_eI[i]) + F_d[i]
        out[i] = (force - params[IMP_B + i] * xi[12 + i] - params[IMP_K + i] * xi[i]) \
            / params[IMP_M + i]


@nb.njit(cache=True)
def xi_step(xi: np.ndarray, F_eI: np.ndarray, F_d: np.ndarray, params: np.ndarray, h: float,
            out: np.ndarray) -> None:
    """One semi-implicit Euler step of eq. 21 over the control period ``h`` into out (24)."""
    acc = np.empty(12)
    xi_ddot(xi, F_eI, F_d, params, acc)
    for i in range(12):
        xd = xi[12 + i] + h * acc[i]
        out[12 + i] = xd
        out[i] = xi[i] + h * xd


@nb.njit(cache=True)
def impedance_refs(model: np.ndarray, targets: np.ndarray, xi: np.ndarray, F_eI: np.ndarray,
                   F_d: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Joint references (eq. 7, 21-23) from the compliant reference X_c = X_d (+) xi into
    out (56): q_d = q + J^+ (X_c - x) + g_n (I - J^+ J)(q_rest - q), qd_d = J^+ Xd_c,
    qdd_d = J^+ (Xdd_c - Jdot qdot), tau_ff = J^T F_eId (at the tools).

    ``targets`` (48): tool poses (2 x [p (3), R (9)]), twists (12), accelerations (12).
    """
    use = params[IMP_USE] != 0.0
    twist = targets[24:36].copy()
    accel = targets[36:48].copy()
    if use:
        acc = np.empty(12)
        xi_ddot(xi, F_eI, F_d, params, acc)
        for i in range(12):
            twist[i] += xi[12 + i]
            accel[i] += acc[i]
    Rd = np.empty((3, 3))
    Rc = np.empty((3, 3))
    E = np.empty((3, 3))
    Rerr = np.empty((3, 3))
    logv = np.empty(3)
    rhs = np.empty((6, 3))
    Jb = np.empty((6, 7))
    dq = np.empty(7)
    Jdq = np.empty(6)
    null = np.zeros(7)
    mapped = np.empty((7, 3))
    gn = params[IMP_GN]
    for k in range(2):
        base = 12 * k
        for a in range(3):
            for b in range(3):
                Rd[a, b] = targets[base + 3 + 3 * a + b]
        if use and (xi[6 * k + 3] != 0.0 or xi[6 * k + 4] != 0.0 or xi[6 * k + 5] != 0.0):
            _rotation_exp(xi[6 * k + 3:6 * k + 6], E)
            for a in range(3):
                for b in range(3):
                    Rc[a, b] = E[a, 0] * Rd[0, b] + E[a, 1] * Rd[1, b] + E[a, 2] * Rd[2, b]
        else:
            Rc[:, :] = Rd
        # R_c R^T, R the measured tool orientation.
        rr = OFF_R + 9 * k
        for a in range(3):
            for b in range(3):
                Rerr[a, b] = (Rc[a, 0] * model[rr + 3 * b] + Rc[a, 1] * model[rr + 3 * b + 1]
                              + Rc[a, 2] * model[rr + 3 * b + 2])
        _rotation_log(Rerr, logv)
        for a in range(3):
            p_c = targets[base + a] + (xi[6 * k + a] if use else 0.0)
            rhs[a, 0] = p_c - model[OFF_P + 3 * k + a]
            rhs[3 + a, 0] = logv[a]
        for a in range(6):
            rhs[a, 1] = twist[6 * k + a]
            rhs[a, 2] = accel[6 * k + a] - model[OFF_JDV + 6 * k + a]
        for a in range(6):
            for b in range(7):
                Jb[a, b] = model[OFF_J + 42 * k + 7 * a + b]
        pinv = damped_pinv_arm(Jb, params[IMP_S0], params[IMP_LM])
        for i in range(7):
            for col in range(3):
                acc = 0.0
                for a in range(6):
                    acc += pinv[i, a] * rhs[a, col]
                mapped[i, col] = acc
        if gn != 0.0:
            for i in range(7):
                dq[i] = params[IMP_QR + 7 * k + i] - model[OFF_Q + 7 * k + i]
            for a in range(6):
                acc = 0.0
                for i in range(7):
                    acc += Jb[a, i] * dq[i]
                Jdq[a] = acc
            for i in range(7):
                acc = 0.0
                for a in range(6):
                    acc += pinv[i, a] * Jdq[a]
                null[i] = dq[i] - acc
        for i in range(7):
            e = mapped[i, 0]
            if gn != 0.0:
                e += gn * null[i]
            out[7 * k + i] = model[OFF_Q + 7 * k + i] + e
            out[14 + 7 * k + i] = mapped[i, 1]
            out[28 + 7 * k + i] = mapped[i, 2]
        if params[IMP_FF] != 0.0:
            # F_eId is referred to the COM (eq. 13-14); at the tool point n = n_o - r x f,
            # r_A = (p_A - p_B) / 2 = -r_B.
            sgn = 1.0 if k == 0 else -1.0
            r0 = sgn * 0.5 * (model[OFF_P] - model[OFF_P + 3])
            r1 = sgn * 0.5 * (model[OFF_P + 1] - model[OFF_P + 4])
            r2 = sgn * 0.5 * (model[OFF_P + 2] - model[OFF_P + 5])
            fd = IMP_FD + 6 * k
            f0, f1, f2 = params[fd], params[fd + 1], params[fd + 2]
            t0, t1, t2 = _cross(r0, r1, r2, f0, f1, f2)
            W = (f0, f1, f2, params[fd + 3] - t0, params[fd + 4] - t1, params[fd + 5] - t2)
            for i in range(7):
                s = 0.0
                for a in range(6):
                    s += Jb[a, i] * W[a]
                out[42 + 7 * k + i] = s
        else:
            for i in range(7):
                out[42 + 7 * k + i] = 0.0


# --- sliding-mode laws (eq. 24-29) ------------------------------------------------------------
# params: Lambda (14), K (14), K / epsilon (14), effort limits (14), eta, law (0 SMIC, 1 MSMIC)
LAW_LAMBDA, LAW_K, LAW_KE, LAW_LIM, LAW_ETA, LAW_KIND = 0, 14, 28, 42, 56, 57
LAW_SIZE = 58
HELD_SIZE = 56  # [s, tau_law, q_d, v_d], 14 each: what the law used and produced


@nb.njit(cache=True)
def sliding_mode_law(model: np.ndarray, refs: np.ndarray, params: np.ndarray,
                     torque: np.ndarray, held: np.ndarray) -> None:
    """tau of eq. 26 (SMIC, sgn) or eq. 29 (MSMIC, tanh) and s = de + Lambda e (eq. 25):
    torque (14) = clip(tau + tau_ff) at the effort limits, held (56) = [s, tau, q_d, v_d]."""
    msmic = params[LAW_KIND] != 0.0
    eta = params[LAW_ETA]
    s = np.empty(14)
    u = np.empty(14)
    for i in range(14):
        e = refs[i] - model[OFF_Q + i]
        de = refs[14 + i] - model[OFF_V + i]
        lam = params[LAW_LAMBDA + i]
        s[i] = de + lam * e
        u[i] = refs[28 + i] + lam * de
        if msmic:
            u[i] += eta * s[i]
        else:
            u[i] += params[LAW_K + i] * np.sign(s[i])
    Mk = np.empty((7, 7))
    ms = np.empty((7, 1))
    for k in range(2):
        om = OFF_M + 49 * k
        for i in range(7):
            acc = model[OFF_H + 7 * k + i]
            for j in range(7):
                acc += model[om + 7 * i + j] * u[7 * k + j]
            held[14 + 7 * k + i] = acc
        if msmic:
            for i in range(7):
                ms[i, 0] = s[7 * k + i]
                for j in range(7):
                    Mk[i, j] = model[om + 7 * i + j]
            _cholesky_solve(Mk, ms)
            for i in range(7):
                j = 7 * k + i
                held[14 + j] += params[LAW_K + j] * np.tanh(params[LAW_KE + j] * ms[i, 0])
    for i in range(14):
        lim = params[LAW_LIM + i]
        torque[i] = min(max(held[14 + i] + refs[42 + i], -lim), lim)
        held[i] = s[i]
        held[28 + i] = refs[i]
        held[42 + i] = refs[14 + i]


# --- guards -----------------------------------------------------------------------------------
# Guard quantities (guards.py): [first joint at its limit (-1: none), object error [m],
# |F_eI,A|, |F_eI,B|, |F_A|, |F_B| (force parts) [N], slip of the cube in tool A, B [m]].
GUARD_SIZE = 8
# Guard configuration (guards.py): [enabled, control period, joint-limit reach, max object
# error, max internal force, max weld force, max slip].
GUARD_CFG_SIZE = 7
# guard_step / guard_bounds codes: 0 healthy; -1 bounds due (a control tick); otherwise the
# trip: 1 state, 2 torque non-finite (out[0] its index); 3 joint limit; 4 object error;
# 5, 6 internal force of arm A, B; 7, 8 weld force; 9, 10 slip.
GUARD_DUE = -1


@nb.njit(cache=True)
def guard_step(x: np.ndarray, tau: np.ndarray, t: float, cfg: np.ndarray,
               last_tick: np.ndarray, out: np.ndarray) -> int:
    """The per-step guard pass: non-finite state or torque (code 1, 2, index in out[0]),
    then whether the bounds are due at t (a control tick not yet checked: GUARD_DUE, and
    last_tick[0] is set to it), else 0."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            out[0] = i
            return 1
    for i in range(tau.shape[0]):
        if not np.isfinite(tau[i]):
            out[0] = i
            return 2
    if cfg[0] == 0.0:
        return 0
    period = cfg[1]
    tick = np.floor(t / period + 0.5)
    if tick <= last_tick[0] or abs(t - tick * period) > 1e-6 * period:
        return 0  # bounds once per control tick
    last_tick[0] = tick
    return GUARD_DUE


@nb.njit(cache=True)
def guard_bounds(x: np.ndarray, t: float, q_index: np.ndarray, lower: np.ndarray,
                 upper: np.ndarray, cfg: np.ndarray, obj_index: int, traj: np.ndarray,
                 bundle: np.ndarray, model: np.ndarray, p_TO: np.ndarray,
                 out: np.ndarray) -> int:
    """The bounded guards at one control tick: their quantities into out (GUARD_SIZE, see
    guard_quantities) and the first that trips (codes 3-10, NaN trips), else 0. ``traj``
    (TRAJ_SIZE, or empty: no desired path) gives the desired object position at t."""
    p_obj_d = np.zeros(0)
    if traj.shape[0] == TRAJ_SIZE:
        sample = np.zeros(3)
        object_sample(t, traj, 0, sample)
        p_obj_d = sample
    guard_quantities(x, q_index, lower, upper, cfg[2], obj_index, p_obj_d, bundle, model,
                     p_TO, out)
    if out[0] >= 0:
        return 3
    if obj_index < 0:
        return 0
    if p_obj_d.shape[0] == 3 and not out[1] <= cfg[3]:
        return 4
    if bundle.shape[0] >= 24:
        for k in range(2):
            if not out[2 + k] <= cfg[4]:
                return 5 + k
        for k in range(2):
            if not out[4 + k] <= cfg[5]:
                return 7 + k
    if model.shape[0] == MODEL_SIZE:
        for k in range(2):
            if not out[6 + k] <= cfg[6]:
                return 9 + k
    return 0


@nb.njit(cache=True)
def guard_quantities(x: np.ndarray, q_index: np.ndarray, lower: np.ndarray,
                     upper: np.ndarray, reach: float, obj_index: int, p_obj_d: np.ndarray,
                     bundle: np.ndarray, model: np.ndarray, p_TO: np.ndarray,
                     out: np.ndarray) -> None:
    """Every bounded guard's quantity at one state into out (GUARD_SIZE), in one pass.

    ``obj_index`` < 0: no cube (object error and slip 0); ``bundle``/``model`` of size 0:
    no sensing / no model (their quantities 0).
    """
    out[0] = -1.0
    for i in range(q_index.shape[0]):
        qi = x[q_index[i]]
        if qi >= upper[i] - reach or qi <= lower[i] + reach:
            out[0] = i
            break
    for i in range(1, GUARD_SIZE):
        out[i] = 0.0
    if obj_index < 0:
        return
    if p_obj_d.shape[0] == 3:
        s = 0.0
        for a in range(3):
            d = x[obj_index + a] - p_obj_d[a]
            s += d * d
        out[1] = np.sqrt(s)
    if bundle.shape[0] >= 24:
        for j, lo in enumerate((12, 18, 0, 6)):
            out[2 + j] = np.sqrt(bundle[lo] ** 2 + bundle[lo + 1] ** 2 + bundle[lo + 2] ** 2)
    if model.shape[0] == MODEL_SIZE:
        # The cube's COM in each tool frame, R^T (p_WO - p), against the grasp at the start.
        for k in range(2):
            s = 0.0
            for a in range(3):
                acc = 0.0
                for b in range(3):
                    acc += model[OFF_R + 9 * k + 3 * b + a] * (
                        x[obj_index + b] - model[OFF_P + 3 * k + b])
                d = acc - p_TO[k, a]
                s += d * d
            out[6 + k] = np.sqrt(s)


# --- object trajectory (eq. 17-18, 38) ----------------------------------------------------------
# params: kind (0 circle, 1 hold), p0 (3), radius, period T, tool offsets r (2, 3) from the
# object, tool orientations (2, 3, 3).
TRAJ_SIZE = 30
SAMPLE_SIZE = 57  # p, v, a of the object (9), tool poses (24), twists (12), accelerations (12)


@nb.njit(cache=True)
def quintic(t: float, T: float) -> tuple[float, float, float]:
    """s(t), ds, dds of the rest-to-rest quintic 10 u^3 - 15 u^4 + 6 u^5, u = t / T."""
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= T:
        return 1.0, 0.0, 0.0
    u = t / T
    s = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) ** 2 / T
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T ** 2
    return s, ds, dds


@nb.njit(cache=True)
def circle_motion(t: float, p0: np.ndarray, radius: float, T: float, out: np.ndarray) -> None:
    """Eq. 38 shifted to start at p0: p = c + r [cos th, sin th, 0], c = p0 - [r, 0, 0],
    theta(t) = 2 pi quintic(t, T); position, velocity, acceleration into out (9)."""
    s, ds, dds = quintic(t, T)
    th, dth, ddth = 2 * np.pi * s, 2 * np.pi * ds, 2 * np.pi * dds
    c, sn = np.cos(th), np.sin(th)
    out[0] = p0[0] - radius + radius * c
    out[1] = p0[1] + radius * sn
    out[2] = p0[2]
    out[3] = -radius * dth * sn
    out[4] = radius * dth * c
    out[5] = 0.0
    out[6] = radius * (-ddth * sn - dth * dth * c)
    out[7] = radius * (ddth * c - dth * dth * sn)
    out[8] = 0.0


@nb.njit(cache=True)
def object_sample(t: float, params: np.ndarray, first: int, out: np.ndarray) -> None:
    """The desired object motion and the tools' targets at time t (ObjectTrajectory.LAYOUT,
    SAMPLE_SIZE entries), entries ``first`` to ``first + len(out)`` into out: the object
    orientation is constant, so the tools translate with the object (eq. 17-18)."""
    full = np.zeros(SAMPLE_SIZE)
    if params[0] == 0.0:
        circle_motion(t, params[1:4], params[4], params[5], full)
    else:
        full[0:3] = params[1:4]
    for k in range(2):
        base = 9 + 12 * k
        for a in range(3):
            full[base + a] = full[a] + params[6 + 3 * k + a]
            full[33 + 6 * k + a] = full[3 + a]  # twist: linear part, angular 0
            full[45 + 6 * k + a] = full[6 + a]
        for a in range(9):
            full[base + 3 + a] = params[12 + 9 * k + a]
    for i in range(first, min(SAMPLE_SIZE, first + out.shape[0])):
        out[i - first] = full[i]


_WARM = False


def warm_up() -> float:
    """Compile (first process on a machine) or load from the cache every kernel, so that no
    simulated tick pays for it. Returns the seconds it took (0 once done in this process)."""
    global _WARM
    if _WARM:
        return 0.0
    import time

    start = time.perf_counter()
    params = np.zeros((2, 8, PARAM_WIDTH))
    params[:, :7, _AXIS + 2] = 1.0
    params[:, :, _MASS] = 1.0
    model = np.zeros(MODEL_SIZE)
    model_eval(np.zeros(28), np.arange(28, dtype=np.int64), params, True, model)
    sensing_eval(np.zeros(12), model, np.zeros(10), np.zeros(SENSING_SIZE))
    imp = np.ones(IMP_SIZE)
    model[OFF_R:OFF_J] = np.tile(np.eye(3).ravel(), 2)
    model[OFF_J:OFF_JDV] = np.tile(np.eye(6, 7).ravel(), 2)
    targets = np.zeros(48)
    targets[0:24] = np.tile(np.r_[np.zeros(3), np.eye(3).ravel()], 2)
    xi = np.zeros(24)
    xi.flags.writeable = False  # as Drake serves a discrete state's value
    impedance_refs(model, targets, xi, np.zeros(12), np.zeros(12), imp, np.zeros(REFS_SIZE))
    xi_step(xi, np.zeros(12), np.zeros(12), imp, 1e-3, np.zeros(24))
    stepped = np.zeros(24)  # ObjectImpedance steps its state in place
    xi_step(stepped, np.zeros(12), np.zeros(12), imp, 1e-3, stepped)
    model[OFF_M:OFF_H] = np.tile(np.eye(7).ravel(), 2)
    law = np.zeros(LAW_SIZE)
    law[LAW_KIND] = 1.0
    sliding_mode_law(model, np.zeros(REFS_SIZE), law, np.zeros(14), np.zeros(HELD_SIZE))
    guard_quantities(np.zeros(28), np.arange(14, dtype=np.int64), -np.ones(14), np.ones(14),
                     0.0, 0, np.zeros(3), np.zeros(SENSING_SIZE), model, np.zeros((2, 3)),
                     np.zeros(GUARD_SIZE))
    traj = np.zeros(TRAJ_SIZE)
    traj[4:6] = 0.2, 10.0
    object_sample(1.0, traj, 9, np.zeros(48))
    cfg = np.ones(GUARD_CFG_SIZE)
    guard_step(np.zeros(28), np.zeros(14), 0.0, cfg, -np.ones(1), np.zeros(GUARD_SIZE))
    guard_bounds(np.zeros(28), 0.0, np.arange(14, dtype=np.int64), -np.ones(14), np.ones(14),
                 cfg, 0, traj, np.zeros(SENSING_SIZE), model, np.zeros((2, 3)),
                 np.zeros(GUARD_SIZE))
    quintic(1.0, 10.0)
    _WARM = True
    return time.perf_counter() - start
