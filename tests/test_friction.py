"""The friction grasp (``station.grasp: friction``): the cube held only by the squeeze.

Checked: the pads start the cube at the desired squeeze (from the station's own geometry,
not the placement probe); a 2 s static hold keeps the slip under 1 mm; a squeeze below
Coulomb's threshold m g / (2 mu) loses the cube (how and when); the MSMIC(tanh) circle holds
it with the squeeze inside +-5 %; the scenarios' desired internal moment is the one a face
contact can carry.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_drake.analysis import grasp_metrics as gm
from dualarm_drake.app.run import compute_metrics
from dualarm_drake.model import friction
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.schema import ScenarioError, StationConfig
from dualarm_drake.simulation.diagram import make_diagram
from tests.conftest import ROOT, run_simulation

FRICTION = ROOT / "diagrams/friction_grasp.yaml"
G = 9.8


def scenario(name: str, text: str = "{}"):
    return load_scenario(FRICTION, name, text)


@pytest.fixture(scope="module")
def hold():
    s = scenario("hold")
    return s, run_simulation(s)


@pytest.fixture(scope="module")
def below():
    s = scenario("below_threshold")
    return s, run_simulation(s)


def pad_contact_area(built) -> float:
    """The contact surface's area of a pad at its initial depth (see ``pads.pad_shape``)."""
    f = built.scenario.station.friction
    area = f.pad_size[0] * f.pad_size[2]
    if f.pad_geometry == "pyramid":
        return area * (1 - built.station.pads.depth_m / (0.5 * f.pad_size[1])) ** 2
    return area


def test_pads_start_the_cube_at_the_desired_squeeze():
    """The station's own contact surfaces at the initial state integrate to the squeeze."""
    from pydrake.geometry import HydroelasticContactRepresentation

    for name, squeeze in (("hold", 15.0), ("below_threshold", 6.0)):
        built = make_diagram(scenario(name))
        assert built.station.pads.squeeze_N == squeeze
        context = built.diagram.CreateDefaultContext()
        sg = built.station.diagram.GetSubsystemByName("scene_graph")
        query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))
        surfaces = query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
        assert len(surfaces) == 2
        for s in surfaces:
            mesh, e = s.poly_mesh_W(), s.poly_e_MN()
            force = sum(mesh.area(f) * e.EvaluateCartesian(f, mesh.element_centroid(f))
                        for f in range(mesh.num_elements()))
            # Both pads press the face over their whole area (60 x 60 mm); a pyramid pad's
            # surface stops where its sides slope away: the face shrunk by (1 - d / h).
            assert force == pytest.approx(squeeze, rel=1e-5)
            assert s.total_area() == pytest.approx(pad_contact_area(built), rel=1e-6)


def _loop_normal(surface):
    n = sum(surface.area(f) * surface.face_normal(f) for f in range(surface.num_faces()))
    return n / np.linalg.norm(n)


def test_pad_sensing_mean_normal_is_the_area_weighted_one():
    """``pads.mean_normal`` (the sensor's shortcut for a planar surface) is the area-weighted
    mean of the face normals: on the station's pads at the start (planar), and on a pad
    pressed across one of the cube's edges (two faces: the per-face sum is used)."""
    from pydrake.geometry import Box, HydroelasticContactRepresentation
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.multibody.tree import SpatialInertia
    from pydrake.systems.framework import DiagramBuilder

    from dualarm_drake.station import pads

    built = make_diagram(scenario("hold"))
    context = built.diagram.CreateDefaultContext()
    sg = built.station.diagram.GetSubsystemByName("scene_graph")
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))
    for s in query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon):
        np.testing.assert_allclose(pads.mean_normal(s), _loop_normal(s), atol=1e-10)

    cfg = StationConfig().friction
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    side = 0.15
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(),
                                    Box(side, side, side), "cube", pads.cube_properties(cfg))
    pad = plant.AddRigidBody("pad", SpatialInertia.SolidBoxWithMass(1.0, *cfg.pad_size))
    plant.RegisterCollisionGeometry(pad, RigidTransform(), Box(*cfg.pad_size), "pad",
                                    pads.pad_properties(cfg))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    # The pad turned 30 degrees about z over the cube's (+x, -y) edge, 1 mm into it.
    X = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 6),
                       [0.5 * side - 0.003, -0.5 * side - 0.004, 0.0])
    plant.SetFreeBodyPose(plant.GetMyContextFromRoot(context), pad, X)
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))
    (s,) = query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
    normals = np.array([s.face_normal(f) for f in range(s.num_faces())])
    assert np.ptp(normals, axis=0).max() > 0.5  # on two faces of the cube
    np.testing.assert_allclose(pads.mean_normal(s), _loop_normal(s), atol=1e-12)


