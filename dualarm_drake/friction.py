"""The friction grasp (``station.grasp: friction``): pads, their placement, contact sensing,
slip, and the squeeze that holds the cube.

The cube is held only by the squeeze: a compliant hydroelastic pad on each tool presses on
one of its faces (along world y, the line between the two flanges), and Coulomb friction on
the two faces carries its weight. The physics the scenarios and tests check:

- Two-sided grasp: each pad pushes with normal force N (the internal force, eq. 16) and can
  give at most mu N of friction, so the cube stays only while 2 mu N >= m |a - g|_t, the part
  of the inertial-plus-weight load in the pads' plane. The smallest squeeze that holds it
  along a path is N_min = m (g + a_max) / (2 mu) (``min_squeeze``, a_max the path's worst
  acceleration): 8.27 N for the 3.375 kg cube at mu = 2 at rest, 8.50 N on the paper's
  circle; the paper's 15 N is then 1.76 times that.
- The pads are placed so that the cube starts squeezed at the desired force (no settling):
  ``pad_penetration`` measures Drake's hydroelastic force of the pad on the rigid face at a
  trial depth, with SceneGraph's own contact surface, and corrects the depth by secant
  steps (the force is linear in depth but for the pad's rim) to 1e-9 relative.
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    HydroelasticContactRepresentation,
    ProximityProperties,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    ContactResults,
    CoulombFriction,
)
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import Context, DiagramBuilder

from dualarm_drake.scenario import FrictionGraspConfig, Scenario, StationConfig
from dualarm_drake.systems.leaf import TickSystem

SQUEEZE_AXIS = 1
"""World y: the line between the two flanges at q_start (arm A at -y pushes +y)."""
PROBE_DEPTH_M = 1e-5


def pad_properties(cfg: FrictionGraspConfig) -> ProximityProperties:
    """Compliant hydroelastic pad: modulus, resolution, friction, dissipation."""
    props = ProximityProperties()
    AddCompliantHydroelasticProperties(cfg.pad_resolution_hint, cfg.pad_hydroelastic_modulus,
                                       props)
    _material(cfg, props)
    return props


def cube_properties(cfg: FrictionGraspConfig) -> ProximityProperties:
    """Rigid hydroelastic cube with the same friction and dissipation."""
    props = ProximityProperties()
    AddRigidHydroelasticProperties(cfg.pad_resolution_hint, props)
    _material(cfg, props)
    return props


def _material(cfg: FrictionGraspConfig, props: ProximityProperties) -> None:
    AddContactMaterial(dissipation=cfg.hunt_crossley_dissipation,
                       friction=CoulombFriction(cfg.mu_static, cfg.mu_dynamic),
                       properties=props)
    props.AddProperty("material", "relaxation_time", cfg.relaxation_time)


def pad_center_offset(side: float, cfg: FrictionGraspConfig, depth: float) -> float:
    """Distance from the cube's centre to a pad's centre along the squeeze axis."""
    return 0.5 * side + 0.5 * cfg.pad_size[1] - depth


def hydroelastic_normal_force(cfg: FrictionGraspConfig, side: float, depth: float) -> float:
    """Normal force [N] of one pad pressed ``depth`` into a rigid cube face, from Drake's
    contact surface (pressure integrated over its polygons; exact for the linear field)."""
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(),
                                    Box(side, side, side), "cube", cube_properties(cfg))
    pad = plant.AddRigidBody("pad", SpatialInertia.SolidBoxWithMass(1.0, *cfg.pad_size))
    plant.RegisterCollisionGeometry(pad, RigidTransform(), Box(*cfg.pad_size), "pad",
                                    pad_properties(cfg))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetFreeBodyPose(plant.GetMyContextFromRoot(context), pad, RigidTransform(
        [0.0, -pad_center_offset(side, cfg, depth), 0.0]))
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))
    surfaces = query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
    total = 0.0
    for s in surfaces:
        mesh, e = s.poly_mesh_W(), s.poly_e_MN()
        total += sum(mesh.area(f) * e.EvaluateCartesian(f, mesh.element_centroid(f))
                     for f in range(mesh.num_elements()))
    return float(total)


def pad_penetration(cfg: FrictionGraspConfig, side: float, squeeze: float) -> float:
    """Depth [m] of each pad into the cube for a normal force ``squeeze`` [N].

    The force is linear in depth but for the pad's rim (within the depth of its sides the
    pressure is lower), so a few secant steps from a probe converge to 1e-9 relative.
    """
    d0, f0 = 0.0, 0.0
    d1 = PROBE_DEPTH_M
    f1 = hydroelastic_normal_force(cfg, side, d1)
    if not f1 > 0:
        raise ValueError("station.friction: the pad probe found no contact force")
    for _ in range(8):
        if abs(f1 - squeeze) <= 1e-9 * squeeze:
            return d1
        d0, d1, f0 = d1, d1 + (squeeze - f1) * (d1 - d0) / (f1 - f0), f1
        f1 = hydroelastic_normal_force(cfg, side, d1)
    raise ValueError(f"station.friction: no pad depth gives {squeeze:.6g} N "
                     f"(last {f1:.6g} N at {d1:.3g} m)")


def desired_squeeze(scenario: Scenario) -> float:
    """The squeeze [N] the cube starts at: arm A's desired internal force along y (F_eId)."""
    return float(scenario.impedance.F_eId[SQUEEZE_AXIS])


