"""The squeeze loop's discrete stability check (feasibility.squeeze_loop_margins, docs/DESIGN.md
§6): scenarios on either side of the limit, the CLI's refusal and --allow-unstable."""

from __future__ import annotations

import numpy as np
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
    """M_m = 25 (r = 1.91) is accepted and settles; M_m = 20 (r = 2.39) is refused, and run
    anyway it diverges (the guard stops it at 20 ms)."""
    ok = load_scenario(CIRCLE, "msmic_tanh", _m_m(25).replace("}}", "}, duration: 0.3}"))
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
    # The limit is 0.9 x the derived 2.19 at 1 ms; what to change: M_m, or K_eId at this M_m.
    assert "K_eId M_X / M_m = 5 x 9.54 kg / 1 kg = 47.7 >= 1.97 (needs M_m > 24.2 kg, or " \
        "K_eId < 0.206" in err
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


# --------------------------------------------------------------------- the paper's 10 ms

PAPER_PERIOD = "msmic_tanh_paper_period"  # control period and plant step 0.01 s, k = 2.5


def _paper(text: str = "{}", **kw):
    return load_scenario(CIRCLE, PAPER_PERIOD, text, **kw)


def _no_ff(M_m: float, duration: float, more: str = "") -> str:
    return (f"{{duration: {duration}, impedance: {{internal_force_feedforward: false, "
            f"M_m: [1, {M_m:g}, 1, 1, 1, 1, 1, {M_m:g}, 1, 1, 1, 1]}}{more}}}")


def _squeeze_ok(logs) -> bool:
    return bool(logs.complete) and abs(logs["F_eI"][-1, 1] - 15.0) < 0.1


def test_the_limit_at_ten_ms_is_derived_for_ten_ms():
    """At a 10 ms control period and plant step the derived limit (r_c = 2.52 at K_eId = 5,
    M_m* = 18.9 kg) lies above the 1 ms one (2.19, 21.8 kg). M_m = 21.5 kg (r = 2.22) is
    between: the 10 ms check accepts it and it settles at 10 ms; the same gains at 1 ms are
    refused and diverge. So the check uses the scenario's own periods, not the 1 ms limit
    (nor the rule r < 2, which refuses 21.5 kg at both)."""
    text = _no_ff(21.5, 3.0)
    (row, _) = feasibility.squeeze_loop_margins(_paper(text))
    assert 2.0 < row.ratio < row.limit < 2.3
    logs = run_simulation(_paper(text))
    assert _squeeze_ok(logs)
    at_1ms = text.replace("duration: 3.0", "duration: 0.3, control_period: 0.001, "
                          "station: {plant_config: {time_step: 0.001}}")
    with pytest.raises(feasibility.UnstableScenarioError, match=r">= 1\.97"):
        _paper(at_1ms)
    logs = run_simulation(_paper(at_1ms, allow_unstable=True), allow_unstable=True)
    assert not logs.complete and logs.stopped_by == "internal_force"


def test_below_the_ten_ms_limit_the_squeeze_diverges_at_ten_ms():
    """M_m = 18.3 kg, 3 % under the derived 10 ms limit: refused, and run anyway the squeeze
    alternates tick by tick with a growing amplitude until the guard stops it; 19.5 kg
    (3 % over) settles. (The check keeps 10 % on the safe side, so it refuses 19.5 kg too.)"""
    with pytest.raises(feasibility.UnstableScenarioError, match=r"impedance.M_m\[1\]"):
        _paper(_no_ff(18.3, 10.0))
    bad = run_simulation(_paper(_no_ff(18.3, 10.0), allow_unstable=True),
                         allow_unstable=True)
    assert not bad.complete and bad.stopped_by == "internal_force"
    good = run_simulation(_paper(_no_ff(19.5, 10.0), allow_unstable=True),
                          allow_unstable=True)
    assert _squeeze_ok(good)


def _switching(k: float) -> str:
    return f", controller: {{switching_gain: {[round(k, 4)] * 14}}}"


def _largest_step(logs, after: float = 0.5) -> float:
    t, tau = logs["t"], logs["tau"]
    return float(np.abs(np.diff(tau[t >= after], axis=0)).max())


def test_a_tanh_too_steep_for_ten_ms_is_flagged_with_the_gain_that_holds():
    """With k = 5 at 10 ms MSMIC's tanh slope makes the servo alone unstable: the tanh
    flips every tick as sgn would. The check says so and names the largest k that holds,
    and derives the squeeze limit with the slope left out (as SMIC's sgn). Under that k
    (0.9 x) the torque is smooth; over it (1.1 x) it chatters tick by tick, bounded by the
    tanh's saturation: the squeeze does not diverge."""
    rows = feasibility.squeeze_loop_margins(_paper(_no_ff(100, 2.0, _switching(5))))
    note = rows[0].switching
    assert note and "at a 0.01 s control period with a 0.01 s plant step" in note
    bound = float(note.split("controller.switching_gain <= ")[1].split(" ")[0])
    assert 3.0 < bound < 4.0 and rows[0].ratio < rows[0].limit
    assert feasibility.squeeze_loop_margins(_paper(_no_ff(100, 2.0, _switching(
        0.9 * bound))))[0].switching is None
    steps = {}
    for factor in (0.9, 1.1):
        logs = run_simulation(_paper(_no_ff(100, 2.0, _switching(factor * bound)),
                                     allow_unstable=True), allow_unstable=True)
        assert logs.complete
        steps[factor] = _largest_step(logs)
    assert steps[0.9] < 0.2 and steps[1.1] > 2.0


def test_no_stable_m_m_names_what_to_change(tmp_path, capsys):
    """Lambda = 300 at a 10 ms control period (plant at 1 ms, k = 2.5 so that the tanh
    holds): the servo alone diverges, so no M_m (nor K_eId) helps. The refusal says so with
    both periods and what to change; run anyway, the torque flips between the effort limits
    tick by tick or a guard stops the run."""
    gains = "switching_gain: [2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, " \
        "2.5, 2.5]"
    text = f"{{duration: 1.0, control_period: 0.01, controller: {{Lambda: {[300] * 14}, {gains}}}}}"
    args = ["run", "--scenario_file", str(CIRCLE), "--scenario_name", "msmic_tanh",
            "--scenario_text", text, "--output", str(tmp_path / "out")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "no M_m is stable at a 0.01 s control period with a 0.001 s plant step" in err
    assert "neither M_m nor K_eId helps; use a shorter control_period" in err
    logs = run_simulation(load_scenario(CIRCLE, "msmic_tanh", text, allow_unstable=True),
                          allow_unstable=True)
    assert not logs.complete or _largest_step(logs, 0.2) > 100.0
    # The same gains at 1 ms are accepted: it is the period, not the gains alone.
    ok = text.replace("control_period: 0.01", "control_period: 0.001")
    assert feasibility.squeeze_loop_margins(load_scenario(CIRCLE, "msmic_tanh", ok))[0].limit > 1
