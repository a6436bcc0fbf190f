"""The loops of the two LCM programs (``simulation.lcm_programs``) and the lock-step run of
both in one process.

``StationLoop`` publishes status k, waits for the command that answers it, and steps:
lock-step waits up to ``command_expire_s``; otherwise it waits one control period of wall
time (a later command is a deadline miss: the previous command stays applied) and Drake's
Simulator paces the steps at ``realtime_rate``. A command older than ``command_expire_s``
(wall time since it arrived, as kuka_driver) makes the cabinets hold (``CabinetHold``)
until a fresh one arrives. ``ControllerLoop`` answers each status with one controller tick;
without a status for ``station_timeout_s`` it stops, and its logs are a partial result.
"""

from __future__ import annotations

import dataclasses as dc
import math
import sys
import time
from collections.abc import Callable

import numpy as np
from drake import (
    lcmt_force_torque,
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_iiwa_status_telemetry,
    lcmt_scope,
)
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator

from dualarm_drake.robot.layouts import N_TWIST
from dualarm_drake.scenario.schema import Scenario
from dualarm_drake.simulation.diagram import prepare_context
from dualarm_drake.simulation.lcm_programs import (
    Channels,
    Program,
    make_controller_program,
    make_station_program,
)
from dualarm_drake.simulation.simulate import Logs
from dualarm_drake.station.cabinet import PAIR_JOINTS, utime
from dualarm_drake.station.messages import pose_message, pose_of, wrench_message, wrench_of
from dualarm_drake.station.wrist import WRENCH_SIZE

Say = Callable[[str], None]


def _stderr(text: str) -> None:
    sys.stderr.write(f"{text}\n")
    sys.stderr.flush()


def latency_summary(seconds: list[float], low: bool = False) -> dict:
    """count, median, 99th percentile and max [ms] of ``seconds`` (None when empty); ``low``:
    the 1st percentile and min instead (``p1_ms``, ``min_ms``: a budget's bad tail)."""
    names = ("p1_ms", "min_ms") if low else ("p99_ms", "max_ms")
    if not seconds:
        return {"count": 0, "median_ms": None, names[0]: None, names[1]: None}
    a = 1e3 * np.asarray(seconds, float)
    return {"count": int(len(a)), "median_ms": float(np.median(a)),
            names[0]: float(np.percentile(a, 1 if low else 99)),
            names[1]: float(a.min() if low else a.max())}


def command_of(data: bytes) -> lcmt_iiwa_command | None:
    """The ``lcmt_iiwa_command`` in ``data``, or None when the bytes are not one."""
    try:
        return lcmt_iiwa_command.decode(data)
    except (ValueError, IndexError, OSError):
        return None


