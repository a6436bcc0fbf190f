"""The compiled fast path (``model.model_kernel``, ``control.kernels``) against its references.

- ``FastDualArmModel`` against Drake's MultibodyPlant evaluation of the same controller model
  (``DualArmModel``): M, C qdot + G, C qdot, G, tool poses, J, Jdot qdot at 50 random states,
  both arms, with and without ``model_error``.
- The closed loop: a 1 s MSMIC circle with ``model_backend: fast`` and ``drake`` gives the same
  logs to 1e-8; SMIC(sgn), whose sign can switch differently on a 1e-15 difference, the same
  metrics.
- The sensing and pseudo-inverse kernels against the numpy functions of ``model.grasp`` and
  ``robot.kinematics`` (separate implementations, used by the offline tools).
"""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_drake.analysis.metrics import circle_metrics
from dualarm_drake.control import kernels as K
from dualarm_drake.model import grasp
from dualarm_drake.model.dynamics import DualArmModel, FastDualArmModel
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.robot import iiwa as P
from dualarm_drake.robot.kinematics import damped_pinv, rotation_exp, rotation_log
from dualarm_drake.scenario.schema import ModelErrorConfig, StationConfig
from tests.conftest import ROOT, run_simulation

N_STATES = 50
REL = 1e-9
CIRCLE = ROOT / "diagrams" / "circle_transport.yaml"

MODELS = {
    "no object": (StationConfig(with_object=False), ModelErrorConfig()),
    "half cube each": (StationConfig(), ModelErrorConfig()),
    "payload x1.5, links x0.8": (StationConfig(),
                                 ModelErrorConfig(payload_scale=1.5, link_mass_scale=0.8)),
    "no payload, links x1.2": (StationConfig(),
                               ModelErrorConfig(payload_scale=0.0, link_mass_scale=1.2)),
}


def _close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    """Elementwise within REL of the larger of 1 and the expected array's largest entry."""
    scale = max(1.0, float(np.abs(expected).max()))
    np.testing.assert_allclose(actual, expected, rtol=0, atol=REL * scale, err_msg=what)


@pytest.mark.parametrize("name", list(MODELS))
def test_fast_model_equals_drake_model(name: str) -> None:
    station, errors = MODELS[name]
    ref = DualArmModel(station, errors)
    fast = FastDualArmModel(ref)
    rng = np.random.default_rng(11)
    limits = np.tile(0.95 * P.POSITION_LIMITS, 2)
    for n in range(N_STATES):
        q = rng.uniform(-limits, limits)
        v = rng.uniform(-2.0, 2.0, 14)
        a, b = ref.evaluate(q, v), fast.evaluate(q, v)
        for field in ("M", "h", "Cv", "G", "p", "R", "J", "Jdot_v", "blocks"):
            _close(getattr(b, field), getattr(a, field), f"{name}, state {n}: {field}")
    # The model errors reach the fast path: a heavier payload changes G where it should.
    if errors.payload_scale != 1.0 and station.with_object:
        nominal = FastDualArmModel(DualArmModel(station))
        q0 = np.r_[station.q_start_a, station.q_start_b]
        assert not np.allclose(fast.evaluate(q0, 0 * q0).G, nominal.evaluate(q0, 0 * q0).G)


def _circle(controller: str, backend: str, duration: float):
    scenario = load_scenario(CIRCLE, controller,
                             f"{{duration: {duration}, model_backend: {backend}}}")
    logs = run_simulation(scenario, validate=False)
    assert logs.complete, logs.stop_reason
    return scenario, logs


def test_msmic_circle_same_logs_with_either_model_backend() -> None:
    _, fast = _circle("msmic_tanh", "fast", 1.0)
    _, drake = _circle("msmic_tanh", "drake", 1.0)
    assert fast.arrays.keys() == drake.arrays.keys()
    assert len(fast.t) == 1001
    for key, ref in drake.arrays.items():
        scale = max(1.0, float(np.abs(ref).max()))
        np.testing.assert_allclose(fast[key], ref, rtol=0, atol=1e-8 * scale, err_msg=key)
    # The run did something: the cube moved along the circle and the squeeze is held.
    assert np.abs(fast["p_obj"][-1] - fast["p_obj"][0]).max() > 1e-3
    assert abs(fast["F_eI"][-1, 1] - 15.0) < 0.75


