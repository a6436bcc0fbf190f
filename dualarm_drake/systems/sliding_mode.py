"""Sliding-mode torque laws (eq. 24-29): SMIC(sgn), MSMIC(tanh), and the IFC baseline.

    e = q_d - q,  s = de + Lambda e                                        (eq. 24-25)
    SMIC(sgn):   tau = M (qdd_d + Lambda de + K sgn(s)) + C qdot + G       (eq. 26)
    MSMIC(tanh): tau = M (qdd_d + Lambda de + eta s) + C qdot + G
                       + K tanh(K M^-1 s / epsilon)                        (eq. 29)

K is per joint: SMIC's K = diag(k) [rad/s^2] sits inside M; MSMIC's K = diag(k_i M_ii(q_start))
[N m] sits outside, so for the same k both laws switch with about the same torque. (With the
same K in both, MSMIC's tanh argument K M^-1 s / epsilon is huge on the light wrist joints and
the discrete loop at 1 ms chatters: DESIGN.md section 6-7.)

The torque is computed at each control tick from the state sampled at that tick and held
(zero-order hold) until the next: one control period of computational delay, as on a real
1 kHz controller. It is saturated at the iiwa14's effort limits, as the drives (and the
plant, which clips actuation) would; the logged torque is therefore the applied one.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import Context, LeafSystem

from dualarm_drake.dynamics import ModelEval
from dualarm_drake.iiwa_params import EFFORT_LIMITS_ARRAY
from dualarm_drake.scenario import SlidingModeConfig

LAWS = ("smic_sgn", "msmic_tanh")
EFFORT_LIMITS_14 = np.tile(EFFORT_LIMITS_ARRAY, 2)


def switching_gains(config: SlidingModeConfig, law: str, M_start: np.ndarray) -> np.ndarray:
    """Diagonal of K as the law applies it: k [rad/s^2] for SMIC, k_i M_ii(q_start) [N m]
    for MSMIC (see the module docstring)."""
    k = np.asarray(config.switching_gain, float)
    return k * np.diag(M_start) if law == "msmic_tanh" else k


class SlidingModeController(LeafSystem):
    """Inputs ``q_d``, ``v_d``, ``a_d``, ``tau_ff`` (14 each), ``model``; outputs ``torque``
    (14, applied: law + tau_ff, saturated), ``tau_law`` (14, eq. 26/29 alone) and
    ``s`` (14, the sliding variable of the last tick), both held between ticks."""

    def __init__(
        self,
        config: SlidingModeConfig,
        law: str,
        M_start: np.ndarray,
        period: float,
        tau_start: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        if law not in LAWS:
            raise ValueError(f"controller: unknown sliding-mode law '{law}' (known: {LAWS})")
        self._law = law
        self._Lambda = np.asarray(config.Lambda, float)
        self._eta = float(config.eta)
        self._eps = float(config.epsilon)
        self._K = switching_gains(config, law, M_start)
        self.q_d = self.DeclareVectorInputPort("q_d", 14)
        self.v_d = self.DeclareVectorInputPort("v_d", 14)
        self.a_d = self.DeclareVectorInputPort("a_d", 14)
        self.tau_ff = self.DeclareVectorInputPort("tau_ff", 14)
        self.model = self.DeclareAbstractInputPort("model", Value(ModelEval.__new__(ModelEval)))
        # Start from tau_start (gravity of the model at q_start) so the first tick is not a drop.
        x0 = np.zeros(42)
        if tau_start is not None:
            x0[:14] = tau_start
            x0[28:] = tau_start
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.torque = self.DeclareVectorOutputPort(
            "torque", 14,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[:14]),
            {self.xd_ticket()},
        )
        self.s = self.DeclareVectorOutputPort(
            "s", 14,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[14:28]),
            {self.xd_ticket()},
        )
        self.tau_law = self.DeclareVectorOutputPort(
            "tau_law", 14,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._state).value()[28:]),
            {self.xd_ticket()},
        )

    @property
    def K(self) -> np.ndarray:
        """The diagonal of K as applied by this law."""
        return self._K.copy()

    def torque_law(
        self, ev: ModelEval, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(tau, s) of eq. 26 or eq. 29 at the model state ``ev``."""
        e = q_d - ev.q
        de = v_d - ev.v
        s = de + self._Lambda * e
        if self._law == "smic_sgn":
            qdd_u = a_d + self._Lambda * de + self._K * np.sign(s)
            tau = ev.M @ qdd_u + ev.Cv + ev.G
        else:
            qdd_u = a_d + self._Lambda * de + self._eta * s
            Minv_s = np.linalg.solve(ev.M, s)
            tau = ev.M @ qdd_u + ev.Cv + ev.G + self._K * np.tanh(self._K * Minv_s / self._eps)
        return tau, s

    def _update(self, context: Context, state) -> None:
        ev: ModelEval = self.model.Eval(context)
        tau, s = self.torque_law(
            ev, self.q_d.Eval(context), self.v_d.Eval(context), self.a_d.Eval(context)
        )
        applied = np.clip(tau + self.tau_ff.Eval(context), -EFFORT_LIMITS_14, EFFORT_LIMITS_14)
        state.get_mutable_vector(self._state).SetFromVector(np.concatenate([applied, s, tau]))
