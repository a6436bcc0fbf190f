"""The controller's model compiled (numba): the flat model layout and ``model_eval``.

The shared model evaluation travels between the controller's blocks as one flat float64
array (``MODEL_SIZE``; offsets below); ``model.dynamics.ModelEval.from_flat`` gives named
views of it. ``model_eval`` is a Newton-Euler / composite-rigid-body pass over parameters
read from Drake's plant (``model.dynamics.FastDualArmModel``). Compiled with ``cache=True``;
the arms' joint count n is the parameters' shape (one compiled kernel serves any n).
"""

from __future__ import annotations

import numba as nb
import numpy as np

# The flat model layout (both arms, arm A first) is ``robot.layouts.layouts_for(n).MODEL``;
# the kernels take its offsets from ``model_offsets(n)``.
from dualarm_drake.base.scratch import scratch
from dualarm_drake.robot.layouts import Layout, model_offsets  # noqa: E402

# --- model parameter layout: (2 arms, n + 1 rows, PARAM_WIDTH) ------------------------------
# Rows 0..n-1, joint i+1: R_PF (9, row-major) and p_PF (3), the joint frame in its parent
# body's frame (joint 1: in the world, the base folded in); the axis in that frame (3); the
# child body's mass (1), COM (3) and rotational inertia about the COM (9), in the child's
# frame. The last link's inertia is that of everything welded to it (tool, payload).
# Row n: R_nT (9), p_nT (3), the tool frame in the last link's frame; gravity (3).
JOINT_ROW = Layout("joint_row", (("R_PF", 9), ("p_PF", 3), ("axis", 3), ("mass", 1),
                                 ("com", 3), ("inertia", 9)))
"""Rows 0..n-1 of an arm's parameters: joint i+1 and its child body."""
TOOL_ROW = Layout("tool_row", (("R_nT", 9), ("p_nT", 3), ("gravity", 3)))
"""Row n of an arm's parameters: the tool frame in the last link's frame, and gravity."""
PARAM_WIDTH = max(JOINT_ROW.size, TOOL_ROW.size)


_POS, _AXIS, _MASS, _COM, _INERTIA = (JOINT_ROW.offset(f)
                                      for f in ("p_PF", "axis", "mass", "com", "inertia"))
_TOOL_POS, _GRAVITY = TOOL_ROW.offset("p_nT"), TOOL_ROW.offset("gravity")


@nb.njit(cache=True, fastmath=False)
def _rot_axis(axis: np.ndarray, angle: float, out: np.ndarray) -> None:
    """Rodrigues: the rotation by ``angle`` about the unit ``axis`` into ``out`` (3x3)."""
    _rot_axis3(axis[0], axis[1], axis[2], angle, out)


