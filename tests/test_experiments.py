"""The paper's experiments: circle transport (Figs. 8-16) and the disturbance test (17-19).

The MSMIC(tanh) runs are in the default suite (about 20 s and 3 s); the comparisons that need
the other controllers' full runs are marked ``experiment`` (``make test-experiments``).
"""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_drake import iiwa_params as P
from dualarm_drake import stability
from dualarm_drake.run import compute_metrics, stability_analysis
from dualarm_drake.scenario import load_scenario
from dualarm_drake.simulate import simulate
from tests.conftest import ROOT

CIRCLE = ROOT / "diagrams" / "circle_transport.yaml"
DISTURBANCE = ROOT / "diagrams" / "disturbance.yaml"
_cache: dict = {}


def run(path, name):
    """Simulate a named scenario once per test session."""
    key = (str(path), name)
    if key not in _cache:
        scenario = load_scenario(path, name)
        logs = simulate(scenario)
        _cache[key] = (scenario, logs, compute_metrics(scenario, logs))
    return _cache[key]


def test_msmic_circle_tracks_path_and_internal_force():
    _, logs, m = run(CIRCLE, "msmic_tanh")
    assert logs.t[-1] == pytest.approx(10.0)
    assert m["pos_err_rms_m"] <= 2e-3
    assert m["pos_err_max_m"] <= 5e-3
    # The paper: the internal force tracks its 15 N target from about t = 1.74 s on.
    assert m["fI_settling_time_s"] is not None and m["fI_settling_time_s"] <= 1.74
    F = logs["F_eI"][:, 1]
    after = logs.t >= m["fI_settling_time_s"]
    assert np.all(np.abs(F[after] - 15.0) <= 0.05 * 15.0)
    # The squeeze is along y: the internal force's x and z parts (inertial loads the two arms
    # do not share exactly) stay under 10 % of it (measured 1.3 N at most).
    assert np.abs(logs["F_eI"][:, [0, 2]]).max() < 0.1 * 15.0
    # No joint at its position limit, no torque sitting at its effort limit after 0.2 s.
    margin = np.tile(P.POSITION_LIMITS, 2) - np.abs(logs["q"])
    assert margin.min() > 0.05
    limits = np.tile(P.EFFORT_LIMITS_ARRAY, 2)
    late = logs.t > 0.2
    assert np.all(np.abs(logs["tau"][late]) < 0.999 * limits)


def test_msmic_circle_torques_are_smooth():
    _, _, m = run(CIRCLE, "msmic_tanh")
    # "no periodic chattering": the largest tick-to-tick torque step after 0.2 s is tiny
    # next to the torques themselves (tens of N m), and almost no power lies above 10 Hz.
    assert m["dtau_max_Nm_max"] < 0.5
    assert m["tau_hf_frac_max"] < 1e-3


def test_msmic_disturbance_tracking_and_lyapunov_bound():
    scenario, logs, m = run(DISTURBANCE, "msmic_tanh")
    assert "f_d" in logs and logs["f_d"].shape == (len(logs.t), 3)
    np.testing.assert_allclose(logs["f_d"][:, 2], 10 * np.sin(logs.t), atol=1e-9)
    assert m["q_err_rms_after_rad"] < 0.01
    assert m["v_err_rms_after_rad_s"] < 0.05
    summary, series = stability_analysis(scenario, logs)
    # Eq. 37 holds wherever the eq. 36 assumption does, checked on a real share of the run.
    assert summary["lyapunov_bound_checked_fraction"] > 0.1
    assert summary["lyapunov_bound_violations_where_assumption_holds"] == 0
    assert summary["lyapunov_assumption_holds_fraction"] < 1.0  # ...and it does fail somewhere
    assert len(series["V"]) == len(logs.t) - 1


@pytest.mark.parametrize("epsilon", [0.01, 0.5, 10.0, 250.0])
def test_theorem1_constant(epsilon):
    assert round(stability.theorem1_constant(epsilon), 4) == 0.2785


def test_lyapunov_bound_formula():
    t = np.linspace(0, 5, 11)
    b = stability.lyapunov_bound(t, 3.0, 2.0, 10.0)
    assert b[0] == pytest.approx(3.0)
    assert b[-1] == pytest.approx(0.2785 * 10 / 4, rel=1e-7)


@pytest.mark.experiment
def test_ifc_cannot_track_internal_force():
    _, logs, m = run(CIRCLE, "ifc")
    assert m["fI_settling_time_s"] is None
    assert np.abs(logs["F_eI"][:, 1]).max() < 0.2 * 15.0


@pytest.mark.experiment
def test_smic_chatters_where_msmic_does_not():
    _, _, smic = run(CIRCLE, "smic_sgn")
    _, _, msmic = run(CIRCLE, "msmic_tanh")
    assert smic["dtau_max_Nm_max"] > 100 * msmic["dtau_max_Nm_max"]
    assert smic["tau_hf_frac_max"] > 100 * msmic["tau_hf_frac_max"]
    assert smic["pos_err_rms_m"] > msmic["pos_err_rms_m"]


@pytest.mark.experiment
def test_smic_tracks_joint2_worse_under_disturbance():
    _, _, smic = run(DISTURBANCE, "smic_sgn")
    _, _, msmic = run(DISTURBANCE, "msmic_tanh")
    assert smic["q_err_rms_after_rad"] > 5 * msmic["q_err_rms_after_rad"]
    assert smic["dtau_max_Nm"] > 10 * msmic["dtau_max_Nm"]
