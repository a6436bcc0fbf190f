"""The controller's model (dynamics.DualArmModel, eq. 8, 10-11) against the station plant and
against an independent recursive Newton-Euler computation written here in plain numpy from the
paper's D-H table and the URDF's inertial data.
"""

from __future__ import annotations

import dataclasses as dc
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.framework import DiagramBuilder

from dualarm_drake.model.dynamics import DualArmModel, task_space_dynamics
from dualarm_drake.robot import iiwa as P
from dualarm_drake.robot.kinematics import damped_pinv
from dualarm_drake.scenario.schema import ModelErrorConfig, StationConfig
from dualarm_drake.station.station import add_station

N_CONFIGS = 5


@dc.dataclass
class Body:
    """A rigid body of one arm for the reference RNEA, in the frame it is described in.

    ``parent`` is the 1-based joint whose link carries it; ``frame`` is "link" (the URDF link
    frame = D-H frame i-1 turned by q_i) or "flange" (D-H frame 7).
    """

    parent: int
    frame: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray  # about the COM, in ``frame``


def urdf_inertials() -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
    """link name -> (mass, COM, 3x3 inertia about the COM) in that link's frame (URDF)."""
    out = {}
    for link in ET.parse(P.IIWA_URDF).getroot().iter("link"):
        inertial = link.find("inertial")
        origin = inertial.find("origin")
        assert np.allclose([float(v) for v in origin.get("rpy").split()], 0.0)
        i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        inertia = np.array(
            [
                [i["ixx"], i["ixy"], i["ixz"]],
                [i["ixy"], i["iyy"], i["iyz"]],
                [i["ixz"], i["iyz"], i["izz"]],
            ]
        )
        com = np.array([float(v) for v in origin.get("xyz").split()])
        out[link.get("name")] = (float(inertial.find("mass").get("value")), com, inertia)
    return out


def arm_bodies(link_scale: float = 1.0, tool: bool = True) -> list[Body]:
    """Links 1-7 (mass and inertia scaled by ``link_scale``) and the tool at the flange."""
    data = urdf_inertials()
    bodies = []
    for i in range(1, 8):
        m, com, inertia = data[f"iiwa_link_{i}"]
        bodies.append(Body(i, "link", link_scale * m, com, link_scale * inertia))
    if tool:
        m, com, inertia = data["iiwa_tool"]
        bodies.append(Body(7, "flange", m, com, inertia))
    return bodies


def payload_bodies(config: StationConfig, scale: float = 1.0) -> list[list[Body]]:
    """Half the cube per arm, fixed to the flange where the cube sits at q_start (eq. 17)."""
    flanges = [
        P.dh_forward_kinematics(np.asarray(q), np.asarray(b))
        for q, b in ((config.q_start_a, config.base_a), (config.q_start_b, config.base_b))
    ]
    p_o = 0.5 * (flanges[0][:3, 3] + flanges[1][:3, 3])  # world-aligned cube at the midpoint
    m = 0.5 * scale * config.object_mass
    inertia_W = np.eye(3) * m * config.object_side**2 / 6.0
    out = []
    for X in flanges:
        R = X[:3, :3]
        out.append([Body(7, "flange", m, R.T @ (p_o - X[:3, 3]), R.T @ inertia_W @ R)])
    return out