def _sap_faces(surface) -> list[int]:
    """The faces SAP makes contact constraints of (area and normal pressure gradient
    above 1e-14, as Drake's DiscreteUpdateManager)."""
    out = []
    for f in range(surface.num_faces()):
        n = surface.face_normal(f)
        g = (surface.EvaluateGradE_M_W(f).dot(n) if surface.HasGradE_M()
             else -surface.EvaluateGradE_N_W(f).dot(n))
        if surface.area(f) > 1e-14 and g > 1e-14:
            out.append(f)
    return out


def _probe_wrench(surface, p_WC) -> tuple[np.ndarray, np.ndarray]:
    """Force and moment about p_WC of a contact surface's pressure, one point per polygon
    (its centroid: as SAP places its contact points)."""
    mesh, e = surface.poly_mesh_W(), surface.poly_e_MN()
    force, moment = np.zeros(3), np.zeros(3)
    for f in range(mesh.num_elements()):
        c = mesh.element_centroid(f)
        fn = mesh.area(f) * e.EvaluateCartesian(f, c) * surface.face_normal(f)
        force += fn
        moment += np.cross(c - p_WC, fn)
    return force, moment


@pytest.mark.parametrize("geometry", ["convex", "pyramid"])
def test_pad_geometries_press_like_the_box(geometry):
    """The cheaper pad shapes (``pads.pad_shape``) have the box's four contact triangles
    and its stiffness (the depth of the 15 N squeeze). Tipped by 0.05 mrad (and twisted by
    50 mrad on the face, so that the cube's diagonal cuts the triangles differently) they
    give the box's force and its tipping moment to 8 % (one contact point per polygon, as
    SAP places them; measured: convex -7 %, pyramid -2 to -5 %, while the box itself is 30 %
    under the continuous (E / h) theta a^4 / 12 = 54 mN m), with fewer contact constraints
    (the pyramid none at the rim)."""
    from pydrake.math import RigidTransform, RotationMatrix

    from dualarm_drake.station import pads

    side = StationConfig().object_side
    box = StationConfig().friction
    box.pad_geometry = "box"
    other = StationConfig().friction
    other.pad_geometry = geometry
    d_box = pads.pad_penetration(box, side, 15.0)
    d = pads.pad_penetration(other, side, 15.0)
    assert d == pytest.approx(d_box, rel=2e-3)
    assert pads.hydroelastic_normal_force(other, side, d) == pytest.approx(15.0, rel=1e-9)
    (s_box,) = pads.probe_contact_surfaces(box, side, d_box)
    (s,) = pads.probe_contact_surfaces(other, side, d)
    big = [sorted((round(x.area(f) * 1e6, 1), *np.round(x.centroid(f) * 1e3, 1))
                  for f in range(x.num_faces()) if x.area(f) > 1e-5) for x in (s_box, s)]
    assert big[1] == big[0] and len(big[0]) == 4  # mm^2 and mm, rounded to 0.1
    p_WC = np.array([0.004, -0.5 * side, 0.003])  # the face centre of the shifted pad
    for R in (RotationMatrix.MakeXRotation(5e-5), RotationMatrix.MakeZRotation(5e-5),
              RotationMatrix.MakeYRotation(0.05) @ RotationMatrix.MakeXRotation(5e-5)):
        X = RigidTransform(p_WC) @ RigidTransform(R) @ RigidTransform(-p_WC) @ RigidTransform(
            p_WC - [0.0, -0.5 * side, 0.0])
        (s_box,) = pads.probe_contact_surfaces(box, side, d_box, X)
        (s,) = pads.probe_contact_surfaces(other, side, d, X)
        f_box, m_box = _probe_wrench(s_box, p_WC)
        f, m = _probe_wrench(s, p_WC)
        np.testing.assert_allclose(f, f_box, rtol=1e-3, atol=1e-6)
        tip = np.abs(m_box).argmax()
        assert abs(m_box[tip]) > 0.03  # N m: 0.05 mrad tips the 15 N pad
        assert m[tip] == pytest.approx(m_box[tip], rel=0.08)
        n_big = sum(s.area(f) > 1e-5 for f in range(s.num_faces()))
        assert len(_sap_faces(s)) < len(_sap_faces(s_box))
        if geometry == "pyramid":
            assert len(_sap_faces(s)) == n_big  # no constraint at the rim


