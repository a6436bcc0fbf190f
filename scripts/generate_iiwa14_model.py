"""Generate ``models/iiwa14_dh.urdf`` from the paper's Table 1 (masses) and Table 2 (D-H).

Regenerate with ``python scripts/generate_iiwa14_model.py`` (``make model``); the test
``tests/test_model.py`` fails when the committed file differs from what this script writes.

Kinematics: the paper's standard D-H table, each row ``Rz(q) Tz(d) Tx(a) Rx(alpha)``. URDF
applies a joint's constant origin *before* its rotation, so the URDF frame of link i is the
D-H frame i-1 turned by q_i about its z axis, and joint i+1's origin is the constant part
``Tz(d_i) Tx(a_i) Rx(alpha_i)`` of row i. The flange (D-H frame 7) is a fixed "F/T sensor"
joint from link 7 to a light tool body.

Inertia: the paper gives masses only. Centres of mass and rotational inertias are taken from
the IFL-CAMP ``iiwa_stack`` description (iiwa14.xacro), whose link masses are exactly the
paper's Table 1 (the same model MATLAB's Robotics System Toolbox ships as kukaIiwa14, which
the paper used). That description has its own link frames; both models are the same straight
arm at q = 0, so each link's COM and inertia are mapped from its iiwa_stack frame to our D-H
link frame through the two models' world poses at q = 0.

Visual geometry (pictures only, no collision geometry): primitives placed on the D-H
offsets, no meshes. Each link with a D-H offset
d_i (links 1, 3, 5, 7) is an orange cylinder from its joint along z to the next joint; each
pure-hinge link (2, 4, 6: d_i = 0) is a grey sphere at its joint with a short axle along its
joint axis, so an elbow's bend direction shows. Link 7 ends in the grey F/T sensor disc and
the tool body carries a silver plate on the flange's side away from the object.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dualarm_drake.robot.iiwa import (
    DH_TABLE,
    EFFORT_LIMITS,
    IIWA_URDF,
    LINK_MASSES,
    POSITION_LIMITS_DEG,
    VELOCITY_LIMITS_DEG,
    dh_row_constant,
    rot_z,
)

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

# Visual primitives [m] (roughly the real arm's proportions) and their colours (RGBA).
LINK_RADII = (0.065, 0.07, 0.06, 0.065, 0.055, 0.06, 0.042)
"""Cylinder radius of each offset link, sphere radius of each hinge link (index = link - 1)."""
AXLE_RADIUS_SCALE, AXLE_LENGTH_SCALE = 0.7, 2.3  # hinge axle vs its sphere
BASE_RADIUS, BASE_HEIGHT = 0.11, 0.08
SENSOR_RADIUS, SENSOR_LENGTH, SENSOR_GAP = 0.05, 0.03, 0.01
"""F/T sensor disc on link 7, ending ``SENSOR_GAP`` before the flange (where the plate is)."""
PLATE_SIDE, PLATE_THICKNESS = 0.09, 0.01
ORANGE = (0.96, 0.45, 0.05, 1.0)
GREY = (0.3, 0.3, 0.33, 1.0)
SILVER = (0.78, 0.78, 0.8, 1.0)

TOOL_MASS = 0.01  # kg; light, so the sensed wrench is almost the grasp wrench
TOOL_INERTIA = 1e-6  # kg m^2

HEADER = """<?xml version="1.0"?>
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


def link_inertials() -> list[tuple[np.ndarray, np.ndarray]]:
    """Per link: (COM in our link frame, 3x3 rotational inertia about the COM in that frame)."""
    X_W_stack = np.eye(4)
    X_W_dh = np.eye(4)  # D-H frame i-1 at q = 0 == our URDF link i frame at q = 0
    out = []
    for i in range(7):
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
        X_W_dh = X_W_dh @ dh_row_constant(*DH_TABLE[i])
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


def _visual_xml(name: str, geometry: str, xyz, rgba) -> str:
    return (
        f'    <visual name="{name}">\n'
        f'      <origin xyz="{_fmt(xyz)}" rpy="0 0 0"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material name="{name}_color"><color rgba="{_fmt(rgba)}"/></material>\n'
        "    </visual>\n"
    )


def _cylinder(radius: float, length: float) -> str:
    return f'<cylinder radius="{radius:.12g}" length="{length:.12g}"/>'


