"""Seeded uncertainty (``scenario.stochastic``, ``station.noise``, ``station.initial``):
distributions in the scenario, sensor noise and bias, control delay, initial offsets, a drawn
disturbance."""

from __future__ import annotations

import re

import numpy as np
import pytest
from pydrake.common import schema as S

from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.scenario.schema import ScenarioError
from dualarm_drake.scenario.stochastic import draw_scenarios, is_distribution, resolve
from dualarm_drake.station.initial import offset_start
from tests.conftest import leaf_systems, run_simulation

CIRCLE = "diagrams/circle_transport.yaml"
STATION = "diagrams/station.yaml"
UNCERTAIN = """{model_error: {payload_scale: !Uniform {min: 0.7, max: 1.3},
                link_mass_scale: !Gaussian {mean: 1.0, stddev: 0.05}},
  disturbance: {amplitude: !UniformDiscrete {values: [5, 10]}},
  sensor_noise: {bias: !GaussianVector {mean: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
                                       stddev: [0.5]}},
  initial_offset: {q_a: !UniformVector {min: [-0.01, -0.01, -0.01, -0.01, -0.01, -0.01, -0.01],
                                        max: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]}}}"""


def _load(text: str, file: str = CIRCLE, name: str = "msmic_tanh"):
    return load_scenario(file, name, text)


def test_drake_distributions_load_and_resolve_to_numbers():
    s = _load(UNCERTAIN)
    assert isinstance(s.model_error.payload_scale, S.Uniform)
    assert isinstance(s.model_error.link_mass_scale, S.Gaussian)
    assert isinstance(s.sensor_noise.bias, S.GaussianVectorX)
    drawn: dict = {}
    r = resolve(s, drawn)
    assert set(drawn) == {"model_error.payload_scale", "model_error.link_mass_scale",
                          "disturbance.amplitude", "sensor_noise.bias", "initial_offset.q_a"}
    assert 0.7 <= r.model_error.payload_scale <= 1.3
    assert r.disturbance.amplitude in (5.0, 10.0)
    assert len(r.sensor_noise.bias) == 12 and len(r.initial_offset.q_a) == 7
    assert max(abs(x) for x in r.initial_offset.q_a) <= 0.01
    # A resolved scenario holds numbers only, written out and read back unchanged.
    text = dump_scenario(r)
    assert not re.search(r"!(Uniform|Gaussian|Deterministic)", text)  # cameras keep !Rpy
    again = load_scenario(None, None, text)
    assert dump_scenario(again) == text
    assert resolve(again) is again  # nothing left to draw


def test_plain_numbers_still_load():
    s = _load("{model_error: {payload_scale: 1.2}}")
    assert s.model_error.payload_scale == 1.2 and not is_distribution(s.model_error.payload_scale)


def test_same_seed_same_draws_other_seed_other_draws():
    base = _load(UNCERTAIN)
    a = draw_scenarios(base, 4, seed=7)
    b = draw_scenarios(base, 4, seed=7)
    assert [x[0] for x in a] == [7, 8, 9, 10]
    assert [dump_scenario(x[1]) for x in a] == [dump_scenario(x[1]) for x in b]
    assert [x[2] for x in a] == [x[2] for x in b]
    c = draw_scenarios(base, 4, seed=8)
    assert dump_scenario(c[0][1]) == dump_scenario(a[1][1])  # sample i uses seed + i
    payloads = [x[1].model_error.payload_scale for x in a]
    assert len(set(payloads)) == 4  # independent draws, not one value repeated


def test_uniform_draws_cover_their_interval():
    base = _load("{model_error: {payload_scale: !Uniform {min: 0.7, max: 1.3}}}",
                 STATION, "hold")
    x = np.array([resolve(s).model_error.payload_scale
                  for _, s, _ in draw_scenarios(base, 400, 0)])
    assert x.min() >= 0.7 and x.max() <= 1.3
    # Mean and spread of U(0.7, 1.3): 1.0 and 0.6 / sqrt(12) = 0.173 (4 standard errors).
    assert abs(x.mean() - 1.0) < 4 * 0.173 / np.sqrt(400)
    assert abs(x.std() - 0.173) < 0.02


