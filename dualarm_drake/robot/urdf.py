"""URDF of one arm from its ``ArmDescription``: D-H kinematics, masses, limits, visuals.

Kinematics: the standard D-H table, each row ``Rz(q) Tz(d) Tx(a) Rx(alpha)``. URDF applies a
joint's constant origin *before* its rotation, so the URDF frame of link i is the D-H frame
i-1 turned by q_i about its z axis, and joint i+1's origin is the constant part
``Tz(d_i) Tx(a_i) Rx(alpha_i)`` of row i. The flange (the last D-H frame) is a fixed "F/T
sensor" joint from the last link to a light tool body. Every arm uses the same link, joint
and tool names (``iiwa_link_<i>``, ``iiwa_joint_<i>``, ``iiwa_tool``), which the station and
the controller's model look up.

Inertia: the iiwa14's centres of mass and rotational inertias are the IFL-CAMP
``iiwa_stack`` values (``iiwa_stack_inertials``: the paper gives masses only). An arm
without such data gets a uniform solid cylinder per link (``uniform_rod_inertials``) of the
link's radius from its joint to the next joint's origin (a solid sphere for a link whose
joints coincide): a plausible mass distribution that keeps every link's inertia positive
definite.

Visual geometry (pictures only, no collision geometry): primitives placed on the D-H
offsets, no meshes. A link with a D-H offset d_i is an orange cylinder from its joint along
z; an offset a_i adds one along x; a pure hinge (d_i = a_i = 0) is a grey sphere at its
joint with a short axle along its joint axis, so an elbow's bend direction shows. The last
link ends in the grey F/T sensor disc and the tool body carries a silver plate on the
flange's side away from the object.

``arm_urdf`` gives the URDF file of a description: the committed one (``models/``) where it
has one, else one generated into a cache folder (written atomically).
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

import numpy as np

from dualarm_drake.base import results
from dualarm_drake.robot.arm_description import ArmDescription, dh_row_constant, rot_z

# iiwa_stack iiwa14.xacro: joint origins (xyz, rpy) of joints 1..7, and per link
# (COM xyz, principal inertia ixx iyy izz) in that description's link frames.
_STACK_JOINT_ORIGINS = (
    ((0, 0, 0.1575), (0, 0, 0)),
    ((0, 0, 0.2025), (np.pi / 2, 0, np.pi)),
    ((0, 0.2045, 0), (np.pi / 2, 0, np.pi)),
    ((0, 0, 0.2155), (np.pi / 2, 0, 0)),
    ((0, 0.1845, 0), (-np.pi / 2, np.pi, 0)),
    ((0, 0, 0.2155), (np.pi / 2, 0, 0)),
    ((0, 0.081, 0), (-np.pi / 2, np.pi, 0)),
)
_STACK_INERTIALS = (
    ((0, -0.03, 0.12), (0.1, 0.09, 0.02)),
    ((0.0003, 0.059, 0.042), (0.05, 0.018, 0.044)),
    ((0, 0.03, 0.13), (0.08, 0.075, 0.01)),
    ((0, 0.067, 0.034), (0.03, 0.01, 0.029)),
    ((0.0001, 0.021, 0.076), (0.02, 0.018, 0.005)),
    ((0, 0.0006, 0.0004), (0.005, 0.0036, 0.0047)),
    ((0, 0, 0.02), (0.001, 0.001, 0.001)),
)
_STACK_BASE = ((-0.1, 0, 0.07), 5.0, (0.05, 0.06, 0.03))
"""The base link's (COM, mass, principal inertia); every generated arm's base uses it."""

# Visual primitives [m] (roughly the real arm's proportions) and their colours (RGBA).
AXLE_RADIUS_SCALE, AXLE_LENGTH_SCALE = 0.7, 2.3  # hinge axle vs its sphere
BASE_RADIUS, BASE_HEIGHT = 0.11, 0.08
SENSOR_RADIUS, SENSOR_LENGTH, SENSOR_GAP = 0.05, 0.03, 0.01
"""F/T sensor disc on the last link, ending ``SENSOR_GAP`` before the flange (the plate)."""
PLATE_SIDE, PLATE_THICKNESS = 0.09, 0.01
ORANGE = (0.96, 0.45, 0.05, 1.0)
GREY = (0.3, 0.3, 0.33, 1.0)
SILVER = (0.78, 0.78, 0.8, 1.0)

TOOL_MASS = 0.01  # kg; light, so the sensed wrench is almost the grasp wrench
TOOL_INERTIA = 1e-6  # kg m^2

IIWA14_HEADER = """<?xml version="1.0"?>
<!-- GENERATED FILE, do not edit: regenerate with `python scripts/generate_iiwa14_model.py`.
     KUKA LBR iiwa14 from Liu et al. 2021 (Sensors 21, 4653): kinematics from the standard
     D-H Table 2 (link i frame = D-H frame i-1 turned by q_i), masses from Table 1.
     COMs and inertias are not in the paper: they are the IFL-CAMP iiwa_stack iiwa14.xacro
     values (whose masses equal Table 1), mapped into these link frames at q = 0.
     Joint limits: +-170/120/170/120/170/120/175 deg, 85/85/100/75/130/135/135 deg/s,
     320/320/176/176/110/40/40 N m. The flange (D-H frame 7) carries a fixed joint
     `iiwa_ft_sensor` to a light tool body `iiwa_tool` (mass {tool_mass} kg), the wrist
     force/torque sensor. Visuals are primitives on the D-H offsets (no meshes): orange
     cylinders for links with an offset, grey spheres and axles at the hinge joints. -->
