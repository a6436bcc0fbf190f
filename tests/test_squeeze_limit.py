"""The squeeze loop's derived stability limit (model/squeeze_loop.py, docs/DESIGN.md §6),
checked against the simulated plant: the SAP weld's response tick by tick, the boundary at
three K_eId, and closed-loop runs that tell the naive limit r < 1 from the real one.

The measured boundary comes from short runs of the circle (``msmic_tanh_no_ff``, 0.3 s,
1 ms): on the unstable side the squeeze oscillates with a sign flip every tick (z = -1) and
grows until the internal-force guard stops the run; on the stable side that oscillation
decays. The tests re-measure it at M_m 2 % either side of the predicted limit.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dualarm_drake.control.controller import wrist_sensing
from dualarm_drake.control.model import ModelEvaluator
from dualarm_drake.model import squeeze_loop as S
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.model.feasibility import SQUEEZE_RATIO_LIMIT, load_scenario
from dualarm_drake.station.station import make_station
from tests.conftest import ROOT, run_simulation

CIRCLE = ROOT / "diagrams/circle_transport.yaml"
SQUEEZE = (1, 7)  # the y axes of arm A and arm B


def _scenario(name: str, K_eId: float, M_m: float, duration: float, period: float = 1e-3):
    K = [0, float(K_eId), 0, 0, 0, 0, 0, float(K_eId), 0, 0, 0, 0]
    M = [1, float(M_m), 1, 1, 1, 1, 1, float(M_m), 1, 1, 1, 1]
    return load_scenario(CIRCLE, name, f"{{duration: {duration}, control_period: {period}, "
                         f"impedance: {{M_m: {M}, K_eId: {K}}}}}", allow_unstable=True)


def _measured_z(F: np.ndarray) -> float:
    """|z| of the period-2 mode of a force log: the growth per tick of the second difference
    F_k - (F_k-1 + F_k+1) / 2, fitted from tick 6 while it is between 1e-7 and 300 N."""
    d = np.abs(F[1:-1] - 0.5 * (F[:-2] + F[2:]))
    k = np.arange(1, F.size - 1)
    ok = (k >= 6) & (d > 1e-7)
    big = np.flatnonzero((k >= 6) & (d >= 300.0))
    if big.size:
        ok &= k < k[big[0]]
    return float(np.exp(np.polyfit(k[ok], np.log(d[ok]), 1)[0]))


def _model_z(loop: S.SqueezeLoop) -> float:
    """|z| of the map's oscillating (Re z < 0) eigenvalue of largest size."""
    z = np.linalg.eigvals(S.one_tick_map(loop))
    return float(np.abs(z[z.real < 0]).max())


def _with_M_m(loop: S.SqueezeLoop, M_m: float) -> S.SqueezeLoop:
    return dc.replace(loop, M_m=np.where(loop.K_eId > 0, M_m, loop.M_m))


@pytest.fixture(scope="module")
def loop() -> S.SqueezeLoop:
    return S.squeeze_loop(load_scenario(CIRCLE, "msmic_tanh_no_ff"))


def test_weld_kernel_is_the_plants_response_tick_by_tick(loop):
    """The station's plant, open loop: the gravity torque plus one step of M_c J^+ times a
    unit squeeze acceleration. Its F_eI,A,y, step by step, is the derived weld kernel; a
    rigid weld would put all of it (M_X) into the first step."""
    scenario = load_scenario(CIRCLE, "msmic_tanh_no_ff")
    station = make_station(scenario.station)
    model = DualArmModel(scenario.station)
    builder = DiagramBuilder()
    st = builder.AddSystem(station.diagram)
    ev = builder.AddSystem(ModelEvaluator(
        model, station.q_index, station.v_index, station.plant.num_positions(),
        station.plant.num_velocities(), split=True))
    sensing = builder.AddSystem(wrist_sensing(station))
    builder.Connect(st.GetOutputPort("state"), ev.plant_state)
    builder.Connect(st.GetOutputPort("wrist_wrench"), sensing.wrist_wrench)
    builder.Connect(ev.model_port, sensing.model)
    builder.ExportInput(st.GetInputPort("actuation"), "u")
    builder.ExportOutput(sensing.F_eI, "F_eI")
    diagram = builder.Build()
    gravity = model.evaluate(np.concatenate([scenario.station.q_start_a,
                                             scenario.station.q_start_b]), np.zeros(14)).G
    push = np.zeros(12)
    push[1], push[7] = 1.0, -1.0
    tau = loop.M_c @ loop.J_pinv @ push

    def forces(first: np.ndarray) -> np.ndarray:
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        out = []
        for k in range(8):
            diagram.get_input_port(0).FixValue(ctx, gravity + (first if k == 0 else 0.0))
            sim.AdvanceTo((k + 1) * scenario.station.plant_config.time_step)
            out.append(diagram.GetOutputPort("F_eI").Eval(ctx)[1])
        return np.array(out)

    measured = (forces(tau) - forces(np.zeros(14))) / loop.M_X[1]
    derived = S.weld_kernel(loop, 8)
    np.testing.assert_allclose(measured, derived, atol=2e-3)
    assert 0.6 < measured[0] < 0.7 and 0.2 < measured[1] < 0.3  # spread, not one tick
    assert S.nyquist_gain(derived) == pytest.approx(0.463, abs=0.005)