def rnea(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    base: np.ndarray,
    gravity: np.ndarray,
    bodies: list[Body],
) -> np.ndarray:
    """Joint torques of one arm, tau = M qdd + C qd + G (world-frame Newton-Euler).

    Forward: w_i = w_{i-1} + z_i qd_i, wd_i = wd_{i-1} + z_i qdd_i + w_{i-1} x z_i qd_i, and
    the joint origins' accelerations, starting from a_0 = -g (gravity as a base acceleration).
    Backward: tau_i = z_i . sum over the bodies outboard of joint i of
    (I_c wd + w x I_c w + (c - o_i) x m a_c).
    """
    T = np.eye(4)
    T[:3, 3] = base
    w, wd, a_o, o_prev = np.zeros(3), np.zeros(3), -np.asarray(gravity, float), T[:3, 3].copy()
    axes, origins, frames, omegas, alphas, accels = [], [], {}, [], [], []
    for i in range(7):
        o = T[:3, 3].copy()
        a_o = a_o + np.cross(wd, o - o_prev) + np.cross(w, np.cross(w, o - o_prev))
        z = T[:3, 2].copy()
        wd = wd + z * qdd[i] + np.cross(w, z * qd[i])
        w = w + z * qd[i]
        Rz = np.eye(4)
        Rz[:3, :3] = P.rot_z(q[i])
        T = T @ Rz
        frames[(i + 1, "link")] = T.copy()
        axes.append(z)
        origins.append(o)
        omegas.append(w)
        alphas.append(wd)
        accels.append(a_o)
        o_prev = o
        T = T @ P.dh_row_constant(*P.DH_TABLE[i])
    frames[(7, "flange")] = T
    tau = np.zeros(7)
    for body in bodies:
        j = body.parent - 1
        X = frames[(body.parent, body.frame)]
        R = X[:3, :3]
        c = X[:3, 3] + R @ body.com
        I_c = R @ body.inertia @ R.T
        w, wd = omegas[j], alphas[j]
        r = c - origins[j]
        a_c = accels[j] + np.cross(wd, r) + np.cross(w, np.cross(w, r))
        f = body.mass * a_c
        n_c = I_c @ wd + np.cross(w, I_c @ w)
        for i in range(j + 1):  # every joint inboard of (and including) the body's link
            tau[i] += axes[i] @ (n_c + np.cross(c - origins[i], f))
    return tau


