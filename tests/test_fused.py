"""The fused per-tick path (control/fused.py) against the block diagram: the same logs, bit for
bit, on every scenario kind the fused path runs; and the choice of path."""

from __future__ import annotations

import numpy as np
import pytest

from dualarm_drake.laws.registry import LAWS, law_tagged
from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.simulation.diagram import make_diagram
from dualarm_drake.simulation.simulate import simulate
from tests.conftest import ROOT

CIRCLE = ROOT / "diagrams/circle_transport.yaml"
DIVERGING = "impedance: {M_m: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1]}"
NOISE = ("sensor_noise: {stddev: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.01, 0.01, "
         "0.01], bias: [0.2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}")
OFFSET = "initial_offset: {q_a: [0.01, 0, 0, 0, 0, 0, 0], q_b: [0, -0.01, 0, 0, 0, 0, 0]}"
CASES = [
    ("msmic_tanh", "{duration: 0.4}"),
    ("smic_sgn", "{duration: 0.3}"),
    ("ifc", "{duration: 0.3}"),
    # The laws added as modules (the ablations): the fused tick runs each with no branch.
    *[("msmic_tanh", f"{{duration: 0.2, controller: {law}}}") for law in
      ("smic_eta", "msmic_no_eta", "eta_only", "msmic_sgn", "msmic_sat")],
    # A law with a state of its own (the super-twisting integral w), both discretisations.
    ("msmic_tanh", "{duration: 0.3, controller: super_twisting}"),
    ("msmic_tanh", "{duration: 0.3, controller: !SuperTwisting {discretisation: explicit}}"),
    ("msmic_tanh", "{duration: 0.3, controller: passive_object}"),
    # A law with a state of its own (its compliant offsets), the sensing bundle and the
    # tools' targets as inputs (laws/caccavale.py).
    ("msmic_tanh", "{duration: 0.3, controller: caccavale_impedance}"),
    ("msmic_tanh", f"{{duration: 0.3, {NOISE}, {OFFSET}}}"),
    # Ticks every 2 plant steps: the guards run from the Simulator monitor, not the tick.
    ("msmic_tanh", "{duration: 0.3, control_period: 0.002}"),
    # One tick of control delay: the same.
    ("msmic_tanh", "{duration: 0.3, control_delay_ticks: 1}"),
    # A duration between two ticks: the last sample is the last tick's (fused.TickLog).
    ("msmic_tanh", "{duration: 0.0105}"),
]


def _both(name: str, text: str, **kwargs):
    scenario = load_scenario(CIRCLE, name, text, allow_unstable=True)
    return tuple(simulate(scenario, allow_unstable=True, controller_path=path, **kwargs)
                 for path in ("blocks", "fused"))


def _assert_same_logs(blocks, fused) -> None:
    assert set(blocks.arrays) == set(fused.arrays)
    for key, a in blocks.arrays.items():
        b = fused.arrays[key]
        assert a.shape == b.shape, key
        # Bit for bit: the same kernels on the same inputs, in the same order.
        assert np.array_equal(a, b), (key, float(np.max(np.abs(a - b))))


def _law_of_case(name: str, text: str) -> str:
    """The law a case runs: the scenario's, or the one its text names or tags."""
    if "controller: " not in text:
        return name
    named = text.split("controller: ")[1].rstrip("}")
    return law_tagged(named[1:].split()[0]).name if named.startswith("!") else named


def test_every_tracking_law_is_among_the_cases():
    named = {_law_of_case(name, text) for name, text in CASES}
    assert named == {n for n, law in LAWS.items() if law.tracks}


@pytest.mark.parametrize("name,text", CASES)
def test_fused_path_logs_what_the_blocks_log_bit_for_bit(name, text):
    blocks, fused = _both(name, text)
    assert blocks.complete and fused.complete
    _assert_same_logs(blocks, fused)
    # A run that moves: the squeeze and the torques are not trivially equal (zero).
    assert np.ptp(blocks["tau"], axis=0).max() > (0.01 if blocks.t[-1] > 0.1 else 0.0)
    if "F_eI" in blocks.arrays and name != "ifc":
        assert np.abs(blocks["F_eI"]).max() > 5.0