@nb.njit(cache=True, fastmath=False)
def _rot_axis3(x: float, y: float, z: float, angle: float, out: np.ndarray) -> None:
    """``_rot_axis`` about the unit axis (x, y, z)."""
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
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
    """One arm: M (CRBA), C qdot + G (RNEA at qdd = 0), tool pose, J, Jdot qdot.

    ``P`` is the arm's (n + 1, PARAM_WIDTH) parameters, n its joint count."""
    N_ARM = P.shape[0] - 1
    last = N_ARM - 1
    _, _, OFF_M, OFF_H, OFF_P, OFF_R, OFF_J, OFF_JDV, OFF_CV, OFF_G, _ = model_offsets(N_ARM)
    R = scratch(9 * N_ARM).reshape((N_ARM, 3, 3))  # body orientations (world)
    z = scratch(3 * N_ARM).reshape((N_ARM, 3))  # joint axes (world)
    o = scratch(3 * N_ARM).reshape((N_ARM, 3))  # joint origins (world)
    c = scratch(3 * N_ARM).reshape((N_ARM, 3))  # body COMs (world)
    Iw = scratch(9 * N_ARM).reshape((N_ARM, 3, 3))  # rotational inertias about the COMs (world)
    w = scratch(3 * N_ARM).reshape((N_ARM, 3))
    wd = scratch(3 * N_ARM).reshape((N_ARM, 3))
    # The linear acceleration of the joint origins (gravity included).
    ao = scratch(3 * N_ARM).reshape((N_ARM, 3))
    Rq = scratch(9).reshape((3, 3))
    RF = scratch(9).reshape((3, 3))
    Rp = scratch(9).reshape((3, 3))  # the parent body's frame: the world's to start
    pp = scratch(3)
    for a in range(3):
        pp[a] = 0.0
        for b in range(3):
            Rp[a, b] = 1.0 if a == b else 0.0
    g = P[N_ARM, _GRAVITY:_GRAVITY + 3]
    for i in range(N_ARM):
        row = P[i]
        # Joint frame F in the world, then the child body frame = F turned about the axis.
        for a in range(3):
            for b in range(3):
                RF[a, b] = (Rp[a, 0] * row[b] + Rp[a, 1] * row[3 + b] + Rp[a, 2] * row[6 + b])
            o[i, a] = (pp[a] + Rp[a, 0] * row[_POS] + Rp[a, 1] * row[_POS + 1]
                       + Rp[a, 2] * row[_POS + 2])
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
    # world origin that bodies i..n need (Newton-Euler).
    F0 = F1 = F2 = 0.0
    N0 = N1 = N2 = 0.0
    G0 = G1 = G2 = 0.0  # gravity only (split): force is -m g at each COM, no moment
    GN0 = GN1 = GN2 = 0.0
    oh = OFF_H + N_ARM * k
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
            out[OFF_G + N_ARM * k + i] = gi
            out[OFF_CV + N_ARM * k + i] = out[oh + i] - gi
    # CRBA: M_ij = z_i . (L_j + (o_j - o_i) x p_j) for i <= j, where L_j (about o_j) and p_j
    # are the angular and linear momentum of bodies j..n turning at unit rate about axis j.
    om = OFF_M + N_ARM * N_ARM * k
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
            out[om + N_ARM * i + j] = mij
            out[om + N_ARM * j + i] = mij
    # Tool pose, Jacobian (rows [v; w]) and Jdot qdot at the tool origin.
    T = P[N_ARM]
    op, orr = OFF_P + 3 * k, OFF_R + 9 * k
    R7 = R[last]
    for a in range(3):
        out[op + a] = (o[last, a] + R7[a, 0] * T[_TOOL_POS] + R7[a, 1] * T[_TOOL_POS + 1]
                       + R7[a, 2] * T[_TOOL_POS + 2])
        for b in range(3):
            out[orr + 3 * a + b] = R7[a, 0] * T[b] + R7[a, 1] * T[3 + b] + R7[a, 2] * T[6 + b]
    pt0, pt1, pt2 = out[op], out[op + 1], out[op + 2]
    oj = OFF_J + 6 * N_ARM * k
    for i in range(N_ARM):
        v0, v1, v2 = _cross(z[i, 0], z[i, 1], z[i, 2], pt0 - o[i, 0], pt1 - o[i, 1],
                            pt2 - o[i, 2])
        out[oj + i] = v0
        out[oj + N_ARM + i] = v1
        out[oj + 2 * N_ARM + i] = v2
        out[oj + 3 * N_ARM + i] = z[i, 0]
        out[oj + 4 * N_ARM + i] = z[i, 1]
        out[oj + 5 * N_ARM + i] = z[i, 2]
    r0, r1, r2 = pt0 - o[last, 0], pt1 - o[last, 1], pt2 - o[last, 2]
    w0, w1, w2 = w[last, 0], w[last, 1], w[last, 2]
    x0, x1, x2 = _cross(wd[last, 0], wd[last, 1], wd[last, 2], r0, r1, r2)
    y0, y1, y2 = _cross(w0, w1, w2, r0, r1, r2)
    u0, u1, u2 = _cross(w0, w1, w2, y0, y1, y2)
    ojd = OFF_JDV + 6 * k
    # The base acceleration -g reaches every point: add g back for the bias acceleration.
    out[ojd] = ao[last, 0] + x0 + u0 + g[0]
    out[ojd + 1] = ao[last, 1] + x1 + u1 + g[1]
    out[ojd + 2] = ao[last, 2] + x2 + u2 + g[2]
    out[ojd + 3] = wd[last, 0]
    out[ojd + 4] = wd[last, 1]
    out[ojd + 5] = wd[last, 2]


@nb.njit(cache=True)
def model_eval(x: np.ndarray, index: np.ndarray, params: np.ndarray, split: bool,
               out: np.ndarray) -> None:
    """Eq. 5-8 for both arms into the flat ``out`` (``layouts_for(n).MODEL``): q, v, M,
    C qdot + G, tool poses, J blocks, Jdot qdot (and C qdot, G when ``split``).

    ``x`` is the plant's whole state, ``index`` the 2n arm positions' then the 2n arm
    velocities' indices in it; ``params`` (2, n + 1, PARAM_WIDTH).
    """
    n = params.shape[1] - 1
    N_Q = 2 * n
    OFF_Q, OFF_V, _, _, _, _, _, _, OFF_CV, _, MODEL_SIZE = model_offsets(n)
    for i in range(N_Q):
        out[OFF_Q + i] = x[index[i]]
        out[OFF_V + i] = x[index[N_Q + i]]
    for k in range(2):
        _arm(out[OFF_Q + n * k:OFF_Q + n * k + n], out[OFF_V + n * k:OFF_V + n * k + n],
             params[k], split, out, k)
    if not split:
        for i in range(OFF_CV, MODEL_SIZE):
            out[i] = np.nan
