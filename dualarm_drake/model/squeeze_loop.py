"""The squeeze loop's discrete stability limit, derived (docs/DESIGN.md §6).

The loop: at each control tick the admittance (eq. 21) turns the internal-force reading F_eI
into xi'' = (K_eId (F_eId - F_eI) - B_m xi' - K_m xi) / M_m; the joint references (eq. 23)
put xi'' into qdd_d, xi' into qd_d and xi into q_d; the sliding-mode law (eq. 24-29) makes
a torque of them, held over the control period; the plant steps; the wrist sensors' reading
of that step is the next tick's F_eI. The naive picture, force = M_X xi'' within one tick,
gives e+ = -r e with r = K_eId M_X / M_m: stable for r < 1.

What the plant really does with a commanded acceleration is set by Drake's SAP weld
constraint. SAP treats a weld as "near rigid": compliant, with the regularization
R = beta^2 / (4 pi^2) w, beta = 0.1 (``SapWeldConstraint``), w = |W|_F / 6 the rms norm of
the weld's 6 x 6 Delassus block W = J diag(A)^-1 J^T (``SapModel`` in Drake 1.51), and the
bias v_hat = -g / (2 h) on the constraint error g. That w is dominated by the wrist roll (link
7's I_zz = 0.001 kg m^2: W_rz ~ 10^3), so the weld is soft in translation: a one-tick push
comes out in the force over several ticks, about 0.65, 0.24, 0.05, -0.02, ... of M_X times
it (``weld_kernel``). The loop's fastest mode flips sign every tick (z = -1); there the
later ticks' shares cancel part of the first one, H(-1) = 0.65 - 0.24 + 0.05 + ... ~ 0.46,
so the loop gain at z = -1 is about 0.46 r and the limit lies near r = 1 / 0.46 ~ 2.2.

``one_tick_map`` is the whole loop linearised about the start pose: the plant (both arms
and the free cube, 20 velocities, held by the two SAP welds), the sliding-mode law
(MSMIC's tanh by its slope, SMIC's sgn left out), the joint references, the admittance
integrated as the code does (semi-implicit Euler over the control period, then n plant steps
under the held torque) and the sampled wrist reading. Configuration-dependent terms (the
change of M, J, G with q) are left out: they act like small stiffnesses, not at z = -1.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, SpatialInertia, UnitInertia

from dualarm_drake.laws.registry import IMPEDANCE_LAWS
from dualarm_drake.model.dynamics import DualArmModel, task_space_dynamics
from dualarm_drake.robot.arms import add_iiwa_arms, arm_description, object_pose_at_start
from dualarm_drake.robot.iiwa import ARMS, TOOL_BODY
from dualarm_drake.robot.kinematics import damped_pinv
from dualarm_drake.robot.layouts import N_TWIST, N_WRENCH, XI
from dualarm_drake.scenario.schema import Scenario, StationConfig
from dualarm_drake.scenario.stochastic import resolve

WELD_BETA = 0.1
"""Drake's near-rigid parameter of a SAP weld constraint (``SapWeldConstraint::kBeta``)."""

NEUTRAL_TOL = 1e-6
"""Eigenvalues this close to z = 1 are the loop's neutral modes, left out of its radius."""


@dc.dataclass(frozen=True)
class SqueezeLoop:
    """The linearised parts of the squeeze loop at q_start (``squeeze_loop`` builds it).

    Plant: ``M`` (nv x nv, nv = 2n + 6: arm A, arm B, the cube's [w; v]), ``J``
    (N_WRENCH x nv: each weld's constraint velocity [w; v] at its tool origin, arm A then B),
    ``R`` (N_WRENCH, the SAP regularization). Controller, from its own model: ``M_c``,
    ``J_c``, ``J_pinv`` (N_Q x N_Q, N_WRENCH x N_Q, N_Q x N_WRENCH). Gains as in the
    scenario; the impedance's are N_WRENCH-vectors.
    """

    M: np.ndarray
    J: np.ndarray
    R: np.ndarray
    arm_v: np.ndarray
    """The arms' velocities' indices (one per joint of the pair) in the plant's."""
    p_tools: np.ndarray
    """The tool origins (2 x 3), world, at q_start [m]."""
    p_obj: np.ndarray
    """The object's COM, world, at q_start [m]: where F_eI's moments are referred."""
    M_c: np.ndarray
    J_c: np.ndarray
    J_pinv: np.ndarray
    M_X: np.ndarray
    """diag(J^+T M_c J^+) (N_WRENCH): the task-space mass r is defined with [kg]."""
    Lambda: np.ndarray
    eta: float
    tanh_gain: np.ndarray
    """MSMIC's K * K / epsilon (one per joint; zero for SMIC, whose sgn has no slope)."""
    null_space_gain: float
    K_eId: np.ndarray
    B_m: np.ndarray
    K_m: np.ndarray
    M_m: np.ndarray
    time_step: float
    period: float

    @property
    def ratios(self) -> np.ndarray:
        """r = K_eId M_X / M_m on each axis (N_WRENCH; 0 where K_eId = 0)."""
        return self.K_eId * self.M_X / self.M_m