def test_a_guard_trips_at_the_same_tick_with_the_same_logs():
    """A diverging impedance trips the object error guard: on the fused path the tick runs
    the guards, and the run stops at the same time, for the same reason, with the same
    samples (the trip's own sample included)."""
    text = (f"{{duration: 0.5, {DIVERGING}, guards: {{max_internal_force_N: 1.0e+6, "
            "max_weld_force_N: 1.0e+6}}")
    blocks, fused = _both("msmic_tanh", text)
    assert not blocks.complete and blocks.stopped_by == "object_error"
    assert (fused.stopped_by, fused.stop_reason, fused.stop_time_s) == (
        blocks.stopped_by, blocks.stop_reason, blocks.stop_time_s)
    _assert_same_logs(blocks, fused)


def test_a_stop_request_stops_both_paths_at_the_same_step():
    calls = {"blocks": 0, "fused": 0}

    def after(n: int, key: str):
        def should_stop():
            calls[key] += 1
            return "SIGINT" if calls[key] > n else None
        return should_stop

    scenario = load_scenario(CIRCLE, "msmic_tanh", "{duration: 0.3}")
    blocks = simulate(scenario, controller_path="blocks", should_stop=after(50, "blocks"))
    fused = simulate(scenario, controller_path="fused", should_stop=after(50, "fused"))
    assert blocks.stopped_by == fused.stopped_by == "interrupted"
    assert blocks.stop_reason == fused.stop_reason
    _assert_same_logs(blocks, fused)


def test_the_tick_logs_the_state_and_its_fields_where_it_ticks_every_plant_step():
    """Where the control period is the plant step the fused tick writes the plant state's and
    its own samples (``TickLog``; the bit-for-bit cases above compare them with the block
    path's loggers); elsewhere VectorLogSinks do. A run past the log's samples is refused
    in one line, not read short."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import VectorLogSink

    built = make_diagram(load_scenario(CIRCLE, "msmic_tanh", "{duration: 0.01}"))
    assert built.controller.tick_system.tick_log is not None
    assert not isinstance(built.loggers["plant_state"], VectorLogSink)
    assert built.logger_diagram is None
    simulator = Simulator(built.diagram)
    simulator.Initialize()
    simulator.AdvanceTo(0.01)
    logs = built.read_logs(simulator.get_context())
    assert len(logs["t"]) == 11 and logs["t"][-1] == simulator.get_context().get_time()
    simulator.AdvanceTo(0.05)
    with pytest.raises(RuntimeError, match=r"the tick's log holds 12 samples; the run reached "
                                           r"t = 0.05 s"):
        built.read_logs(simulator.get_context())
    slower = make_diagram(load_scenario(CIRCLE, "msmic_tanh",
                                        "{duration: 0.01, control_period: 0.002}"))
    assert slower.controller.tick_system.tick_log is None
    assert isinstance(slower.loggers["plant_state"], VectorLogSink)


@pytest.mark.parametrize("duration", [0.009, 0.013, 0.051, 0.7, 0.0105, 0.3])
def test_the_tick_log_ends_where_the_loggers_do(duration):
    """A duration d whose k-th sample time k h, in floating point, lies just above d (0.009,
    0.013, 0.051, 0.7) ends the run between two samples, as one that ends mid-step does
    (0.0105): the loggers have no sample at d, nor has the tick's log; at 0.3 both have."""
    scenario = load_scenario(CIRCLE, "msmic_tanh", f"{{duration: {duration}}}")
    blocks, fused = (simulate(scenario, controller_path=path) for path in ("blocks", "fused"))
    _assert_same_logs(blocks, fused)
    assert (blocks.t[-1] == duration) == (duration in (0.3,))


