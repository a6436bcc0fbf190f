"""The squeeze loop's discrete stability check (feasibility.squeeze_loop_margins, docs/DESIGN.md
§6): scenarios on either side of the limit, the CLI's refusal and --allow-unstable."""

from __future__ import annotations

import pytest

from dualarm_drake.app.cli import main
from dualarm_drake.model import feasibility
from dualarm_drake.model.feasibility import load_scenario
from tests.conftest import ROOT, run_simulation

CIRCLE = ROOT / "diagrams/circle_transport.yaml"


def _m_m(y: float) -> str:
    return f"{{impedance: {{M_m: [1, {y:g}, 1, 1, 1, 1, 1, {y:g}, 1, 1, 1, 1]}}}}"


def _m_m_ab(a: float, b: float) -> str:
    return f"{{impedance: {{M_m: [1, {a:g}, 1, 1, 1, 1, 1, {b:g}, 1, 1, 1, 1]}}}}"


def test_margins_of_the_paper_circle():
    rows = feasibility.squeeze_loop_margins(load_scenario(CIRCLE, "msmic_tanh"))
    assert [r.axis for r in rows] == ["A.y", "B.y"]
    for r in rows:
        assert 9.4 < r.M_X < 9.7  # the arm's task-space mass along y at q_start (with cube)
        assert 4.0 < r.margin < 4.4 and 23 < r.M_m_min < 24.5
    # The margin reads each arm's own squeeze entries: K_eId and M_m scaled together leave
    # it unchanged; arm B's M_m doubled halves only arm B's ratio.
    same = feasibility.squeeze_loop_margins(load_scenario(
        CIRCLE, "msmic_tanh", "{impedance: {K_eId: [0, 10, 0, 0, 0, 0, 0, 10, 0, 0, 0, 0], "
        "M_m: [1, 200, 1, 1, 1, 1, 1, 200, 1, 1, 1, 1]}}"))
    assert [r.ratio for r in same] == pytest.approx([r.ratio for r in rows], rel=1e-12)
    half_b = feasibility.squeeze_loop_margins(load_scenario(CIRCLE, "msmic_tanh", _m_m_ab(
        100, 200)))
    assert half_b[0].ratio == pytest.approx(rows[0].ratio, rel=1e-12)
    assert half_b[1].ratio == pytest.approx(rows[1].ratio / 2, rel=1e-12)
    assert feasibility.squeeze_loop_margins(load_scenario(CIRCLE, "ifc")) == []


def test_limit_separates_measured_stable_and_diverging_runs():
    """M_m = 24 (r = 1.99) is accepted and settles; M_m = 20 (r = 2.39) is refused, and run
    anyway it diverges (the guard stops it at 20 ms)."""
    ok = load_scenario(CIRCLE, "msmic_tanh", _m_m(24).replace("}}", "}, duration: 0.3}"))
    logs = run_simulation(ok)
    assert logs.complete and abs(logs["F_eI"][-1, 1] - 15.0) < 0.1
    with pytest.raises(feasibility.UnstableScenarioError, match=r"impedance.M_m\[1\]: the squeeze"):
        load_scenario(CIRCLE, "msmic_tanh", _m_m(20))
    bad = load_scenario(CIRCLE, "msmic_tanh", _m_m(20).replace("}}", "}, duration: 0.3}"),
                        allow_unstable=True)
    with pytest.raises(feasibility.UnstableScenarioError):
        run_simulation(bad)
    logs = run_simulation(bad, allow_unstable=True)
    assert not logs.complete and logs.stopped_by == "internal_force"


def test_cli_refuses_with_exit_2_and_runs_with_allow_unstable(tmp_path, capsys):
    args = ["run", "--scenario_file", str(CIRCLE), "--scenario_name", "msmic_tanh",
            "--scenario_text", "{duration: 0.1, impedance: {M_m: [1, 1, 1, 1, 1, 1, 1, 1, 1, "
            "1, 1, 1]}}", "--output", str(tmp_path / "out")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "K_eId M_X / M_m = 5 x 9.54 kg / 1 kg = 47.7 >= 2 (needs M_m > 23.9 kg" in err
    assert not (tmp_path / "out").exists()
    assert main(args + ["--allow-unstable"]) == 3  # the guards stop it
    out = capsys.readouterr().out
    assert "squeeze loop A.y: K_eId M_X / M_m = 5 x 9.54 kg / 1 kg = 47.7" in out
    assert "UNSTABLE" in out


def test_a_slower_control_period_lowers_the_limit():
    """With the torque held over two plant steps (control period 2 ms) the weld's spread no
    longer cancels and the loop's limit falls to r = 1.26 (DESIGN §6): M_m = 30 kg (r = 1.59,
    which the 1 ms rule r < 2 would accept) is refused, and run anyway it diverges."""
    text = _m_m(30).replace("}}", "}, control_period: 0.002, duration: 0.4}")
    with pytest.raises(feasibility.UnstableScenarioError, match=r">= 1\.1"):
        load_scenario(CIRCLE, "msmic_tanh_no_ff", text)
    bad = load_scenario(CIRCLE, "msmic_tanh_no_ff", text, allow_unstable=True)
    (row, _) = feasibility.squeeze_loop_margins(bad)
    assert 1.10 < row.limit < 1.16 and 40 < row.M_m_min < 45
    logs = run_simulation(bad, allow_unstable=True)
    assert not logs.complete and logs.stopped_by == "internal_force"
    ok = _m_m(60).replace("}}", "}, control_period: 0.002, duration: 0.4}")
    logs = run_simulation(load_scenario(CIRCLE, "msmic_tanh_no_ff", ok))
    assert logs.complete