def _plant_with_cube(station: StationConfig) -> tuple[MultibodyPlant, object, dict]:
    """The station's bodies in a continuous plant: both arms and the cube as a free body."""
    plant = MultibodyPlant(0.0)
    arms = add_iiwa_arms(plant, station)
    side = station.object_side
    cube = plant.AddRigidBody(
        "cube", plant.AddModelInstance("object"),
        SpatialInertia(station.object_mass, np.zeros(3), UnitInertia.SolidBox(side, side, side)))
    plant.Finalize()
    for arm, q in zip(ARMS, (station.q_start_a, station.q_start_b), strict=True):
        plant.SetDefaultPositions(arms[arm], np.asarray(q, float))
    plant.SetDefaultFloatingBaseBodyPose(cube, object_pose_at_start(station))
    return plant, cube, arms


def _weld_parts(station: StationConfig) -> tuple[np.ndarray, ...]:
    """M, J, R, the arm velocity indices and the tool origins of the welded station."""
    plant, cube, arms = _plant_with_cube(station)
    ctx = plant.CreateDefaultContext()
    M = plant.CalcMassMatrix(ctx)
    W = plant.world_frame()
    X_WC = plant.EvalBodyPoseInWorld(ctx, cube)
    trees, rows, tools = [], [], []
    n_arm = arm_description(station).n_joints
    for arm in ARMS:
        tool = plant.GetBodyByName(TOOL_BODY, arms[arm])
        p = plant.EvalBodyPoseInWorld(ctx, tool).translation()
        J_tool = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, tool.body_frame(), np.zeros(3), W, W)
        J_cube = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, cube.body_frame(), X_WC.inverse() @ p, W, W)
        rows.append(J_cube - J_tool)  # the weld's body A is the tool, body B the cube
        tools.append(p)
        trees.append(np.array([plant.GetJointByName(f"iiwa_joint_{i}", arms[arm])
                               .velocity_start() for i in range(1, n_arm + 1)]))
    start = cube.floating_velocities_start_in_v()
    trees.append(np.arange(start, start + N_TWIST))
    J = np.vstack(rows)
    R = np.empty(N_WRENCH)
    for i in range(len(ARMS)):
        weld = slice(N_TWIST * i, N_TWIST * (i + 1))
        Ji = J[weld]
        Wi = sum(Ji[:, t] @ (Ji[:, t] / np.diag(M)[t]).T for t in trees)
        R[weld] = WELD_BETA**2 / (4 * np.pi**2) * np.linalg.norm(Wi) / N_TWIST
    return M, J, R, np.concatenate(trees[:2]), np.array(tools)


def squeeze_loop(scenario: Scenario) -> SqueezeLoop:
    """The squeeze loop of ``scenario``, linearised at q_start. Raises ValueError for what it
    does not model: no impedance loop, no welded cube, a control delay."""
    scenario = resolve(scenario)
    st = scenario.station
    if (not scenario.law.uses_impedance or not st.with_object
            or st.grasp != "weld" or scenario.control_delay_ticks != 0):
        raise ValueError(f"squeeze_loop: models an impedance controller "
                         f"({', '.join(IMPEDANCE_LAWS)}) on the welded cube with no control "
                         "delay")
    M, J, R, arm_v, tools = _weld_parts(st)
    q_start = np.concatenate([st.q_start_a, st.q_start_b])
    ev = DualArmModel(st, scenario.model_error).evaluate(q_start, np.zeros(len(q_start)))
    imp = scenario.impedance
    J_pinv = damped_pinv(ev.J, imp.pinv_sigma0, imp.pinv_lambda_max)
    # The law about s = 0: its eta and the slope of its outer switching (sgn has none).
    Lam, eta, outer_gain = scenario.law.linearised(scenario.controller, ev.M)
    return SqueezeLoop(
        M=M, J=J, R=R, arm_v=arm_v, p_tools=tools,
        p_obj=object_pose_at_start(st).translation(),
        M_c=ev.M, J_c=ev.J, J_pinv=J_pinv,
        M_X=np.diag(task_space_dynamics(ev, J_pinv)[0]).copy(),
        Lambda=Lam, eta=eta, tanh_gain=outer_gain,
        null_space_gain=float(imp.null_space_gain),
        K_eId=np.asarray(imp.K_eId, float), B_m=np.asarray(imp.B_m, float),
        K_m=np.asarray(imp.K_m, float), M_m=np.asarray(imp.M_m, float),
        time_step=float(st.plant_config.time_step), period=float(scenario.control_period))


