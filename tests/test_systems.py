"""Each controller LeafSystem: its ports and one known output."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common.value import Value
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from dualarm_drake.control.impedance import ObjectImpedance
from dualarm_drake.control.trajectory import ObjectTrajectory
from dualarm_drake.laws.registry import LAWS, law_named
from dualarm_drake.laws.sliding_mode import SlidingModeConfig, SlidingModeController
from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.model.path import circle_point, quintic
from dualarm_drake.robot.iiwa import EFFORT_LIMITS_14
from dualarm_drake.scenario.schema import (
    ImpedanceConfig,
    StationConfig,
    TrajectoryConfig,
)
from dualarm_drake.station.station import add_station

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
    imp = ObjectImpedance(ImpedanceConfig(null_space_gain=0.0), Q0, 1e-3,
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


def _tick(smc, ctx) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One periodic update of the controller, then its public outputs (torque, s, tau_law)."""
    values = smc.EvalUniquePeriodicDiscreteUpdate(ctx)
    for i in range(values.num_groups()):
        ctx.SetDiscreteState(i, values.get_vector(i).value())
    return smc.torque.Eval(ctx), smc.s.Eval(ctx), smc.tau_law.Eval(ctx)


def _plant_acceleration(plant, ctx, q, v, tau):
    """q'' = M^-1 (tau - C v + tau_g) of the station plant (no cube): the true arms."""
    plant.SetPositionsAndVelocities(ctx, np.concatenate([q, v]))
    M = plant.CalcMassMatrix(ctx)
    rhs = tau - plant.CalcBiasTerm(ctx) + plant.CalcGravityGeneralizedForces(ctx)
    return np.linalg.solve(M, rhs)


def _sat(x):
    return np.clip(x, -1.0, 1.0)


SLIDING_DYNAMICS = {
    # law: (eta s in s', the switching term inside M (applied to s), outside M (to
    # K M^-1 s / eps, then through M^-1 K)); each as the law's module docstring writes it.
    "smic_sgn": (False, np.sign, None),
    "msmic_tanh": (True, None, np.tanh),
    "ifc": (True, None, np.tanh),
    "smic_eta": (True, np.sign, None),
    "msmic_no_eta": (False, None, np.tanh),
    "eta_only": (True, None, None),
    "msmic_sgn": (True, None, np.sign),
    "msmic_sat": (True, None, _sat),
}
"""The closed-loop s' each sliding-mode law must give (eq. 32 and its ablations)."""


def test_every_sliding_mode_law_has_its_dynamics_here():
    from dualarm_drake.laws.sliding_mode import SlidingModeLaw
    family = {n for n, law in LAWS.items() if isinstance(law, SlidingModeLaw)}
    assert family == set(SLIDING_DYNAMICS)


