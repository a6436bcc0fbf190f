"""The controller and the station as two LCM programs (docs/lcm.md).

In one process over ``memq://`` the lock-step run must log what ``dualarm run`` logs. Between
processes the messages go over UDP multicast inside a network namespace of the test's own
(``unshare -n``, loopback only, multicast routed on lo): nothing leaves the machine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dualarm_drake.model.feasibility import load_scenario
from dualarm_drake.simulation.lcm_loops import run_lock_step
from tests.conftest import ROOT, run_simulation

CIRCLE = ROOT / "diagrams/circle_transport.yaml"
DUALARM = Path(sys.executable).with_name("dualarm")


def _lock_step_and_reference(text: str, controller_path: str = "auto"):
    scenario = load_scenario(CIRCLE, "msmic_tanh", text)
    logs, station, controller = run_lock_step(scenario, controller_path)
    return logs, run_simulation(scenario), station, controller


@pytest.mark.parametrize("path", ["auto", "blocks"])
def test_lock_step_over_memq_equals_dualarm_run(path):
    logs, ref, station, controller = _lock_step_and_reference("{duration: 1.0}", path)
    # auto is the fused tick here, as in dualarm run (whose reference ran fused too).
    assert controller["controller_path"] == ("fused" if path == "auto" else "blocks")
    assert logs.complete and len(logs.t) == len(ref.t) == 1001
    assert station["deadline_misses"] == 0 and station["held_steps"] == 0
    assert controller["statuses_answered"] == 1001 and controller["statuses_skipped"] == 0
    raw = [k for k in ref.arrays if k in ("t", "q", "v", "quat_obj", "p_obj", "F_A", "F_B",
                                          "F_eI", "s", "tau_law", "q_d", "v_d", "tau", "F_eId")]
    assert len(raw) == 14, raw
    for key in raw:
        # The one arithmetic difference: the law's torque reaches the plant as
        # (tau - g) + g, which rounds (1 ulp of ~100 N m); the stiff welds carry it into
        # the wrist readings (1e-10 N). The zero-gravity test below removes it.
        np.testing.assert_allclose(logs[key], ref[key], rtol=0, atol=1e-9, err_msg=key)
    assert np.abs(logs["tau"] - logs["tau_command"]).max() > 10.0  # g(q) was subtracted
    # The answer time, per status k >= 1 (status 0 initializes the controller: apart): from
    # the status's arrival to its command's publish; the tick alone is a part of it.
    answer, compute = controller["answer_time"], controller["compute_time"]
    assert answer["count"] == compute["count"] == 1000
    assert 0 < answer["median_ms"] <= answer["p99_ms"] <= answer["max_ms"] < 1e3
    assert 0 < compute["median_ms"] <= answer["median_ms"]
    assert compute["max_ms"] <= answer["max_ms"]
    assert controller["first_answer_ms"] > 0
    assert station["step_time"]["count"] == 1000 and station["step_time"]["median_ms"] > 0
    assert station["publish_time"]["count"] == 1001  # the last status too


@pytest.mark.parametrize("extra", [
    "sensor_noise: {stddev: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.01, 0.01, 0.01]}",
    "initial_offset: {q_a: [0.01, 0, 0, 0, 0, 0, 0], q_b: [0, -0.01, 0, 0, 0, 0, 0]}",
])
def test_lock_step_with_the_stations_noise_or_offset_start_equals_dualarm_run(extra):
    logs, ref, *_ = _lock_step_and_reference(f"{{duration: 0.2, {extra}}}")
    assert logs.complete
    for key in ("q", "v", "p_obj", "F_eI", "tau", "s"):
        np.testing.assert_allclose(logs[key], ref[key], rtol=0, atol=1e-9, err_msg=key)
    if "noise" in extra:  # the controller read the noisy wrists, as in process
        assert np.abs(ref["F_eI"] - ref["F_eI_true"]).max() > 0.01
    else:  # it started off q_start
        from dualarm_drake.robot.iiwa import Q_START_A

        assert logs["q"][0, 0] - Q_START_A[0] == pytest.approx(0.01, abs=1e-6)


@pytest.mark.parametrize("path", ["fused", "blocks"])
def test_lock_step_is_bit_identical_without_gravity(path):
    logs, ref, _, controller = _lock_step_and_reference(
        "{duration: 0.2, station: {gravity: [0, 0, 0]}}", path)
    assert controller["controller_path"] == path
    for key in ("q", "v", "p_obj", "F_eI", "tau", "s", "q_d", "tau_law", "F_A", "F_B"):
        assert np.array_equal(logs[key], ref[key]), key
    assert np.abs(ref["tau"]).max() > 1.0  # torques that would show a difference


def _recorded_station(text: str):
    """A lock-step run of the MSMIC circle over memq://: (its scenario on memq, the
    station's log, the controller's logs)."""
    from dualarm_drake.simulation.lcm_loops import lock_step, memq_loops

    lcm, st, ct = memq_loops(load_scenario(CIRCLE, "msmic_tanh", text))
    lock_step(st, ct, lcm)
    return st.program.scenario, st.logs(), ct.logs()


def test_a_replayed_station_log_gives_the_controller_the_same_run_bit_for_bit():
    """The replay sends what the station sent: a fresh controller fed the recorded log
    answers each status with the torque it answered in the live run."""
    from pydrake.lcm import DrakeLcm

    from dualarm_drake.simulation.lcm_loops import ControllerLoop, ReplayLoop, replay_lock_step
    from dualarm_drake.simulation.lcm_programs import make_controller_program

    scenario, station_log, live = _recorded_station("{duration: 0.2}")
    lcm = DrakeLcm("memq://")
    controller = ControllerLoop(make_controller_program(scenario, lcm), lcm)
    replay = ReplayLoop(station_log, scenario, lcm)
    replay_lock_step(replay, controller, lcm)
    logs = controller.logs()
    assert logs.complete and len(logs.t) == len(live.t) == 201
    for key in ("q", "v", "p_obj", "F_A", "F_B", "F_eI", "s", "tau", "tau_command"):
        assert np.array_equal(logs[key], live[key]), key
    summary = replay.summary()
    assert summary["statuses"] == 200 and summary["answered_on_time"] == 200
    assert summary["round_trip"]["count"] == 200
    assert controller.summary()["answer_time"]["count"] == 200


def _memq_loops(text: str):
    """(scenario, lcm, station loop, controller loop) of the MSMIC circle over memq://."""
    from dualarm_drake.simulation.lcm_loops import memq_loops

    scenario = load_scenario(CIRCLE, "msmic_tanh", text)
    return (scenario, *memq_loops(scenario))