def with_ratio(loop: SqueezeLoop, r: float) -> SqueezeLoop:
    """``loop`` with M_m = K_eId M_X / r on every axis with K_eId > 0 (others unchanged)."""
    force = loop.K_eId > 0
    M_m = np.where(force, loop.K_eId * loop.M_X / max(r, 1e-300), loop.M_m)
    return dc.replace(loop, M_m=M_m)


def _state_size(nv: int) -> int:
    """The one-tick map's state size: the plant's [dq; dv] (nv each), the admittance's
    state (``XI``) and arm A's F_eI reading (N_TWIST)."""
    return 2 * nv + XI.size + N_TWIST


def _matrices(loop: SqueezeLoop) -> tuple[np.ndarray, ...]:
    """The one-tick map's pieces: (controller: state -> torque, the impedance step,
    one plant step) as matrices; see ``one_tick_map`` for the state."""
    nv, h, P = loop.M.shape[0], loop.time_step, loop.period
    Jp, Jc, Mc = loop.J_pinv, loop.J_c, loop.M_c
    n_q = Mc.shape[0]
    n = _state_size(nv)
    iq, iv, ixi, ixd, iF = (slice(0, nv), slice(nv, 2 * nv),
                            slice(2 * nv, 2 * nv + N_WRENCH),
                            slice(2 * nv + N_WRENCH, 2 * nv + XI.size), slice(2 * nv + XI.size, n))
    # xi'' of eq. 21 (F_d = 0): arm A reads F_eI, arm B reads -F_eI (eq. 16, W = I).
    A_acc = np.zeros((N_WRENCH, n))
    A_acc[:, iF] = -loop.K_eId[:, None] * np.vstack([np.eye(N_TWIST), -np.eye(N_TWIST)])
    A_acc[:, ixd] = -np.diag(loop.B_m)
    A_acc[:, ixi] -= np.diag(loop.K_m)
    A_acc /= loop.M_m[:, None]
    # Joint references (eq. 23) and the law (eq. 24-29), about rest: e, de and qdd_d.
    Sq = np.zeros((n_q, n))
    Sq[:, iq] = np.eye(nv)[loop.arm_v]
    Sv = np.zeros((n_q, n))
    Sv[:, iv] = np.eye(nv)[loop.arm_v]
    X_xi, X_xd = np.zeros((N_WRENCH, n)), np.zeros((N_WRENCH, n))
    X_xi[:, ixi], X_xd[:, ixd] = np.eye(N_WRENCH), np.eye(N_WRENCH)
    null = np.eye(n_q) - Jp @ Jc
    e = Jp @ (X_xi - Jc @ Sq) - loop.null_space_gain * null @ Sq
    de = Jp @ X_xd - Sv
    s = de + loop.Lambda[:, None] * e
    tau = Mc @ (Jp @ A_acc + loop.Lambda[:, None] * de + loop.eta * s)
    tau += loop.tanh_gain[:, None] * np.linalg.solve(Mc, s)
    # The impedance's semi-implicit Euler step over the control period (kernels.xi_step).
    imp = np.zeros((XI.size, n))
    imp[XI.slice("xi_dot")] = X_xd + P * A_acc
    imp[XI.slice("xi")] = X_xi + P * imp[XI.slice("xi_dot")]
    # One SAP step of the welded plant under the held torque, and its wrist reading.
    Rinv = 1.0 / loop.R
    H_inv = np.linalg.inv(loop.M + loop.J.T @ (Rinv[:, None] * loop.J))
    B_tau = np.zeros((nv, n_q))
    B_tau[loop.arm_v] = np.eye(n_q)
    # v+ = H^-1 (M v* + J^T R^-1 v_hat), v* = v + h M^-1 tau, v_hat = -J q / (2 h)
    V_q = H_inv @ loop.J.T @ (Rinv[:, None] * -loop.J) / (2 * h)
    V_v = H_inv @ loop.M
    V_tau = h * H_inv @ B_tau
    # gamma = -R^-1 (J v+ - v_hat); the wrench on the cube [f; n at the COM] / h per weld
    G_q = -Rinv[:, None] * (loop.J @ V_q + loop.J / (2 * h))
    G_v = -Rinv[:, None] * (loop.J @ V_v)
    G_tau = -Rinv[:, None] * (loop.J @ V_tau)
    to_F = np.zeros((N_TWIST, N_WRENCH))
    for k, sign in enumerate((0.5, -0.5)):
        r = loop.p_tools[k] - loop.p_obj
        cross = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        # gamma rows per weld: [moment (3), force (3)]; F_eI rows: [force (3), moment (3)]
        w = N_TWIST * k
        to_F[0:3, w + 3:w + 6] = sign * np.eye(3)
        to_F[3:6, w:w + 3] = sign * np.eye(3)
        to_F[3:6, w + 3:w + 6] = sign * cross
    to_F /= h
    return tau, imp, (V_q, V_v, V_tau, to_F @ G_q, to_F @ G_v, to_F @ G_tau)