@pytest.mark.parametrize("law", sorted(SLIDING_DYNAMICS))
def test_sliding_mode_law_gives_the_sliding_dynamics(law, rng):
    """Eq. 32: the torque the controller outputs, fed through the plant's q'' = M^-1 (tau - h),
    makes s' = -[eta s] - [K f_in(s)] - [M^-1 K f_out(K M^-1 s / eps)] with the law's terms
    (``SLIDING_DYNAMICS``): s' = -K sgn(s) for SMIC, -eta s - M^-1 K tanh(K M^-1 s / eps)
    for MSMIC, and so on for each ablation.

    The plant here is the station's own MultibodyPlant without the cube (an exact model), not
    the controller's; s' = e'' + Lambda e' with e'' = qdd_d - q''. Checked on the surface
    (s = 0) and off it (|s| up to about 0.1 rad/s, where the wrist's tanh argument
    K M^-1 s / eps is of order one, so tanh, sat and sgn differ there).
    """
    use_eta, inner, outer = SLIDING_DYNAMICS[law]
    station = add_station(DiagramBuilder(), StationConfig(with_object=False))
    plant = station.plant
    pctx = plant.CreateDefaultContext()
    bare = DualArmModel(StationConfig(with_object=False))
    cfg = SlidingModeConfig()
    Lam = np.asarray(cfg.Lambda)
    for scale in (0.0, 1e-3, 1e-2):
        q = Q0 + 0.05 * rng.normal(size=14)
        v = 0.2 * rng.normal(size=14)
        ev = bare.evaluate(q, v)
        smc = SlidingModeController(law_named(law), cfg, bare.evaluate(Q0, np.zeros(14)).M,
                                    1e-3)
        ctx = smc.CreateDefaultContext()
        q_d = q + scale * rng.normal(size=14)
        v_d = v + 10 * scale * rng.normal(size=14)
        a_d = 0.3 * rng.normal(size=14)
        smc.refs.FixValue(ctx, np.concatenate([q_d, v_d, a_d, np.zeros(14)]))
        smc.model.FixValue(ctx, ev.pack())
        tau, s, tau_law = _tick(smc, ctx)
        assert np.all(np.abs(tau) < EFFORT_LIMITS_14)  # unsaturated: the law as applied
        np.testing.assert_array_equal(tau, tau_law)
        qdd = _plant_acceleration(plant, pctx, q, v, tau)
        s_dot = (a_d - qdd) + Lam * (v_d - v)
        np.testing.assert_allclose(s, (v_d - v) + Lam * (q_d - q), atol=1e-12)
        K = smc.K
        expected = np.zeros(14)
        if use_eta:
            expected -= cfg.eta * s
        if inner is not None:
            expected -= K * inner(s)
        if outer is not None:
            Minv_s = np.linalg.solve(ev.M, s)
            expected -= np.linalg.solve(ev.M, K * outer(K * Minv_s / cfg.epsilon))
        # Round-off of M^-1 on the light wrist (cond(M) ~ 1e4): 1e-7 of the largest term.
        tol = 1e-7 * max(1.0, np.abs(expected).max())
        np.testing.assert_allclose(s_dot, expected, atol=tol)
        if scale > 0 and inner is not None:
            assert np.all(s * s_dot < 0)  # every joint moves towards its surface
        elif scale > 0 and use_eta:
            # V = s^T s / 2 (eq. 33): V' = -eta s^T s - y^T K f(K y / eps), y = M^-1 s,
            # and the second term is never negative (f odd, increasing), so
            # V' <= -eta s^T s (eq. 34).
            assert s @ s_dot <= -cfg.eta * (s @ s) * (1 - 1e-9)
        elif scale > 0:
            assert s @ s_dot < 0  # the outer switching alone still decreases V


def test_sliding_mode_ports_and_hold(model):
    ev = model.evaluate(Q0, np.zeros(14))
    smc = SlidingModeController(law_named("msmic_tanh"), SlidingModeConfig(), ev.M, 1e-3,
                                tau_start=ev.G)
    ctx = smc.CreateDefaultContext()
    np.testing.assert_allclose(smc.torque.Eval(ctx), ev.G)  # starts at the model's gravity
    names = [smc.get_input_port(i).get_name() for i in range(smc.num_input_ports())]
    assert names == ["refs", "model"]
    with pytest.raises(ValueError, match="controller: unknown controller 'pid'"):
        law_named("pid")