def link_visuals(i: int) -> str:
    """Visual primitives of link ``i`` (0 = base, 1..7) in its URDF frame (z = joint i axis).

    A link with D-H offset d_i spans z in [0, d_i] to the next joint (D-H Table 2, a_i = 0);
    a hinge link (d_i = 0) is a sphere at its joint and an axle along the joint axis.
    """
    if i == 0:
        return _visual_xml("base", _cylinder(BASE_RADIUS, BASE_HEIGHT),
                           (0, 0, BASE_HEIGHT / 2), GREY)
    d, a, _ = DH_TABLE[i - 1]
    assert a == 0.0, "visuals assume the paper's a_i = 0"
    r = LINK_RADII[i - 1]
    if d == 0.0:
        axle = _cylinder(AXLE_RADIUS_SCALE * r, AXLE_LENGTH_SCALE * r)
        return (_visual_xml(f"joint{i}", f'<sphere radius="{r:.12g}"/>', (0, 0, 0), GREY)
                + _visual_xml(f"axle{i}", axle, (0, 0, 0), GREY))
    if i < 7:
        return _visual_xml(f"link{i}", _cylinder(r, d), (0, 0, d / 2), ORANGE)
    length = d - SENSOR_LENGTH - SENSOR_GAP
    return (_visual_xml(f"link{i}", _cylinder(r, length), (0, 0, length / 2), ORANGE)
            + _visual_xml("ft_sensor", _cylinder(SENSOR_RADIUS, SENSOR_LENGTH),
                          (0, 0, length + SENSOR_LENGTH / 2), GREY))


def tool_visual() -> str:
    """The tool's plate: on the flange, on the link side (the object side is z > 0)."""
    box = f'<box size="{_fmt((PLATE_SIDE, PLATE_SIDE, PLATE_THICKNESS))}"/>'
    return _visual_xml("tool_plate", box, (0, 0, -PLATE_THICKNESS / 2), SILVER)


def generate_urdf() -> str:
    """Return the URDF text of one iiwa14 arm (base link, 7 links, F/T sensor, tool)."""
    parts = [HEADER.format(tool_mass=TOOL_MASS), '<robot name="iiwa14">\n']
    base_com, base_mass, base_diag = _STACK_BASE
    parts.append('  <link name="iiwa_link_0">\n')
    parts.append(_inertial_xml(base_mass, np.asarray(base_com), np.diag(base_diag)))
    parts.append(link_visuals(0))
    parts.append("  </link>\n")
    inertials = link_inertials()
    origin = np.eye(4)
    for i in range(7):
        lower, vel = np.deg2rad(POSITION_LIMITS_DEG[i]), np.deg2rad(VELOCITY_LIMITS_DEG[i])
        parts.append(
            f'  <joint name="iiwa_joint_{i + 1}" type="revolute">\n'
            f'    <parent link="iiwa_link_{i}"/>\n'
            f'    <child link="iiwa_link_{i + 1}"/>\n'
            f'    <origin xyz="{_fmt(origin[:3, 3])}" rpy="{_fmt(_rpy_of(origin[:3, :3]))}"/>\n'
            '    <axis xyz="0 0 1"/>\n'
            f'    <limit lower="{-lower:.12g}" upper="{lower:.12g}" '
            f'effort="{EFFORT_LIMITS[i]:g}" velocity="{vel:.12g}"/>\n'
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
        parts.append(_inertial_xml(LINK_MASSES[i], com, inertia))
        parts.append(link_visuals(i + 1))
        parts.append("  </link>\n")
        origin = dh_row_constant(*DH_TABLE[i])
    parts.append(
        '  <joint name="iiwa_ft_sensor" type="fixed">\n'
        '    <parent link="iiwa_link_7"/>\n'
        '    <child link="iiwa_tool"/>\n'
        f'    <origin xyz="{_fmt(origin[:3, 3])}" rpy="{_fmt(_rpy_of(origin[:3, :3]))}"/>\n'
        "  </joint>\n"
        '  <link name="iiwa_tool">\n'
    )
    parts.append(_inertial_xml(TOOL_MASS, np.zeros(3), TOOL_INERTIA * np.eye(3)))
    parts.append(tool_visual())
    parts.append("  </link>\n</robot>\n")
    return "".join(parts)


MODEL_PATH = IIWA_URDF


def main(argv: list[str] | None = None) -> int:
    """Write the URDF (default ``models/iiwa14_dh.urdf``) or check that it is current."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=MODEL_PATH)
    parser.add_argument("--check", action="store_true", help="exit 1 if the file is stale")
    args = parser.parse_args(argv)
    text = generate_urdf()
    if args.check:
        current = args.output.read_text() if args.output.exists() else ""
        if current != text:
            print(f"{args.output} is stale: run python scripts/generate_iiwa14_model.py")
            return 1
        return 0
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(args.output)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
