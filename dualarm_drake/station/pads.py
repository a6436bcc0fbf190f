"""The friction grasp's pads: contact properties, placement, and the pad contact sensor.

A compliant hydroelastic pad on each tool presses on one face of the rigid hydroelastic cube
(along world y). The pads are placed so that the cube starts squeezed at the desired force:
``pad_penetration`` measures Drake's hydroelastic force of the pad on the face at a trial
depth, with SceneGraph's own contact surface, and corrects the depth by secant steps.
"""

from __future__ import annotations

import dataclasses as dc

import numba as nb
import numpy as np
from pydrake.common import MemoryFile
from pydrake.common.value import Value
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    Convex,
    HydroelasticContactRepresentation,
    InMemoryMesh,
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

from dualarm_drake.base.systems import TickSystem
from dualarm_drake.robot.layouts import Layout
from dualarm_drake.scenario.schema import PAD_GEOMETRIES, FrictionGraspConfig

PROBE_DEPTH_M = 1e-5


def pad_shape(cfg: FrictionGraspConfig, facing: float = 1.0) -> Box | Convex:
    """The pad's collision shape (``cfg.pad_geometry``); ``facing`` (+1 or -1): the pad's
    contact face is its face at y = facing * thickness / 2 (in the pad's frame, the box's
    centre).

    - ``box``: Drake's compliant Box, its medial-axis mesh (44 tetrahedra); the contact face
      is cut into 4 triangles about its centre, each the base of a tetrahedron whose far
      vertex lies a half-thickness h behind it: pressure E d / h.
    - ``convex``: a Convex of the same box. Drake fans each face from its centre to one
      interior vertex, the box's centre (16 tetrahedra): the same 4 triangles and the same
      pressure E d / h under them; only the rim (a strip d h / (width / 2) wide) differs.
    - ``pyramid``: a Convex square pyramid on the contact face, its apex 4 h behind it, so
      that the interior vertex (the volume centroid) again lies h behind the face: the same
      4 triangles and pressure under them, 8 tetrahedra, and the rim's sloped faces give no
      contact constraints. ``facing`` matters only for it.
    """
    hx, hy, hz = (0.5 * float(a) for a in cfg.pad_size)
    if cfg.pad_geometry == "box":
        return Box(*cfg.pad_size)
    if cfg.pad_geometry == "convex":
        vertices = [(sx * hx, sy * hy, sz * hz)
                    for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    elif cfg.pad_geometry == "pyramid":
        y0 = facing * hy
        vertices = [(sx * hx, y0, sz * hz) for sx in (-1, 1) for sz in (-1, 1)]
        vertices.append((0.0, y0 - facing * 4 * hy, 0.0))
    else:
        raise ValueError(f"station.friction.pad_geometry: '{cfg.pad_geometry}' is not one "
                         f"of {PAD_GEOMETRIES}")
    # Drake's Convex is the hull of the vertices (an OBJ without faces).
    obj = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in vertices)
    return Convex(InMemoryMesh(mesh_file=MemoryFile(obj, ".obj", f"pad_{cfg.pad_geometry}.obj")))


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


def probe_contact_surfaces(cfg: FrictionGraspConfig, side: float, depth: float,
                           X_offset: RigidTransform | None = None) -> list:
    """Drake's contact surfaces (polygons) of one pad pressed ``depth`` into the -y face of
    a rigid cube of ``side`` at the origin, in a probe scene; ``X_offset`` moves the pad
    further (tests)."""
    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(),
                                    Box(side, side, side), "cube", cube_properties(cfg))
    pad = plant.AddRigidBody("pad", SpatialInertia.SolidBoxWithMass(1.0, *cfg.pad_size))
    # The pad at -y of the cube: its +y face presses the cube's -y face.
    plant.RegisterCollisionGeometry(pad, RigidTransform(), pad_shape(cfg, facing=1.0), "pad",
                                    pad_properties(cfg))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    X = RigidTransform([0.0, -pad_center_offset(side, cfg, depth), 0.0])
    plant.SetFreeBodyPose(plant.GetMyContextFromRoot(context), pad,
                          X if X_offset is None else X_offset @ X)
    query = sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))
    return query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)


def hydroelastic_normal_force(cfg: FrictionGraspConfig, side: float, depth: float) -> float:
    """Normal force [N] of one pad pressed ``depth`` into a rigid cube face, from Drake's
    contact surface (pressure integrated over its polygons; exact for the linear field)."""
    total = 0.0
    for s in probe_contact_surfaces(cfg, side, depth):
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


PLANAR_TOL_M = 1e-9
"""[m] How far the contact surface's centroid may lie off its first face's plane for the
surface to count as planar (``mean_normal``)."""


def mean_normal(surface) -> np.ndarray:
    """The area-weighted mean unit normal of a hydroelastic contact surface.

    A pad's surface lies on the rigid cube's mesh, so it is planar while the pad presses one
    face: then every face normal is the first one (to 1e-11) and the per-face loop (Python,
    over a pad's 45 polygons: its cost a tick is measured in docs/friction_grasp.md, "Speed")
    is skipped. Planar is checked, not
    assumed: the cube is convex, so a positive area on another of its faces would move the
    surface's centroid off the first face's plane; and the last face's normal must agree.
    """
    n0 = surface.face_normal(0)  # unit (Drake's)
    if _planar(n0, surface.face_normal(surface.num_faces() - 1), surface.centroid(),
               surface.centroid(0)):
        return n0
    return _face_sum_normal(surface)


