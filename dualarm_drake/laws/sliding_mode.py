"""The sliding-mode family (eq. 24-29): the config, kernel and block the paper's laws and
their ablations share. Each law is a module of its own (``laws.msmic``, ``laws.smic``, ...)
that picks the family's terms:

    e = q_d - q,  s = de + Lambda e                                        (eq. 24-25)
    tau = M (qdd_d + Lambda de [+ eta s] [+ K sgn(s)]) + C qdot + G
          [+ K f(K M^-1 s / epsilon)],  f = tanh, sgn or sat               (eq. 26, 29)

SMIC (eq. 26) is the inner ``K sgn(s)`` alone; MSMIC (eq. 29) is ``eta s`` with the outer
``K tanh``. K is per joint: with the switching term inside M, K = diag(k) [rad/s^2]; outside
it, K = diag(k_i M_ii(q_start)) [N m], so for the same k every law switches with about the
same torque. (With the same K in both, MSMIC's tanh argument K M^-1 s / epsilon is huge on
the light wrist joints and the discrete loop at 1 ms chatters: docs/DESIGN.md §8.)

The torque is computed at each control tick and held (zero-order hold) until the next.
Drake steps the discrete plant before the controllers' updates at the same time, so the
state a tick sees is the one its torque is applied from: no computational delay
(tests/test_timing.py). It is saturated at the iiwa14's effort limits, as the drives (and the
plant, which clips actuation) would; the logged torque is therefore the applied one.

No ``from __future__ import annotations`` here: Drake's ``yaml_load_typed`` reads
``SlidingModeConfig``'s field types.
"""

import dataclasses as dc
import typing

import numba as nb
import numpy as np
from pydrake.systems.framework import Context

from dualarm_drake.base.dense import cholesky_solve
from dualarm_drake.base.scratch import scratch
from dualarm_drake.laws.base import BlockInputs, Law, LawBlock
from dualarm_drake.robot.iiwa import EFFORT_LIMITS_14
from dualarm_drake.robot.layouts import (
    N_Q,
    Layout,
    layouts_for,
    model_offsets,
)


def _rep(value: float, n: int) -> typing.Callable[[], list[float]]:
    return lambda: [float(value)] * n


@dc.dataclass
class SlidingModeConfig:
    """Sliding-mode torque law (eq. 24-29): what every law of the family reads. Each law's
    own config (``laws.msmic.Msmic``, ...) is this class under the law's name, so the
    scenario's ``controller: !Msmic {...}`` names the law and sets its parameters at once."""

    Lambda: list[float] = dc.field(default_factory=_rep(60.0, N_Q))
    """Sliding surface s = de + Lambda e (eq. 25) [1/s]."""
    eta: float = 2.0
    """MSMIC reaching rate (eq. 29) [1/s]; the paper's 2."""
    epsilon: float = 10.0
    """tanh boundary (eq. 28-29); the paper's 10."""
    switching_gain: list[float] = dc.field(default_factory=_rep(5.0, N_Q))
    """k_i [rad/s^2]: SMIC uses K = diag(k) inside M (eq. 26); MSMIC uses
    K = diag(k_i M_ii(q_start)) [N m] (eq. 29), so both switch with the same torque size."""


SWITCH_NONE, SWITCH_SGN, SWITCH_TANH, SWITCH_SAT = 0, 1, 2, 3
"""The switching functions of the family's kernel (``PARAMS``' ``inner`` and ``outer``)."""
SWITCHES = {None: SWITCH_NONE, "sgn": SWITCH_SGN, "tanh": SWITCH_TANH, "sat": SWITCH_SAT}

def params_layout(n_q: int) -> Layout:
    """``sliding_mode_law``'s parameters for ``n_q`` joints: Lambda, the applied K,
    K / epsilon, the effort limits, eta, and the law's terms (``eta s`` on or off, the inner
    and outer switching)."""
    return Layout("sliding_mode_params", (
        ("Lambda", n_q), ("K", n_q), ("K_over_eps", n_q), ("limits", n_q),
        ("eta", 1), ("use_eta", 1), ("inner", 1), ("outer", 1),
    ))


PARAMS = params_layout(N_Q)
"""The iiwa14 pair's ``params_layout``."""


@nb.njit(cache=True)
def _switch(kind: float, x: float) -> float:
    if kind == SWITCH_TANH:
        return np.tanh(x)
    if kind == SWITCH_SGN:
        return np.sign(x)
    return min(max(x, -1.0), 1.0)




