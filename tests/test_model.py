"""The generated iiwa14 model: current, and it implements the paper's D-H table."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from pydrake.math import RigidTransform

from dualarm_drake.robot import iiwa as P
from dualarm_drake.robot.arms import arm_bases
from dualarm_drake.robot.iiwa import ARMS
from tests.conftest import ROOT


def test_committed_model_is_current():
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts/generate_iiwa14_model.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_flanges_at_q_start_match_paper(station):
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    X = {a: plant.EvalBodyPoseInWorld(ctx, station.tools[a]) for a in ARMS}
    paper = {"iiwa_a": np.array([0.2, -0.075, 0.8]), "iiwa_b": np.array([0.2, 0.075, 0.8])}
    for arm, other in (("iiwa_a", "iiwa_b"), ("iiwa_b", "iiwa_a")):
        assert np.linalg.norm(X[arm].translation() - paper[arm]) < 3e-3
        z = X[arm].rotation().matrix()[:, 2]
        towards = X[other].translation() - X[arm].translation()
        towards /= np.linalg.norm(towards)
        assert np.degrees(np.arccos(np.clip(z @ towards, -1, 1))) < 2.0


def test_drake_flange_equals_dh_product(station, rng):
    plant = station.plant
    ctx = plant.CreateDefaultContext()
    bases = arm_bases(station.config)
    for _ in range(20):
        q = {a: rng.uniform(-P.POSITION_LIMITS, P.POSITION_LIMITS) for a in ARMS}
        for a in ARMS:
            plant.SetPositions(ctx, station.arms[a], q[a])
        for a in ARMS:
            X_drake = plant.EvalBodyPoseInWorld(ctx, station.tools[a]).GetAsMatrix4()
            X_dh = P.dh_forward_kinematics(q[a], bases[a])
            np.testing.assert_allclose(X_drake, X_dh, atol=1e-9)


def test_model_masses_and_limits_are_the_papers(station):
    plant = station.plant
    for a in ARMS:
        inst = station.arms[a]
        masses = [plant.GetBodyByName(f"iiwa_link_{i}", inst).default_mass() for i in range(1, 8)]
        np.testing.assert_allclose(masses, P.LINK_MASSES)
        for i in range(1, 8):
            joint = plant.GetJointByName(f"iiwa_joint_{i}", inst)
            np.testing.assert_allclose(joint.position_upper_limits(), P.POSITION_LIMITS[i - 1])
            np.testing.assert_allclose(joint.velocity_upper_limits(), P.VELOCITY_LIMITS[i - 1])
            actuator = plant.GetJointActuatorByName(f"iiwa_motor_{i}", inst)
            assert actuator.effort_limit() == P.EFFORT_LIMITS[i - 1]
    assert isinstance(station.X_WO_start, RigidTransform)
