"""The default camera views for pictures (Drake ``CameraConfig``, as in examples/hardware_sim).

Pictures only, never the simulation. ``CameraConfig`` does not pickle, so it travels to worker
processes as Drake's own YAML of it (the ``copyreg`` registration below).
"""

from __future__ import annotations

import copyreg

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraConfig


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> RigidTransform:
    """Pose of a Drake camera body at ``eye`` looking at ``target`` (camera frame: +z out of
    the lens, +x right and +y down in the image), with world ``up`` pointing up in the image."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    return RigidTransform(RotationMatrix(np.column_stack([x, np.cross(z, x), z])), eye)


SCENE_CENTER = (0.0, 0.0, 0.5)
"""Middle of the station: the bases at z = 0, the circle at z = 0.8, the arms below 1.2 m."""


def _camera(eye, target=SCENE_CENTER, up=(0.0, 0.0, 1.0)) -> CameraConfig:
    return CameraConfig(
        width=400, height=300, renderer_name="vtk", renderer_class="RenderEngineVtk",
        background=Rgba(1.0, 1.0, 1.0, 1.0), X_PB=Transform(look_at(eye, target, up)),
        z_far=10.0)


def default_cameras() -> dict[str, CameraConfig]:
    """``oblique``: from the front right, above, both arms and the whole circle in view;
    ``top``: straight down, world +y to the right and +x down (arm A left, arm B right)."""
    return {"oblique": _camera(eye=(1.6, -1.0, 1.35)),
            "top": _camera(eye=(0.0, 0.0, 2.1), target=(0.0, 0.0, 0.0), up=(-1.0, 0.0, 0.0))}


def _camera_from_yaml(text: str) -> CameraConfig:
    return yaml_load_typed(schema=CameraConfig, data=text)


# Scenarios go to worker processes by pickle (sweeps, reproduce); Drake's CameraConfig does
# not pickle, so it travels as Drake's own YAML of it.
copyreg.pickle(CameraConfig, lambda c: (_camera_from_yaml, (yaml_dump_typed(c),)))