@nb.njit(cache=True)
def sliding_surface_into(model: np.ndarray, refs: np.ndarray, lam: np.ndarray, s: np.ndarray,
                         u: np.ndarray) -> None:
    """s = de + Lambda e (eq. 25) and u = qdd_d + Lambda de, the acceleration a joint-space
    sliding-mode law adds its reaching terms to (e = q_d - q; refs: ``layouts.REFS``)."""
    n_q = s.shape[0]
    off_q, off_v, _, _, _, _, _, _, _, _, _ = model_offsets(n_q // 2)
    for i in range(n_q):
        e = refs[i] - model[off_q + i]
        de = refs[n_q + i] - model[off_v + i]
        s[i] = de + lam[i] * e
        u[i] = refs[2 * n_q + i] + lam[i] * de


@nb.njit(cache=True)
def inverse_dynamics_into(model: np.ndarray, u: np.ndarray, held: np.ndarray, at: int) -> None:
    """``held[at:at + 2n]`` = M_k(q) u_k + h_k per arm k, the computed-torque part of eq. 26
    and eq. 29 (and of every law built on them): the model's blocks (``model_offsets``)
    applied to the commanded joint accelerations ``u`` (2n)."""
    n_q = u.shape[0]
    n_arm = n_q // 2
    _, _, off_m, off_h, _, _, _, _, _, _, _ = model_offsets(n_arm)
    for k in range(2):
        om = off_m + n_arm * n_arm * k
        for i in range(n_arm):
            acc = model[off_h + n_arm * k + i]
            for j in range(n_arm):
                acc += model[om + n_arm * i + j] * u[n_arm * k + j]
            held[at + n_arm * k + i] = acc


@nb.njit(cache=True)
def finish_joint_law(refs: np.ndarray, limits: np.ndarray, s: np.ndarray, torque: np.ndarray,
                     held: np.ndarray) -> None:
    """A joint-space law's last step: torque = clip(tau + tau_ff) at the effort ``limits``,
    and held (``layouts.HELD``) = [s, tau, q_d, v_d] (refs: ``layouts.REFS``)."""
    n_q = torque.shape[0]
    for i in range(n_q):
        lim = limits[i]
        torque[i] = min(max(held[n_q + i] + refs[3 * n_q + i], -lim), lim)
        held[i] = s[i]
        held[2 * n_q + i] = refs[i]
        held[3 * n_q + i] = refs[n_q + i]


@nb.njit(cache=True)
def sliding_mode_law(model: np.ndarray, refs: np.ndarray, bundle: np.ndarray,
                     targets: np.ndarray, params: np.ndarray, state: np.ndarray,
                     torque: np.ndarray, held: np.ndarray) -> None:
    """The family's tau (module docstring; eq. 26 and 29) and s = de + Lambda e (eq. 25):
    torque (2n) = clip(tau + tau_ff) at the effort limits, held (``layouts.HELD``) =
    [s, tau, q_d, v_d]. The joint count is the torque's length. A law kernel's signature
    (``laws.base``): the family reads neither the sensing ``bundle`` nor the tool
    ``targets`` and has no ``state`` of its own."""
    N_Q = torque.shape[0]
    N_ARM = N_Q // 2
    _, _, OFF_M, _, _, _, _, _, _, _, _ = model_offsets(N_ARM)
    # params_layout(N_Q)'s and layouts.HELD's offsets
    _LAMBDA, _K, _KE, _LIM, _ETA = 0, N_Q, 2 * N_Q, 3 * N_Q, 4 * N_Q
    _USE_ETA, _INNER, _OUTER = _ETA + 1, _ETA + 2, _ETA + 3
    _TAU_LAW = N_Q
    use_eta = params[_USE_ETA] != 0.0
    inner = params[_INNER]
    outer = params[_OUTER]
    eta = params[_ETA]
    s = scratch(N_Q)
    u = scratch(N_Q)
    sliding_surface_into(model, refs, params[_LAMBDA:_LAMBDA + N_Q], s, u)
    for i in range(N_Q):
        if use_eta:
            u[i] += eta * s[i]
        if inner != SWITCH_NONE:
            u[i] += params[_K + i] * _switch(inner, s[i])
    inverse_dynamics_into(model, u, held, _TAU_LAW)
    Mk = scratch(N_ARM * N_ARM).reshape((N_ARM, N_ARM))
    ms = scratch(N_ARM).reshape((N_ARM, 1))
    for k in range(2):
        om = OFF_M + N_ARM * N_ARM * k
        if outer != SWITCH_NONE:
            for i in range(N_ARM):
                ms[i, 0] = s[N_ARM * k + i]
                for j in range(N_ARM):
                    Mk[i, j] = model[om + N_ARM * i + j]
            cholesky_solve(Mk, ms)
            for i in range(N_ARM):
                j = N_ARM * k + i
                held[_TAU_LAW + j] += params[_K + j] * _switch(outer,
                                                               params[_KE + j] * ms[i, 0])
    finish_joint_law(refs, params[_LIM:_LIM + N_Q], s, torque, held)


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
    matrix (or a block-diagonal N_Q x N_Q), ``gains`` the diagonal of K as the law applies it
    (``SlidingModeLaw.switching_gains``). Returns h lambda_max(A)."""
    MK = np.linalg.solve(np.asarray(M, float), np.diag(np.asarray(gains, float)))
    A = eta * np.eye(len(gains)) + MK @ MK.T / float(epsilon)
    return float(period * np.linalg.eigvalsh(0.5 * (A + A.T))[-1])


@dc.dataclass(frozen=True)
class SlidingModeLaw(Law):
    """A law of the sliding-mode family: which of eq. 26 / 29's terms it has."""

    use_eta: bool = False
    """The reaching term ``eta s`` inside M (eq. 29)."""
    inner: str | None = None
    """The switching function inside M, ``K f(s)`` (eq. 26: ``sgn``), or None."""
    outer: str | None = None
    """The switching function outside M, ``K f(K M^-1 s / epsilon)`` (eq. 29: ``tanh``)."""

    def __post_init__(self) -> None:
        for which in (self.inner, self.outer):
            if which not in SWITCHES:
                raise ValueError(f"{self.name}: switching function '{which}' is not one of "
                                 f"{[k for k in SWITCHES if k]}")

    def switching_gains(self, config: SlidingModeConfig, M_start: np.ndarray) -> np.ndarray:
        """Diagonal of K as the law applies it: k [rad/s^2] inside M, k_i M_ii(q_start)
        [N m] outside it (module docstring)."""
        k = np.asarray(config.switching_gain, float)
        return k * np.diag(M_start) if self.outer is not None else k

    def linearised(self, config: SlidingModeConfig, M_start: np.ndarray
                   ) -> tuple[np.ndarray, float, np.ndarray]:
        """(Lambda, eta, g) of the law about s = 0 for the squeeze loop
        (``model.squeeze_loop``): s = de + Lambda e, tau ~ M (... + eta s) + diag(g) M^-1 s.
        A sgn term has no slope there (0); tanh and sat have K / epsilon, so
        g = K^2 / epsilon."""
        Lam = np.asarray(config.Lambda, float)
        eta = float(config.eta) if self.use_eta else 0.0
        if self.outer in ("tanh", "sat"):
            K = self.switching_gains(config, M_start)
            return Lam, eta, K * K / float(config.epsilon)
        return Lam, eta, np.zeros(len(config.switching_gain))

    def params(self, config: SlidingModeConfig, M_start: np.ndarray,
               effort_limits: np.ndarray | None = None) -> np.ndarray:
        """``sliding_mode_law``'s parameters (``params_layout``); ``effort_limits`` of the
        pair's joints (None: the iiwa14's)."""
        K = self.switching_gains(config, M_start)
        limits = EFFORT_LIMITS_14 if effort_limits is None else effort_limits
        packed = np.concatenate([
            np.asarray(config.Lambda, float), K, K / float(config.epsilon), limits,
            [float(config.eta), float(self.use_eta), float(SWITCHES[self.inner]),
             float(SWITCHES[self.outer])]])
        assert packed.size == params_layout(len(M_start)).size
        return packed

    def make_block(self, inputs: BlockInputs) -> "SlidingModeController":
        """The law's block (``SlidingModeController``)."""
        return SlidingModeController(self, inputs.config, inputs.M_start, inputs.period,
                                     tau_start=inputs.G_start, q_start=inputs.q_start,
                                     offset=inputs.offset,
                                     effort_limits=inputs.effort_limits)


class SlidingModeController(LawBlock):
    """Inputs ``refs`` (``layouts.REFS``: q_d, v_d, a_d, tau_ff, N_Q each) and ``model``;
    held outputs ``torque`` (N_Q, applied: law + tau_ff, saturated), ``s`` (N_Q), ``tau_law``
    (N_Q, the law alone) and ``q_d_used`` / ``v_d_used`` (the references of the last tick),
    and ``held`` (``layouts.HELD``: those four stacked). ``torque`` and ``held`` are
    discrete-state groups that Drake serves without Python (the plant and the logger read
    them). The arithmetic is ``sliding_mode_law`` with the law's terms (``SlidingModeLaw``).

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

    kernel = staticmethod(sliding_mode_law)
    """The per-tick kernel (the fused tick calls it with ``tick_params``)."""

    def __init__(
        self,
        law: SlidingModeLaw,
        config: SlidingModeConfig,
        M_start: np.ndarray,
        period: float,
        tau_start: np.ndarray | None = None,
        q_start: np.ndarray | None = None,
        offset: float = 0.0,
        effort_limits: np.ndarray | None = None,
    ) -> None:
        n_q = len(M_start)
        super().__init__(law, law.params(config, M_start, effort_limits), n_q, period, offset,
                         tau_start, q_start)
        self._K = law.switching_gains(config, M_start)
        held_layout = layouts_for(n_q // 2).HELD
        for port, field in zip(("s", "tau_law", "q_d_used", "v_d_used"), held_layout.names,
                               strict=True):
            setattr(self, port, self.DeclareVectorOutputPort(
                port, n_q, self._slicer(held_layout.slice(field)), {self.xd_ticket()}))

    def _slicer(self, part: slice):
        def calc(context: Context, out) -> None:
            out.SetFromVector(context.get_discrete_state(self._held).value()[part])

        return calc

    @property
    def K(self) -> np.ndarray:
        """The diagonal of K as applied by this law."""
        return self._K.copy()
