"""Sliding-mode torque laws (eq. 24-29): SMIC(sgn), MSMIC(tanh), and the IFC baseline.

    e = q_d - q,  s = de + Lambda e                                        (eq. 24-25)
    SMIC(sgn):   tau = M (qdd_d + Lambda de + K sgn(s)) + C qdot + G       (eq. 26)
    MSMIC(tanh): tau = M (qdd_d + Lambda de + eta s) + C qdot + G
                       + K tanh(K M^-1 s / epsilon)                        (eq. 29)

K is per joint: SMIC's K = diag(k) [rad/s^2] sits inside M; MSMIC's K = diag(k_i M_ii(q_start))
[N m] sits outside, so for the same k both laws switch with about the same torque. (With the
same K in both, MSMIC's tanh argument K M^-1 s / epsilon is huge on the light wrist joints and
the discrete loop at 1 ms chatters: docs/DESIGN.md §8.)

The torque is computed at each control tick and held (zero-order hold) until the next.
Drake steps the discrete plant before the controllers' updates at the same time, so the
state a tick sees is the one its torque is applied from: no computational delay
(tests/test_timing.py). It is saturated at the iiwa14's effort limits, as the drives (and the
plant, which clips actuation) would; the logged torque is therefore the applied one.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import Context, LeafSystem

from dualarm_drake.dynamics import ModelEval
from dualarm_drake.iiwa_params import EFFORT_LIMITS_14
from dualarm_drake.scenario import SlidingModeConfig

LAWS = ("smic_sgn", "msmic_tanh")
HELD = ("torque", "s", "tau_law", "q_d_used", "v_d_used")
"""The held outputs, one discrete-state group each (so Drake serves them without Python)."""


def switching_gains(config: SlidingModeConfig, law: str, M_start: np.ndarray) -> np.ndarray:
    """Diagonal of K as the law applies it: k [rad/s^2] for SMIC, k_i M_ii(q_start) [N m]
    for MSMIC (see the module docstring)."""
    k = np.asarray(config.switching_gain, float)
    return k * np.diag(M_start) if law == "msmic_tanh" else k


class SlidingModeController(LeafSystem):
    """Inputs ``refs`` (56: q_d, v_d, a_d, tau_ff, 14 each) and ``model``; held outputs
    ``torque`` (14, applied: law + tau_ff, saturated), ``s`` (14), ``tau_law`` (14, eq. 26/29
    alone) and ``q_d_used`` / ``v_d_used`` (the references of the last tick)."""

    def __init__(
        self,
        config: SlidingModeConfig,
        law: str,
        M_start: np.ndarray,
        period: float,
        tau_start: np.ndarray | None = None,
        q_start: np.ndarray | None = None,
        offset: float = 0.0,
    ) -> None:
        super().__init__()
        if law not in LAWS:
            raise ValueError(f"controller: unknown sliding-mode law '{law}' (known: {LAWS})")
        self._law = law
        self._Lambda = np.asarray(config.Lambda, float)
        self._eta = float(config.eta)
        self._eps = float(config.epsilon)
        self._K = switching_gains(config, law, M_start)
        self._K_over_eps = self._K / self._eps
        self.refs = self.DeclareVectorInputPort("refs", 56)
        self.model = self.DeclareAbstractInputPort("model", Value(ModelEval.__new__(ModelEval)))
        # Start from tau_start (gravity of the model at q_start) so the first tick is not a drop.
        tau0 = np.zeros(14) if tau_start is None else np.asarray(tau_start, float)
        q0 = np.zeros(14) if q_start is None else np.asarray(q_start, float)
        initial = {"torque": tau0, "s": np.zeros(14), "tau_law": tau0, "q_d_used": q0,
                   "v_d_used": np.zeros(14)}
        self._groups = [self.DeclareDiscreteState(initial[name]) for name in HELD]
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        for name, group in zip(HELD, self._groups, strict=True):
            setattr(self, name, self.DeclareStateOutputPort(name, group))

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
            tau = ev.M @ (a_d + self._Lambda * de + self._K * np.sign(s)) + ev.h
        else:
            Minv_s = np.linalg.solve(ev.M, s)
            tau = (ev.M @ (a_d + self._Lambda * de + self._eta * s) + ev.h
                   + self._K * np.tanh(self._K_over_eps * Minv_s))
        return tau, s

    def _update(self, context: Context, state) -> None:
        ev: ModelEval = self.model.Eval(context)
        refs = self.refs.Eval(context)
        q_d, v_d = refs[0:14], refs[14:28]
        tau, s = self.torque_law(ev, q_d, v_d, refs[28:42])
        applied = np.clip(tau + refs[42:56], -EFFORT_LIMITS_14, EFFORT_LIMITS_14)
        for group, value in zip(self._groups, (applied, s, tau, q_d, v_d), strict=True):
            state.get_mutable_vector(group).SetFromVector(value)