"""
"""The committed iiwa14 model's header (its text is part of the file the test checks)."""

GENERIC_HEADER = """<?xml version="1.0"?>
<!-- GENERATED FILE, do not edit: dualarm_drake.robot.urdf.generate_urdf of the arm
     description '{name}' ({n} joints): {summary}. Kinematics from its standard D-H table
     (link i frame = D-H frame i-1 turned by q_i); link masses from the description,
     inertias of uniform solid cylinders between consecutive joints. The flange carries a
     fixed joint `iiwa_ft_sensor` to a light tool body `iiwa_tool` (mass {tool_mass} kg),
     the wrist force/torque sensor. Visuals are primitives on the D-H offsets. -->
"""

Inertial = tuple[np.ndarray, np.ndarray]
"""(COM in the link frame, 3x3 rotational inertia about the COM in that frame)."""


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rot_z(y) @ ry @ rx


def _homogeneous(rot: np.ndarray, xyz) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = xyz
    return out


def _rpy_of(rot: np.ndarray) -> tuple[float, float, float]:
    pitch = np.arctan2(-rot[2, 0], np.hypot(rot[0, 0], rot[1, 0]))
    roll = np.arctan2(rot[2, 1], rot[2, 2])
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    return roll, pitch, yaw


def _fmt(values) -> str:
    return " ".join(f"{v:.12g}" if abs(v) > 1e-14 else "0" for v in values)


def iiwa_stack_inertials(arm: ArmDescription) -> list[Inertial]:
    """The iiwa14's links' inertials from iiwa_stack, mapped into our D-H link frames.

    iiwa_stack has its own link frames; both models are the same straight arm at q = 0, so
    each link's COM and inertia are mapped through the two models' world poses at q = 0.
    """
    if arm.n_joints != len(_STACK_INERTIALS):
        raise ValueError(f"arm '{arm.name}': iiwa_stack inertials are for 7 joints")
    X_W_stack = np.eye(4)
    X_W_dh = np.eye(4)  # D-H frame i-1 at q = 0 == our URDF link i frame at q = 0
    out = []
    for i in range(arm.n_joints):
        xyz, rpy = _STACK_JOINT_ORIGINS[i]
        X_W_stack = X_W_stack @ _homogeneous(_rpy(*rpy), xyz)
        com_s, diag = _STACK_INERTIALS[i]
        # Both descriptions must share joint axis i (line and direction) at q = 0.
        axis_s, axis_d = X_W_stack[:3, 2], X_W_dh[:3, 2]
        assert np.allclose(axis_s, axis_d, atol=1e-12), f"joint {i + 1} axes differ"
        X_dh_stack = np.linalg.inv(X_W_dh) @ X_W_stack
        R = X_dh_stack[:3, :3]
        com = R @ np.asarray(com_s, float) + X_dh_stack[:3, 3]
        inertia = R @ np.diag(diag) @ R.T
        out.append((com, inertia))
        X_W_dh = X_W_dh @ dh_row_constant(*arm.dh_table[i])
    return out


