"""Bad scenarios are refused before anything is built, with one line naming file, field, reason.

One test per kind of bad input (the README's "Bad input and guards" lists them); each checks
the message names the right source, field and problem.
"""

from __future__ import annotations

import dataclasses as dc
import pickle
import time

import pytest
from pydrake.multibody.plant import DiscreteContactApproximation

from dualarm_drake.app.cli import main
from dualarm_drake.laws.msmic import Msmic
from dualarm_drake.laws.registry import LAWS
from dualarm_drake.model import feasibility
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.scenario.loading import dump_scenario
from dualarm_drake.scenario.schema import Scenario, ScenarioError
from dualarm_drake.simulation import diagram
from dualarm_drake.simulation.simulate import simulate
from tests.conftest import ROOT

CIRCLE = ROOT / "diagrams/circle_transport.yaml"
TWELVE_ONES = "[1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"

# (case, --scenario_text on the paper's MSMIC circle, the message after "--scenario_text: ")
CASES = [
    ("malformed_yaml", "{duration: [1.0}",
     "malformed YAML at line 1, column 16: expected ',' or ']'"),
    ("not_a_mapping", "[1, 2]", "a scenario must be a mapping of keys, got [1, 2]"),
    ("unknown_key", "{controller: {epsilom: 1}}", "controller.epsilom: unknown key"),
    ("type_number", "{duration: abc}", "duration: must be a number, got 'abc'"),
    ("type_quoted_number", "{controller: {eta: '2'}}",
     "controller.eta: must be a number, got '2'"),
    ("type_bool", "{station: {with_object: maybe}}",
     "station.with_object: must be true or false, got 'maybe'"),
    ("type_int", "{trajectory: {joint: 1.5}}", "trajectory.joint: must be an integer, got 1.5"),
    ("type_list", "{controller: {Lambda: 60}}",
     "controller.Lambda: must be a list of numbers, got 60"),
    ("type_list_entry", "{impedance: {K_m: [400, x, 400, 400, 400, 400, 400, 0, 400, 400, 400, "
     "400]}}", "impedance.K_m[1]: must be a number, got 'x'"),
    ("type_section", "{trajectory: 3}", "trajectory: must be a mapping of keys, got 3"),
    ("dim_12_given_6", "{impedance: {K_eId: [0, 5, 0, 0, 0, 0]}}",
     "impedance.K_eId: must have 12 entries (arm A x y z rx ry rz, then arm B), got 6"),
    ("dim_14_given_12", "{controller: {switching_gain: " + TWELVE_ONES + "}}",
     "controller.switching_gain: must have 14 entries (joints A1..A7, B1..B7), got 12"),
    ("dim_3", "{station: {gravity: [0, -9.8]}}", "station.gravity: must have 3 entries"),
    ("dim_7", "{station: {q_start_b: [-1.61, -0.61, 0.56, -1.85, 2.28, -0.56]}}",
     "station.q_start_b: must have 7 entries"),
    ("epsilon_negative", "{controller: {epsilon: -1}}",
     "controller.epsilon: must be positive (the tanh boundary divides by it), got -1"),
    ("eta_zero", "{controller: {eta: 0}}", "controller.eta: must be positive, got 0"),
    ("mass_zero", "{station: {object_mass: 0}}", "station.object_mass: must be positive, got 0"),
    ("link_mass_zero", "{model_error: {link_mass_scale: 0}}",
     "model_error.link_mass_scale: must be positive"),
    ("time_step_negative", "{station: {plant_config: {time_step: -1e-3}}}",
     "station.plant_config.time_step: must be positive (a discrete plant"),
    ("old_time_step_key", "{station: {time_step: 1e-3}}",
     "station.time_step: renamed: use station.plant_config.time_step (Drake's "
     "MultibodyPlantConfig"),
    ("old_approximation_key", "{station: {discrete_contact_approximation: sap}}",
     "station.discrete_contact_approximation: renamed: use "
     "station.plant_config.discrete_contact_approximation"),
    ("plant_config_unknown_key", "{station: {plant_config: {timestep: 1e-3}}}",
     "station.plant_config.timestep: unknown key (known keys here: "
     "adjacent_bodies_collision_filters,"),
    ("key_of_a_law_without_fields", "{controller: !GravityCompensation {eta: 1}}",
     "controller.eta: unknown key (nothing can be set here)"),
    ("unknown_contact_model", "{station: {plant_config: {contact_model: soft}}}",
     "station.plant_config.contact_model: unknown contact model 'soft' (known: point, "
     "hydroelastic, hydroelastic_with_fallback)"),
    ("duration_zero", "{duration: 0}", "duration: must be positive, got 0"),
    ("duration_nan", "{duration: .nan}", "duration: must be finite, got nan"),
    ("duration_below_two_periods", "{duration: 0.0015}",
     "duration: must be at least 2 control periods (2 x control_period = 0.002 s) so the log "
     "has the 3 samples its metrics and figures need, got 0.0015 s"),
    ("duration_below_two_slow_periods", "{duration: 0.005, control_period: 0.005}",
     "duration: must be at least 2 control periods (2 x control_period = 0.01 s)"),
    ("duplicate_key", "{duration: 1.0, controller: {eta: 2}, duration: 2.0}",
     "duplicate key 'duration' (first at line 1, again at line 1)"),
    ("duplicate_nested_key", "controller:\n  eta: 2\n  epsilon: 5\n  eta: 3\n",
     "duplicate key 'eta' (first at line 2, again at line 4)"),
    ("missing_space_after_colon", "{duration:1.0}",
     "); YAML needs a space after ':' (write 'duration: ...')"),
    ("lambda_zero", "{controller: {Lambda: [60, 60, 60, 0, 60, 60, 60, 60, 60, 60, 60, 60, 60, "
     "60]}}", "controller.Lambda[3]: must be positive (A4;"),
    ("M_m_not_pd", "{impedance: {M_m: [1, 100, 0, 1, 1, 1, 1, 100, 1, 1, 1, 1]}}",
     "impedance.M_m[2]: must be positive (A.z; M_m must be positive definite"),
    ("K_m_not_psd", "{impedance: {K_m: [400, -1, 400, 400, 400, 400, 400, 0, 400, 400, 400, "
     "400]}}", "impedance.K_m[1]: must be >= 0 (A.y; K_m must be positive semi-definite"),
    ("B_m_not_psd", "{impedance: {B_m: [40, 100, 40, 40, 40, 40, 40, -100, 40, 40, 40, 40]}}",
     "impedance.B_m[7]: must be >= 0 (B.y;"),
    ("control_period_not_multiple", "{control_period: 0.0015}",
     "control_period: must be a positive integer multiple of station.plant_config.time_step "
     "= 0.001 s, "
     "got 0.0015 s (1.5 steps)"),
    ("control_period_below_step", "{control_period: 0.0005}",
     "control_period: must be a positive integer multiple of station.plant_config.time_step"),
    ("circle_leaves_workspace", "{trajectory: {radius: 1.5}}",
     "trajectory: the circle leaves arm iiwa_a's workspace at t = "),
    ("q_start_beyond_limit", "{station: {q_start_a: [1.61, -0.61, -0.56, -2.5, -2.28, -0.56, "
     "0.46]}}", "station.q_start_a[3]: joint A4 starts at -2.5 rad, outside its limits ±2.094"),
    ("q_start_inside_guard_margin", "{guards: {joint_limit_margin_rad: 0.3}}",
     "station.q_start_a[3]: joint A4 starts at -1.85 rad, within "
     "guards.joint_limit_margin_rad = 0.3"),
    ("joint_sine_beyond_limit", "{trajectory: {kind: joint_sine, amplitude: 3.0, offset: zero}}",
     "trajectory.amplitude: joint A2 would track 0 ± 3 rad, beyond its limits ±2.094 rad"),
    ("unknown_controller", "{controller: pid}",
     "controller: unknown controller 'pid' (known: msmic_tanh, smic_sgn, ifc, "
     "gravity_compensation, smic_eta, msmic_no_eta, eta_only, msmic_sgn, msmic_sat"),  # + more
    ("unknown_trajectory_kind", "{trajectory: {kind: square}}",
     "trajectory.kind: unknown trajectory kind 'square' (known: circle, hold, joint_sine)"),
    ("weld_needs_sap", "{station: {plant_config: {discrete_contact_approximation: tamsi}}}",
     "station.plant_config.discrete_contact_approximation: the cube's weld constraints need "
     "one of sap, "
     "lagged, got 'tamsi'"),
    ("disturbance_zero_direction", "{disturbance: {enabled: true, direction: [0, 0, 0]}}",
     "disturbance.direction: must be a non-zero vector"),
    ("guard_bound_zero", "{guards: {max_internal_force_N: 0}}",
     "guards.max_internal_force_N: must be positive, got 0"),
]


