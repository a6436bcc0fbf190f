"""Each controller LeafSystem: its ports and one known output."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from dualarm_drake.dynamics import DualArmModel
from dualarm_drake.kinematics import damped_pinv
from dualarm_drake.scenario import (
    ImpedanceConfig,
    SlidingModeConfig,
    StationConfig,
    TrajectoryConfig,
)
from dualarm_drake.station import add_station
from dualarm_drake.systems.impedance import ObjectImpedance
from dualarm_drake.systems.sliding_mode import SlidingModeController
from dualarm_drake.systems.trajectory import ObjectTrajectory, circle_point, quintic

Q0 = np.concatenate([StationConfig().q_start_a, StationConfig().q_start_b])


@pytest.fixture(scope="module")
def model():
    return DualArmModel(StationConfig())


def test_quintic_rest_to_rest():
    T = 10.0
    assert quintic(0.0, T) == (0.0, 0.0, 0.0)
    assert quintic(T, T) == (1.0, 0.0, 0.0)
    s, ds, dds = quintic(T / 2, T)
    assert s == pytest.approx(0.5) and ds == pytest.approx(1.875 / T) and dds == pytest.approx(0)
    h = 1e-5
    for t in (1.0, 3.3, 7.9):
        assert quintic(t, T)[1] == pytest.approx((quintic(t + h, T)[0] - quintic(t - h, T)[0])
                                                 / (2 * h), rel=1e-6)


def test_circle_starts_at_object_and_closes():
    p0 = np.array([0.2007, 0.0, 0.8015])
    for t in (0.0, 10.0):
        p, v, a = circle_point(t, p0, 0.2, 10.0)
        np.testing.assert_allclose(p, p0, atol=1e-12)
        np.testing.assert_allclose(v, 0, atol=1e-12)
        np.testing.assert_allclose(a, 0, atol=1e-12)
    p, _, _ = circle_point(5.0, p0, 0.2, 10.0)  # half way round: the far side of the circle
    np.testing.assert_allclose(p, p0 - [0.4, 0, 0], atol=1e-12)
    h = 1e-5
    for t in (2.0, 6.1):
        p1, v1, a1 = circle_point(t, p0, 0.2, 10.0)
        pp, vp, _ = circle_point(t + h, p0, 0.2, 10.0)
        pm, vm, _ = circle_point(t - h, p0, 0.2, 10.0)
        np.testing.assert_allclose(v1, (pp - pm) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(a1, (vp - vm) / (2 * h), atol=1e-7)
        assert p1[2] == pytest.approx(p0[2])


def test_trajectory_system_ports():
    X_WO = RigidTransform([0.2, 0.0, 0.8])
    X_WT = [RigidTransform([0.2, -0.075, 0.8]), RigidTransform([0.2, 0.075, 0.8])]
    traj = ObjectTrajectory(TrajectoryConfig(), X_WO, X_WT, lookahead=1e-3)
    ctx = traj.CreateDefaultContext()
    ctx.SetTime(2.499)
    # The outputs at t are the targets of t + lookahead.
    np.testing.assert_allclose(traj.p_obj_d.Eval(ctx), traj.object_motion(2.5)[0])
    sizes = {traj.get_output_port(i).get_name(): traj.get_output_port(i).size()
             for i in range(traj.num_output_ports())}
    assert sizes == {"p_obj_d": 3, "v_obj_d": 3, "a_obj_d": 3, "ee_pose_d": 24,
                     "ee_twist_d": 12, "ee_accel_d": 12, "ee_targets": 48}
    p = traj.p_obj_d.Eval(ctx)
    pose = traj.ee_pose_d.Eval(ctx)
    np.testing.assert_allclose(pose[0:3] - p, [0, -0.075, 0], atol=1e-12)  # eq. 17, R_o = I
    np.testing.assert_allclose(pose[12:15] - p, [0, 0.075, 0], atol=1e-12)
    np.testing.assert_allclose(traj.ee_twist_d.Eval(ctx)[0:3], traj.v_obj_d.Eval(ctx))


def _impedance_context(model, q, use_impedance=True):
    imp = ObjectImpedance(ImpedanceConfig(), SlidingModeConfig(null_space_gain=0.0), Q0, 1e-3,
                          use_impedance)
    ctx = imp.CreateDefaultContext()
    ev = model.evaluate(q, np.zeros(14))
    ev0 = model.evaluate(Q0, np.zeros(14))
    pose = np.concatenate([np.r_[ev0.p[k], ev0.R[k].ravel()] for k in range(2)])
    imp.ee_targets.FixValue(ctx, np.concatenate([pose, np.zeros(24)]))
    imp.F_d.FixValue(ctx, np.zeros(12))
    imp.model.FixValue(ctx, ev.pack())
    return imp, ctx, ev


def test_impedance_reference_maps_pose_error(model):
    q = Q0 + 0.01 * np.sin(np.arange(14))
    imp, ctx, ev = _impedance_context(model, q)
    imp.F_eI.FixValue(ctx, np.array(ImpedanceConfig().F_eId))  # no force error
    q_d = imp.q_d.Eval(ctx)
    # First order: J (q_d - q) equals the pose error of the start pose seen from q.
    e_x = model.evaluate(Q0, np.zeros(14)).J @ (Q0 - q)
    np.testing.assert_allclose(ev.J @ (q_d - q), e_x, atol=5e-4)
    np.testing.assert_allclose(imp.v_d.Eval(ctx), 0, atol=1e-12)


def test_impedance_force_error_moves_reference_into_the_object(model):
    imp, ctx, ev = _impedance_context(model, Q0)
    imp.F_eI.FixValue(ctx, np.zeros(12))  # squeeze too weak: 0 N instead of 15 N
    # At q_start the tools and the COM are collinear along y, so the internal-force
    # feed-forward is exactly J^T F_eId, and it has no net wrench on the object.
    F_eId = np.array(ImpedanceConfig().F_eId)
    np.testing.assert_allclose(imp.tau_ff.Eval(ctx), ev.J.T @ F_eId, atol=1e-6)
    for _ in range(50):
        ctx.SetDiscreteState(imp.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
    xi = imp.xi_port.Eval(ctx)
    assert xi[1] > 0 and xi[7] < 0  # arm A moves +y, arm B -y: towards the object
    np.testing.assert_allclose(xi[1], -xi[7], rtol=1e-12)
    np.testing.assert_allclose(np.delete(xi, [1, 7]), 0, atol=1e-15)
    # IFC: no impedance, the reference stays nominal.
    ifc, ictx, _ = _impedance_context(model, Q0, use_impedance=False)
    ifc.F_eI.FixValue(ictx, np.zeros(12))
    ictx.SetDiscreteState(ifc.EvalUniquePeriodicDiscreteUpdate(ictx).get_vector().value())
    np.testing.assert_allclose(ifc.xi_port.Eval(ictx), 0)
    np.testing.assert_allclose(ifc.tau_ff.Eval(ictx), 0)


@pytest.mark.parametrize("law", ["smic_sgn", "msmic_tanh"])
def test_sliding_mode_known_output(model, law):
    ev = model.evaluate(Q0, 0.1 * np.ones(14))
    cfg = SlidingModeConfig()
    smc = SlidingModeController(cfg, law, ev.M, 1e-3)
    a_d = 0.3 * np.cos(np.arange(14))
    # On the sliding surface (e = de = 0) both laws are the computed torque M a_d + C v + G.
    tau, s = smc.torque_law(ev, ev.q, ev.v, a_d)
    np.testing.assert_allclose(s, 0)
    np.testing.assert_allclose(tau, ev.M @ a_d + ev.Cv + ev.G, atol=1e-9)
    # Off the surface: the law's own formula.
    e = 1e-3 * np.ones(14)
    tau, s = smc.torque_law(ev, ev.q + e, ev.v, a_d)
    Lam = np.asarray(cfg.Lambda)
    np.testing.assert_allclose(s, Lam * e)
    k = np.asarray(cfg.switching_gain)
    if law == "smic_sgn":
        expected = ev.M @ (a_d + k) + ev.Cv + ev.G
    else:
        K = k * np.diag(ev.M)
        expected = (ev.M @ (a_d + cfg.eta * s) + ev.Cv + ev.G
                    + K * np.tanh(K * np.linalg.solve(ev.M, s) / cfg.epsilon))
    np.testing.assert_allclose(tau, expected, atol=1e-9)


def test_sliding_mode_ports_and_hold(model):
    ev = model.evaluate(Q0, np.zeros(14))
    smc = SlidingModeController(SlidingModeConfig(), "msmic_tanh", ev.M, 1e-3, tau_start=ev.G)
    ctx = smc.CreateDefaultContext()
    np.testing.assert_allclose(smc.torque.Eval(ctx), ev.G)  # starts at the model's gravity
    names = [smc.get_input_port(i).get_name() for i in range(smc.num_input_ports())]
    assert names == ["refs", "model"]
    with pytest.raises(ValueError, match="unknown sliding-mode law"):
        SlidingModeController(SlidingModeConfig(), "pid", ev.M, 1e-3)


def test_damped_pinv_used_by_impedance_is_exact_at_start(model):
    ev = model.evaluate(Q0, np.zeros(14))
    np.testing.assert_allclose(ev.J @ damped_pinv(ev.J), np.eye(12), atol=1e-9)


def test_station_builds_without_object():
    st = add_station(DiagramBuilder(), StationConfig(with_object=False))
    assert st.object_body is None and st.plant.num_constraints() == 0