def reference_dynamics(
    q: np.ndarray, v: np.ndarray, config: StationConfig, arms_bodies: list[list[Body]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C v, G) of both arms (block diagonal) from ``rnea``."""
    M, Cv, G = np.zeros((14, 14)), np.zeros(14), np.zeros(14)
    g, zero = np.asarray(config.gravity, float), np.zeros(3)
    for k, base in enumerate((config.base_a, config.base_b)):
        s = slice(7 * k, 7 * k + 7)
        qk, vk, bodies = q[s], v[s], arms_bodies[k]
        base = np.asarray(base, float)
        for j in range(7):
            M[s, 7 * k + j] = rnea(qk, np.zeros(7), np.eye(7)[j], base, zero, bodies)
        Cv[s] = rnea(qk, vk, np.zeros(7), base, zero, bodies)
        G[s] = rnea(qk, np.zeros(7), np.zeros(7), base, g, bodies)
    return M, Cv, G


def random_states(rng: np.random.Generator, n: int = N_CONFIGS) -> list[tuple[np.ndarray, ...]]:
    """(q, v): q inside 80 % of the joint limits, |v| up to 1 rad/s."""
    limits = np.tile(0.8 * P.POSITION_LIMITS, 2)
    return [(rng.uniform(-limits, limits), rng.uniform(-1.0, 1.0, 14)) for _ in range(n)]


def assert_close(actual: np.ndarray, expected: np.ndarray, rel: float) -> None:
    """|actual - expected| <= rel * max(1, max |expected|) elementwise."""
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rel * scale)


NO_OBJECT = StationConfig(with_object=False)


@pytest.fixture(scope="module")
def bare_model() -> DualArmModel:
    """The model without payload (the arms and tools only)."""
    return DualArmModel(NO_OBJECT)


@pytest.fixture(scope="module")
def full_model() -> DualArmModel:
    """The default model: each arm carries half of the cube."""
    return DualArmModel(StationConfig())


def test_model_equals_station_arm_blocks(bare_model: DualArmModel, rng) -> None:
    """No payload, unit scales: M, C v, G are the station plant's (no cube, no welds)."""
    station = add_station(DiagramBuilder(), NO_OBJECT)
    plant = station.plant
    assert plant.num_positions() == 14 and plant.num_constraints() == 0
    ctx = plant.CreateDefaultContext()
    qi, vi = station.q_index, station.v_index
    for q, v in random_states(rng):
        x = np.zeros(plant.num_positions() + plant.num_velocities())
        x[qi], x[plant.num_positions() + vi] = q, v
        plant.SetPositionsAndVelocities(ctx, x)
        ev = bare_model.evaluate(q, v)
        assert_close(ev.M, plant.CalcMassMatrix(ctx)[np.ix_(vi, vi)], 1e-9)
        assert_close(ev.Cv, plant.CalcBiasTerm(ctx)[vi], 1e-9)
        assert_close(ev.G, -plant.CalcGravityGeneralizedForces(ctx)[vi], 1e-9)


def test_model_matches_reference_rnea(bare_model: DualArmModel, rng) -> None:
    """Drake's M(q), C(q, v) v, G(q) equal the numpy RNEA from the D-H table and the URDF
    inertias. Same physics, different algorithm: they agree to ~1e-12 relative, the level set
    by the URDF writing pi/2 with 12 digits (Drake reads the URDF joint origins, the RNEA
    uses the exact D-H rows); 1e-10 leaves two decades, while a 1 mm COM error shows as 2e-2."""
    bodies = [arm_bodies(), arm_bodies()]
    for q, v in random_states(rng):
        ev = bare_model.evaluate(q, v)
        M, Cv, G = reference_dynamics(q, v, NO_OBJECT, bodies)
        assert_close(ev.M, M, 1e-10)
        assert_close(ev.Cv, Cv, 1e-10)
        assert_close(ev.G, G, 1e-10)
        assert np.linalg.eigvalsh(ev.M).min() > 0.0
        np.testing.assert_allclose(ev.M, ev.M.T, atol=1e-14)


def test_payload_is_half_the_cube_at_the_grasp(full_model: DualArmModel, rng) -> None:
    """With the object, each arm carries m_o / 2 (and its inertia) where the cube sits."""
    config = StationConfig()
    payloads = payload_bodies(config)
    bodies = [arm_bodies() + payloads[0], arm_bodies() + payloads[1]]
    assert len(full_model.payloads) == 2
    assert sum(b.default_mass() for b in full_model.payloads) == pytest.approx(3.375)
    for q, v in random_states(rng):
        ev = full_model.evaluate(q, v)
        M, Cv, G = reference_dynamics(q, v, config, bodies)
        assert_close(ev.M, M, 1e-10)
        assert_close(ev.Cv, Cv, 1e-10)
        assert_close(ev.G, G, 1e-10)
    # Statics by hand at q_start: each half's weight W = -m_o g / 2 hangs at its COM, at
    # lever R_k c_k from the tool, so G(with payload) - G(bare) = J_v^T W + J_w^T (lever x W).
    q0 = np.r_[config.q_start_a, config.q_start_b]
    ev = full_model.evaluate(q0, np.zeros(14))
    ev0 = DualArmModel(NO_OBJECT).evaluate(q0, np.zeros(14))
    weight_half = -0.5 * config.object_mass * np.asarray(config.gravity)
    for k in range(2):
        s = slice(7 * k, 7 * k + 7)
        lever = ev.R[k] @ payloads[k][0].com
        J_v, J_w = ev.J[6 * k : 6 * k + 3, s], ev.J[6 * k + 3 : 6 * k + 6, s]
        expected = J_v.T @ weight_half + J_w.T @ np.cross(lever, weight_half)
        assert_close(ev.G[s] - ev0.G[s], expected, 1e-10)
        # The cube's COM is the midpoint of the flanges: 7.65 cm from each along the tool z.
        np.testing.assert_allclose(np.abs(payloads[k][0].com), [0, 0, 0.0765], atol=1e-3)


def test_payload_scale(full_model: DualArmModel, bare_model: DualArmModel, rng) -> None:
    """payload_scale = 0 is the no-object model; otherwise M, C v, G are affine in the scale
    (the payload's mass and inertia both scale) and match the reference with s m_o / 2."""
    config = StationConfig()
    zero = DualArmModel(config, ModelErrorConfig(payload_scale=0.0))
    assert zero.payloads == []
    doubled = DualArmModel(config, ModelErrorConfig(payload_scale=2.0))
    payloads = payload_bodies(config, 2.0)
    bodies = [arm_bodies() + payloads[0], arm_bodies() + payloads[1]]
    for q, v in random_states(rng, 3):
        e0, e1, e2 = zero.evaluate(q, v), full_model.evaluate(q, v), doubled.evaluate(q, v)
        eb = bare_model.evaluate(q, v)
        for name in ("M", "Cv", "G", "J", "Jdot_v"):
            np.testing.assert_array_equal(getattr(e0, name), getattr(eb, name))
        for name in ("M", "Cv", "G"):
            a0, a1, a2 = (getattr(e, name) for e in (e0, e1, e2))
            assert_close(a2 - a0, 2.0 * (a1 - a0), 1e-12)
        M, Cv, G = reference_dynamics(q, v, config, bodies)
        assert_close(e2.M, M, 1e-10)
        assert_close(e2.G, G, 1e-10)


def test_link_mass_scale(bare_model: DualArmModel, full_model: DualArmModel, rng) -> None:
    """link_mass_scale multiplies the mass and rotational inertia of links 1-7 (COMs kept);
    the 0.01 kg tool and the payload are not links and keep their values. So with scale 2
    the link part of G (and of M, C v) doubles: G_2 - G_1 = G_links, the reference without
    tool; and the payload's contribution is the same in both."""
    scaled = DualArmModel(NO_OBJECT, ModelErrorConfig(link_mass_scale=2.0))
    scaled_full = DualArmModel(StationConfig(), ModelErrorConfig(link_mass_scale=2.0))
    links_only = [arm_bodies(tool=False), arm_bodies(tool=False)]
    bodies_2 = [arm_bodies(2.0), arm_bodies(2.0)]
    for q, v in random_states(rng, 3):
        e1, e2 = bare_model.evaluate(q, v), scaled.evaluate(q, v)
        M_L, Cv_L, G_L = reference_dynamics(q, v, NO_OBJECT, links_only)
        assert_close(e2.G - e1.G, G_L, 1e-10)
        assert_close(e2.M - e1.M, M_L, 1e-10)
        assert_close(e2.Cv - e1.Cv, Cv_L, 1e-10)
        M, Cv, G = reference_dynamics(q, v, NO_OBJECT, bodies_2)
        assert_close(e2.G, G, 1e-10)
        assert_close(e2.M, M, 1e-10)
        # The payload part does not depend on the link scale.
        f1, f2 = full_model.evaluate(q, v), scaled_full.evaluate(q, v)
        assert_close(f2.G - e2.G, f1.G - e1.G, 1e-10)
        assert_close(f2.M - e2.M, f1.M - e1.M, 1e-10)
        # Kinematics are untouched by any scale.
        np.testing.assert_array_equal(e2.J, e1.J)


# --- task-space dynamics (eq. 9-11) ------------------------------------------------------------


def _regular_state(model: DualArmModel, rng) -> tuple[np.ndarray, np.ndarray]:
    """A random (q, v) with both arms' s_min above 0.1 (so J^+ is undamped)."""
    limits = np.tile(0.8 * P.POSITION_LIMITS, 2)
    while True:
        q = rng.uniform(-limits, limits)
        J = model.evaluate(q, np.zeros(14)).J
        if min(np.linalg.svd(J[6 * k : 6 * k + 6, 7 * k : 7 * k + 7], compute_uv=False)[-1]
               for k in range(2)) > 0.1:
            return q, rng.uniform(-1.0, 1.0, 14)


def test_eq11_predicts_the_simulated_task_space_acceleration(
    bare_model: DualArmModel, rng
) -> None:
    """Eq. 11 against Drake's forward dynamics (articulated-body algorithm, not the model's
    mass matrix): apply a torque tau, take the acceleration the plant produces, x'' = J q'' +
    Jdot qdot, and check M_X x'' + C_X x' + G_X = J^+T tau with task_space_dynamics' M_X,
    C_X x', G_X. Eq. 11 holds for motions without null-space acceleration, so tau is the
    inverse dynamics (Drake's, with gravity) of q''* = J^+ (x''* - Jdot qdot) for a random
    x''*. Tolerance 1e-8 of the wrench scale: forward and inverse dynamics round-off only."""
    plant = bare_model.plant
    ctx = plant.CreateDefaultContext()
    forces = MultibodyForces(plant)
    derivs = plant.AllocateTimeDerivatives()
    for _ in range(N_CONFIGS):
        q, v = _regular_state(bare_model, rng)
        ev = bare_model.evaluate(q, v)
        Jp = damped_pinv(ev.J)
        np.testing.assert_allclose(ev.J @ Jp, np.eye(12), atol=1e-9)  # undamped here
        xdd_target = rng.normal(size=12)
        qdd_target = Jp @ (xdd_target - ev.Jdot_v)
        plant.SetPositionsAndVelocities(ctx, np.concatenate([q, v]))
        plant.CalcForceElementsContribution(ctx, forces)
        tau = plant.CalcInverseDynamics(ctx, qdd_target, forces)
        plant.get_actuation_input_port().FixValue(ctx, tau)
        plant.CalcTimeDerivatives(ctx, derivs)
        qdd = derivs.get_vector().CopyToVector()[14:]
        xdd = ev.J @ qdd + ev.Jdot_v
        np.testing.assert_allclose(xdd, xdd_target, atol=1e-8 * max(1, abs(xdd_target).max()))
        M_X, Cx_xdot, G_X = task_space_dynamics(ev, Jp)
        F = Jp.T @ tau
        assert_close(M_X @ xdd + Cx_xdot + G_X, F, 1e-8)