def uniform_rod_inertials(arm: ArmDescription) -> list[Inertial]:
    """Per link: a uniform solid cylinder (the link's radius) from its joint to the next
    joint's origin (``(a_i, 0, d_i)`` in the link frame), or a solid sphere when they
    coincide."""
    out = []
    for (d, a, _), m, r in zip(arm.dh_table, arm.link_masses, arm.radii(), strict=True):
        seg = np.array([a, 0.0, d])
        length = float(np.linalg.norm(seg))
        if length < 1e-9:
            out.append((np.zeros(3), 0.4 * m * r * r * np.eye(3)))
            continue
        u = seg / length
        axial = 0.5 * m * r * r
        transverse = m * (3.0 * r * r + length * length) / 12.0
        inertia = transverse * np.eye(3) + (axial - transverse) * np.outer(u, u)
        out.append((0.5 * seg, inertia))
    return out


def _inertial_xml(mass: float, com: np.ndarray, inertia: np.ndarray) -> str:
    I = np.where(np.abs(inertia) < 1e-14, 0.0, inertia)  # noqa: E741 (the inertia tensor)
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_fmt(com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{mass:.12g}"/>\n'
        f'      <inertia ixx="{I[0, 0]:.12g}" ixy="{I[0, 1]:.12g}" ixz="{I[0, 2]:.12g}" '
        f'iyy="{I[1, 1]:.12g}" iyz="{I[1, 2]:.12g}" izz="{I[2, 2]:.12g}"/>\n'
        "    </inertial>\n"
    )


def _visual_xml(name: str, geometry: str, xyz, rgba, rpy=(0, 0, 0)) -> str:
    return (
        f'    <visual name="{name}">\n'
        f'      <origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material name="{name}_color"><color rgba="{_fmt(rgba)}"/></material>\n'
        "    </visual>\n"
    )


def _cylinder(radius: float, length: float) -> str:
    return f'<cylinder radius="{radius:.12g}" length="{length:.12g}"/>'


def link_visuals(arm: ArmDescription, i: int) -> str:
    """Visual primitives of link ``i`` (0 = base, 1..n) in its URDF frame (z = joint i axis).

    A link with D-H offset d_i spans z in [0, d_i]; an offset a_i adds a cylinder along x at
    z = d_i to the next joint; a hinge link (d_i = a_i = 0) is a sphere at its joint and an
    axle along the joint axis.
    """
    if i == 0:
        return _visual_xml("base", _cylinder(BASE_RADIUS, BASE_HEIGHT),
                           (0, 0, BASE_HEIGHT / 2), GREY)
    d, a, _ = arm.dh_table[i - 1]
    r = arm.radii()[i - 1]
    last = i == arm.n_joints
    out = ""
    if d == 0.0 and a == 0.0:
        axle = _cylinder(AXLE_RADIUS_SCALE * r, AXLE_LENGTH_SCALE * r)
        return (_visual_xml(f"joint{i}", f'<sphere radius="{r:.12g}"/>', (0, 0, 0), GREY)
                + _visual_xml(f"axle{i}", axle, (0, 0, 0), GREY))
    if a != 0.0:
        # Along x (a cylinder's axis is its z: turned by pi/2 about y), at the joint's height.
        out += _visual_xml(f"link{i}_a", _cylinder(r, abs(a)), (a / 2, 0, d), ORANGE,
                           (0, np.pi / 2, 0))
    if d == 0.0:
        return out
    if not last or d <= SENSOR_LENGTH + SENSOR_GAP:
        return _visual_xml(f"link{i}", _cylinder(r, abs(d)), (0, 0, d / 2), ORANGE) + out
    length = d - SENSOR_LENGTH - SENSOR_GAP
    return (_visual_xml(f"link{i}", _cylinder(r, length), (0, 0, length / 2), ORANGE)
            + _visual_xml("ft_sensor", _cylinder(SENSOR_RADIUS, SENSOR_LENGTH),
                          (0, 0, length + SENSOR_LENGTH / 2), GREY) + out)


def tool_visual() -> str:
    """The tool's plate: on the flange, on the link side (the object side is z > 0)."""
    box = f'<box size="{_fmt((PLATE_SIDE, PLATE_SIDE, PLATE_THICKNESS))}"/>'
    return _visual_xml("tool_plate", box, (0, 0, -PLATE_THICKNESS / 2), SILVER)