def test_bad_distributions_name_the_field():
    with pytest.raises(ScenarioError, match=r"model_error.payload_scale.*min <= max"):
        _load("{model_error: {payload_scale: !Uniform {min: 1.3, max: 0.7}}}")
    with pytest.raises(ScenarioError, match=r"model_error.payload_scale.*unknown distribution"):
        _load("{model_error: {payload_scale: !Beta {a: 1}}}")
    with pytest.raises(ScenarioError, match=r"sensor_noise.stddev\[1\].*>= 0"):
        _load("{sensor_noise: {stddev: [0, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}}")
    with pytest.raises(ScenarioError, match="control_delay_ticks"):
        _load("{control_delay_ticks: -1}")
    # The draw itself is validated: a link mass scale drawn <= 0 is refused.
    with pytest.raises(ScenarioError, match="model_error.link_mass_scale"):
        _load("{model_error: {link_mass_scale: !Uniform {min: -2, max: -1}}}")


def _same_logs(a, b) -> bool:
    return set(a.arrays) == set(b.arrays) and all(
        np.array_equal(a.arrays[k], b.arrays[k]) for k in a.arrays)


def test_zero_noise_zero_delay_zero_offset_is_the_plain_run():
    plain = _load("{duration: 0.1}")
    zero = _load("{duration: 0.1, random_seed: 12345, control_delay_ticks: 0, "
                 "sensor_noise: {stddev: [0,0,0,0,0,0,0,0,0,0,0,0], "
                 "bias: !GaussianVector {mean: [0,0,0,0,0,0,0,0,0,0,0,0], stddev: [0]}}, "
                 "initial_offset: {q_a: [0, 0, 0, 0, 0, 0, 0]}}")
    from dualarm_drake.simulation.diagram import make_diagram

    names = {s.get_name() for s in leaf_systems(make_diagram(zero).diagram)}
    assert names == {s.get_name() for s in leaf_systems(make_diagram(plain).diagram)}
    assert _same_logs(run_simulation(plain), run_simulation(zero))


def _hold(text: str):
    # Gravity compensation ignores the sensors: the motion is the same with or without noise,
    # so the reading's difference is the sensor error alone.
    return run_simulation(_load("{duration: 0.4, " + text + "}", STATION, "hold"))


def test_sensor_bias_enters_in_the_sensor_frame_force_then_moment():
    clean = _hold("")
    force = _hold("sensor_noise: {bias: [0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}")  # A: 3 N, y
    moment = _hold("sensor_noise: {bias: [0, 0, 0, 0, 0, 0.2, 0, 0, 0, 0, 0, 0]}")  # 0.2 N m
    assert np.array_equal(clean["q"], force["q"])
    # F_A is referred to the object's COM, in the world: a force bias f_b appears as R f_b
    # (norm kept) plus the moment r x R f_b; a moment bias only as R n_b.
    df = force["F_A"] - clean["F_A"]
    np.testing.assert_allclose(np.linalg.norm(df[:, :3], axis=1), 3.0, rtol=1e-9)
    assert np.all(np.linalg.norm(df[:, 3:], axis=1) <= 3.0 * 0.15)  # |r| < half the cube + tool
    dm = moment["F_A"] - clean["F_A"]
    np.testing.assert_allclose(dm[:, :3], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(dm[:, 3:], axis=1), 0.2, rtol=1e-9)
    np.testing.assert_allclose(force["F_B"], clean["F_B"], atol=1e-9)  # arm B's untouched