def one_tick_map(loop: SqueezeLoop, r: float | None = None) -> np.ndarray:
    """The squeeze loop's linearised one-tick map x+ = A x (eq. 21, 23, 24-29, the welds).

    State x = [dq (nv), dv (nv), xi, xi' (``XI``), F_eI of arm A (N_TWIST)]: the plant's
    displacement and velocity from rest (arms, then the cube's [w; v]), the admittance's
    state, and the wrist reading the next tick uses (Drake's sampled reaction forces: the
    last plant step's). A tick computes the torque from x, steps xi, then the plant takes
    ``period / time_step`` steps under that torque. ``r``: set M_m = K_eId M_X / r first
    (``with_ratio``); None keeps the scenario's M_m.
    """
    if r is not None:
        loop = with_ratio(loop, r)
    nv = loop.M.shape[0]
    n = _state_size(nv)
    tau, imp, (V_q, V_v, V_tau, F_q, F_v, F_tau) = _matrices(loop)
    steps = max(1, round(loop.period / loop.time_step))
    A = np.zeros((n, n))
    A[2 * nv:2 * nv + XI.size] = imp
    q, v = np.eye(n)[:nv], np.eye(n)[nv:2 * nv]
    for _ in range(steps):
        F = F_q @ q + F_v @ v + F_tau @ tau
        v = V_q @ q + V_v @ v + V_tau @ tau
        q = q + loop.time_step * v
    A[:nv], A[nv:2 * nv], A[2 * nv + XI.size:] = q, v, F
    return A


def spectral_radius(loop: SqueezeLoop, r: float | None = None) -> float:
    """Largest |z| of ``one_tick_map(loop, r)``, leaving out its neutral modes at z = 1 (the
    common drift of an axis pair with K_m = 0, which the internal force does not see)."""
    z = np.linalg.eigvals(one_tick_map(loop, r))
    z = z[np.abs(z - 1.0) > NEUTRAL_TOL]
    return float(np.abs(z).max())


