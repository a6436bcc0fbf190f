"""Combinative kinematics (eq. 1-7, 17-18): J, Jdot qdot, damped pseudo-inverse, rotations.

Derivatives are checked against central finite differences. The step sizes are chosen so that
the truncation error (~h^2 times a third derivative of order one for this arm) and the
round-off error (~1e-16 / h) both sit at least two decades below the asserted tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_drake.model.dynamics import DualArmModel
from dualarm_drake.robot import iiwa as P
from dualarm_drake.robot.arms import arm_bases
from dualarm_drake.robot.kinematics import (
    DEFAULT_LAMBDA_MAX,
    DEFAULT_SIGMA0,
    damped_pinv,
    damped_pinv_blocks,
    rotation_exp,
    rotation_log,
    rotation_log_batch,
    skew,
)
from dualarm_drake.scenario.schema import StationConfig

N_CONFIGS = 6
S_MIN_AWAY = 0.1
"""Smallest singular value of each arm's 6x7 block that counts as 'away from singular'."""


@pytest.fixture(scope="module")
def model() -> DualArmModel:
    """The controller's model with the default station (half the cube on each arm)."""
    return DualArmModel(StationConfig())


def arm_s_min(J: np.ndarray) -> list[float]:
    """Smallest singular value of each arm's 6x7 diagonal block of the 12x14 J."""
    return [
        float(np.linalg.svd(J[6 * k : 6 * k + 6, 7 * k : 7 * k + 7], compute_uv=False)[-1])
        for k in range(2)
    ]


def random_regular_configs(
    model: DualArmModel, rng: np.random.Generator, n: int = N_CONFIGS
) -> list[np.ndarray]:
    """``n`` random 14-vectors inside 80 % of the joint limits, both arms non-singular."""
    limits = np.tile(0.8 * P.POSITION_LIMITS, 2)
    out: list[np.ndarray] = []
    while len(out) < n:
        q = rng.uniform(-limits, limits)
        if min(arm_s_min(model.evaluate(q, np.zeros(14)).J)) > S_MIN_AWAY:
            out.append(q)
    return out