def test_pad_geometry_bad_input():
    from dualarm_drake.station import pads

    cfg = StationConfig().friction
    cfg.pad_geometry = "sphere"
    with pytest.raises(ValueError, match="pad_geometry: 'sphere' is not one of"):
        pads.pad_shape(cfg)
    # A scenario says so when it is loaded, naming the field, before any station is built.
    with pytest.raises(ScenarioError, match=r"station\.friction\.pad_geometry.*sphere"):
        load_scenario(ROOT / "diagrams/friction_grasp.yaml", "msmic_tanh",
                      "{station: {friction: {pad_geometry: sphere}}}")


def test_static_hold_keeps_the_cube(hold):
    """2 s at the 15 N squeeze: slip under 1 mm, the squeeze regulated, the weight carried
    by friction with margin (|f_t| / (mu f_n) = m g / (2 mu N) = 0.55)."""
    s, logs = hold
    assert logs.complete, logs.stop_reason
    a = logs.arrays
    mu = s.station.friction.mu_dynamic
    for arm in "AB":
        assert gm.tangential_slip(a, arm).max() < 1e-3
        assert gm.rotational_slip(a, arm).max() < 1e-3  # rad
        f_n, f_t = gm.pad_forces(a, arm)
        late = a["t"] > 0.5
        np.testing.assert_allclose(f_n[late], 15.0, rtol=0.02)
        # Each pad carries half the weight (the tool's weight is not on the pad).
        np.testing.assert_allclose(f_t[late], 0.5 * s.station.object_mass * G, rtol=0.02)
        ratio = gm.friction_ratio(a, arm, mu)[late]
        np.testing.assert_allclose(ratio, s.station.object_mass * G / (2 * mu * 15.0),
                                   rtol=0.03)
    assert np.abs(a["F_eI"][a["t"] > 0.1, 1] - 15.0).max() < 0.05 * 15.0
    m = compute_metrics(s, logs)
    assert m["cube_lost_s"] is None and m["slip_tangential_max_mm"] < 1.0


def test_squeeze_below_threshold_drops_the_cube(below):
    """6 N < m g / (2 mu) = 8.27 N: the cube slides down out of the pads at Coulomb's limit
    and the grasp-lost guard stops the run, the partial log kept."""
    s, logs = below
    th = friction.squeeze_threshold(s)
    assert th["desired_squeeze_N"] == 6.0
    assert th["min_squeeze_N"] == pytest.approx(s.station.object_mass * G / 4.0)
    assert th["squeeze_over_min"] < 1
    assert not logs.complete and logs.stopped_by == "grasp_lost", logs.stop_reason
    a = logs.arrays
    mu = s.station.friction.mu_dynamic
    t_lost = gm.lost_time(a, s.guards.max_grasp_slip_m)
    assert t_lost is not None and t_lost == pytest.approx(logs.stop_time_s, abs=2e-3)
    # It drops: the slip is downward, by about free fall slowed by kinetic friction,
    # z = 1/2 (g - 2 mu N / m) t^2 (to within the transient of the first steps).
    for arm in "AB":
        dz = a[f"slip_{arm}"][-1, 2]
        assert dz < -0.009 and abs(a[f"slip_{arm}"][-1, 0]) < 0.3 * abs(dz)
        ratio = gm.friction_ratio(a, arm, mu)
        assert np.nanmax(ratio[a["t"] > 0.01]) > 0.97  # at the limit: sliding
    # Between free fall and a slide braked by kinetic friction at the desired squeeze
    # (the pads chatter while the cube slides, so the squeeze is not held at 6 N).
    slip = s.guards.max_grasp_slip_m
    t_free = np.sqrt(2 * slip / G)
    t_braked = np.sqrt(2 * slip / (G - 2 * mu * 6.0 / s.station.object_mass))
    assert t_free <= logs.stop_time_s <= 1.2 * t_braked
    print(f"below threshold: the cube drops, lost at t = {t_lost:.3f} s "
          f"({logs.stop_reason})")