def test_impedance_known_disturbance_moves_the_reference_along_it(model):
    """F_d (eq. 21, the external wrench on the end-effector) with no force error: the
    compliant reference yields along it to xi = F_d / K_m (10 N on arm A's z, K_m = 400 N/m:
    25 mm); M_m = 1, B_m = 40 is critically damped at 20 rad/s, settled well within 1 s."""
    imp, ctx, _ = _impedance_context(model, Q0)
    imp.F_eI.FixValue(ctx, np.array(ImpedanceConfig().F_eId))
    F_d = np.zeros(12)
    F_d[2] = 10.0
    imp.F_d.FixValue(ctx, F_d)
    for _ in range(1500):
        ctx.SetDiscreteState(imp.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
    xi = imp.xi_port.Eval(ctx)
    assert xi[2] == pytest.approx(10.0 / 400.0, rel=1e-4)
    np.testing.assert_allclose(np.delete(xi, 2), 0, atol=1e-15)


def _non_collinear_state(model, rng):
    """q near q_start with the tools moved so r_A = (p_A - p_B) / 2 is not along y."""
    q = Q0.copy()
    q[[0, 1, 3]] += [0.15, -0.1, 0.12]
    ev = model.evaluate(q, np.zeros(14))
    r = 0.5 * (ev.p[0] - ev.p[1])
    assert np.linalg.norm(np.cross(r, [0, 1.0, 0])) > 0.02  # a real moment arm for r x f
    return q, ev


def test_internal_force_feedforward_with_offset_is_the_desired_internal_wrench(model, rng):
    """tau_ff = J^T W: the tool wrenches W it makes, referred to the COM (eq. 13-14, the
    midpoint of the tools), are F_eId (a pure squeeze, no moment at the COM) and sum to no
    net wrench on the object, also when the tools are offset so that r x f != 0."""
    q, ev = _non_collinear_state(model, rng)
    imp, ctx, _ = _impedance_context(model, q)
    imp.F_eI.FixValue(ctx, np.array(ImpedanceConfig().F_eId))
    tau_ff = imp.tau_ff.Eval(ctx)
    p_o = 0.5 * (ev.p[0] + ev.p[1])
    F_eId = np.array(ImpedanceConfig().F_eId).reshape(2, 6)
    net = np.zeros(6)
    for k in range(2):
        W, *_ = np.linalg.lstsq(ev.blocks[k].T, tau_ff[7 * k : 7 * k + 7], rcond=None)
        np.testing.assert_allclose(ev.blocks[k].T @ W, tau_ff[7 * k : 7 * k + 7], atol=1e-9)
        at_com = np.r_[W[:3], W[3:] + np.cross(ev.p[k] - p_o, W[:3])]
        np.testing.assert_allclose(at_com, F_eId[k], atol=1e-9)
        assert np.linalg.norm(W[3:]) > 0.1  # the tool moment r x f is really there
        net += at_com
    np.testing.assert_allclose(net, 0, atol=1e-9)


def test_null_space_posture_term_moves_posture_not_tools(model, rng):
    """null_space_gain = 1 with the tools on target: q_d moves towards q_rest = q_start (by
    the null-space share of the gap) while J (q_d - q) stays zero: the tools do not move."""
    q_target = Q0
    q = Q0 + 0.05 * rng.normal(size=14)
    ev = model.evaluate(q, np.zeros(14))
    imp = ObjectImpedance(ImpedanceConfig(null_space_gain=1.0), Q0, 1e-3)
    ctx = imp.CreateDefaultContext()
    pose = np.concatenate([np.r_[ev.p[k], ev.R[k].ravel()] for k in range(2)])  # on target
    imp.ee_targets.FixValue(ctx, np.concatenate([pose, np.zeros(24)]))
    imp.F_eI.FixValue(ctx, np.array(ImpedanceConfig().F_eId))
    imp.F_d.FixValue(ctx, np.zeros(12))
    imp.model.FixValue(ctx, ev.pack())
    q_d = imp.q_d.Eval(ctx)
    np.testing.assert_allclose(ev.J @ (q_d - q), 0, atol=1e-9)
    assert np.linalg.norm(q_d - q_target) < np.linalg.norm(q - q_target)
    assert np.linalg.norm(q_d - q) > 1e-3  # the posture term is on


def test_station_builds_without_object():
    st = add_station(DiagramBuilder(), StationConfig(with_object=False))
    assert st.object_body is None and st.plant.num_constraints() == 0


def test_known_disturbance_is_routed_to_the_impedance():
    """disturbance.known_to_impedance: the impedance's F_d input is the disturbance force in
    the disturbed arm's slot; by default it is zero; without the impedance it is refused."""
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.scenario.schema import ScenarioError
    from dualarm_drake.simulation.diagram import make_diagram
    from tests.conftest import ROOT

    circle = ROOT / "diagrams/circle_transport.yaml"
    text = ("{disturbance: {enabled: true, arm: iiwa_b, amplitude: 4.0, omega: 2.0, "
            "direction: [0, 0, 1], known_to_impedance: %s}}")
    for known in ("true", "false"):
        # The block path has the impedance's F_d port (the fused path's F_d is zero, and a
        # known disturbance runs the blocks).
        built = make_diagram(load_scenario(circle, "msmic_tanh", text % known), "blocks")
        ctx = built.diagram.CreateDefaultContext()
        ctx.SetTime(0.3)
        imp = built.controller.diagram.GetSubsystemByName("impedance")
        F_d = imp.F_d.Eval(imp.GetMyContextFromRoot(ctx))
        expected = np.zeros(12)
        if known == "true":
            expected[8] = 4.0 * np.sin(2.0 * 0.3)  # arm B's z force
        np.testing.assert_allclose(F_d, expected, atol=1e-12)
    with pytest.raises(ScenarioError, match="known_to_impedance: needs the impedance"):
        load_scenario(circle, "ifc", text % "true")


@pytest.mark.parametrize("path,at_least", [("blocks", 5), ("fused", 2)])
def test_python_systems_cost_no_attribute_lookups_per_step(path, at_least):
    """Every Python system of the circle diagram is a TickSystem: after the first step,
    Drake's per-step witness-function query (the plant's step is an unrestricted update)
    finds pybind11's cached "not overridden" instead of a failing getattr on each system."""
    from pydrake.systems.analysis import Simulator

    from dualarm_drake.base.systems import PYBIND11_BINDINGS, TickSystem
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.simulation.diagram import make_diagram
    from tests.conftest import ROOT, leaf_systems

    built = make_diagram(load_scenario(ROOT / "diagrams/circle_transport.yaml", "msmic_tanh",
                                       "{duration: 0.02}"), path)
    python_systems = [s for s in leaf_systems(built.diagram)
                      if type(s).__module__.startswith("dualarm_drake")]
    assert len(python_systems) >= at_least
    assert all(isinstance(s, TickSystem) for s in python_systems)
    missing: list[str] = []

    def record(self, name):  # called only when normal attribute lookup fails
        missing.append(name)
        raise AttributeError(name)

    simulator = Simulator(built.diagram)
    simulator.Initialize()
    simulator.AdvanceTo(0.002)  # pybind11 fills its cache on the first lookups
    TickSystem.__getattr__ = record
    try:
        simulator.AdvanceTo(0.02)
    finally:
        del TickSystem.__getattr__
    if PYBIND11_BINDINGS:
        assert missing == []
    else:  # nanobind: the shortcut would recurse; the lookups stay (and the run completes)
        assert "DoGetWitnessFunctions" not in vars(TickSystem)
        assert set(missing) == {"DoGetWitnessFunctions"}
    assert simulator.get_context().get_time() == pytest.approx(0.02)
    # The same probe sees the lookups on a plain LeafSystem subclass (the probe works).
    class Plain(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareAbstractState(Value(0))
            self.DeclarePeriodicUnrestrictedUpdateEvent(1e-3, 0.0, lambda c, s: None)

    builder = DiagramBuilder()
    builder.AddSystem(Plain())
    sim = Simulator(builder.Build())
    sim.Initialize()
    Plain.__getattr__ = record
    try:
        sim.AdvanceTo(0.005)
    finally:
        del Plain.__getattr__
    assert "DoGetWitnessFunctions" in missing


def _documented_ports(doc: str) -> dict[str, set[str]]:
    """The port names of a ``.. pydrake_system::`` block (an "(optional)" note dropped)."""
    ports: dict[str, set[str]] = {"input_ports": set(), "output_ports": set()}
    section = None
    for line in doc.split(".. pydrake_system::", 1)[1].splitlines():
        text = line.strip()
        if text.rstrip(":") in ports:
            section = text.rstrip(":")
        elif text.startswith("- ") and section is not None:
            ports[section].add(text[2:].split(" (")[0])
        elif text and not text.startswith("name:") and section is not None:
            break
    return ports


def test_every_python_system_documents_its_ports():
    """Each of the package's LeafSystems carries a ``.. pydrake_system::`` block naming its
    ports (as Drake's own Python systems do): checked on the diagrams that use them all."""
    from dualarm_drake.model.feasibility import load_scenario
    from dualarm_drake.simulation.diagram import make_diagram
    from tests.conftest import ROOT, leaf_systems

    runs = [("circle_transport", "msmic_tanh", "{sensor_noise: {bias: [1,0,0,0,0,0,0,0,0,0,0,0]}}"),
            ("friction_grasp", "msmic_tanh", "{}"), ("disturbance", "msmic_tanh", "{}"),
            ("station", "hold", "{}")]
    from pydrake.lcm import DrakeLcm

    from dualarm_drake.simulation.lcm_programs import (
        make_controller_program,
        make_station_program,
    )

    circle = load_scenario(ROOT / "diagrams/circle_transport.yaml", "msmic_tanh")
    diagrams = [make_diagram(load_scenario(ROOT / f"diagrams/{stem}.yaml", name, text)).diagram
                for stem, name, text in runs]
    diagrams += [make(circle, DrakeLcm("memq://")).diagram
                 for make in (make_station_program, make_controller_program)]
    # Both controller paths: the block path's systems are in no fused diagram.
    diagrams.append(make_diagram(circle, controller_path="blocks").diagram)
    diagrams.append(make_controller_program(circle, DrakeLcm("memq://"), "blocks").diagram)
    seen = set()
    for diagram in diagrams:
        for system in leaf_systems(diagram):
            cls = type(system)
            if not cls.__module__.startswith("dualarm_drake"):
                continue
            seen.add(cls.__name__)
            documented = _documented_ports(cls.__doc__)
            ins = {system.get_input_port(i).get_name() for i in range(system.num_input_ports())}
            outs = {system.get_output_port(i).get_name()
                    for i in range(system.num_output_ports())}
            assert ins <= documented["input_ports"], (cls.__name__, ins)
            assert outs <= documented["output_ports"], (cls.__name__, outs)
    assert {"WristWrenches", "WristSensing", "ModelEvaluator", "ObjectImpedance",
            "SlidingModeController", "ObjectTrajectory", "JointSineTrajectory",
            "GravityCompensationController", "EndEffectorDisturbance", "PadContactSensing",
            "ConstantVector", "CabinetHold"} <= seen


def test_undamped_admittance_keeps_its_energy_and_natural_frequency():
    """The admittance step (eq. 21, ``ObjectImpedance``'s state update) on M_m xi'' + K_m xi
    = 0 (B_m = 0, no force error): a semi-implicit (symplectic) Euler step neither gains nor
    loses energy, so after 10 s (10 000 ticks) the swing keeps its amplitude to 2 %, and it
    swings at sqrt(K_m / M_m) = 20 rad/s to 0.5 %. An explicit step grows by e^2 over that
    time, an implicit one decays as much, and a wrong time step or a sign change shifts the
    frequency or diverges."""
    cfg = ImpedanceConfig(M_m=[1.0] * 12, B_m=[0.0] * 12, K_m=[400.0] * 12,
                          K_eId=[0.0] * 12, F_eId=[0.0] * 12)
    imp = ObjectImpedance(cfg, Q0, 1e-3)
    ctx = imp.CreateDefaultContext()
    imp.F_eI.FixValue(ctx, np.zeros(12))
    imp.F_d.FixValue(ctx, np.zeros(12))
    x0 = 0.01
    values = np.r_[np.full(12, x0), np.zeros(12)]
    xs = []
    for _ in range(10_000):
        # Through get_mutable_discrete_state each tick: that is what invalidates the cache.
        ctx.get_mutable_discrete_state(0).set_value(values)
        values = imp.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector()
        xs.append(values[0])
    xs = np.array(xs)
    last = xs[-700:]  # more than two periods (0.314 s each) at the end
    assert abs(np.max(np.abs(last)) / x0 - 1.0) < 0.02
    # Zero crossings, two per period, placed by linear interpolation between ticks.
    k = np.flatnonzero(np.diff(np.sign(xs)) != 0)
    t = 1e-3 * (k + xs[k] / (xs[k] - xs[k + 1]))
    omega = np.pi * (len(t) - 1) / (t[-1] - t[0])
    assert omega == pytest.approx(20.0, rel=5e-3)