def face_grasp_internal_wrench(config: StationConfig, squeeze: float) -> np.ndarray:
    """The desired internal wrench F_eId (12, COM-referred, eq. 16) of a friction grasp at
    rest: the squeeze along y, and the internal moment a force-only face contact has.

    The controller's model welds half the cube to each tool (the W = I split), so at rest
    each arm's share is half the weight at the COM with no moment about it. Through a pad
    the tool gives only a force at the face, a distance d = |p_O - p_T| from the COM, so
    the COM-referred moments are r_A x f_A and r_B x f_B: an internal moment pair of
    magnitude (m / 2) |g| d about x (1.265 N m here). With F_eId's moment zero (the weld
    scenarios) the feed-forward J^T F_eId asks each pad to carry that moment, more than a
    pad can at this squeeze (N a / 2 = 0.45 N m for a 60 mm pad at 15 N): the pads tip.
    """
    p_A, p_B = station_flanges(config)
    p_O = 0.5 * (p_A + p_B)
    f = -0.5 * config.object_mass * np.asarray(config.gravity, float)  # each tool lifts half
    out = np.zeros(12)
    out[SQUEEZE_AXIS], out[6 + SQUEEZE_AXIS] = squeeze, -squeeze
    # eq. 13-16: F_oA's moment is r_A x f (r_A = p_A - p_O), F_oB's r_B x f; internal half.
    out[3:6] = 0.5 * (np.cross(p_A - p_O, f) - np.cross(p_B - p_O, f))
    out[9:12] = -out[3:6]
    return out


def station_flanges(config: StationConfig) -> list[np.ndarray]:
    """Both flange (tool) positions at q_start."""
    from dualarm_drake.station import flange_poses_at_start

    X = flange_poses_at_start(config)
    return [X["iiwa_a"].translation(), X["iiwa_b"].translation()]


def min_squeeze(mass: float, g: float, mu: float, a_max: float = 0.0) -> float:
    """N_min = m (g + a_max) / (2 mu): the smallest squeeze a two-sided friction grasp holds
    a mass ``m`` with, at accelerations up to ``a_max`` [m/s^2] (Coulomb, both faces)."""
    return mass * (g + a_max) / (2.0 * mu)


def path_max_acceleration(scenario: Scenario, samples: int = 2001) -> float:
    """The worst |a| [m/s^2] of the desired object path (0 for a hold)."""
    from dualarm_drake.systems.trajectory import circle_point

    tr = scenario.trajectory
    if tr.kind != "circle" or scenario.controller == "gravity_compensation":
        return 0.0
    end = min(scenario.duration, tr.period)
    ts = np.linspace(0.0, end, samples)
    return float(max(np.linalg.norm(circle_point(t, np.zeros(3), tr.radius, tr.period)[2])
                     for t in ts))


def squeeze_threshold(scenario: Scenario) -> dict:
    """The threshold physics of ``scenario``'s friction grasp (metrics.json, README)."""
    st = scenario.station
    g = float(np.linalg.norm(st.gravity))
    mu = st.friction.mu_dynamic
    a = path_max_acceleration(scenario)
    n_min = min_squeeze(st.object_mass, g, mu, a)
    n = desired_squeeze(scenario)
    return {"mu": mu, "path_max_accel_mps2": a, "min_squeeze_N": n_min,
            "desired_squeeze_N": n, "squeeze_over_min": n / n_min}