def test_smic_circle_same_metrics_with_either_model_backend() -> None:
    _, fast = _circle("smic_sgn", "fast", 1.0)
    _, drake = _circle("smic_sgn", "drake", 1.0)
    mf, md = circle_metrics(fast.arrays), circle_metrics(drake.arrays)
    # SMIC's chatter makes the force noisy; the tracking and the chatter level agree.
    for key in ("pos_err_rms_m", "pos_err_max_m", "dtau_rms_Nm_max", "tau_hf_frac_max"):
        assert mf[key] == pytest.approx(md[key], rel=0.05), (key, mf[key], md[key])


def test_sensing_kernel_matches_grasp_functions() -> None:
    rng = np.random.default_rng(3)
    model = DualArmModel(StationConfig())
    ev = model.evaluate(np.r_[P.Q_START_A, P.Q_START_B] + rng.normal(0, 0.1, 14),
                        np.zeros(14), split=False)
    p_TO = rng.normal(0, 0.1, (2, 3))
    g = np.array([0.0, 0.0, -9.8])
    reaction = rng.normal(0, 20, 12)
    out = np.empty(K.SENSING_SIZE)
    K.sensing_eval(reaction, ev.pack(), np.r_[p_TO.ravel(), 0.01, g], out)
    p_o = (ev.p + np.einsum("kij,kj->ki", ev.R, p_TO)).mean(axis=0)
    _, _, F_e = grasp.sensed_wrenches(reaction.reshape(2, 6), ev.R, ev.p, p_o, 0.01, g)
    np.testing.assert_allclose(out[0:12], F_e, atol=1e-12)
    np.testing.assert_allclose(out[12:24], grasp.INTERNAL_PROJECTOR @ F_e, atol=1e-12)
    np.testing.assert_allclose(out[24:27], p_o, atol=1e-15)
    # F_eI has no net wrench on the object (eq. 16): G_o F_eI = 0.
    np.testing.assert_allclose(grasp.G_O @ out[12:24], 0, atol=1e-12)


@pytest.mark.parametrize("scale", [1.0, 0.3])
def test_pinv_kernel_matches_damped_pinv(scale: float) -> None:
    """Regular (undamped) and near-singular (damped branch) configurations."""
    model = DualArmModel(StationConfig())
    q = scale * np.r_[P.Q_START_A, P.Q_START_B]
    ev = model.evaluate(q, np.zeros(14), split=False)
    expected = damped_pinv(ev.J)
    for k in range(2):
        got = K.damped_pinv_arm(ev.blocks[k].copy(), 0.05, 0.05)
        np.testing.assert_allclose(got, expected[7 * k:7 * k + 7, 6 * k:6 * k + 6], atol=1e-10)


def test_rotation_kernels_match_kinematics() -> None:
    rng = np.random.default_rng(5)
    out = np.empty(3)
    R = np.empty((3, 3))
    for angle in (0.0, 1e-8, 0.3, 2.0, np.pi - 1e-5, np.pi):
        axis = rng.normal(size=3)
        w = angle * axis / np.linalg.norm(axis)
        K._rotation_exp(w, R)
        np.testing.assert_allclose(R, rotation_exp(w), atol=1e-14)
        K._rotation_log(R, out)
        np.testing.assert_allclose(out, rotation_log(R), atol=1e-9)


def test_compiled_kernels_are_cached() -> None:
    """cache=True on every kernel: a new process loads machine code instead of compiling."""
    for name in ("model_eval", "sensing_eval", "impedance_refs", "xi_step",
                 "sliding_mode_law", "guard_quantities", "guard_step", "guard_bounds"):
        assert getattr(K, name)._cache.__class__.__name__ == "FunctionCache", name


def test_min_eigenvalue_kernel_matches_lapack() -> None:
    """The Jacobi routine behind the damped pseudo-inverse against LAPACK (numpy), on
    well-conditioned, ill-conditioned and singular J J^T."""
    rng = np.random.default_rng(7)
    for n in range(100):
        B = rng.normal(size=(6, 7)) * rng.uniform(1e-4, 1.0, (6, 1))
        if n % 10 == 0:
            B[5] = B[4]  # rank 5: smallest eigenvalue 0
        A = B @ B.T
        expected = np.linalg.eigvalsh(A)[0]
        assert abs(K.min_eigenvalue(A) - expected) <= 1e-14 * np.abs(A).max()