@pytest.mark.parametrize("text,expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_override_names_field_and_reason(text, expected):
    with pytest.raises(ScenarioError) as info:
        load_scenario(CIRCLE, "msmic_tanh", text)
    message = str(info.value)
    assert message == message.splitlines()[0], "one line"
    assert message.startswith("--scenario_text: "), message
    assert expected in message, message


def test_bad_value_in_a_file_names_the_file_and_scenario(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("bad:\n  controller: msmic_tanh\n  sliding_mode: {epsilon: -1}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, "bad")
    assert str(info.value) == (f"{path}[bad]: controller.epsilon: must be positive "
                               "(the tanh boundary divides by it), got -1")
    # A problem in a field the override did not touch is blamed on the file.
    with pytest.raises(ScenarioError, match=r"x\.yaml\[bad\]: controller\.epsilon"):
        load_scenario(path, "bad", "{duration: 1.0}")


def test_malformed_yaml_file_names_file_and_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("ok:\n  duration: 1.0\n  trajectory: {kind: circle\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, "ok")
    assert str(info.value).startswith(f"{path}: malformed YAML at line 4")


def test_unknown_key_in_file(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("t:\n  impedance: {M_n: [1]}\n")
    with pytest.raises(ScenarioError, match=r"typo\.yaml\[t\]: impedance\.M_n: unknown key"):
        load_scenario(path, "t")


def test_missing_file_and_scenario_name(tmp_path):
    with pytest.raises(ScenarioError, match="nope.yaml: cannot read"):
        load_scenario(tmp_path / "nope.yaml", "x")
    with pytest.raises(ScenarioError, match="no scenario named 'ifx' .has: ifc, msmic_tanh"):
        load_scenario(CIRCLE, "ifx")


def test_paper_scenarios_validate_and_reach_check_is_fast():
    for file, names in (("circle_transport.yaml", ("msmic_tanh", "smic_sgn", "ifc")),
                        ("disturbance.yaml", ("msmic_tanh", "smic_sgn")),
                        ("station.yaml", ("hold",))):
        for name in names:
            load_scenario(ROOT / "diagrams" / file, name)
    scenario = load_scenario(CIRCLE, "msmic_tanh", validate=False)
    assert scenario.duration == 10.0
    start = time.perf_counter()
    feasibility.validate_scenario(scenario, "paper circle")
    assert time.perf_counter() - start < 5.0  # about 0.1 s; generous for a loaded machine
    assert feasibility.circle_reach_failure(scenario) is None
    scenario.trajectory.radius = 1.5
    assert "workspace" in feasibility.circle_reach_failure(scenario)


def test_control_period_multiple_of_step_is_accepted():
    s = load_scenario(CIRCLE, "msmic_tanh", "{control_period: 0.002}")
    assert s.control_period == 0.002
    s = load_scenario(CIRCLE, "msmic_tanh",
                      "{control_period: 3e-3, station: {plant_config: {time_step: 1e-3}}}")
    assert s.control_period == 0.003


def test_plant_config_reaches_the_plant_and_survives_workers_and_dumps():
    """station.plant_config is Drake's MultibodyPlantConfig: it is what the plant is built
    with, it pickles (the runner sends scenarios to worker processes) and it round-trips
    through the resolved scenario.yaml."""
    text = ("{control_period: 4e-3, station: {plant_config: {time_step: 2e-3, "
            "discrete_contact_approximation: lagged}}}")
    s = load_scenario(CIRCLE, "msmic_tanh", text)
    back = pickle.loads(pickle.dumps(s))
    again = load_scenario(scenario_text=dump_scenario(back))
    for t in (back, again):
        assert t.station.plant_config.time_step == 2e-3
        assert t.station.plant_config.discrete_contact_approximation == "lagged"
    plant = diagram.make_diagram(again).station.plant
    assert plant.time_step() == 2e-3
    assert plant.get_discrete_contact_approximation() == DiscreteContactApproximation.kLagged


def test_simulate_refuses_a_bad_scenario_built_in_code():
    s = Scenario(controller=Msmic())
    s.controller.epsilon = -1.0
    with pytest.raises(ScenarioError, match="^scenario: controller.epsilon: must be positive"):
        simulate(s)
    s = Scenario()
    s.duration = "2"  # a string where a number belongs
    with pytest.raises(ScenarioError, match="^scenario: duration: must be a number, got '2'"):
        simulate(s)
    s = Scenario()
    s.impedance.M_m = [1.0] * 6
    with pytest.raises(ScenarioError, match="impedance.M_m: must have 12 entries"):
        feasibility.validate_scenario(s, "code")


def test_every_controller_builds_and_no_other():
    for name, law in LAWS.items():
        built = diagram.make_diagram(Scenario(controller=law.config(), trajectory=dc.replace(
            Scenario().trajectory, kind="hold")))
        assert built.diagram.get_name() == f"dualarm_{name}"
    with pytest.raises(ScenarioError, match="controller: unknown controller 'pid'"):
        load_scenario(None, None, "{controller: pid}")
    with pytest.raises(ScenarioError, match="controller: unknown law !Pid"):
        load_scenario(None, None, "{controller: !Pid {}}")
    with pytest.raises(ValueError, match="controller: str is no law's config"):
        diagram.make_diagram(Scenario(controller="msmic_tanh"))


def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / "never"
    rc = main(["run", "--scenario_file", str(CIRCLE), "--scenario_name", "msmic_tanh",
               "--scenario_text", "{controller: {epsilon: -1}}", "--output", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err == ("dualarm: error: --scenario_text: controller.epsilon: must be positive "
                   "(the tanh boundary divides by it), got -1\n")
    assert not out.exists() and not list(tmp_path.iterdir())


def test_cli_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ScenarioError, match="trajectory.kind"):
        main(["--debug", "run", "--scenario_file", str(CIRCLE), "--scenario_name", "ifc",
              "--scenario_text", "{trajectory: {kind: spiral}}", "--output", str(tmp_path / "x")])