@dc.dataclass
class PadGeometry:
    """The friction grasp's geometry ids (station.py registers them)."""

    pads: dict
    """arm -> the pad's GeometryId."""
    cube: object
    depth_m: float
    """Each pad's initial penetration into the cube [m]."""
    squeeze_N: float


class PadContactSensing(TickSystem):
    """Input ``contact_results`` (plant); output ``pad_contact`` (12): per pad (A, B) the
    hydroelastic force on the cube [N, world] and the contact surface's mean unit normal
    (pointing from the pad into the cube; zeros when the pad does not touch)."""

    def __init__(self, geometry: PadGeometry, arms: tuple[str, str]) -> None:
        super().__init__()
        self._pad_index = {geometry.pads[a]: k for k, a in enumerate(arms)}
        self._cube = geometry.cube
        self.contact_results = self.DeclareAbstractInputPort(
            "contact_results", Value(ContactResults()))
        self.pad_contact = self.DeclareVectorOutputPort("pad_contact", 12, self._calc)

    def _calc(self, context: Context, out) -> None:
        results: ContactResults = self.contact_results.Eval(context)
        y = np.zeros(12)
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            ids = (surface.id_M(), surface.id_N())
            k = self._pad_index.get(ids[0], self._pad_index.get(ids[1]))
            if k is None or self._cube not in ids:
                continue
            # F_Ac_W acts on body A, the body of id_M; the face normals point out of N into M.
            f = info.F_Ac_W().translational()
            n = np.zeros(3)
            for face in range(surface.num_faces()):
                n += surface.area(face) * surface.face_normal(face)
            n /= np.linalg.norm(n)
            if ids[0] == self._cube:  # M is the cube: the force is on the cube, n into it
                f_cube, n_cube = f, n
            else:  # M is the pad: the force on the cube is -f, and n points into the pad
                f_cube, n_cube = -f, -n
            y[6 * k: 6 * k + 3] += f_cube
            y[6 * k + 3: 6 * k + 6] = n_cube
        out.SetFromVector(y)


def slip_arrays(station, q: np.ndarray, x_obj: np.ndarray) -> dict[str, np.ndarray]:
    """Cube motion relative to each pad from the logged states: ``slip_A``/``slip_B`` the
    COM's displacement [m] and ``slip_rot_A``/``slip_rot_B`` the rotation vector [rad] of
    the cube relative to that tool since the start, in the pad frame (the tool frame turned
    to the world axes at the start, so y is the pad normal and x, z are tangential).

    ``q`` (N x 14) arm joints; ``x_obj`` (N x 7) the cube's [quaternion wxyz, position].
    """
    from dualarm_drake.kinematics import rotation_log_batch

    plant = station.plant
    context = plant.CreateDefaultContext()
    positions = plant.GetPositions(context)
    R_WT = np.empty((2, len(q), 3, 3))
    p_WT = np.empty((2, len(q), 3))
    for n in range(len(q)):
        positions[station.q_index] = q[n]
        plant.SetPositions(context, positions)
        for k, arm in enumerate(("iiwa_a", "iiwa_b")):
            X = plant.EvalBodyPoseInWorld(context, station.tools[arm])
            R_WT[k, n], p_WT[k, n] = X.rotation().matrix(), X.translation()
    quat = x_obj[:, :4] / np.linalg.norm(x_obj[:, :4], axis=1, keepdims=True)
    R_WO = _quat_to_rot(quat)
    arrays = {}
    for k, tag in enumerate("AB"):
        R0 = R_WT[k, 0]
        p_TO = np.einsum("nji,nj->ni", R_WT[k], x_obj[:, 4:7] - p_WT[k])
        arrays[f"slip_{tag}"] = (p_TO - p_TO[0]) @ R0.T
        R_TO = np.einsum("nji,njk->nik", R_WT[k], R_WO)
        rel = np.einsum("nij,kj->nik", R_TO, R_TO[0])  # R_TO(t) R_TO(0)^T, tool axes
        arrays[f"slip_rot_{tag}"] = rotation_log_batch(np.einsum("ij,njk,lk->nil", R0, rel,
                                                                 R0))
    return arrays


def _quat_to_rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)