def generate_urdf(arm: ArmDescription, inertials: list[Inertial] | None = None,
                  header: str | None = None) -> str:
    """The URDF text of one arm (base link, n links, F/T sensor, tool).

    ``inertials``: per link (COM, inertia) in the link frames; None: uniform rods.
    ``header``: the leading XML comment (``{tool_mass}`` is filled in); None: a generic one.
    """
    n = arm.n_joints
    if inertials is None:
        inertials = uniform_rod_inertials(arm)
    if header is None:
        header = GENERIC_HEADER.replace("{name}", arm.name).replace("{n}", str(n)).replace(
            "{summary}", arm.summary or "no source given")
    parts = [header.format(tool_mass=TOOL_MASS), f'<robot name="{arm.name}">\n']
    base_com, base_mass, base_diag = _STACK_BASE
    parts.append('  <link name="iiwa_link_0">\n')
    parts.append(_inertial_xml(base_mass, np.asarray(base_com), np.diag(base_diag)))
    parts.append(link_visuals(arm, 0))
    parts.append("  </link>\n")
    origin = np.eye(4)
    for i in range(n):
        lower = np.deg2rad(arm.position_limits_deg[i])
        vel = np.deg2rad(arm.velocity_limits_deg[i])
        parts.append(
            f'  <joint name="iiwa_joint_{i + 1}" type="revolute">\n'
            f'    <parent link="iiwa_link_{i}"/>\n'
            f'    <child link="iiwa_link_{i + 1}"/>\n'
            f'    <origin xyz="{_fmt(origin[:3, 3])}" rpy="{_fmt(_rpy_of(origin[:3, :3]))}"/>\n'
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{-lower:.12g}" upper="{lower:.12g}" '
            f'effort="{arm.effort_limits[i]:g}" velocity="{vel:.12g}"/>\n'
            "  </joint>\n"
        )
        parts.append(
            f'  <transmission name="iiwa_tran_{i + 1}">\n'
            "    <type>transmission_interface/SimpleTransmission</type>\n"
            f'    <joint name="iiwa_joint_{i + 1}"/>\n'
            f'    <actuator name="iiwa_motor_{i + 1}"/>\n'
            "  </transmission>\n"
        )
        com, inertia = inertials[i]
        parts.append(f'  <link name="iiwa_link_{i + 1}">\n')
        parts.append(_inertial_xml(arm.link_masses[i], com, inertia))
        parts.append(link_visuals(arm, i + 1))
        parts.append("  </link>\n")
        origin = dh_row_constant(*arm.dh_table[i])
    parts.append(
        '  <joint name="iiwa_ft_sensor" type="fixed">\n'
        f'    <parent link="iiwa_link_{n}"/>\n'
        '    <child link="iiwa_tool"/>\n'
        f'    <origin xyz="{_fmt(origin[:3, 3])}" rpy="{_fmt(_rpy_of(origin[:3, :3]))}"/>\n'
        "  </joint>\n"
        '  <link name="iiwa_tool">\n'
    )
    parts.append(_inertial_xml(TOOL_MASS, np.zeros(3), TOOL_INERTIA * np.eye(3)))
    parts.append(tool_visual())
    parts.append("  </link>\n</robot>\n")
    return "".join(parts)


def generate_iiwa14_urdf(arm: ArmDescription) -> str:
    """The committed iiwa14 model's text (iiwa_stack inertials, its own header)."""
    return generate_urdf(arm, iiwa_stack_inertials(arm), IIWA14_HEADER)


def cache_dir() -> Path:
    """Where generated arm models are written (``DUALARM_MODEL_CACHE``, else the user's
    cache folder)."""
    given = os.environ.get("DUALARM_MODEL_CACHE")
    if given:
        return Path(given)
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "dualarm_drake" / "models"


def arm_urdf(arm: ArmDescription) -> Path:
    """The URDF file of ``arm``: its committed one, else one generated into ``cache_dir``.

    A generated file is named by its content's hash and written atomically
    (``results.write_text_atomic``), so concurrent runs never read a partly written model.
    A cached file is used only if it holds exactly that content: a file planted under the
    name (a cache folder others can write) is replaced, never loaded.
    """
    if arm.urdf is not None:
        return arm.urdf
    text = generate_urdf(arm)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    folder = cache_dir()
    path = folder / f"{arm.name}_{digest}.urdf"
    if _holds(path, text.encode()):
        return path
    results.make_folders(folder)
    results.write_text_atomic(path, text)
    return path


def _holds(path: Path, data: bytes) -> bool:
    """Whether ``path`` is a regular file of this user holding exactly ``data``."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return False
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_uid != os.geteuid():
            return False
        return f.read(len(data) + 1) == data
