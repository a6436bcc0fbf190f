"""The super-twisting algorithm (STA), a second-order sliding-mode law, on the paper's sliding
surface and behind its object impedance with internal-force regulation (eq. 20-25):

    e = q_d - q,  s = de + Lambda e                                        (eq. 24-25)
    tau = M (qdd_d + Lambda de + k1 |s|^(1/2) sgn(s) + w) + C qdot + G,
    w' = k2 sgn(s)                                               (per joint, k1, k2 > 0)

With the plant M qdd + C qdot + G = tau + tau_p (tau_p: whatever the model misses), the
closed loop is the super-twisting algorithm of Levant (1993) in s:

    s' = -k1 |s|^(1/2) sgn(s) + v,   v' = -k2 sgn(s) + rho,   v = -w - M^-1 tau_p,
    rho = -d/dt (M^-1 tau_p),

so s and s' reach zero in finite time for a perturbation rate |rho| <= L when k2 is large
enough for k1 (``moreno_osorio_k2_min``), and w converges to -M^-1 tau_p: the integral
absorbs the perturbation instead of switching against it. The control is continuous in time:
only w' switches. References: A. Levant, "Sliding order and sliding accuracy in sliding mode
control", Int. J. Control 58(6), 1247-1263, 1993; J. A. Moreno and M. Osorio, "Strict
Lyapunov functions for the super-twisting algorithm", IEEE Trans. Automatic Control 57(4),
1035-1040, 2012.

Discrete time (docs/DESIGN.md §2): the torque is computed at each control tick and held for
the control period h, as the family's; w is the law's own state (2n entries, arm A's joints
first), a discrete state of the block and a field of the fused tick's state. Two
discretisations (``discretisation``):

- ``implicit`` (the default; Brogliato, Polyakov and Efimov, "The implicit discretization
  of the super-twisting sliding-mode control algorithm", IEEE Trans. Automatic Control
  65(8), 3707-3713, 2020): the tick solves the STA for the next s its own model predicts,
  x = s_k - h u_k (the plant without tau_p), with the set-valued sgn at x = 0,

      x = s_k - h w_k - h k1 |x|^(1/2) Sgn(x) - h^2 k2 Sgn(x),   w+ = w_k + h k2 Sgn(x),
      u_k = k1 |x|^(1/2) Sgn(x) + w+   (= (s_k - x) / h),

  in closed form (``_implicit_step``): x = 0 and w+ = s_k / h while |s_k - h w_k| <= h^2
  k2, else sqrt|x| is the positive root of r^2 + h k1 r + h^2 k2 = |s_k - h w_k|. The
  control has no numerical chattering: on the surface it is u_k = s_k / h, which cancels a
  perturbation changing by less than h k2 a tick with one tick's lag (|s| of order h |M^-1
  tau_p|).
- ``explicit`` (forward Euler): u_k = k1 |s_k|^(1/2) sgn(s_k) + w_k, then
  w+ = w_k + h k2 sgn(s_k). The sampled STA of Levant (1993): |s| stays within a band of
  order h^2 and s' of order h, so u chatters by an amount of order (k1^2 + k2) h a tick.

The torque is saturated at the effort limits (w keeps integrating while saturated: no
anti-windup). The held values (``layouts.HELD``) are the family's: s, tau_law (M (...) + h,
without tau_ff), q_d, v_d.

No ``from __future__ import annotations`` here: Drake's ``yaml_load_typed`` reads
``SuperTwisting``'s field types.
"""

import dataclasses as dc

import numba as nb
import numpy as np

from dualarm_drake.laws.base import BlockInputs, Law, LawBlock
from dualarm_drake.laws.sliding_mode import (
    _rep,
    finish_joint_law,
    inverse_dynamics_into,
    sliding_surface_into,
)
from dualarm_drake.robot.iiwa import EFFORT_LIMITS_14
from dualarm_drake.robot.layouts import N_Q, Layout

PERTURBATION_RATE = 100.0
"""L [rad/s^3]: the bound on every joint's |d/dt M^-1 tau_p| the default gains are made for,
above what the circle needs after its start (docs/DESIGN.md §2 gives the measurement)."""