def test_white_noise_level_seed_and_independence_from_other_diagrams():
    sigma = 0.5
    text = f"random_seed: 3, sensor_noise: {{stddev: {[sigma] * 3 + [0.0] * 9}}}"
    clean = _hold("")
    noisy = _hold(text)
    d = noisy["F_A"][:, :3] - clean["F_A"][:, :3]
    # Rotation-invariant: the three world components' variances sum to 3 sigma^2.
    total = d.var(axis=0).sum()
    assert abs(total / (3 * sigma**2) - 1) < 0.2
    assert abs(d.mean(axis=0)).max() < 4 * sigma / np.sqrt(len(d))
    # Fresh every tick: successive samples are uncorrelated.
    lag1 = np.mean([np.corrcoef(d[:-1, i], d[1:, i])[0, 1] for i in range(3)])
    assert abs(lag1) < 0.15
    _hold("random_seed: 99, sensor_noise: {stddev: [1,1,1,1,1,1,1,1,1,1,1,1]}")  # another one
    again = _hold(text)
    assert _same_logs(noisy, again)  # Drake's per-instance seed counter does not leak in
    other = _hold(text.replace("random_seed: 3", "random_seed: 4"))
    assert not np.array_equal(other["F_A"], noisy["F_A"])


@pytest.mark.parametrize("ticks,period", [(1, 0.001), (2, 0.001), (1, 0.002)])
def test_control_delay_is_whole_ticks(ticks, period):
    logs = run_simulation(_load(f"{{duration: 0.1, control_period: {period}, "
                          f"control_delay_ticks: {ticks}}}"))
    tau, applied = logs["tau"], logs["tau_applied"]
    # Without a delay the plant applies the torque logged one sample before (the log's
    # sampling convention, tests/test_timing.py); the delay adds exactly `ticks` samples.
    lag = ticks + 1
    np.testing.assert_array_equal(applied[lag:], tau[:-lag])
    assert not np.array_equal(applied[lag - 1:], tau[:-(lag - 1)])


def test_initial_offset_keeps_the_grasp_and_the_error_decays():
    text = "{duration: 0.6, initial_offset: {q_a: [0.01, -0.01, 0.01, 0.01, 0, 0, 0]}}"
    s = _load(text)
    qa, qb, X_WO = offset_start(s)
    logs = run_simulation(s)
    assert logs.complete, logs.stop_reason
    np.testing.assert_allclose(logs["q"][0, :7], qa, atol=1e-3)  # first sample: 1 ms later
    np.testing.assert_allclose(logs["p_obj"][0], X_WO[:3, 3], atol=1e-3)
    e = np.linalg.norm(logs["p_obj"] - logs["p_obj_d"], axis=1)
    assert e[0] > 3e-3 and e[-1] < 0.3 * e[0]
    # The welds were satisfied at t = 0: the squeeze stays within a few times its 15 N over
    # the first 50 ms, not a weld correction of hundreds of newtons.
    assert np.abs(logs["F_eI"][:50]).max() < 60.0


def test_disturbance_amplitude_and_direction_are_drawn():
    s = _load("{duration: 0.8, random_seed: 5, disturbance: {enabled: true, "
              "amplitude: !Uniform {min: 5, max: 15}, omega: 6.283185307179586, "
              "direction: !UniformVector {min: [-1, -1, -1], max: [1, 1, 1]}}}")
    drawn: dict = {}
    r = resolve(s, drawn)
    logs = run_simulation(s)
    f = logs["f_d"]
    direction = np.asarray(drawn["disturbance.direction"])
    # f_d = A sin(omega t) d / |d|: one full period in the log reaches A along d.
    assert np.linalg.norm(f, axis=1).max() == pytest.approx(r.disturbance.amplitude, rel=1e-3)
    k = np.argmax(np.linalg.norm(f, axis=1))
    np.testing.assert_allclose(f[k] / np.linalg.norm(f[k]), direction / np.linalg.norm(direction),
                               atol=1e-9)
