"""Compiled per-tick kernels (numba) of the controller's blocks: sensing, impedance, laws,
guards, the object trajectory.

Every kernel takes whole arrays and writes into a caller-owned output array: the slicing,
small allocations and copies that cost more than the arithmetic in numpy happen inside
compiled code. The systems in ``dualarm_drake/control`` stay the paper's blocks with their
ports; each calls one kernel per tick. The model's kernel and the flat model layout are
``model.model_kernel``'s; the path's are ``model.path``'s.

Compiled with ``cache=True``: the first process on a machine compiles (seconds, measured by
``make bench`` as ``compile_s``), later ones load the machine code from ``__pycache__``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

# The damped pseudo-inverse lives in base.dense (the laws use it too); K.min_eigenvalue and
# K.damped_pinv_arm stay importable from here.
from dualarm_drake.base.dense import (  # noqa: F401 (re-exported)
    damped_pinv_arm,
    damped_pinv_arm_into,
    mat_mul_into,
    mat_vec_into,
    min_eigenvalue,
)
from dualarm_drake.base.scratch import scratch
from dualarm_drake.laws.sliding_mode import PARAMS as LAW_PARAMS
from dualarm_drake.laws.sliding_mode import SWITCH_TANH, sliding_mode_law
from dualarm_drake.model.model_kernel import (
    _AXIS,
    _MASS,
    PARAM_WIDTH,
    _cross,
    _rot_axis3,
    model_eval,
)
from dualarm_drake.model.path import circle_motion, quintic
from dualarm_drake.robot.layouts import (
    HELD_SIZE,
    MODEL_SIZE,
    N_ARM,
    N_POSE,
    N_Q,
    N_TWIST,
    N_WRENCH,
    OFF_H,
    OFF_J,
    OFF_JDV,
    OFF_M,
    OFF_R,
    REFS_SIZE,
    SENSING,
    SENSING_SIZE,
    TARGETS,
    TARGETS_SIZE,
    XI_SIZE,
    Layout,
    model_arm_joints,
    model_offsets,
)

# Every kernel takes the arms' joint count n from its arrays (the flat model's size:
# ``model_arm_joints``, a Jacobian's columns) and the model's offsets from ``model_offsets``,
# so one compiled kernel serves any n; the layouts' n-independent offsets are folded in.
_TWISTS, _ACCELS = TARGETS.offset("twists"), TARGETS.offset("accelerations")
_F_EI_A = SENSING.offset("F_eI")
_F_EI_B = _F_EI_A + N_TWIST
_P_OBJ = SENSING.offset("p_obj_est")

# --- sensing (eq. 13-16) ----------------------------------------------------------------------


@nb.njit(cache=True)
def sensing_eval(reaction: np.ndarray, model: np.ndarray, params: np.ndarray,
                 out: np.ndarray) -> None:
    """Wrist reactions -> [F_e (N_WRENCH, eq. 13-14), F_eI (N_WRENCH, eq. 16 with W = I),
    p_o (3)] (``layouts.SENSING``).

    ``reaction`` (N_WRENCH): each sensor joint's reaction [n; f] on the tool, in the tool frame
    (Drake's reaction-force port), arm A then B; an additive sensor-frame term (noise, a bias)
    is simply added to it before the call. ``params``: the COM in each tool frame (6), the
    tool mass, gravity (3). The tool's weight is removed; the COM is estimated from the tool
    poses and the rigid grasp (eq. 17), the wrenches referred to it (F_oA, F_oB).
    """
    _, _, _, _, OFF_P, OFF_R, _, _, _, _, _ = model_offsets(model_arm_joints(model.shape[0]))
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
        n = scratch(3)
        f = scratch(3)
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
    for i in range(N_TWIST):
        # (I - G_o^+ G_o) F_e with G_o^+ = [I6; I6] / 2
        half = 0.5 * (out[i] - out[N_TWIST + i])
        out[_F_EI_A + i] = half
        out[_F_EI_B + i] = -half
    out[_P_OBJ], out[_P_OBJ + 1], out[_P_OBJ + 2] = po0, po1, po2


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
        a = scratch(3)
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
    _rot_axis3(w[0] / angle, w[1] / angle, w[2] / angle, angle, out)


# --- impedance (eq. 20-23) --------------------------------------------------------------------
def impedance_params(n_arm: int) -> Layout:
    """``impedance_refs``' and ``xi_step``'s parameters (``ObjectImpedance``) for arms of
    ``n_arm`` joints; the joint-sized ``q_rest`` is last, so every other offset is fixed."""
    return Layout("impedance_params", (
        ("M_m", N_WRENCH), ("B_m", N_WRENCH), ("K_m", N_WRENCH), ("K_eId", N_WRENCH),
        ("F_eId", N_WRENCH), ("null_space_gain", 1), ("sigma0", 1), ("lambda_max", 1),
        ("use_impedance", 1), ("feedforward", 1), ("q_rest", 2 * n_arm),
    ))


IMPEDANCE_PARAMS = impedance_params(N_ARM)
"""The iiwa14's ``impedance_params``."""
IMP_M, IMP_B, IMP_K, IMP_KE, IMP_FD, IMP_GN, IMP_S0, IMP_LM, IMP_USE, IMP_FF, IMP_QR = (
    IMPEDANCE_PARAMS.offset(name) for name in IMPEDANCE_PARAMS.names)
IMP_SIZE = IMPEDANCE_PARAMS.size


@nb.njit(cache=True)
def xi_ddot(xi: np.ndarray, F_eI: np.ndarray, F_d: np.ndarray, params: np.ndarray,
            out: np.ndarray) -> None:
    """Eq. 21 solved for xi'' (diagonal M_m): xi (``layouts.XI``) -> out (N_WRENCH)."""
    for i in range(N_WRENCH):
        force = params[IMP_KE + i] * (params[IMP_FD + i] - F_eI[i]) + F_d[i]
        out[i] = (force - params[IMP_B + i] * xi[N_WRENCH + i] - params[IMP_K + i] * xi[i]) \
            / params[IMP_M + i]


@nb.njit(cache=True)
def xi_step(xi: np.ndarray, F_eI: np.ndarray, F_d: np.ndarray, params: np.ndarray, h: float,
            out: np.ndarray) -> None:
    """One semi-implicit Euler step of eq. 21 over the control period ``h`` into out
    (``layouts.XI``)."""
    acc = scratch(N_WRENCH)
    xi_ddot(xi, F_eI, F_d, params, acc)
    for i in range(N_WRENCH):
        xd = xi[N_WRENCH + i] + h * acc[i]
        out[N_WRENCH + i] = xd
        out[i] = xi[i] + h * xd


@nb.njit(cache=True)
def impedance_refs(model: np.ndarray, targets: np.ndarray, xi: np.ndarray, F_eI: np.ndarray,
                   F_d: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Joint references (eq. 7, 21-23) from the compliant reference X_c = X_d (+) xi into
    out (``layouts.REFS``, 8 n): q_d = q + J^+ (X_c - x) + g_n (I - J^+ J)(q_rest - q),
    qd_d = J^+ Xd_c, qdd_d = J^+ (Xdd_c - Jdot qdot), tau_ff = J^T F_eId (at the tools).

    ``targets`` (``layouts.TARGETS``): tool poses (2 x [p (3), R (9)]), twists and
    accelerations (N_WRENCH each).
    """
    N_ARM = model_arm_joints(model.shape[0])
    OFF_Q, _, _, _, OFF_P, OFF_R, OFF_J, OFF_JDV, _, _, _ = model_offsets(N_ARM)
    _R_V, _R_A, _R_TAU = 2 * N_ARM, 4 * N_ARM, 6 * N_ARM  # layouts.REFS' v_d, a_d, tau_ff
    use = params[IMP_USE] != 0.0
    twist = scratch(N_WRENCH)
    accel = scratch(N_WRENCH)
    for i in range(N_WRENCH):
        twist[i] = targets[_TWISTS + i]
        accel[i] = targets[_ACCELS + i]
    if use:
        acc = scratch(N_WRENCH)
        xi_ddot(xi, F_eI, F_d, params, acc)
        for i in range(N_WRENCH):
            twist[i] += xi[N_WRENCH + i]
            accel[i] += acc[i]
    Rd = scratch(9).reshape((3, 3))
    Rc = scratch(9).reshape((3, 3))
    E = scratch(9).reshape((3, 3))
    Rerr = scratch(9).reshape((3, 3))
    logv = scratch(3)
    rhs = scratch(18).reshape((6, 3))
    Jb = scratch(6 * N_ARM).reshape((6, N_ARM))
    dq = scratch(N_ARM)
    Jdq = scratch(6)
    null = scratch(N_ARM)
    null[:] = 0.0
    mapped = scratch(3 * N_ARM).reshape((N_ARM, 3))
    pinv = scratch(6 * N_ARM).reshape((N_ARM, 6))
    gn = params[IMP_GN]
    for k in range(2):
        base = N_POSE * k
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
            for b in range(N_ARM):
                Jb[a, b] = model[OFF_J + 6 * N_ARM * k + N_ARM * a + b]
        damped_pinv_arm_into(Jb, params[IMP_S0], params[IMP_LM], pinv)
        mat_mul_into(pinv, rhs, mapped)
        if gn != 0.0:
            for i in range(N_ARM):
                dq[i] = params[IMP_QR + N_ARM * k + i] - model[OFF_Q + N_ARM * k + i]
            mat_vec_into(Jb, dq, Jdq)
            for i in range(N_ARM):
                acc = 0.0
                for a in range(6):
                    acc += pinv[i, a] * Jdq[a]
                null[i] = dq[i] - acc
        for i in range(N_ARM):
            e = mapped[i, 0]
            if gn != 0.0:
                e += gn * null[i]
            out[N_ARM * k + i] = model[OFF_Q + N_ARM * k + i] + e
            out[_R_V + N_ARM * k + i] = mapped[i, 1]
            out[_R_A + N_ARM * k + i] = mapped[i, 2]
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
            for i in range(N_ARM):
                s = 0.0
                for a in range(6):
                    s += Jb[a, i] * W[a]
                out[_R_TAU + N_ARM * k + i] = s
        else:
            for i in range(N_ARM):
                out[_R_TAU + N_ARM * k + i] = 0.0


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
    p_obj_d = scratch(3)[:0]  # empty: no desired path
    if traj.shape[0] == TRAJ_SIZE:
        sample = scratch(3)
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
    if bundle.shape[0] >= SENSING_SIZE:
        for k in range(2):
            if not out[2 + k] <= cfg[4]:
                return 5 + k
        for k in range(2):
            if not out[4 + k] <= cfg[5]:
                return 7 + k
    if model.shape[0] > 0:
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
    if bundle.shape[0] >= SENSING_SIZE:
        for j, lo in enumerate((_F_EI_A, _F_EI_B, 0, N_TWIST)):
            out[2 + j] = np.sqrt(bundle[lo] ** 2 + bundle[lo + 1] ** 2 + bundle[lo + 2] ** 2)
    if model.shape[0] > 0:
        # The cube's COM in each tool frame, R^T (p_WO - p), against the grasp at the start.
        _, _, _, _, OFF_P, OFF_R, _, _, _, _, _ = model_offsets(
            model_arm_joints(model.shape[0]))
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
TRAJECTORY_PARAMS = Layout("trajectory_params", (
    ("kind", 1), ("p0", 3), ("radius", 1), ("period", 1), ("tool_offsets", 6),
    ("tool_orientations", 18),
))
"""``object_sample``'s parameters: kind (0 circle, 1 hold), the object's start p0, radius,
period T, each tool's offset r (2, 3) from the object and orientation (2, 3, 3)."""
TRAJ_SIZE = TRAJECTORY_PARAMS.size
SAMPLE = Layout("object_sample", (("p", 3), ("v", 3), ("a", 3)) + TARGETS.fields)
"""``object_sample``'s output: the object's desired p, v, a, then the tools' targets
(``layouts.TARGETS``)."""
SAMPLE_SIZE = SAMPLE.size
_S_V, _S_A = SAMPLE.offset("v"), SAMPLE.offset("a")
_S_POSES, _S_TWISTS, _S_ACC = (SAMPLE.offset(f) for f in ("poses", "twists", "accelerations"))
_T_P0, _T_RADIUS, _T_PERIOD = (TRAJECTORY_PARAMS.offset(f) for f in ("p0", "radius", "period"))
_T_OFFSETS, _T_ROTATIONS = (TRAJECTORY_PARAMS.offset(f)
                            for f in ("tool_offsets", "tool_orientations"))


@nb.njit(cache=True)
def object_sample(t: float, params: np.ndarray, first: int, out: np.ndarray) -> None:
    """The desired object motion and the tools' targets at time t (ObjectTrajectory.LAYOUT,
    SAMPLE_SIZE entries), entries ``first`` to ``first + len(out)`` into out: the object
    orientation is constant, so the tools translate with the object (eq. 17-18)."""
    full = scratch(SAMPLE_SIZE)
    full[:] = 0.0
    if params[0] == 0.0:
        circle_motion(t, params[_T_P0:_T_P0 + 3], params[_T_RADIUS], params[_T_PERIOD], full)
    else:
        full[0:3] = params[_T_P0:_T_P0 + 3]
    for k in range(2):
        base = _S_POSES + N_POSE * k
        for a in range(3):
            full[base + a] = full[a] + params[_T_OFFSETS + 3 * k + a]
            full[_S_TWISTS + N_TWIST * k + a] = full[_S_V + a]  # linear part, angular 0
            full[_S_ACC + N_TWIST * k + a] = full[_S_A + a]
        for a in range(9):
            full[base + 3 + a] = params[_T_ROTATIONS + 9 * k + a]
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
    params = np.zeros((2, N_ARM + 1, PARAM_WIDTH))
    params[:, :N_ARM, _AXIS + 2] = 1.0
    params[:, :, _MASS] = 1.0
    model = np.zeros(MODEL_SIZE)
    model_eval(np.zeros(2 * N_Q), np.arange(2 * N_Q, dtype=np.int64), params, True, model)
    sensing_eval(np.zeros(N_WRENCH), model, np.zeros(10), np.zeros(SENSING_SIZE))
    imp = np.ones(IMP_SIZE)
    model[OFF_R:OFF_J] = np.tile(np.eye(3).ravel(), 2)
    model[OFF_J:OFF_JDV] = np.tile(np.eye(N_TWIST, N_ARM).ravel(), 2)
    targets = np.zeros(TARGETS_SIZE)
    targets[0:2 * N_POSE] = np.tile(np.r_[np.zeros(3), np.eye(3).ravel()], 2)
    xi = np.zeros(XI_SIZE)
    xi.flags.writeable = False  # as Drake serves a discrete state's value
    wrench = np.zeros(N_WRENCH)
    impedance_refs(model, targets, xi, wrench, wrench, imp, np.zeros(REFS_SIZE))
    xi_step(xi, np.zeros(N_WRENCH), np.zeros(N_WRENCH), imp, 1e-3, np.zeros(XI_SIZE))
    stepped = np.zeros(XI_SIZE)  # ObjectImpedance steps its state in place
    xi_step(stepped, np.zeros(N_WRENCH), np.zeros(N_WRENCH), imp, 1e-3, stepped)
    model[OFF_M:OFF_H] = np.tile(np.eye(N_ARM).ravel(), 2)
    law = np.zeros(LAW_PARAMS.size)
    law[LAW_PARAMS.offset("use_eta")] = 1.0
    law[LAW_PARAMS.offset("outer")] = SWITCH_TANH
    sliding_mode_law(model, np.zeros(REFS_SIZE), np.zeros(0), np.zeros(0), law, np.zeros(0),
                     np.zeros(N_Q), np.zeros(HELD_SIZE))
    guard_quantities(np.zeros(2 * N_Q), np.arange(N_Q, dtype=np.int64), -np.ones(N_Q), np.ones(N_Q),
                     0.0, 0, np.zeros(3), np.zeros(SENSING_SIZE), model, np.zeros((2, 3)),
                     np.zeros(GUARD_SIZE))
    traj = np.zeros(TRAJ_SIZE)
    traj[4:6] = 0.2, 10.0
    object_sample(1.0, traj, 9, np.zeros(TARGETS_SIZE))
    cfg = np.ones(GUARD_CFG_SIZE)
    guard_step(np.zeros(2 * N_Q), np.zeros(N_Q), 0.0, cfg, -np.ones(1), np.zeros(GUARD_SIZE))
    guard_bounds(np.zeros(2 * N_Q), 0.0, np.arange(N_Q, dtype=np.int64), -np.ones(N_Q),
                 np.ones(N_Q), cfg, 0, traj, np.zeros(SENSING_SIZE), model, np.zeros((2, 3)),
                 np.zeros(GUARD_SIZE))
    quintic(1.0, 10.0)
    _WARM = True
    return time.perf_counter() - start
