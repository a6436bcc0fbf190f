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
from pydrake.systems.framework import Context

from dualarm_drake.base.systems import TickSystem
from dualarm_drake.control import kernels as K
from dualarm_drake.control.model import model_value
from dualarm_drake.model.dynamics import ModelEval
from dualarm_drake.robot.iiwa import EFFORT_LIMITS_14
from dualarm_drake.scenario.schema import SlidingModeConfig

LAWS = ("smic_sgn", "msmic_tanh")
HELD = ("s", "tau_law", "q_d_used", "v_d_used")
"""The held values besides the torque, 14 each, in the ``held`` state group and port."""


def switching_gains(config: SlidingModeConfig, law: str, M_start: np.ndarray) -> np.ndarray:
    """Diagonal of K as the law applies it: k [rad/s^2] for SMIC, k_i M_ii(q_start) [N m]
    for MSMIC (see the module docstring)."""
    k = np.asarray(config.switching_gain, float)
    return k * np.diag(M_start) if law == "msmic_tanh" else k


TANH_SWITCHING_LIMIT = 2.0
"""``tanh_switching_ratio`` above this: MSMIC's tanh switches like sgn (forward-Euler limit)."""


def tanh_switching_ratio(M: np.ndarray, gains: np.ndarray, epsilon: float, eta: float,
                         period: float) -> float:
    """How far MSMIC's discrete loop is from switching like sgn (eq. 29 linearised).

    With the plant M qdd + h = tau, eq. 29 gives s' = -eta s - M^-1 K tanh(K M^-1 s / eps),
    linearised s' = -A s with A = eta I + (M^-1 K)(M^-1 K)^T / eps (K diagonal, M symmetric).
    Held over one control period h, s+ = (I - h A) s, which contracts only while
    h lambda_max(A) < 2: above ``TANH_SWITCHING_LIMIT`` s overshoots its surface every tick
    and the tanh term flips sign each tick as sgn would. ``M`` is one arm's 7 x 7 mass
    matrix (or a block-diagonal 14 x 14), ``gains`` the diagonal of K as the law applies it
    (``switching_gains``). Returns h lambda_max(A)."""
    MK = np.linalg.solve(np.asarray(M, float), np.diag(np.asarray(gains, float)))
    A = eta * np.eye(len(gains)) + MK @ MK.T / float(epsilon)
    return float(period * np.linalg.eigvalsh(0.5 * (A + A.T))[-1])


class SlidingModeController(TickSystem):
    """Inputs ``refs`` (56: q_d, v_d, a_d, tau_ff, 14 each) and ``model``; held outputs
    ``torque`` (14, applied: law + tau_ff, saturated), ``s`` (14), ``tau_law`` (14, eq. 26/29
    alone) and ``q_d_used`` / ``v_d_used`` (the references of the last tick), and ``held``
    (56: those four stacked). ``torque`` and ``held`` are discrete-state groups that Drake
    serves without Python (the plant and the logger read them). The law is
    ``kernels.sliding_mode_law``.

    .. pydrake_system::

        name: SlidingModeController
        input_ports:
        - refs
        - model
        output_ports:
        - torque
        - held
        - s
        - tau_law
        - q_d_used
        - v_d_used
    """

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
        self._K = switching_gains(config, law, M_start)
        self._params = np.concatenate([
            np.asarray(config.Lambda, float), self._K, self._K / float(config.epsilon),
            EFFORT_LIMITS_14, [float(config.eta), float(law == "msmic_tanh")],
        ])
        assert self._params.size == K.LAW_SIZE
        self.refs = self.DeclareVectorInputPort("refs", 56)
        self.model = self.DeclareAbstractInputPort("model", model_value())
        # Start from tau_start (gravity of the model at q_start) so the first tick is not a drop.
        tau0 = np.zeros(14) if tau_start is None else np.asarray(tau_start, float)
        q0 = np.zeros(14) if q_start is None else np.asarray(q_start, float)
        self._torque = self.DeclareDiscreteState(tau0)
        self._held = self.DeclareDiscreteState(np.concatenate([np.zeros(14), tau0, q0,
                                                               np.zeros(14)]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        # Bound once: these run every control tick.
        self._model_of, self._refs_of = self.model.Eval, self.refs.Eval
        self._law_of = K.sliding_mode_law
        self.torque = self.DeclareStateOutputPort("torque", self._torque)
        self.held = self.DeclareStateOutputPort("held", self._held)
        for k, name in enumerate(HELD):
            setattr(self, name, self.DeclareVectorOutputPort(
                name, 14, self._slicer(14 * k), {self.xd_ticket()}))

    def _slicer(self, lo: int):
        def calc(context: Context, out) -> None:
            out.SetFromVector(context.get_discrete_state(self._held).value()[lo:lo + 14])

        return calc

    def tick_params(self) -> np.ndarray:
        """``kernels.sliding_mode_law``'s parameters (the fused path's)."""
        return self._params

    @property
    def K(self) -> np.ndarray:
        """The diagonal of K as applied by this law."""
        return self._K.copy()

    def torque_law(
        self, ev: ModelEval | np.ndarray, q_d: np.ndarray, v_d: np.ndarray, a_d: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(tau, s) of eq. 26 or eq. 29 at the model state ``ev`` (ModelEval or flat)."""
        flat = ev.pack() if isinstance(ev, ModelEval) else np.asarray(ev, float)
        torque, held = np.empty(14), np.empty(K.HELD_SIZE)
        refs = np.concatenate([q_d, v_d, a_d, np.zeros(14)]).astype(float)
        K.sliding_mode_law(flat, refs, self._params, torque, held)
        return held[14:28].copy(), held[0:14].copy()

    def _update(self, context: Context, state) -> None:
        self._law_of(self._model_of(context), self._refs_of(context), self._params,
                     state.get_mutable_value(self._torque), state.get_mutable_value(self._held))