def test_the_cabinet_adds_back_the_gravity_the_command_left_out():
    """The command is the law's torque minus the cabinet's g(q); the torque the plant applies
    (the station's own log) is the law's torque again."""
    from dualarm_drake.simulation.lcm_loops import lock_step

    scenario, lcm, st, ct = _memq_loops("{duration: 0.05}")
    lock_step(st, ct, lcm)
    station, control = st.logs(), ct.logs().arrays
    # The station's loggers sample at t_k before the command answering status k is fixed:
    # they show the torque applied over [t_k-1, t_k], the controller's answer to k - 1.
    np.testing.assert_allclose(station["tau_applied"][1:], control["tau"][:-1], rtol=0,
                               atol=1e-11)
    # What was left out of the command is the arms' (and tools', not the cube's) gravity
    # torque at the measured q: the station's plant without the cube says so.
    import dataclasses as dc

    from pydrake.systems.framework import DiagramBuilder

    from dualarm_drake.station.station import add_station

    bare = add_station(DiagramBuilder(), dc.replace(scenario.station, with_object=False))
    ctx = bare.plant.CreateDefaultContext()
    gravity = control["tau"] - control["tau_command"]
    for k in (0, len(gravity) // 2, len(gravity) - 1):
        bare.plant.SetPositions(ctx, control["q"][k])
        expect = -bare.plant.CalcGravityGeneralizedForces(ctx)
        np.testing.assert_allclose(gravity[k], expect, rtol=0, atol=1e-9)
    assert np.abs(gravity).max() > 5.0
    np.testing.assert_array_equal(station["tau_cabinet"][1:], control["tau_command"][:-1])

def test_cabinet_hold_is_kuka_driver_hold_capped_for_the_sampled_model():
    from dualarm_drake.station.cabinet import HOLD_KD, HOLD_KP, CabinetHold, hold_gains

    # A heavy joint keeps kuka_driver's gains; the wrist (M 0.001 kg m^2, no rotor inertia
    # in the model) gets the largest stable ones: kd h / M = 0.5, critically damped.
    kp, kd = hold_gains(np.array([2.0, 0.001]), 1e-3)
    assert (kp[0], kd[0]) == (HOLD_KP[0], HOLD_KD[0]) == (1000.0, 50.0)
    assert kd[1] == pytest.approx(0.5) and kp[1] == pytest.approx(62.5)
    hold = CabinetHold(np.full(14, 1000.0), np.full(14, 50.0))
    ctx = hold.CreateDefaultContext()
    q, v, q_hold = np.full(14, 0.2), np.full(14, -0.1), np.zeros(14)
    hold.command.FixValue(ctx, np.arange(14.0))
    hold.state.FixValue(ctx, np.r_[q, v])
    hold.hold.FixValue(ctx, np.r_[0.0, q_hold])
    np.testing.assert_array_equal(hold.torque.Eval(ctx), np.arange(14.0))
    hold.hold.FixValue(ctx, np.r_[1.0, q_hold])
    np.testing.assert_allclose(hold.torque.Eval(ctx), -1000 * 0.2 + 50 * 0.1)


def _command(utime: int, torque) -> bytes:
    from drake import lcmt_iiwa_command

    msg = lcmt_iiwa_command()
    msg.utime, msg.num_joints, msg.joint_position = utime, 0, []
    msg.num_torques, msg.joint_torque = 14, [float(x) for x in torque]
    return msg.encode()


class _Clock:
    """A wall clock the test moves."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _station_alone(text: str, clock: _Clock):
    from pydrake.lcm import DrakeLcm

    from dualarm_drake.simulation.lcm_loops import StationLoop
    from dualarm_drake.simulation.lcm_programs import Channels, make_station_program

    scenario = load_scenario(CIRCLE, "msmic_tanh", text)
    lcm = DrakeLcm("memq://")
    st = StationLoop(make_station_program(scenario, lcm), lcm, say=lambda _: None,
                     clock=clock)
    st.simulator.Initialize()
    return st, lcm, Channels.of(scenario.lcm).command


def test_a_late_command_is_applied_and_a_silent_controller_makes_the_cabinets_hold():
    """kuka_driver's rule: the latest command received is applied, late or not; none for
    command_expire_s (paced: of simulated time) engages the hold; a fresh one resumes."""
    from dualarm_drake.station.cabinet import utime

    clock = _Clock()
    st, lcm, channel = _station_alone("{duration: 1.0, lcm: {realtime_rate: 0.5}}", clock)
    A, B, C = (np.full(14, v) for v in (1.0, 2.0, 3.0))
    lcm.Publish(channel, _command(utime(0.0), A))
    lcm.HandleSubscriptions(0)
    st.advance()  # answered
    st.advance()  # status 1 unanswered: A again
    assert st.deadline_misses == 1 and np.array_equal(st.applied, A)
    lcm.Publish(channel, _command(utime(0.001), B))  # status 1's answer, a step late
    lcm.HandleSubscriptions(0)
    st.advance()
    assert st.deadline_misses == 2 and np.array_equal(st.applied, B) and not st.holding
    assert st.expire_s == pytest.approx(0.1)  # 0.05 s of simulated time at half speed
    clock.now = 0.099
    st.advance()
    assert not st.holding
    clock.now = 0.101
    st.advance()
    assert st.holding and st.hold_events == [{"t_s": 0.004, "what": "hold"}]
    lcm.Publish(channel, _command(utime(st.t), C))
    lcm.HandleSubscriptions(0)
    st.advance()
    assert not st.holding and np.array_equal(st.applied, C)
    assert [e["what"] for e in st.hold_events] == ["hold", "resume"] and st.held_steps == 1
    log = st.logs()
    # What the cabinets passed on, per step (logged at the step's end): A, A, B, B, hold, C.
    np.testing.assert_array_equal(log["tau_cabinet"][1:4], [A, A, B])
    assert not np.array_equal(log["tau_cabinet"][5], B)  # the hold's own torque
    np.testing.assert_array_equal(log["tau_cabinet"][6], C)


@pytest.mark.parametrize("capped", [True, False])
def test_the_hold_holds_the_plant_with_capped_gains_and_not_with_kuka_drivers(monkeypatch,
                                                                             capped):
    """The cabinets hold the arms and the cube for 0.4 s with the capped gains; with
    kuka_driver's own gains the wrists' 1 kHz PD is unstable on the model (no rotor
    inertia)."""
    from dualarm_drake.station import cabinet

    if not capped:
        monkeypatch.setattr(cabinet, "hold_gains", lambda M, h: (
            np.tile(cabinet.HOLD_KP, 2), np.tile(cabinet.HOLD_KD, 2)))
        import dualarm_drake.simulation.lcm_programs as programs

        monkeypatch.setattr(programs, "hold_gains", cabinet.hold_gains)
    clock = _Clock()
    st, lcm, channel = _station_alone("{duration: 1.0}", clock)
    clock.now = 1.0  # no command ever: the hold engages at the first step
    for _ in range(400):
        st.advance()
    assert st.holding and st.held_steps == 400
    log = st.logs()
    drift = np.abs(log["q"] - log["q"][0]).max()
    speed = np.abs(log["v"][-50:]).max()
    if capped:
        # The cube's weight, which the cabinets' gravity compensation does not know, sags
        # the arms by a few mrad against the hold's stiffness; then they rest.
        assert drift < 0.02 and speed < 0.01, (drift, speed)
    else:
        assert drift > 0.05 or speed > 0.5, (drift, speed)


# --- two processes, UDP multicast, the test's own network namespace -------------------

NETNS = textwrap.dedent("""
    import subprocess, sys
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    subprocess.run(["ip", "route", "add", "224.0.0.0/4", "dev", "lo"], check=True)
    sys.exit(subprocess.run(sys.argv[1:]).returncode)
""")


def _namespace_available() -> str | None:
    from dualarm_drake.app.bench_lcm import netns_problem

    return netns_problem()


needs_netns = pytest.mark.skipif(_namespace_available() is not None,
                                 reason=str(_namespace_available()))

DRIVER = textwrap.dedent("""
    # Inside the namespace: the station and the controller; optionally kill one of them
    # a wall-clock time after the station says the controller answered.
    import json, os, signal, subprocess, sys, time
    cfg = json.loads(sys.argv[1])
    common = ["--scenario_file", cfg["file"], "--scenario_name", "msmic_tanh",
              "--scenario_text", cfg["text"]]
    st = subprocess.Popen([cfg["dualarm"], "station", *common, "--output", cfg["st"]],
                          stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    ct = subprocess.Popen([cfg["dualarm"], "control", *common, "--output", cfg["ct"],
                           "--no-figures"], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                          text=True)
    lines = []
    for line in st.stderr:
        lines.append(line)
        if "the controller answered" in line:
            break
    if cfg.get("kill"):
        time.sleep(cfg["after_s"])
        (ct if cfg["kill"] == "control" else st).send_signal(signal.SIGKILL)
    st_out, st_err = st.communicate(timeout=600)
    ct_out, ct_err = ct.communicate(timeout=600)
    print(json.dumps({"station": [st.returncode, st_out, "".join(lines) + st_err],
                      "control": [ct.returncode, ct_out, ct_err]}))
""")


def _two_processes(tmp_path: Path, text: str, kill: str | None = None,
                   after_s: float = 1.0) -> dict:
    cfg = {"dualarm": str(DUALARM), "file": str(CIRCLE), "text": text,
           "st": str(tmp_path / "station"), "ct": str(tmp_path / "control"),
           "kill": kill, "after_s": after_s}
    res = subprocess.run(["unshare", "-n", sys.executable, "-c", NETNS, sys.executable,
                          "-c", DRIVER, json.dumps(cfg)], capture_output=True, text=True,
                         timeout=900, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.serial
@needs_netns
def test_two_processes_over_udp_multicast_track_like_the_in_process_run(tmp_path):
    # Paced at a twentieth of real time: one 1 kHz step of station and controller costs about
    # 2.3 ms of wall time on this 2-core machine (docs/lcm.md), so at 1.0 the station could
    # only run late. At 0.05 Drake's pacing really holds the station back, and each command
    # has 20 ms of wall time before it counts as a deadline miss (at 0.1, 10 ms, a quiet
    # fresh clone's make test once saw 81 misses of 2000 and a path error 2.5x the
    # in-process run's).
    text = "{duration: 2.0, lcm: {realtime_rate: 0.05}}"
    out = _two_processes(tmp_path, text)
    assert out["station"][0] == 0, out["station"][2][-1500:]
    assert out["control"][0] == 0, out["control"][2][-1500:]
    metrics = json.loads((tmp_path / "control/metrics.json").read_text())
    station = json.loads((tmp_path / "station/station.json").read_text())
    ref = load_scenario(CIRCLE, "msmic_tanh", text)
    from dualarm_drake.analysis.logs import derive_logs
    from dualarm_drake.analysis.study_stats import squeeze_error_after
    from dualarm_drake.app.run import compute_metrics
    from dualarm_drake.app.studies.common import SQUEEZE_AXES
    from dualarm_drake.app.studies.monte_carlo import SuccessConfig

    logs = derive_logs(run_simulation(ref))
    inproc = compute_metrics(ref, logs)
    assert metrics["complete"] and station["complete"]
    # Real time on a shared machine: some commands come a control period late (the previous
    # one stays applied). The bands are the studies' rule for "keeps its nominal
    # performance" (SuccessConfig): the path error RMS after the transient within
    # degradation_max of the in-process run's, the squeeze error from force_after_s within
    # force_band F_eId of the in-process run's.
    crit = SuccessConfig()
    ratio = metrics["pos_err_rms_after_m"] / inproc["pos_err_rms_after_m"]
    assert ratio <= crit.degradation_max, (ratio, station["deadline_misses"])
    control = np.load(tmp_path / "control/log.npz")
    err = squeeze_error_after(control["t"], control["F_eI"], control["F_eId"], SQUEEZE_AXES,
                              crit.force_after_s)
    ref_err = squeeze_error_after(logs.t, logs["F_eI"], logs["F_eId"], SQUEEZE_AXES,
                                  crit.force_after_s)
    assert err - ref_err <= crit.force_band * inproc["fI_target_N"], (err, ref_err)
    lat = metrics["lcm"]["one_way_latency"]
    assert lat["count"] > 1000 and 0 < lat["median_ms"] < 50, lat
    assert station["round_trip"]["count"] > 1000
    assert 0.05 < station["realtime_rate_achieved"] <= 0.105  # paced, not free-running


# Paced by the wall clock (the station's timeout), so run alone.
@pytest.mark.serial
@needs_netns
def test_a_killed_controller_leaves_the_station_holding(tmp_path):
    out = _two_processes(tmp_path, "{duration: 3.0}", kill="control", after_s=1.0)
    code, _, err = out["station"]
    assert code == 3, err[-1500:]
    assert "the cabinets hold position" in err
    station = json.loads((tmp_path / "station/station.json").read_text())
    hold = station["hold_events"][0]
    assert hold["what"] == "hold" and 0.05 < hold["t_s"] < 2.9, station
    assert station["held_steps"] > 50
    log = np.load(tmp_path / "station/log.npz")
    k = int(np.searchsorted(log["t"], hold["t_s"]))
    drift = np.abs(log["q"][k:] - log["q"][k]).max()
    # The hold's PD (1000 N m/rad at the shoulders) carries the cube the cabinets' gravity
    # compensation does not know: a sag of a few mrad, then rest.
    assert drift < 0.02, drift
    assert np.abs(log["v"][-1]).max() < 0.05


# Paced by the wall clock (the station's timeout), so run alone.
@pytest.mark.serial
@needs_netns
def test_a_killed_station_stops_the_controller_with_a_partial_result(tmp_path):
    text = "{duration: 3.0, lcm: {station_timeout_s: 0.5}}"
    out = _two_processes(tmp_path, text, kill="station", after_s=1.0)
    code, stdout, err = out["control"]
    assert code == 3, err[-1500:]
    assert "station_lost" in err and "partial result" in stdout
    metrics = json.loads((tmp_path / "control/metrics.json").read_text())
    assert metrics["complete"] is False and metrics["stopped_by"] == "station_lost"
    assert 0.05 < metrics["stop_time_s"] < 2.9
    log = np.load(tmp_path / "control/log.npz")
    assert len(log["t"]) == metrics["samples"] > 50


@pytest.mark.serial
@needs_netns
def test_the_controller_answers_a_replay_and_reports_its_answer_time(tmp_path):
    """A third process (``dualarm replay``) publishes a recorded station log on the wall
    clock's schedule; the controller answers it, and says how fast (metrics.json, its last
    line). Paced at a fifth of real time (5 ms a status): at 1 kHz, on this shared machine,
    a controller at normal priority can skip most statuses (docs/lcm.md, "Measured here");
    ``make bench`` measures that pace."""
    from dualarm_drake.base import results
    from dualarm_drake.scenario.loading import dump_scenario

    text = "{duration: 0.5}"
    _, station_log, live = _recorded_station(text)
    folder = tmp_path / "recorded"
    folder.mkdir()
    (folder / "scenario.yaml").write_text(dump_scenario(load_scenario(CIRCLE, "msmic_tanh",
                                                                      text)))
    results.save_logs(folder / "log.npz", station_log)
    driver = textwrap.dedent("""
        import json, subprocess, sys
        cfg = json.loads(sys.argv[1])
        ct = subprocess.Popen([cfg["dualarm"], "control", "--scenario_file", cfg["file"],
                               "--scenario_name", "msmic_tanh", "--scenario_text", cfg["text"],
                               "--output", cfg["ct"], "--no-figures"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        rp = subprocess.run([cfg["dualarm"], "replay", cfg["rec"], "--output", cfg["rp"],
                             "--realtime_rate", "0.2"], capture_output=True, text=True,
                            timeout=600)
        out, err = ct.communicate(timeout=600)
        print(json.dumps({"control": [ct.returncode, out, err],
                          "replay": [rp.returncode, rp.stdout, rp.stderr]}))
    """)
    cfg = {"dualarm": str(DUALARM), "file": str(CIRCLE), "text": text, "rec": str(folder),
           "ct": str(tmp_path / "control"), "rp": str(tmp_path / "replay")}
    res = subprocess.run(["unshare", "-n", sys.executable, "-c", NETNS, sys.executable, "-c",
                          driver, json.dumps(cfg)], capture_output=True, text=True,
                         timeout=900)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["control"][0] == 0, out["control"][2][-1500:]
    assert out["replay"][0] in (0, 3), out["replay"][2][-1500:]
    metrics = json.loads((tmp_path / "control/metrics.json").read_text())
    replay = json.loads((tmp_path / "replay/replay.json").read_text())
    info = metrics["lcm"]
    assert metrics["complete"] and info["controller_path"] == "fused"
    answer = info["answer_time"]
    # Every status the controller answered (status 0 apart) has its answer time; one it
    # skipped (a newer one had come meanwhile: on this shared machine a process can lose
    # its core for milliseconds) has none. The replay heard back from each answer it
    # was still listening for.
    assert answer["count"] == info["statuses_answered"] - 1, info
    assert info["statuses_answered"] + info["statuses_skipped"] == 501, info
    assert answer["count"] >= 100 and 0 < answer["median_ms"] <= answer["p99_ms"] <= (
        answer["max_ms"]), info
    last = out["control"][1].strip().splitlines()[-1]
    assert last.startswith("control: answer time (fused tick) median ") and "p99" in last
    assert replay["statuses"] == 500 and 0 < replay["answered"] <= answer["count"], replay
    # Paced by the wall clock, not by the controller.
    assert 0.16 < replay["realtime_rate_achieved"] <= 0.202, replay
    if info["statuses_skipped"] == 0:  # the same inputs: the same torques as the live run
        control = np.load(tmp_path / "control/log.npz")
        np.testing.assert_array_equal(control["tau"], live["tau"])


def test_bad_cpu_and_station_folder_are_one_line_exit_2(tmp_path):
    res = subprocess.run([str(DUALARM), "control", "--scenario_file", str(CIRCLE),
                          "--scenario_name", "msmic_tanh", "--lcm_url", "memq://",
                          "--cpu", "4096", "--output", str(tmp_path / "c")],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "--cpu: 4096" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "c").exists()
    res = subprocess.run([str(DUALARM), "replay", str(tmp_path)], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 2 and "scenario.yaml" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    # A station log of one arm's joints: refused, naming the array, before anything is sent.
    from dualarm_drake.scenario.loading import dump_scenario

    (tmp_path / "scenario.yaml").write_text(dump_scenario(load_scenario(CIRCLE, "msmic_tanh")))
    n = 5
    np.savez(tmp_path / "log.npz", t=np.arange(n) * 1e-3, q=np.zeros((n, 7)),
             v=np.zeros((n, 14)), quat_obj=np.tile([1.0, 0, 0, 0], (n, 1)),
             p_obj=np.zeros((n, 3)), wrist_wrench=np.zeros((n, 12)),
             tau_cabinet=np.zeros((n, 14)), tau_applied=np.zeros((n, 14)))
    res = subprocess.run([str(DUALARM), "replay", str(tmp_path), "--lcm_url", "memq://"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "damaged station log (q:" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("program, text, field", [
    ("station", "{lcm: {lcm_bus: lab}}", "lcm.lcm_bus"),
    ("control", "{lcm: {command_expire_s: 0}}", "lcm.command_expire_s"),
    ("station", "{lcm: {wrench_channels: [FT]}}", "lcm.wrench_channels"),
    ("control", "{controller: gravity_compensation}", "controller"),
])
def test_bad_lcm_scenarios_are_one_line_exit_2_before_anything_is_written(tmp_path, program,
                                                                          text, field):
    out = tmp_path / program
    res = subprocess.run([str(DUALARM), program, "--scenario_file", str(CIRCLE),
                          "--scenario_name", "msmic_tanh", "--scenario_text", text,
                          "--lcm_url", "memq://", "--output", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], res.stderr
    assert not out.exists() and not list(tmp_path.glob(f".{program}*"))


def test_malformed_messages_are_counted_not_fatal():
    from dualarm_drake.simulation.lcm_programs import Channels

    scenario, lcm, st, ct = _memq_loops("{duration: 0.01}")
    ch = Channels.of(scenario.lcm)
    from drake import lcmt_iiwa_command

    short = lcmt_iiwa_command()
    short.num_torques, short.joint_torque = 7, [0.0] * 7
    nan = lcmt_iiwa_command()
    nan.num_torques, nan.joint_torque = 14, [float("nan")] * 14
    for data in (b"garbage", short.encode(), nan.encode()):
        lcm.Publish(ch.command, data)
    for channel in (ch.status, ch.object_pose, *ch.wrench):
        lcm.Publish(channel, b"\x00\x01")
    from drake import lcmt_iiwa_status

    seven = lcmt_iiwa_status()  # a one-arm status, on the control period
    seven.num_joints = 7
    for field in ("joint_position_measured", "joint_velocity_estimated",
                  "joint_position_commanded", "joint_position_ipo", "joint_torque_measured",
                  "joint_torque_commanded", "joint_torque_external"):
        setattr(seven, field, [0.0] * 7)
    lcm.Publish(ch.status, seven.encode())
    lcm.HandleSubscriptions(0)
    assert st.invalid_commands == 3 and st.latest is None
    assert ct.invalid_messages == 5 and ct.ready() is None
    # The run goes on: the next good status is answered as if nothing had come before.
    from dualarm_drake.simulation.lcm_loops import lock_step

    lock_step(st, ct, lcm)
    assert ct.logs().complete and ct.ticks == 11