@pytest.mark.parametrize("K_eId", [2.0, 5.0, 8.0])
def test_derived_limit_matches_the_measured_boundary(loop, K_eId):
    """At M_m 2 % below the derived limit (r 2 % above it) the run diverges; 2 % above it
    the run settles; the measured growth per tick of the z = -1 mode is the map's."""
    loop = dc.replace(loop, K_eId=np.where(loop.K_eId > 0, K_eId, 0.0))
    r_c = S.critical_ratio(loop)
    assert 2.1 < r_c < 2.25
    M_m_limit = K_eId * np.mean(loop.M_X[list(SQUEEZE)]) / r_c
    for factor, stable in ((0.98, False), (1.02, True)):
        M_m = factor * M_m_limit
        logs = run_simulation(_scenario("msmic_tanh_no_ff", K_eId, M_m, 0.3),
                              allow_unstable=True)
        F = logs["F_eI"][:, 1]
        z = _measured_z(F)
        assert z == pytest.approx(_model_z(_with_M_m(loop, M_m)), abs=0.01)
        if stable:
            assert logs.complete and z < 1.0
            assert np.ptp(F[-50:]) < 0.5  # the oscillation has died out
        else:
            assert z > 1.0
            assert not logs.complete and logs.stopped_by == "internal_force"


def test_the_limit_is_near_two_not_one():
    """r = 1.5 settles (the naive one-tick model, e+ = -r e, calls it unstable); r = 2.6
    diverges. With the J^T F_eId feed-forward (``msmic_tanh``): it does not change the loop."""
    loop = S.squeeze_loop(load_scenario(CIRCLE, "msmic_tanh"))
    assert S.spectral_radius(loop, 1.5) < 1.0 < S.spectral_radius(loop, 2.6)
    M_X = loop.M_X[1]
    ok = run_simulation(_scenario("msmic_tanh", 5.0, 5.0 * M_X / 1.5, 0.3))
    assert ok.complete and abs(ok["F_eI"][-1, 1] - 15.0) < 0.1
    assert np.ptp(ok["F_eI"][-50:, 1]) < 0.05
    bad = run_simulation(_scenario("msmic_tanh", 5.0, 5.0 * M_X / 2.6, 0.3),
                         allow_unstable=True)
    assert not bad.complete and bad.stopped_by == "internal_force"
    assert bad.t[-1] < 0.05


def test_the_rule_is_on_the_safe_side_at_1_ms_only(loop):
    """SQUEEZE_RATIO_LIMIT (2) lies under the derived limit at the 1 ms control period; at
    2 ms the torque is held for two plant steps, the weld's spread no longer helps, and the
    limit falls to r ~ 1.26 (r = 1.33 diverges, 1.19 settles), which the rule does not see."""
    assert SQUEEZE_RATIO_LIMIT < S.critical_ratio(loop) < 1.1 * SQUEEZE_RATIO_LIMIT
    slow = S.squeeze_loop(_scenario("msmic_tanh_no_ff", 5.0, 100.0, 0.4, period=2e-3))
    r_c = S.critical_ratio(slow)
    assert 1.2 < r_c < 1.3
    for factor, stable in ((1.05, False), (0.95, True)):
        M_m = 5.0 * slow.M_X[1] / (factor * r_c)
        logs = run_simulation(_scenario("msmic_tanh_no_ff", 5.0, M_m, 0.4, period=2e-3),
                              allow_unstable=True)
        assert (_measured_z(logs["F_eI"][:, 1]) < 1.0) == stable