def _face_sum_normal(surface) -> np.ndarray:
    """The area-weighted mean unit normal, face by face (a surface that is not planar)."""
    n = np.zeros(3)
    for face in range(surface.num_faces()):
        n += surface.area(face) * surface.face_normal(face)
    return n / np.linalg.norm(n)


@nb.njit(cache=True)
def _planar(n0: np.ndarray, n_last: np.ndarray, centroid: np.ndarray,
            centroid0: np.ndarray) -> bool:
    """``mean_normal``'s test: the surface's centroid on its first face's plane (within
    ``PLANAR_TOL_M``) and its last face's normal the first's (to 1e-6 in length)."""
    off_plane = 0.0
    d_sq = 0.0
    for a in range(3):
        off_plane += n0[a] * (centroid[a] - centroid0[a])
        d = n_last[a] - n0[a]
        d_sq += d * d
    return abs(off_plane) <= PLANAR_TOL_M and d_sq <= 1e-12


@nb.njit(cache=True)
def _add_pad(y: np.ndarray, force_at: int, normal_at: int, sign: float, force: np.ndarray,
             n0: np.ndarray, n_last: np.ndarray, centroid: np.ndarray,
             centroid0: np.ndarray) -> bool:
    """One pad's contact into ``y`` (``PAD_CONTACT``): ``sign`` x its force added, and where
    the surface is planar (``_planar``) ``sign`` x its normal n0; returns whether it was
    (else the caller writes the face-by-face normal)."""
    for a in range(3):
        y[force_at + a] += sign * force[a]
    if not _planar(n0, n_last, centroid, centroid0):
        return False
    for a in range(3):
        y[normal_at + a] = sign * n0[a]
    return True


@dc.dataclass
class PadGeometry:
    """The friction grasp's geometry ids (station.py registers them)."""

    pads: dict
    """arm -> the pad's GeometryId."""
    cube: object
    depth_m: float
    """Each pad's initial penetration into the cube [m]."""
    squeeze_N: float


PAD_CONTACT = Layout("pad_contact", (("force_A", 3), ("normal_A", 3),
                                      ("force_B", 3), ("normal_B", 3)))
"""``PadContactSensing``'s output: per pad (A, B) the force on the cube and the mean normal."""
PAD_CONTACT_SPLIT = {
    name: np.r_[PAD_CONTACT.index(f"{field}_A"), PAD_CONTACT.index(f"{field}_B")]
    for name, field in (("pad_force", "force"), ("pad_normal", "normal"))}
"""The ``pad_force`` and ``pad_normal`` log arrays' columns of ``pad_contact`` (A, then B)."""


class PadContactSensing(TickSystem):
    """Input ``contact_results`` (plant); output ``pad_contact`` (``PAD_CONTACT``): per pad
    (A, B) the
    hydroelastic force on the cube [N, world] and the contact surface's mean unit normal
    (pointing from the pad into the cube; zeros when the pad does not touch).

    .. pydrake_system::

        name: PadContactSensing
        input_ports:
        - contact_results
        output_ports:
        - pad_contact
    """

    def __init__(self, geometry: PadGeometry, arms: tuple[str, str]) -> None:
        super().__init__()
        self._cube = geometry.cube
        # (id_M, id_N) of a pad's contact surface with the cube -> where its force and normal
        # go, and their sign (-1 where M is the pad: the force F_Ac_W is on the pad, and
        # the face normals point into it). Read every tick: one lookup, no per-id branches.
        self._surfaces = {}
        for k, arm in enumerate(arms):
            pad = "AB"[k]
            at = (PAD_CONTACT.offset(f"force_{pad}"), PAD_CONTACT.offset(f"normal_{pad}"))
            self._surfaces[(self._cube, geometry.pads[arm])] = (*at, 1.0)
            self._surfaces[(geometry.pads[arm], self._cube)] = (*at, -1.0)
        self._size = PAD_CONTACT.size
        self.contact_results = self.DeclareAbstractInputPort(
            "contact_results", Value(ContactResults()))
        # Bound once: runs every tick (the abstract value's get_value costs less than the
        # port's Eval: measured).
        self._results_of = self.contact_results.EvalAbstract
        self.pad_contact = self.DeclareVectorOutputPort("pad_contact", PAD_CONTACT.size,
                                                        self._calc)

    def _calc(self, context: Context, out) -> None:
        results: ContactResults = self._results_of(context).get_value()
        y = out.get_mutable_value()
        y[:] = 0.0
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            # F_Ac_W acts on body A, the body of id_M; the face normals point out of N into M.
            hit = self._surfaces.get((surface.id_M(), surface.id_N()))
            if hit is None:
                continue
            force_at, normal_at, sign = hit
            # The arithmetic compiled (``mean_normal``'s planar test included): this runs
            # every tick, and numpy's per-call cost on 3-vectors is most of it.
            if not _add_pad(y, force_at, normal_at, sign, info.F_Ac_W().translational(),
                            surface.face_normal(0),
                            surface.face_normal(surface.num_faces() - 1),
                            surface.centroid(), surface.centroid(0)):
                y[normal_at:normal_at + 3] = sign * _face_sum_normal(surface)