def test_the_tick_log_serves_one_run_and_says_so():
    """A TickLog is its controller's, not its context's (a sink's log lives in its Context):
    after the diagram runs in a second context, or the same context is initialized again,
    reading the first run refuses in one line instead of returning another run's samples."""
    from pydrake.systems.analysis import Simulator

    built = make_diagram(load_scenario(CIRCLE, "msmic_tanh", "{duration: 0.01}"))
    first = Simulator(built.diagram)
    first.Initialize()
    first.AdvanceTo(0.01)
    assert len(built.read_logs(first.get_context())["t"]) == 11
    second = Simulator(built.diagram)
    second.Initialize()
    second.AdvanceTo(0.005)
    assert len(built.read_logs(second.get_context())["t"]) == 6
    with pytest.raises(RuntimeError, match="the tick's log holds one run: this context's was "
                                           "replaced by a later Simulator.Initialize"):
        built.read_logs(first.get_context())
    second.Initialize()
    with pytest.raises(RuntimeError, match="the tick's log holds one run"):
        built.read_logs(second.get_context())


def test_auto_runs_fused_where_it_applies_and_blocks_elsewhere():
    auto = make_diagram(load_scenario(CIRCLE, "msmic_tanh", "{duration: 0.1}"))
    assert auto.controller.path == "fused" and auto.controller.tick_system is not None
    # The blocks stay the paper's LeafSystems on the block path.
    blocks = make_diagram(load_scenario(CIRCLE, "msmic_tanh", "{duration: 0.1}"), "blocks")
    d = blocks.controller.diagram
    assert all(d.HasSubsystemNamed(n) for n in
               ("model", "sensing", "trajectory", "impedance", "law"))
    for text in ("{model_backend: drake}", "{trajectory: {kind: joint_sine}}",
                 "{disturbance: {enabled: true, known_to_impedance: true}}"):
        built = make_diagram(load_scenario(CIRCLE, "msmic_tanh", text))
        assert built.controller.path == "blocks", text
    with pytest.raises(ValueError, match="controller_path: fused does not apply here: "
                                         "model_backend 'drake'"):
        make_diagram(load_scenario(CIRCLE, "msmic_tanh", "{model_backend: drake}"), "fused")
    with pytest.raises(ValueError, match="controller_path: 'fast' is not one of"):
        make_diagram(load_scenario(CIRCLE, "msmic_tanh", "{}"), "fast")


def test_one_python_entry_a_tick(monkeypatch):
    """On the fused path a healthy run crosses into Python once a tick: the controller's
    update, which reads the wrist reactions itself and runs the guards compiled; no wrist
    system, no Simulator monitor, no guard Python. With a sensor error the station's wrist
    system (which adds it) is read instead."""
    from dualarm_drake.control.fused import FusedController
    from dualarm_drake.simulation.simulate import StopWatch
    from dualarm_drake.station.wrist import WristWrenches

    calls = {"update": 0, "wrist": 0, "monitor": 0, "trip": 0}

    def counting(key, fn):
        def counted(*args, **kwargs):
            calls[key] += 1
            return fn(*args, **kwargs)
        return counted

    monkeypatch.setattr(FusedController, "_update",
                        counting("update", FusedController._update))
    monkeypatch.setattr(WristWrenches, "_calc", counting("wrist", WristWrenches._calc))
    monkeypatch.setattr(StopWatch, "after_tick", counting("monitor", StopWatch.after_tick))
    monkeypatch.setattr(StopWatch, "__call__", counting("monitor", StopWatch.__call__))
    monkeypatch.setattr(StopWatch, "_tripped", counting("trip", StopWatch._tripped))
    logs = simulate(load_scenario(CIRCLE, "msmic_tanh", "{duration: 0.05}"))
    assert logs.complete and logs.controller_path == "fused"
    assert calls == {"update": 50, "wrist": 0, "monitor": 0, "trip": 0}
    noisy = make_diagram(load_scenario(CIRCLE, "msmic_tanh", f"{{duration: 0.05, {NOISE}}}"))
    assert noisy.controller.tick_system.reaction_forces is None
    assert not noisy.controller.diagram.HasInputPort("reaction_forces")
