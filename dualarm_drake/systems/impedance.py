"""Object impedance with internal-force regulation (eq. 20-23), read as an admittance.

The literal eq. 22 feeds the *measured* object error back through M_m^-1; on a rigid grasp the
internal (squeeze) direction cannot move, so that loop integrates the force error with no
damping and diverges (docs/DESIGN.md §3). Here the impedance model instead moves a
compliant reference X_c = X_d + xi for the end-effectors:

    M_m xi'' + B_m xi' + K_m xi = K_eId (F_eId - F_eI) + F_d          (eq. 21, admittance)

Signs: both force terms are the OPPOSITE of the paper's printed eq. 22 (and eq. 23, 29 through
qdd_d), which with X~ = X_d - X = -xi reads M_m xi'' + B_m xi' + K_m xi = -K_eId F~ - F_d.
F_eI is the internal wrench the end-effectors apply *on* the object (sensing.py; arm A's
15 N squeeze reads +15 N, the paper's F_eId). A squeeze that is too weak (F_eI,A,y < 15 N)
must push arm A's reference further into the object (xi_A,y > 0): the + sign. On a rigid grasp
F_eI ~ F_ff + k xi (k > 0), so the loop stiffness is K_m + K_eId k with this sign and
K_m - K_eId k (divergent) with the printed one, which holds only for F_eI measured as the force
on the end-effector (F_eId,A,y = -15 N). F_d here is the external wrench acting on the
end-effector (the disturbance as known to the impedance, ``disturbance.known_to_impedance``;
0 otherwise), and a compliant reference yields along it (steady state xi = F_d / K_m): the +
sign; the paper's -F_d is the same for F_d as the force the end-effector exerts.
Derivation: docs/DESIGN.md §4-5. With the
joint servo's Cartesian stiffness k = eta Lambda M_X on a rigid grasp, the squeeze loop is
(M_m + K_eId m) xi'' + (B_m + K_eId m (Lambda + eta)) xi' + (K_m + K_eId m eta Lambda) xi =
K_eId F_eId: every coefficient is positive, so it is stable for any positive gains, and
K_m = 0 on the force axes gives zero steady-state force error.

The joint references (eq. 23) are then the compliant Cartesian reference mapped through the
damped pseudo-inverse at the measured configuration:

    e = J^+ (X_c - x(q)) + g_n (I - J^+ J)(q_rest - q),  q_d = q + e
    qd_d = J^+ Xd_c (+ the null-space term's rate, zero),
    qdd_d = J^+ (Xdd_c - Jdot qdot)                                  (eq. 7, 23)

q_d is re-made from the measured q every tick, so qd_d and qdd_d are NOT the time derivatives
of q_d (the derivation of eq. 32-37 assumes they are): the law tracks the Cartesian reference
X_c, not a joint trajectory (docs/DESIGN.md §7).

Eq. 19 puts F_eI in the unified arm-object dynamics, so the torque law's model term includes
the desired internal wrench, tau_ff = J^T F_eId (``internal_force_feedforward``); the force
loop above then only removes the residual. Without it the squeeze must come from servo error,
and the servo's anisotropic Cartesian stiffness (eta Lambda M_X) turns a y squeeze into a
millimetre-scale z sag of the object.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from dualarm_drake.dynamics import ModelEval
from dualarm_drake.kinematics import (
    cross_rows,
    damped_pinv_blocks,
    pose_error_batch,
    rotation_exp,
)
from dualarm_drake.scenario import ImpedanceConfig, SlidingModeConfig


class ObjectImpedance(LeafSystem):
    """Inputs: ``ee_targets`` (48: tool poses (24), twists (12), accelerations (12), as
    ObjectTrajectory), ``F_eI`` (12), ``F_d`` (12), ``model``. State: xi, xi' (24),
    updated every control period.
    Outputs: ``q_d``, ``v_d``, ``a_d`` (14 each), ``tau_ff`` (14: J^T F_eId, the desired
    internal wrench of the unified model eq. 19), ``refs`` (56: those four stacked, what the
    sliding-mode law reads), ``F_eId`` (12), ``xi`` (12).

    ``use_impedance=False`` is the IFC baseline: xi stays 0 and F_eI is ignored.
    """

    def __init__(
        self,
        config: ImpedanceConfig,
        servo: SlidingModeConfig,
        q_rest: np.ndarray,
        period: float,
        use_impedance: bool = True,
        offset: float = 0.0,
    ) -> None:
        super().__init__()
        self._M = np.asarray(config.M_m, float)
        self._B = np.asarray(config.B_m, float)
        self._K = np.asarray(config.K_m, float)
        self._KeId = np.asarray(config.K_eId, float)
        self._F_eId = np.asarray(config.F_eId, float)
        self._use = use_impedance
        self._feedforward = use_impedance and config.internal_force_feedforward
        self._q_rest = np.asarray(q_rest, float)
        self._g_null = servo.null_space_gain
        self._sigma0, self._lam = servo.pinv_sigma0, servo.pinv_lambda_max
        self._h = period
        self.ee_targets = self.DeclareVectorInputPort("ee_targets", 48)
        self.F_eI = self.DeclareVectorInputPort("F_eI", 12)
        self.F_d = self.DeclareVectorInputPort("F_d", 12)
        self.model = self.DeclareAbstractInputPort("model", Value(ModelEval.__new__(ModelEval)))
        self._state = self.DeclareDiscreteState(24)
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        self._refs = self.DeclareCacheEntry(
            "joint references",
            _producer(self._calc_refs),
            {self.input_port_ticket(port.get_index()) for port in (
                self.ee_targets, self.F_eI, self.F_d, self.model
            )} | {self.xd_ticket()},
        )
        self.refs = self.DeclareVectorOutputPort(
            "refs", 56, self._slicer(0, 56), {self._refs.ticket()}
        )
        for name, lo in (("q_d", 0), ("v_d", 14), ("a_d", 28), ("tau_ff", 42)):
            port = self.DeclareVectorOutputPort(
                name, 14, self._slicer(lo, lo + 14), {self._refs.ticket()}
            )
            setattr(self, name, port)
        self.F_eId_port = self.DeclareVectorOutputPort(
            "F_eId", 12, lambda c, o: o.SetFromVector(self._F_eId), {self.nothing_ticket()}
        )
        self.xi_port = self.DeclareVectorOutputPort(
            "xi", 12, lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[:12]),
            {self.xd_ticket()},
        )

    def _slicer(self, lo: int, hi: int):
        def calc(context: Context, out: BasicVector) -> None:
            out.SetFromVector(self._refs.Eval(context)[lo:hi])

        return calc

    def _xi_ddot(self, context: Context, xi: np.ndarray, xi_dot: np.ndarray) -> np.ndarray:
        """Eq. 21 solved for xi'' (diagonal M_m)."""
        force = self._KeId * (self._F_eId - self.F_eI.Eval(context)) + self.F_d.Eval(context)
        return (force - self._B * xi_dot - self._K * xi) / self._M

    def _update(self, context: Context, state) -> None:
        if not self._use:
            return
        x = context.get_discrete_state(self._state).value()
        xi, xi_dot = x[:12], x[12:]
        xi_dot_new = xi_dot + self._h * self._xi_ddot(context, xi, xi_dot)
        xi_new = xi + self._h * xi_dot_new  # semi-implicit Euler
        state.get_mutable_vector(self._state).SetFromVector(np.concatenate([xi_new, xi_dot_new]))

    def compliant_reference(self, context: Context):
        """X_c = X_d (+) xi and its rates: (p (2,3), R (2,3,3), twist (12), accel (12))."""
        targets = self.ee_targets.Eval(context)
        pose = targets[:24].reshape(2, 12)
        twist, accel = targets[24:36], targets[36:48]
        p = pose[:, :3]
        R = pose[:, 3:].reshape(2, 3, 3)
        if self._use:
            x = context.get_discrete_state(self._state).value()
            xi, xi_dot = x[:12], x[12:]
            xi2 = xi.reshape(2, 6)
            p = p + xi2[:, :3]
            if xi2[:, 3:].any():  # orientation offsets only arise from moment errors or F_d
                R = np.array([rotation_exp(xi2[k, 3:]) @ R[k] for k in range(2)])
            twist = twist + xi_dot
            accel = accel + self._xi_ddot(context, xi, xi_dot)
        return p, R, twist, accel

    def _calc_refs(self, context: Context, value) -> None:
        ev: ModelEval = self.model.Eval(context)
        p_c, R_c, twist_c, accel_c = self.compliant_reference(context)
        pinv = damped_pinv_blocks(ev.blocks, self._sigma0, self._lam)  # (2, 7, 6)
        # Columns: pose error, reference twist, reference acceleration less Jdot qdot.
        rhs = np.stack(
            [pose_error_batch(p_c, R_c, ev.p, ev.R),
             twist_c.reshape(2, 6),
             (accel_c - ev.Jdot_v).reshape(2, 6)],
            axis=2,
        )
        mapped = pinv @ rhs  # (2, 7, 3)
        e = mapped[:, :, 0].ravel()
        if self._g_null:
            dq = (self._q_rest - ev.q).reshape(2, 7, 1)
            e += self._g_null * (dq - pinv @ (ev.blocks @ dq)).ravel()
        out = value.get_mutable_value()
        out[0:14] = ev.q + e
        out[14:28] = mapped[:, :, 1].ravel()
        out[28:42] = mapped[:, :, 2].ravel()
        if self._feedforward:
            # F_eId is referred to the COM (eq. 13-14); at the tool point n = n_o - r x f.
            W = self._F_eId.reshape(2, 6).copy()
            r = 0.5 * (ev.p[0] - ev.p[1]) * np.array([[1.0], [-1.0]])  # r_A, r_B
            W[:, 3:] -= cross_rows(r, W[:, :3])
            out[42:56] = (ev.blocks.transpose(0, 2, 1) @ W[:, :, None]).ravel()
        else:
            out[42:56] = 0.0


def _producer(calc):
    from pydrake.common.value import AbstractValue
    from pydrake.systems.framework import ValueProducer

    return ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(56)), calc=calc)
