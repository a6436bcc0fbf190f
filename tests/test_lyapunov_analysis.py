"""analysis.stability.analyze: eq. 37 checked along a log, on logs whose answer is known."""

from __future__ import annotations

import types

import numpy as np

from dualarm_drake.analysis import stability


class _UnitModel:
    """M = I, C qdot + G = 0: tau* = tau_law - qdd (eq. 32), zero on the logs below."""

    def evaluate(self, q, v, split=False):
        return types.SimpleNamespace(M=np.eye(14), h=np.zeros(14))


def _log(rate: float, n: int = 400, period: float = 1e-3) -> dict[str, np.ndarray]:
    t = np.arange(n) * period
    s = np.outer(np.exp(-rate * t), np.linspace(0.5, 1.5, 14))
    zeros = np.zeros((n, 14))  # constant v, no torque: tau* = 0, the assumption holds
    return {"t": t, "s": s, "q": zeros, "v": zeros, "tau_law": zeros}


def test_v_decaying_faster_than_the_bound_stays_under_it():
    eta = 5.0  # V of s ~ e^(-20 t) falls as e^(-40 t), the bound as e^(-10 t)
    summary, _ = stability.analyze(_UnitModel(), _log(rate=20.0), np.full(14, 1.0), eta,
                                   epsilon=1e-6, period=1e-3)
    assert summary["assumption_holds_fraction"] == 1.0
    assert summary["bound_violations_where_assumption_holds"] == 0
    # After the restart sample (where V/bound = 1 by construction) V is well under: at the
    # second sample e^(-2 (20 - 5) 1e-3) = 0.970.
    assert 0.96 < summary["bound_max_ratio_after_restart"] < 0.975


def test_v_decaying_slower_than_the_bound_violates_it():
    eta = 20.0  # the bound demands e^(-40 t); V of s ~ e^(-2 t) falls as e^(-4 t)
    summary, _ = stability.analyze(_UnitModel(), _log(rate=2.0), np.full(14, 1.0), eta,
                                   epsilon=1e-6, period=1e-3)
    assert summary["bound_violations_where_assumption_holds"] > 300
    assert summary["bound_max_ratio_after_restart"] > 100.0  # e^(36 * 0.4) at the end