def levant_gains(L: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """(k1, k2) = (1.5 sqrt(L), 1.1 L), Levant's choice for a perturbation rate bound L
    (Levant 1998's differentiator and 2003's controller; an empirical rule, not his 1993
    sufficient condition)."""
    L = np.asarray(L, float)
    return 1.5 * np.sqrt(L), 1.1 * L


def moreno_osorio_k2_min(k1: np.ndarray | float, L: np.ndarray | float,
                         delta1: float = 0.0) -> np.ndarray:
    """The smallest k2 of Moreno and Osorio's (2012) sufficient condition for the perturbed
    STA (their perturbations |rho1| <= delta1 |s|^(1/2), |rho2| <= delta2 = L), which also
    needs k1 > 2 delta1:

        k2 > k1 (5 delta1 k1 + 6 delta2 + 4 (delta1 + delta2 / k1)^2) / (2 (k1 - 2 delta1)).

    Here the perturbation enters the integral's channel only (delta1 = 0), where it reads
    k2 > 3 L + 2 L^2 / k1^2."""
    k1 = np.asarray(k1, float)
    L = np.asarray(L, float)
    if np.any(k1 <= 2.0 * delta1):
        raise ValueError("moreno_osorio_k2_min: needs k1 > 2 delta1")
    return k1 * (5 * delta1 * k1 + 6 * L + 4 * (delta1 + L / k1) ** 2) / (2 * (k1 - 2 * delta1))


def _default_k1() -> list[float]:
    # Levant's k1 = 1.5 sqrt(L).
    return [float(levant_gains(PERTURBATION_RATE)[0])] * N_Q


def _default_k2() -> list[float]:
    # Moreno and Osorio's condition at k1 = 1.5 sqrt(L) is k2 > 3.89 L: 4 L.
    return [4.0 * PERTURBATION_RATE] * N_Q


@dc.dataclass
class SuperTwisting:
    """The super-twisting law's parameters: ``controller: !SuperTwisting {k1: [...], ...}``.
    Its own gains (what a tuning study sweeps) are ``k1`` and ``k2``; ``Lambda`` is the
    family's sliding surface."""

    Lambda: list[float] = dc.field(default_factory=_rep(60.0, N_Q))
    """Sliding surface s = de + Lambda e (eq. 25) [1/s], as the family's."""
    k1: list[float] = dc.field(default_factory=_default_k1)
    """The proportional gain of k1 |s|^(1/2) sgn(s) inside M [rad^(1/2) s^(-3/2)], per
    joint (A1..A7, B1..B7)."""
    k2: list[float] = dc.field(default_factory=_default_k2)
    """The integral's rate w' = k2 sgn(s) inside M [rad/s^3], per joint."""
    discretisation: str = "implicit"
    """``implicit`` (Brogliato et al. 2020) or ``explicit`` (forward Euler): module
    docstring."""


DISCRETISATIONS = ("implicit", "explicit")


def params_layout(n_q: int) -> Layout:
    """``super_twisting_law``'s parameters for ``n_q`` joints: Lambda, k1, k2, the effort
    limits, the control period and the discretisation (1: implicit, 0: explicit)."""
    return Layout("super_twisting_params", (
        ("Lambda", n_q), ("k1", n_q), ("k2", n_q), ("limits", n_q), ("period", 1),
        ("implicit", 1)))


PARAMS = params_layout(N_Q)
"""The iiwa14 pair's ``params_layout``."""


@nb.njit(cache=True)
def _implicit_step(s: float, k1: float, k2: float, h: float, w: np.ndarray, i: int) -> float:
    """One implicit STA tick of joint i (module docstring): steps ``w[i]`` to w+ in place and
    returns u_k = k1 |x|^(1/2) Sgn(x) + w+, x the next s of the nominal loop."""
    p = s - h * w[i]
    if abs(p) <= h * h * k2:
        # x = 0: Sgn(x) = p / (h^2 k2) in [-1, 1], so w+ = w_k + p / h = s_k / h.
        w[i] = s / h
        return w[i]
    sgn = np.sign(p)
    root = 0.5 * (np.sqrt(h * h * k1 * k1 + 4.0 * (abs(p) - h * h * k2)) - h * k1)
    w[i] += h * k2 * sgn
    return k1 * root * sgn + w[i]


@nb.njit(cache=True)
def super_twisting_law(model: np.ndarray, refs: np.ndarray, bundle: np.ndarray,
                       targets: np.ndarray, params: np.ndarray, state: np.ndarray,
                       torque: np.ndarray, held: np.ndarray) -> None:
    """One tick of the super-twisting law (module docstring): torque (2n) = clip(tau +
    tau_ff) at the effort limits, held (``layouts.HELD``) = [s, tau, q_d, v_d], and the
    integral ``state`` (w, 2n) stepped in place over the control period, implicitly or by
    forward Euler (``params``' flag). A law kernel's signature (``laws.base``); the sensing
    ``bundle`` and the tool ``targets`` are not read."""
    N_Q = torque.shape[0]
    # params_layout(N_Q)'s and layouts.HELD's offsets
    _LAMBDA, _K1, _K2, _LIM, _PERIOD = 0, N_Q, 2 * N_Q, 3 * N_Q, 4 * N_Q
    _IMPLICIT = _PERIOD + 1
    _TAU_LAW = N_Q
    h = params[_PERIOD]
    implicit = params[_IMPLICIT] != 0.0
    s = np.empty(N_Q)
    u = np.empty(N_Q)
    sliding_surface_into(model, refs, params[_LAMBDA:_LAMBDA + N_Q], s, u)
    for i in range(N_Q):
        k1 = params[_K1 + i]
        k2 = params[_K2 + i]
        if implicit:
            sta = _implicit_step(s[i], k1, k2, h, state, i)
        else:
            sgn = np.sign(s[i])
            sta = k1 * np.sqrt(abs(s[i])) * sgn + state[i]
            # This tick's torque uses w_k; the next one's w_k + h k2 sgn(s_k).
            state[i] += h * k2 * sgn
        u[i] += sta
    inverse_dynamics_into(model, u, held, _TAU_LAW)
    finish_joint_law(refs, params[_LIM:_LIM + N_Q], s, torque, held)


@dc.dataclass(frozen=True)
class SuperTwistingLaw(Law):
    """The super-twisting law (module docstring) behind the shared object impedance."""

    def params(self, config: SuperTwisting, period: float,
               effort_limits: np.ndarray | None = None) -> np.ndarray:
        """``super_twisting_law``'s parameters (``params_layout``) for the control period
        ``period``; ``effort_limits`` of the pair's joints (None: the iiwa14's)."""
        if config.discretisation not in DISCRETISATIONS:
            raise ValueError(f"controller.discretisation: '{config.discretisation}' is not "
                             f"one of {', '.join(DISCRETISATIONS)}")
        limits = EFFORT_LIMITS_14 if effort_limits is None else effort_limits
        packed = np.concatenate([
            np.asarray(config.Lambda, float), np.asarray(config.k1, float),
            np.asarray(config.k2, float), np.asarray(limits, float),
            [float(period), float(config.discretisation == "implicit")]])
        assert packed.size == params_layout(len(config.Lambda)).size
        return packed

    def linearised(self, config: SuperTwisting, M_start: np.ndarray
                   ) -> tuple[np.ndarray, float, np.ndarray]:
        """(Lambda, eta, g) about s = 0 for the squeeze loop (``model.squeeze_loop``), as
        ``SlidingModeLaw.linearised``: the STA has no eta s, and neither of its terms has a
        finite slope there (|s|^(1/2) is infinitely steep, w integrates a sgn), so they are
        left out as SMIC's sgn is (docs/DESIGN.md §6)."""
        n = len(config.Lambda)
        return np.asarray(config.Lambda, float), 0.0, np.zeros(n)

    def make_block(self, inputs: BlockInputs) -> "SuperTwistingController":
        """The law's block (``SuperTwistingController``)."""
        return SuperTwistingController(self, inputs.config, inputs.period,
                                       tau_start=inputs.G_start, q_start=inputs.q_start,
                                       offset=inputs.offset,
                                       effort_limits=inputs.effort_limits)


class SuperTwistingController(LawBlock):
    """Inputs ``refs`` (``layouts.REFS``: q_d, v_d, a_d, tau_ff) and ``model``; state
    outputs ``torque`` (2n, applied: law + tau_ff, saturated), ``held`` (``layouts.HELD``:
    s, tau_law, q_d, v_d of the last tick) and ``w`` (2n, the integral after the last tick,
    rad/s^2). Drake serves the three without Python. The arithmetic is
    ``super_twisting_law``.

    .. pydrake_system::

        name: SuperTwistingController
        input_ports:
        - refs
        - model
        output_ports:
        - torque
        - held
        - w
    """

    kernel = staticmethod(super_twisting_law)
    """The per-tick kernel (the fused tick calls it with ``tick_params`` and keeps
    ``tick_state`` in its own state)."""

    def __init__(self, law: SuperTwistingLaw, config: SuperTwisting, period: float,
                 tau_start: np.ndarray | None = None, q_start: np.ndarray | None = None,
                 offset: float = 0.0, effort_limits: np.ndarray | None = None,
                 w_start: np.ndarray | None = None) -> None:
        n_q = len(config.Lambda)
        super().__init__(law, law.params(config, period, effort_limits), n_q, period, offset,
                         tau_start, q_start, state_name="w",
                         # The integral w starts at zero: the model's gravity and the
                         # references' feed-forward carry the first tick.
                         state_start=np.zeros(n_q) if w_start is None else w_start)


LAW = SuperTwistingLaw(
    name="super_twisting", config=SuperTwisting, label="super-twisting",
    equation="Levant 1993 STA on eq. 25's s", uses_impedance=True)