class _Loop:
    """What both loops hold: the program, its LCM, its Simulator, the scenario's timing."""

    def __init__(self, program: Program, lcm: DrakeLcm, say: Say = _stderr,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.program, self.lcm, self.say, self.clock = program, lcm, say, clock
        scenario = program.scenario
        self.config = scenario.lcm
        self.channels = Channels.of(self.config)
        self.period = scenario.control_period
        self.steps = int(round(scenario.duration / self.period))
        self.simulator = Simulator(program.diagram)
        self.context = self.simulator.get_mutable_context()
        # Each message system's own context, found once: the loops use them every step.
        self._publishers = [(pub, pub.GetMyContextFromRoot(self.context))
                            for pub in program.publishers.values()]
        self._subscribers = [(sub, sub.GetMyMutableContextFromRoot(self.context))
                             for sub in program.subscribers.values()]


class StationLoop(_Loop):
    """The simulated station's loop (``dualarm station``): status out, command in, step."""

    def __init__(self, program: Program, lcm: DrakeLcm, say: Say = _stderr,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(program, lcm, say, clock)
        prepare_context(program.station, program.scenario, self.context)
        diagram = program.diagram
        self._command = diagram.GetInputPort("command")
        self._hold = diagram.GetInputPort("hold")
        self._state = diagram.GetOutputPort("state")
        self._wrench = diagram.GetOutputPort("wrist_wrench")
        self._pose = diagram.GetOutputPort("object_pose")
        self._arm_rows = np.concatenate([program.station.q_index,
                                         program.station.plant.num_positions()
                                         + program.station.v_index])
        self.k = 0
        self.latest: tuple[int, np.ndarray, float] | None = None
        self.applied = np.zeros(PAIR_JOINTS)
        self.holding = False
        self.published_wall: float | None = None
        self.round_trip: list[float] = []
        self.publish_time: list[float] = []
        """Wall seconds of each ``publish`` (the step's five messages)."""
        self.budget: list[float] = []
        """Paced: wall seconds from each status's publish to its command's deadline (the
        controller's budget; negative: the station was already behind its schedule)."""
        self.step_time: list[float] = []
        """Wall seconds of each step's ``AdvanceTo`` (the plant and the cabinets alone)."""
        self.deadline_misses = 0
        self.invalid_commands = 0
        self.held_steps = 0
        self.hold_events: list[dict] = []
        self.started_wall: float | None = None
        self._command.FixValue(self.context, self.applied)
        self._hold.FixValue(self.context, np.zeros(1 + PAIR_JOINTS))
        self._subscription = lcm.Subscribe(self.channels.command, self._on_command)

    @property
    def t(self) -> float:
        """Simulated time of step k (k control periods: ``utime`` agrees on both sides)."""
        return self.k * self.period

    def _on_command(self, data: bytes) -> None:
        wall = self.clock()
        msg = command_of(data)
        if msg is None:
            self.invalid_commands += 1
            return
        torque = np.asarray(msg.joint_torque, float)
        if (msg.num_torques != PAIR_JOINTS or torque.shape != (PAIR_JOINTS,)
                or not np.all(np.isfinite(torque))):
            self.invalid_commands += 1
            return
        self.latest = (int(msg.utime), torque, wall)
        if msg.utime == utime(self.t) and self.published_wall is not None:
            self.round_trip.append(wall - self.published_wall)

    def answered(self) -> bool:
        """Whether the command answering the current status has arrived."""
        return self.latest is not None and self.latest[0] == utime(self.t)

    def publish(self) -> None:
        """Wrist wrenches, cube pose, status and telemetry of the current step. The status
        goes last but for the telemetry: the controller's step is ready when it arrives, so
        its answer time is its own (not the encoding of the other messages here)."""
        start = self.clock()
        u = utime(self.t)
        w = self._wrench.Eval(self.context)
        for k, channel in enumerate(self.channels.wrench):
            self.lcm.Publish(channel, wrench_message(w[N_TWIST * k:N_TWIST * (k + 1)], u).encode())
        self.lcm.Publish(self.channels.object_pose,
                         pose_message(self._pose.Eval(self.context), u).encode())
        for pub, pub_context in self._publishers:
            pub.ForcedPublish(pub_context)
        tele = lcmt_iiwa_status_telemetry()
        tele.iiwa_utime = utime(self.t)
        tele.host_utime = time.time_ns() // 1000
        tele.estimated_dt_host_minus_iiwa = tele.host_utime - tele.iiwa_utime
        self.lcm.Publish(self.channels.telemetry, tele.encode())
        self.published_wall = self.clock()
        self.publish_time.append(self.published_wall - start)

    @property
    def expire_s(self) -> float:
        """Wall seconds without a command before the hold: ``command_expire_s`` of
        simulated time when paced (``/ realtime_rate``), ``lock_step_timeout_s`` in
        lock-step."""
        cfg = self.config
        return cfg.lock_step_timeout_s if cfg.lock_step else cfg.command_expire_s / (
            cfg.realtime_rate)

    def advance(self) -> None:
        """One control period from the current state, under the command that answers it,
        or (late) the latest one that arrived (kuka_driver's rule), or (none for
        ``expire_s``) the cabinets' hold."""
        if not self.answered():
            self.deadline_misses += 1
        torque = self.latest[1] if self.latest is not None else self.applied
        expired = self.latest is None or self.clock() - self.latest[2] > self.expire_s
        if expired and not self.holding:
            x = self._state.Eval(self.context)[self._arm_rows]
            self._hold.FixValue(self.context, np.r_[1.0, x[:PAIR_JOINTS]])
            self.holding = True
            self.hold_events.append({"t_s": self.t, "what": "hold"})
            self.say(f"station: no command for {self.expire_s:g} s at t = {self.t:.4g} s: "
                     "the cabinets hold position (torque-only hold)")
        elif not expired and self.holding:
            self._hold.FixValue(self.context, np.zeros(1 + PAIR_JOINTS))
            self.holding = False
            self.hold_events.append({"t_s": self.t, "what": "resume"})
            self.say(f"station: fresh command at t = {self.t:.4g} s: resuming")
        if self.holding:
            self.held_steps += 1
        self.applied = torque
        self._command.FixValue(self.context, torque)
        start = self.clock()
        self.simulator.AdvanceTo((self.k + 1) * self.period)
        self.step_time.append(self.clock() - start)
        self.k += 1

    def _wait(self, seconds: float) -> None:
        """Handle messages until the current status is answered or ``seconds`` pass (at
        least one poll)."""
        end = self.clock() + seconds
        self.lcm.HandleSubscriptions(0)
        while not self.answered():
            left = end - self.clock()
            if left <= 0:
                return
            self.lcm.HandleSubscriptions(max(1, int(math.ceil(1e3 * min(left, 0.05)))))

    def run(self, should_stop: Callable[[], object] | None = None) -> dict:
        """The whole run; returns ``summary()``. Waits up to ``lcm.startup_timeout_s`` for
        the controller's first command (publishing status 0 every control period)."""
        self.simulator.Initialize()
        startup_timeout_s = self.config.startup_timeout_s
        give_up = self.clock() + startup_timeout_s
        self.publish()
        while not self.answered():
            if self.clock() > give_up:
                raise TimeoutError(f"station: no command on {self.channels.command} within "
                                   f"{startup_timeout_s:g} s of the first status")
            if should_stop is not None and should_stop():
                return self.summary(stopped="interrupted")
            self._wait(self.period)
            if not self.answered():
                self.publish()
        self.round_trip.clear()  # the start-up wait is not a latency
        self.say("station: the controller answered; running")
        if not self.config.lock_step:
            self.simulator.set_target_realtime_rate(self.config.realtime_rate)
        self.simulator.ResetStatistics()
        self.started_wall = self.clock()
        pace = self.period / self.config.realtime_rate
        while self.k < self.steps:
            if self.k > 0:
                self.publish()
                if self.config.lock_step and not self.holding:
                    self._wait(self.config.lock_step_timeout_s)
                else:
                    # The command for step k is due before step k + 1 begins on the wall
                    # clock's schedule: a station behind it misses at once.
                    due = self.started_wall + (self.k + 1) * pace
                    self.budget.append(due - self.published_wall)
                    self._wait(due - self.clock())
            self.advance()
            if should_stop is not None and should_stop():
                return self.summary(stopped="interrupted")
        # The final state, which the controller logs, until it is answered (UDP: a
        # controller that lost its core for a while may have lost the messages queued
        # meanwhile), for up to half the controller's station_timeout_s.
        give_up = self.clock() + self.config.station_timeout_s / 2
        self.publish()
        self._wait(self.period)
        while not self.answered() and self.clock() < give_up:
            self.publish()
            self._wait(self.period)
        return self.summary()

    def logs(self) -> dict[str, np.ndarray]:
        """The station's own logs (the plant's truth): t, q, v, quat_obj, p_obj,
        tau_applied, tau_cabinet (the torque the cabinets passed on, before their gravity
        compensation), wrist_wrench."""
        return self.program.read_logs(self.simulator.get_context())

    def summary(self, stopped: str = "") -> dict:
        """What the station did: steps, misses, holds, round-trip latency, pace."""
        wall = (self.clock() - self.started_wall) if self.started_wall is not None else 0.0
        return {"complete": not stopped and self.k >= self.steps, "stopped_by": stopped,
                "simulated_s": self.t, "steps": self.k, "wall_time_s": wall,
                "realtime_rate_achieved": self.t / wall if wall > 0 else None,
                "lock_step": self.config.lock_step, "deadline_misses": self.deadline_misses,
                "invalid_commands": self.invalid_commands, "held_steps": self.held_steps,
                "hold_events": self.hold_events,
                "round_trip": latency_summary(self.round_trip),
                "step_time": latency_summary(self.step_time),
                "publish_time": latency_summary(self.publish_time),
                "budget": latency_summary(self.budget, low=True),
                "behind_schedule_steps": int(np.sum(np.asarray(self.budget) <= 0))}


@dc.dataclass
class _Seen:
    """The utime of the latest message per channel, and the wrenches' and pose's values."""

    status: int = -1
    wrench: list[int] = dc.field(default_factory=lambda: [-1, -1])
    pose: int = -1
    wrench_value: np.ndarray = dc.field(default_factory=lambda: np.zeros(WRENCH_SIZE))
    pose_value: np.ndarray = dc.field(default_factory=lambda: np.r_[1.0, np.zeros(6)])


class ControllerLoop(_Loop):
    """The controller's loop (``dualarm control``): one tick per status, one command back."""

    def __init__(self, program: Program, lcm: DrakeLcm, say: Say = _stderr,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(program, lcm, say, clock)
        self.seen = _Seen()
        self._wrench = program.diagram.GetInputPort("wrist_wrench")
        self._pose = program.diagram.GetInputPort("object_pose")
        self._command_publisher = program.publishers["command"]
        self._command_context = self._command_publisher.GetMyContextFromRoot(self.context)
        self._warm_up()
        self.k = -1
        self.ticks = 0
        self.skipped = 0
        self.invalid_messages = 0
        self.latency: list[float] = []
        self.arrivals: list[float] = []
        self.answer: list[float] = []
        """Per answered status k >= 1: wall seconds from its arrival (its callback) to the
        publish of its command (the controller's answer time)."""
        self.compute: list[float] = []
        """Per answered status k >= 1: wall seconds from the last of its messages (its
        tick's start) to the publish (the tick and the command's encoding alone)."""
        self.first_answer_s: float | None = None
        self.last_status_wall: float | None = None
        self.started_wall: float | None = None
        self.stop_reason = ""
        self.stop_time: float | None = None
        ch = self.channels
        self._subs = [lcm.Subscribe(ch.status, self._on_status),
                      lcm.Subscribe(ch.telemetry, self._on_telemetry),
                      lcm.Subscribe(ch.object_pose, self._on_pose)]
        for k, channel in enumerate(ch.wrench):
            self._subs.append(lcm.Subscribe(channel, lambda d, k=k: self._on_wrench(k, d)))

    def _warm_up(self) -> None:
        """A few ticks on a throwaway context: the first tick of a fresh diagram costs tens
        of ms (measured: docs/lcm.md, "Measured here"), which would make the first real
        command late enough for the cabinets' watchdog (``command_expire_s``) to hold."""
        diagram = self.program.diagram
        context = diagram.CreateDefaultContext()
        diagram.GetInputPort("wrist_wrench").FixValue(context, np.zeros(WRENCH_SIZE))
        diagram.GetInputPort("object_pose").FixValue(context, np.r_[1.0, np.zeros(6)])
        warm = Simulator(diagram, context)
        warm.Initialize()
        warm.AdvanceTo(3 * self.period)

    def _decode(self, message_type, data: bytes, read=None):
        """``message_type.decode(data)`` (and ``read`` of it, when given), or None, counted
        in ``invalid_messages``, when the bytes are not such a message."""
        try:
            msg = message_type.decode(data)
            return msg if read is None else (msg, read(msg))
        except (ValueError, IndexError, OSError):
            self.invalid_messages += 1
            return None

    def _on_status(self, data: bytes) -> None:
        msg = self._decode(lcmt_iiwa_status, data)
        if msg is None:
            return
        on_period = utime(round(msg.utime / (1e6 * self.period)) * self.period) == msg.utime
        if msg.num_joints != PAIR_JOINTS or not on_period:
            self.invalid_messages += 1  # not two arms, or not on the control period
            return
        # Only a valid status reaches the diagram's subscriber (on its private bus): Drake's
        # receiver would throw on a malformed one.
        self.program.status_bus.Publish(self.channels.status, data)
        self.program.status_bus.HandleSubscriptions(0)
        self.seen.status = int(msg.utime)
        self.last_status_wall = self.clock()
        self.arrivals.append(self.last_status_wall)

    def _on_telemetry(self, data: bytes) -> None:
        msg = self._decode(lcmt_iiwa_status_telemetry, data)
        if msg is None:
            return
        self.latency.append(1e-6 * (time.time_ns() // 1000 - msg.host_utime))

    def _on_wrench(self, k: int, data: bytes) -> None:
        decoded = self._decode(lcmt_force_torque, data, wrench_of)
        if decoded is None:
            return
        msg, value = decoded
        self.seen.wrench_value[N_TWIST * k:N_TWIST * (k + 1)] = value
        self.seen.wrench[k] = int(msg.timestamp)

    def _on_pose(self, data: bytes) -> None:
        decoded = self._decode(lcmt_scope, data, pose_of)
        if decoded is None:
            return
        msg, value = decoded
        self.seen.pose_value = value
        self.seen.pose = int(msg.utime)

    def ready(self) -> int | None:
        """The step of a new status whose wrenches and pose have all arrived, else None."""
        u = self.seen.status
        if u < 0 or self.seen.pose != u or any(w != u for w in self.seen.wrench):
            return None
        k = int(round(u / (1e6 * self.period)))
        return k if k > self.k else None

    def tick(self, k: int) -> None:
        """Latch the messages of status k, take the tick that sees them, send the command."""
        if self.k < 0 and k != 0:
            raise ConnectionError(f"control: the station is already running (first status "
                                  f"at t = {k * self.period:.4g} s); restart the station")
        start = self.clock()
        for sub, sub_context in self._subscribers:
            sub.ExecuteForcedEvents(sub_context)
        self._wrench.FixValue(self.context, self.seen.wrench_value)
        self._pose.FixValue(self.context, self.seen.pose_value)
        if self.k < 0:
            # (The sensor noise and the offset start are the station's: nothing to seed.)
            self.simulator.Initialize()  # logs sample 0; the command is the initial torque
            self.started_wall = self.clock()
        else:
            self.skipped += k - self.k - 1
            self.simulator.AdvanceTo(k * self.period)
        self._command_publisher.ForcedPublish(self._command_context)
        sent = self.clock()
        if self.k < 0:
            self.first_answer_s = sent - self.last_status_wall
        else:
            self.answer.append(sent - self.last_status_wall)
            self.compute.append(sent - start)
        self.k = k
        self.ticks += 1

    @property
    def done(self) -> bool:
        """Whether the status of the scenario's last step has been answered."""
        return self.k >= self.steps

    def run(self, should_stop: Callable[[], object] | None = None) -> Logs:
        """Answer statuses until the scenario's duration, a lost station or a stop request;
        returns the logs (``complete`` False for the last two). Waits up to
        ``lcm.startup_timeout_s`` for the first status."""
        start = self.clock()
        startup_timeout_s = self.config.startup_timeout_s
        while not self.done:
            why = should_stop() if should_stop is not None else None
            if why:
                self.stop_reason = f"interrupted: {why if isinstance(why, str) else 'stop'}"
                break
            self.lcm.HandleSubscriptions(10)
            k = self.ready()
            if k is not None:
                self.tick(k)
                continue
            now = self.clock()
            if self.k < 0:
                if now - start > startup_timeout_s:
                    raise TimeoutError(f"control: no status on {self.channels.status} within "
                                       f"{startup_timeout_s:g} s")
                continue
            if now - self.last_status_wall > self.config.station_timeout_s:
                self.stop_reason = (f"station_lost: no status on {self.channels.status} for "
                                    f"{self.config.station_timeout_s:g} s")
                break
        return self.logs()

    def logs(self) -> Logs:
        """The controller's logs as ``simulate`` returns them (``dualarm run``'s arrays)."""
        t_stop = max(self.k, 0) * self.period
        arrays = (self.program.read_logs(self.simulator.get_context()) if self.k >= 0
                  else {"t": np.zeros(0)})
        wall = self.clock() - self.started_wall if self.started_wall is not None else 0.0
        logs = Logs(arrays=arrays, wall_time_s=wall, station=self.program.station,
                    object_motion=self.program.object_motion)
        if self.stop_reason or not self.done:
            logs.complete = False
            logs.stopped_by = self.stop_reason.split(":")[0] or "station_lost"
            logs.stop_time_s = t_stop
            logs.stop_reason = f"{self.stop_reason or 'stopped'} at t = {t_stop:.6g} s"
        return logs

    def summary(self) -> dict:
        """Latency (station's wall clock at the status to its arrival here; one host) and
        jitter of the status arrivals, statuses skipped; the answer time (a status's
        arrival to its command's publish, statuses k >= 1; status 0's apart: it initializes
        the controller) and the tick's share of it (``compute``)."""
        gaps = np.diff(self.arrivals) if len(self.arrivals) > 1 else np.zeros(0)
        first = self.first_answer_s
        return {"statuses_answered": self.ticks, "statuses_skipped": self.skipped,
                "invalid_messages": self.invalid_messages,
                "controller_path": self.program.controller_path,
                "answer_time": latency_summary(self.answer),
                "compute_time": latency_summary(self.compute),
                "first_answer_ms": None if first is None else 1e3 * first,
                "one_way_latency": latency_summary(self.latency),
                "arrival_jitter_ms": float(1e3 * np.std(gaps)) if len(gaps) else None}


REPLAY_ARRAYS = {"q": PAIR_JOINTS, "v": PAIR_JOINTS, "quat_obj": 4, "p_obj": 3,
                 "wrist_wrench": WRENCH_SIZE, "tau_cabinet": PAIR_JOINTS,
                 "tau_applied": PAIR_JOINTS}
"""What ``ReplayLoop`` reads of a station's ``log.npz`` (besides ``t``), and its columns."""


def status_message(q: np.ndarray, v: np.ndarray, tau_commanded: np.ndarray,
                   tau_measured: np.ndarray, utime_us: int) -> lcmt_iiwa_status:
    """Both arms' ``lcmt_iiwa_status`` as the station's ``IiwaStatusSender`` fills it in
    torque-only mode: the commanded position is the measured one, no external torque."""
    msg = lcmt_iiwa_status()
    msg.utime, msg.num_joints = int(utime_us), PAIR_JOINTS
    q = [float(x) for x in q]
    msg.joint_position_measured = q
    msg.joint_position_commanded = q
    msg.joint_position_ipo = [math.nan] * PAIR_JOINTS
    msg.joint_velocity_estimated = [float(x) for x in v]
    msg.joint_torque_commanded = [float(x) for x in tau_commanded]
    msg.joint_torque_measured = [float(x) for x in tau_measured]
    msg.joint_torque_external = [0.0] * PAIR_JOINTS
    return msg


class ReplayLoop:
    """A recorded station log's messages, published at the control period (``dualarm
    replay``): status k (the logged q, v and torques of sample k), both wrists' readings,
    the cube's pose and the telemetry, as ``StationLoop.publish`` sends them, on the wall
    clock's schedule (one period / ``realtime_rate`` a status) whatever the commands say.
    So the controller's answer time is measured without the station's step. As the
    station, it repeats status 0 until the controller answers it, and counts the commands
    that came back: on time (before the next status went out), late, or never.
    """

    def __init__(self, arrays: dict[str, np.ndarray], scenario: Scenario, lcm: DrakeLcm,
                 say: Say = _stderr, clock: Callable[[], float] = time.monotonic) -> None:
        self.lcm, self.say, self.clock = lcm, say, clock
        self.config = scenario.lcm
        self.channels = Channels.of(self.config)
        self.period = scenario.control_period
        self.arrays = arrays
        samples = len(arrays["t"])
        self.steps = min(samples - 1, int(round(scenario.duration / self.period)))
        self.k = 0
        self.published_wall = np.full(self.steps + 1, np.nan)
        self.command_wall = np.full(self.steps + 1, np.nan)
        self.lateness: list[float] = []
        self.invalid_commands = 0
        self.started_wall: float | None = None
        self._subscription = lcm.Subscribe(self.channels.command, self._on_command)

    def _on_command(self, data: bytes) -> None:
        wall = self.clock()
        msg = command_of(data)
        if msg is None:
            self.invalid_commands += 1
            return
        k = int(round(msg.utime / (1e6 * self.period)))
        if msg.num_torques != PAIR_JOINTS or not 0 <= k <= self.steps:
            self.invalid_commands += 1
        elif np.isnan(self.command_wall[k]):
            self.command_wall[k] = wall

    def publish(self, k: int) -> None:
        """The messages of sample k, in ``StationLoop.publish``'s order."""
        a, u = self.arrays, utime(k * self.period)
        w = a["wrist_wrench"][k]
        for j, channel in enumerate(self.channels.wrench):
            self.lcm.Publish(channel, wrench_message(w[N_TWIST * j:N_TWIST * (j + 1)], u)
                             .encode())
        self.lcm.Publish(self.channels.object_pose,
                         pose_message(np.r_[a["quat_obj"][k], a["p_obj"][k]], u).encode())
        self.lcm.Publish(self.channels.status, status_message(
            a["q"][k], a["v"][k], a["tau_cabinet"][k], a["tau_applied"][k], u).encode())
        tele = lcmt_iiwa_status_telemetry()
        tele.iiwa_utime = u
        tele.host_utime = time.time_ns() // 1000
        tele.estimated_dt_host_minus_iiwa = tele.host_utime - tele.iiwa_utime
        self.lcm.Publish(self.channels.telemetry, tele.encode())
        self.published_wall[k] = self.clock()

    def _until(self, deadline: float) -> None:
        """Handle commands until the wall clock reaches ``deadline`` (sleeping in steps of
        at most 0.2 ms below the last millisecond: ``HandleSubscriptions`` waits whole
        milliseconds)."""
        self.lcm.HandleSubscriptions(0)
        while (left := deadline - self.clock()) > 0:
            if left > 2e-3:
                self.lcm.HandleSubscriptions(int(1e3 * left) - 1)
            else:
                time.sleep(min(left, 2e-4))
                self.lcm.HandleSubscriptions(0)

    def run(self, should_stop: Callable[[], object] | None = None) -> dict:
        """Every status of the log (up to the scenario's duration); returns ``summary()``.
        Waits up to ``lcm.startup_timeout_s`` for the answer to status 0."""
        give_up = self.clock() + self.config.startup_timeout_s
        while np.isnan(self.command_wall[0]):
            if self.clock() > give_up:
                raise TimeoutError(f"replay: no command on {self.channels.command} within "
                                   f"{self.config.startup_timeout_s:g} s of the first status")
            if should_stop is not None and should_stop():
                return self.summary(stopped="interrupted")
            self.publish(0)
            self._until(self.clock() + self.period)
        self.say("replay: the controller answered; replaying")
        pace = self.period / self.config.realtime_rate
        self.started_wall = start = self.clock()
        for k in range(1, self.steps + 1):
            due = start + k * pace
            self._until(due)
            self.lateness.append(self.clock() - due)
            self.publish(k)
            self.k = k
            if should_stop is not None and should_stop():
                return self.summary(stopped="interrupted")
        # The last status again until it is answered (UDP: a controller that lost its core
        # for a while may have lost the messages queued meanwhile), for up to half the
        # controller's station_timeout_s, then a last wait for late answers.
        give_up = self.clock() + self.config.station_timeout_s / 2
        while np.isnan(self.command_wall[self.steps]) and self.clock() < give_up:
            self._until(self.clock() + pace)
            if np.isnan(self.command_wall[self.steps]):
                self.publish(self.steps)
        self._until(self.clock() + max(pace, 0.05))
        return self.summary()

    def summary(self, stopped: str = "") -> dict:
        """Statuses sent; commands back on time (before the next status), late or missing;
        the round trip (status out to its command in); the replay's own lateness against
        its schedule; the pace achieved."""
        n = self.k
        wall = (self.clock() - self.started_wall) if self.started_wall is not None else 0.0
        answered = ~np.isnan(self.command_wall[1:n + 1])
        on_time = answered.copy()
        on_time[:-1] &= self.command_wall[1:n] < self.published_wall[2:n + 1]
        round_trip = (self.command_wall[1:n + 1] - self.published_wall[1:n + 1])[answered]
        return {"complete": not stopped and n >= self.steps, "stopped_by": stopped,
                "statuses": n, "answered": int(answered.sum()),
                "answered_on_time": int(on_time.sum()),
                "unanswered": int(n - answered.sum()),
                "invalid_commands": self.invalid_commands,
                "round_trip": latency_summary(list(round_trip)),
                "replay_lateness": latency_summary(self.lateness),
                "wall_time_s": wall,
                "realtime_rate_achieved": n * self.period / wall if wall > 0 else None}


def lock_step(station: StationLoop, controller: ControllerLoop, lcm: DrakeLcm) -> None:
    """Run both loops to the end in this thread over one ``memq://`` bus: status k out, its
    answer back, step; raises RuntimeError if a message does not arrive."""
    station.simulator.Initialize()
    station.started_wall = station.clock()
    while True:
        station.publish()
        lcm.HandleSubscriptions(0)
        k = controller.ready()
        if k is None:
            raise RuntimeError(f"lock-step: status {station.k} did not reach the controller")
        controller.tick(k)
        if station.k >= station.steps:
            return
        lcm.HandleSubscriptions(0)
        if not station.answered():
            raise RuntimeError(f"lock-step: no command for status {station.k}")
        station.advance()


def replay_lock_step(replay: ReplayLoop, controller: ControllerLoop, lcm: DrakeLcm) -> None:
    """Every status of ``replay`` to ``controller`` in this thread over one ``memq://`` bus,
    each answered before the next goes out; raises RuntimeError if a message does not
    arrive."""
    for k in range(replay.steps + 1):
        replay.publish(k)
        replay.k = k
        lcm.HandleSubscriptions(0)
        if controller.ready() != k:
            raise RuntimeError(f"replay: status {k} did not reach the controller")
        controller.tick(k)
        lcm.HandleSubscriptions(0)
        if np.isnan(replay.command_wall[k]):
            raise RuntimeError(f"replay: no command for status {k}")


def memq_loops(scenario: Scenario, controller_path: str = "auto"
               ) -> tuple[DrakeLcm, StationLoop, ControllerLoop]:
    """Both programs of ``scenario`` on one ``memq://`` bus, in lock-step mode (the
    controller's tick: ``controller_path``, ``make_controller_program``'s)."""
    from pydrake.lcm import DrakeLcmParams

    scenario = dc.replace(scenario, lcm=dc.replace(
        scenario.lcm, lcm_buses={scenario.lcm.lcm_bus: DrakeLcmParams(lcm_url="memq://")},
        lock_step=True))
    lcm = DrakeLcm("memq://")
    return (lcm, StationLoop(make_station_program(scenario, lcm), lcm),
            ControllerLoop(make_controller_program(scenario, lcm, controller_path), lcm))


def run_lock_step(scenario: Scenario, controller_path: str = "auto"
                  ) -> tuple[Logs, dict, dict]:
    """The station and the controller in one process over ``memq://``, in lock-step: the
    controller's logs, the station's summary and the controller's summary."""
    lcm, station, controller = memq_loops(scenario, controller_path)
    lock_step(station, controller, lcm)
    return controller.logs(), station.summary(), controller.summary()


__all__ = ["ControllerLoop", "ReplayLoop", "StationLoop", "latency_summary", "lock_step",
           "memq_loops", "replay_lock_step", "run_lock_step", "status_message"]