def poses(model: DualArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool origins (2,3) and rotations (2,3,3) at q."""
    ev = model.evaluate(q, np.zeros(14))
    return ev.p.copy(), ev.R.copy()


def test_poses_are_the_dh_product(model: DualArmModel, rng: np.random.Generator) -> None:
    """The model's q ordering is [arm A joints 1-7, arm B joints 1-7] (paper Table 2)."""
    bases = arm_bases(StationConfig())
    for q in random_regular_configs(model, rng, 3):
        p, R = poses(model, q)
        for k, arm in enumerate(("iiwa_a", "iiwa_b")):
            X = P.dh_forward_kinematics(q[7 * k : 7 * k + 7], bases[arm])
            np.testing.assert_allclose(p[k], X[:3, 3], atol=1e-12)
            np.testing.assert_allclose(R[k], X[:3, :3], atol=1e-12)


def test_jacobian_matches_finite_differences(
    model: DualArmModel, rng: np.random.Generator
) -> None:
    """Rows [v_A; w_A; v_B; w_B] vs d p/dq and log(R(q+h e_i) R(q-h e_i)^T) / 2h."""
    h = 1e-6  # truncation ~1e-12, round-off ~1e-10: far below the 1e-6 tolerance
    for q in random_regular_configs(model, rng):
        J = model.evaluate(q, np.zeros(14)).J
        J_fd = np.zeros((12, 14))
        for i in range(14):
            dq = np.zeros(14)
            dq[i] = h
            p_plus, R_plus = poses(model, q + dq)
            p_minus, R_minus = poses(model, q - dq)
            for k in range(2):
                J_fd[6 * k : 6 * k + 3, i] = (p_plus[k] - p_minus[k]) / (2 * h)
                J_fd[6 * k + 3 : 6 * k + 6, i] = rotation_log(R_plus[k] @ R_minus[k].T) / (2 * h)
        np.testing.assert_allclose(J, J_fd, atol=1e-6)
        # Block diagonal: arm A's joints do not move tool B and vice versa.
        assert np.all(J[:6, 7:] == 0.0) and np.all(J[6:, :7] == 0.0)


def test_jdot_v_matches_time_derivative(model: DualArmModel, rng: np.random.Generator) -> None:
    """Jdot(q) qdot = d/dt [J(q0 + t qdot) qdot] at t = 0, by a central difference in t.

    With h = 1e-4 s and |qdot| ~ 1 rad/s the truncation error is ~h^2/6 |d^3/dt^3 (J qdot)|
    ~ 1e-9 and the round-off ~1e-16 / h ~ 1e-12, so 1e-6 (relative to max(1, |Jdot qdot|))
    leaves three decades of margin while a missing term (e.g. w x v) would be order one.
    """
    h = 1e-4
    for q in random_regular_configs(model, rng):
        qd = rng.uniform(-1.0, 1.0, 14)
        ev = model.evaluate(q, qd)
        plus = model.evaluate(q + h * qd, qd).J @ qd
        minus = model.evaluate(q - h * qd, qd).J @ qd
        fd = (plus - minus) / (2 * h)
        scale = max(1.0, float(np.abs(ev.Jdot_v).max()))
        np.testing.assert_allclose(ev.Jdot_v, fd, atol=1e-6 * scale)
        np.testing.assert_allclose(ev.x_dot(), ev.J @ qd)


# --- damped pseudo-inverse -------------------------------------------------------------------


def test_damped_pinv_is_a_right_inverse_when_regular(
    model: DualArmModel, rng: np.random.Generator
) -> None:
    """With s_min >= sigma0 there is no damping: J J^+ = I, for 12x14 and each 6x7 block."""
    for q in random_regular_configs(model, rng):
        J = model.evaluate(q, np.zeros(14)).J
        Jp = damped_pinv(J)
        assert Jp.shape == (14, 12)
        np.testing.assert_allclose(J @ Jp, np.eye(12), atol=1e-6)
        np.testing.assert_allclose(Jp, np.linalg.pinv(J), atol=1e-9)
        for k in range(2):
            Jk = J[6 * k : 6 * k + 6, 7 * k : 7 * k + 7]
            np.testing.assert_allclose(Jk @ damped_pinv(Jk), np.eye(6), atol=1e-6)
    with pytest.raises(ValueError):
        damped_pinv(np.zeros((7, 6)))


def test_damped_pinv_bounded_at_singularity(model: DualArmModel) -> None:
    """q = 0 (both arms straight up) is singular: joints 1, 3, 5, 7 lie on one line (one twist)
    and joints 2, 4, 6 are parallel axes through that line (two more), so rank J_k = 3.

    Damped least squares maps a singular value s to s / (s^2 + lambda^2) <= 1 / (2 lambda),
    and at s_min = 0 lambda = lambda_max, so ||J^+||_2 <= 1 / (2 lambda_max) = 10 here;
    J J^+ has singular values s^2 / (s^2 + lambda^2) < 1.
    """
    J = model.evaluate(np.zeros(14), np.zeros(14)).J
    assert max(arm_s_min(J)) < 1e-12
    assert np.linalg.matrix_rank(J[:6, :7], tol=1e-9) == 3
    Jp = damped_pinv(J)
    assert np.all(np.isfinite(Jp))
    assert np.linalg.norm(Jp, 2) <= 1.0 / (2.0 * DEFAULT_LAMBDA_MAX) * (1 + 1e-9)
    assert np.linalg.norm(J @ Jp, 2) <= 1.0 + 1e-12


def _pinv_gain_bound(sigma0: float, lambda_max: float) -> float:
    """sup over J of ||J^+||_2 for the damping law lambda^2 = lambda_max^2 (1 - s_min^2/sigma0^2).

    Every singular value s_i >= s_min is mapped to s_i / (s_i^2 + lambda^2). Undamped
    (s_min >= sigma0) that is at most 1 / sigma0; damped, the sup over s_i >= s_min is
    1 / (2 lambda) when lambda >= s_min, else s_min / (s_min^2 + lambda^2).
    """
    s = np.linspace(0.0, sigma0, 20001)
    lam = lambda_max * np.sqrt(1.0 - (s / sigma0) ** 2)
    with np.errstate(divide="ignore"):
        damped = np.where(lam >= s, 1.0 / (2.0 * lam), s / (s**2 + lam**2))
    return float(max(1.0 / sigma0, damped.max()))


def _synthetic_jacobian(s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A 6x7 matrix U diag(s) V^T with random orthogonal U, V and the given singular values."""
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    return U @ np.diag(s) @ V[:, :6].T


def test_damped_pinv_continuous_across_sigma0(rng: np.random.Generator) -> None:
    """lambda goes to zero at s_min = sigma0: no jump there; the gain stays bounded below it."""
    sigma0, lam = DEFAULT_SIGMA0, DEFAULT_LAMBDA_MAX
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(7, 7)))

    def J_of(s_min: float) -> np.ndarray:
        return U @ np.diag([1.2, 0.9, 0.6, 0.4, 0.2, s_min]) @ V[:, :6].T

    below, above = damped_pinv(J_of(sigma0 * (1 - 1e-9))), damped_pinv(J_of(sigma0 * (1 + 1e-9)))
    # Gain 1/sigma0 = 20 changes by ~1e-9 * 20 across the switch: no jump.
    assert np.linalg.norm(below - above, 2) < 1e-6
    bound = _pinv_gain_bound(sigma0, lam)
    for s_min in np.linspace(0.0, 2 * sigma0, 81):
        Jp = damped_pinv(J_of(s_min))
        gain = np.linalg.norm(Jp, 2)
        assert np.isfinite(gain) and gain <= bound * (1 + 1e-9), (s_min, gain, bound)
    # The same with a second random matrix and a smaller-than-default lambda_max.
    J = _synthetic_jacobian(np.array([1.0, 0.7, 0.5, 0.3, 0.1, 1e-3]), rng)
    assert np.linalg.norm(damped_pinv(J, sigma0, 0.02), 2) <= _pinv_gain_bound(sigma0, 0.02)


def test_damped_pinv_continuous_along_a_joint_path(model: DualArmModel) -> None:
    """Along q(t) = (1 - t) q_start (towards the singular q = 0) s_min crosses sigma0; at the
    crossing (found by bisection) J^+ changes by no more than a first-order bound.

    First-order perturbation of J^T (J J^T + lambda^2 I)^-1 with lambda(s_min): the J term is
    at most sqrt(2) ||J^+||^2 <= sqrt(2) / sigma0^2, the lambda(s_min) term at most
    2 / lambda_max^2 (with sigma0 = lambda_max); 5 / sigma0^2 covers both.
    """
    cfg = StationConfig()
    q_start = np.r_[cfg.q_start_a, cfg.q_start_b]

    def s_min_at(t: float) -> float:
        return arm_s_min(model.evaluate((1 - t) * q_start, np.zeros(14)).J)[0]

    lo, hi = 0.0, 1.0
    assert s_min_at(lo) > DEFAULT_SIGMA0 > s_min_at(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if s_min_at(mid) > DEFAULT_SIGMA0 else (lo, mid)
    dt = 1e-7
    J_a = model.evaluate((1 - lo + dt) * q_start, np.zeros(14)).J
    J_b = model.evaluate((1 - hi - dt) * q_start, np.zeros(14)).J
    assert arm_s_min(J_a)[0] > DEFAULT_SIGMA0 > arm_s_min(J_b)[0]
    jump = np.linalg.norm(damped_pinv(J_a) - damped_pinv(J_b), 2)
    assert jump <= 5.0 / DEFAULT_SIGMA0**2 * np.linalg.norm(J_a - J_b, 2)


# --- rotations and pose error ----------------------------------------------------------------

ANGLES = (0.0, 1e-12, 1e-8, 1e-6, 1e-3, 0.5, 2.0, np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9)


def test_rotation_exp_is_a_rotation_and_log_inverts_it(rng: np.random.Generator) -> None:
    """log(exp(w)) = w for |w| < pi (1e-9: round-off is ~1e-13 even within 1e-9 of pi)."""
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        for angle in ANGLES:
            w = angle * axis
            R = rotation_exp(w)
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
            assert abs(np.linalg.det(R) - 1.0) < 1e-14
            np.testing.assert_allclose(rotation_log(R), w, atol=1e-9)
            np.testing.assert_allclose(rotation_exp(rotation_log(R)), R, atol=1e-12)


def test_rotation_log_at_pi(rng: np.random.Generator) -> None:
    """At exactly pi the axis sign is free: exp(log(R)) = R and |log R| = pi."""
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = 2.0 * np.outer(axis, axis) - np.eye(3)  # rotation by pi about axis
        w = rotation_log(R)
        assert abs(np.linalg.norm(w) - np.pi) < 1e-12
        assert abs(abs(w @ axis) - np.pi) < 1e-9
        np.testing.assert_allclose(rotation_exp(w), R, atol=1e-12)


def test_skew_is_the_cross_product(rng: np.random.Generator) -> None:
    a, b = rng.normal(size=(2, 3))
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-15)


def test_rotation_log_batch_inverts_exp_up_to_pi(rng: np.random.Generator) -> None:
    """The batched log (orientation errors in the impedance and in the logs) inverts exp for
    every angle up to pi - 1e-9, including the near-pi branch, and at exactly pi returns a
    rotation vector of length pi that exp maps back to R."""
    axes = rng.normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for angle in ANGLES:
        w = angle * axes
        R = np.array([rotation_exp(x) for x in w])
        np.testing.assert_allclose(rotation_log_batch(R), w, atol=1e-9)
    R_pi = np.array([2.0 * np.outer(a, a) - np.eye(3) for a in axes])
    w = rotation_log_batch(R_pi)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), np.pi, atol=1e-12)
    for k in range(len(axes)):
        np.testing.assert_allclose(rotation_exp(w[k]), R_pi[k], atol=1e-12)


def test_damped_pinv_blocks_regular_and_singular(model: DualArmModel,
                                                 rng: np.random.Generator) -> None:
    """The batched damped pseudo-inverse the impedance runs: the Moore-Penrose inverse when
    both arms are regular, bounded by 1 / (2 lambda_max) at the singular q = 0."""
    for q in random_regular_configs(model, rng, 3):
        blocks = model.evaluate(q, np.zeros(14)).blocks
        out = damped_pinv_blocks(blocks)
        for k in range(2):
            np.testing.assert_allclose(out[k], np.linalg.pinv(blocks[k]), atol=1e-9)
    out = damped_pinv_blocks(model.evaluate(np.zeros(14), np.zeros(14)).blocks)
    for k in range(2):
        assert np.linalg.norm(out[k], 2) <= 1.0 / (2.0 * DEFAULT_LAMBDA_MAX) * (1 + 1e-9)


def test_object_orientation_error_from_quaternions():
    """logs.orientation_error: a quaternion turned by 0.3 rad about z reads -0.3 z."""
    from dualarm_drake.analysis.logs import orientation_error

    a = 0.3
    quat = np.array([[1.0, 0, 0, 0], [np.cos(a / 2), 0, 0, np.sin(a / 2)]])
    err = orientation_error(quat, np.eye(3))
    np.testing.assert_allclose(err, [[0, 0, 0], [0, 0, -a]], atol=1e-12)