def critical_ratio(loop: SqueezeLoop, lo: float = 0.5, hi: float = 6.0,
                   tol: float = 1e-4) -> float:
    """The r = K_eId M_X / M_m at which ``spectral_radius`` reaches 1 (bisection; stable
    below). Raises ValueError if [lo, hi] does not bracket it."""
    if spectral_radius(loop, lo) >= 1.0 or spectral_radius(loop, hi) < 1.0:
        raise ValueError(f"critical_ratio: r in [{lo:g}, {hi:g}] does not bracket the limit")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if spectral_radius(loop, mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def weld_kernel(loop: SqueezeLoop, steps: int = 12, axis: int = 1) -> np.ndarray:
    """The welded plant alone: F_eI[axis] / M_X[axis] after each of ``steps`` plant steps,
    when the first step's torque is M_c J^+ times a unit acceleration reference (+e_axis on
    arm A, -e_axis on arm B) and the others' zero. A rigid weld would give [1, 0, 0, ...]:
    the naive one-tick model."""
    nv = loop.M.shape[0]
    _, _, (V_q, V_v, V_tau, F_q, F_v, F_tau) = _matrices(loop)
    push = np.zeros(N_WRENCH)
    push[axis], push[N_TWIST + axis] = 1.0, -1.0
    tau = loop.M_c @ loop.J_pinv @ push
    q, v, out = np.zeros(nv), np.zeros(nv), []
    for k in range(steps):
        u = tau if k == 0 else np.zeros_like(tau)
        out.append((F_q @ q + F_v @ v + F_tau @ u)[axis])
        v = V_q @ q + V_v @ v + V_tau @ u
        q = q + loop.time_step * v
    return np.asarray(out) / loop.M_X[axis]


def nyquist_gain(kernel: np.ndarray) -> float:
    """H(-1) = c_1 - c_2 + c_3 - ... of a ``weld_kernel``: the loop gain per unit r of the
    pure force loop 1 + r H(z) = 0 at z = -1, where it first goes unstable (r = 1 / H(-1))."""
    c = np.asarray(kernel, float)
    return float(np.sum(c * (-1.0) ** np.arange(c.size)))


def with_squeeze_mass(loop: SqueezeLoop, M_m: float) -> SqueezeLoop:
    """``loop`` with M_m = ``M_m`` on every axis with K_eId > 0 (others unchanged): the same
    mass on both arms, as a scenario sets it."""
    return dc.replace(loop, M_m=np.where(loop.K_eId > 0, float(M_m), loop.M_m))


def critical_mass(loop: SqueezeLoop, tol: float = 1e-4) -> float:
    """M_m* [kg]: the M_m (the same on every axis with K_eId > 0) at which
    ``spectral_radius`` reaches 1, stable above (bisection in log M_m to ``tol`` relative).
    inf when the loop is unstable at every M_m (``motion_radius`` >= 1); raises ValueError
    when it is stable at every M_m down to 10^-6 of the force axes' K_eId M_X."""
    force = loop.K_eId > 0
    if not np.any(force):
        raise ValueError("critical_mass: no axis with K_eId > 0")
    scale = float(np.max(loop.K_eId[force] * loop.M_X[force]))
    lo, hi = 1e-6 * scale, 1e3 * scale  # r from 10^6 down to 10^-3
    if spectral_radius(with_squeeze_mass(loop, hi)) >= 1.0:
        return float("inf")
    if spectral_radius(with_squeeze_mass(loop, lo)) < 1.0:
        raise ValueError("critical_mass: stable at every M_m")
    while hi / lo > 1.0 + tol:
        mid = np.sqrt(lo * hi)
        if spectral_radius(with_squeeze_mass(loop, mid)) < 1.0:
            hi = mid
        else:
            lo = mid
    return float(np.sqrt(lo * hi))


def motion_radius(loop: SqueezeLoop) -> float:
    """The loop's spectral radius with no force feedback (K_eId = 0): above 1 the servo
    itself (eq. 24-29 at the control period) is unstable and no M_m or K_eId can help."""
    return spectral_radius(dc.replace(loop, K_eId=np.zeros_like(loop.K_eId)))


def without_switching(loop: SqueezeLoop) -> SqueezeLoop:
    """``loop`` with MSMIC's tanh slope left out, as SMIC's sgn is: the loop a switching
    term that flips every tick (saturated, no slope on average) leaves."""
    return dc.replace(loop, tanh_gain=np.zeros_like(loop.tanh_gain))


def largest_stable_scale(loop: SqueezeLoop, field: str, tol: float = 1e-3) -> float:
    """The largest c in [0, 1] for which the servo alone (K_eId = 0) with ``field``
    (``"tanh_gain"``: MSMIC's slope K^2 / epsilon, so c = (k'/k)^2 = epsilon / epsilon')
    scaled by c is stable: 1 when it is stable as it is, 0 when not even
    at c -> 0."""
    free = dc.replace(loop, K_eId=np.zeros_like(loop.K_eId))
    value = np.asarray(getattr(loop, field), float)

    def radius(c: float) -> float:
        return spectral_radius(dc.replace(free, **{field: c * value}))

    if radius(1.0) < 1.0:
        return 1.0
    if not np.any(value) or radius(tol) >= 1.0:
        return 0.0
    lo, hi = tol, 1.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return lo