@pytest.mark.parametrize("factor", [1.15, 0.9])
def test_coulomb_threshold_brackets_hold_and_drop(factor):
    """A squeeze 15 % above N_min = m g / (2 mu) holds the cube (friction use m g / (2 mu N)
    = 0.87), 10 % below drops it: the full station reproduces Coulomb's threshold."""
    base = scenario("hold")
    n_min = friction.squeeze_threshold(base)["min_squeeze_N"]
    n = factor * n_min
    w = friction.face_grasp_internal_wrench(base.station, n)
    s = scenario("hold", f"{{duration: 0.5, impedance: {{F_eId: {list(map(float, w))}}}}}")
    logs = run_simulation(s)
    mu = s.station.friction.mu_dynamic
    if factor > 1:
        assert logs.complete, logs.stop_reason
        late = logs.t > 0.2
        for arm in "AB":
            assert gm.tangential_slip(logs.arrays, arm).max() < 1e-4
            ratio = gm.friction_ratio(logs.arrays, arm, mu)[late]
            np.testing.assert_allclose(ratio, 1 / factor, rtol=0.02)
    else:
        assert not logs.complete and logs.stopped_by == "grasp_lost", logs.stop_reason
        assert logs.stop_time_s < 0.2
        assert logs["slip_A"][-1, 2] < -0.009  # downward


def test_desired_internal_moment_is_the_face_contacts():
    """The scenarios' F_eId carry the moment a force-only face contact has (see
    ``face_grasp_internal_wrench``), so the feed-forward does not twist the pads."""
    for name in ("msmic_tanh", "hold", "below_threshold"):
        s = scenario(name)
        expected = friction.face_grasp_internal_wrench(s.station, friction.desired_squeeze(s))
        np.testing.assert_allclose(s.impedance.F_eId, expected, atol=1e-4)
    w = friction.face_grasp_internal_wrench(StationConfig(), 15.0)
    # (m / 2) g d with d the tool-to-COM distance, 0.0765 m.
    assert abs(w[3]) == pytest.approx(0.5 * 3.375 * G * 0.0765, rel=1e-2)


def test_msmic_circle_start_on_the_friction_grasp():
    """The first 1.5 s of the MSMIC(tanh) circle: slip under 2 mm, the squeeze inside
    +-5 % after 1 s (the full circle: test_msmic_full_circle_on_the_friction_grasp)."""
    s = scenario("msmic_tanh", "{duration: 1.5}")
    logs = run_simulation(s)
    assert logs.complete, logs.stop_reason
    m = compute_metrics(s, logs)
    assert m["slip_tangential_max_mm"] < 2.0
    assert m["squeeze_deviation_after_1s"] < 0.05
    assert np.linalg.norm(logs["p_obj"][-1] - logs["p_obj"][0]) > 0.005  # it moved


@pytest.mark.experiment
def test_msmic_full_circle_on_the_friction_grasp():
    s = scenario("msmic_tanh")
    logs = run_simulation(s)
    assert logs.complete, logs.stop_reason
    m = compute_metrics(s, logs)
    assert m["slip_tangential_max_mm"] < 2.0
    assert m["squeeze_deviation_after_1s"] < 0.05


def test_friction_grasp_bad_input():
    with pytest.raises(ScenarioError, match="station.grasp: unknown grasp 'glue'"):
        scenario("hold", "{station: {grasp: glue}}")
    with pytest.raises(ScenarioError, match=r"impedance.F_eId: a friction grasp starts "
                       r"squeezed at the desired internal force"):
        scenario("hold", "{impedance: {F_eId: [0, 15, 0, 0, 0, 0, 0, -10, 0, 0, 0, 0]}}")
    with pytest.raises(ScenarioError, match="station.friction.mu_dynamic: must be positive"):
        scenario("hold", "{station: {friction: {mu_dynamic: 0}}}")
    with pytest.raises(ScenarioError, match="station.friction.pad_size: a pad wider"):
        scenario("hold", "{station: {friction: {pad_size: [0.2, 0.01, 0.06]}}}")


@pytest.mark.experiment
def test_zero_internal_moment_tips_the_pads(hold):
    """With the weld scenarios' zero internal moment the feed-forward twists each pad with
    (m/2) g d = 1.27 N m, more than a 60 mm pad carries at 15 N: the tools turn on the
    cube (the docs' 14 mrad in 0.5 s), against 0.07 mrad over the 2 s hold with it."""
    s = scenario("hold", "{duration: 0.5, impedance: {F_eId: [0, 15, 0, 0, 0, 0, 0, -15, 0, "
                 "0, 0, 0]}}")
    logs = run_simulation(s)
    for arm in "AB":
        assert gm.rotational_slip(logs.arrays, arm).max() > 5e-3
        assert gm.rotational_slip(hold[1].arrays, arm).max() < 5e-4
