"""simulate(scenario) -> Logs (the loggers' arrays; ``analysis.logs.derive_logs`` adds the
arrays computed from them). No file I/O here.

A run that goes wrong is not lost: a tripped guard (guards.py), a solver error from
``AdvanceTo`` or a stop request (``should_stop``: a signal, a cancelled sweep) ends it early
with ``Logs.complete = False``, ``Logs.stop_reason`` (``"<guard>: <what> at t = <time> s"``)
and the logs up to that moment.
"""

from __future__ import annotations

import dataclasses as dc
import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import Simulator, SimulatorStatus
from pydrake.systems.framework import Context, EventStatus

from dualarm_drake.control.fused import FusedController
from dualarm_drake.model.feasibility import validate_scenario
from dualarm_drake.scenario.schema import Scenario
from dualarm_drake.simulation.diagram import DualArmDiagram, make_diagram
from dualarm_drake.simulation.guards import GuardMonitor, Trip
from dualarm_drake.station.station import Station

RUN_ERRORS = (RuntimeError, ArithmeticError, ValueError)
"""Errors from ``AdvanceTo`` that end a run as incomplete (SAP not converging, a singular
matrix, a NaN reaching Drake) rather than as a traceback; others are bugs and propagate."""


class IncompleteRunError(RuntimeError):
    """A run that had to be complete (``dualarm reproduce``) stopped early."""


@dc.dataclass
class Logs:
    """Arrays sampled at the control period (see README, "log.npz"), plus run facts."""

    arrays: dict[str, np.ndarray]
    complete: bool = True
    stop_reason: str = ""
    """Why an incomplete run stopped: ``"<guard>: <what> at t = <time> s"``."""
    wall_time_s: float = 0.0
    cpu_time_s: float = 0.0
    """The simulating thread's CPU seconds over the same stretch as ``wall_time_s``."""
    stopped_by: str = ""
    """The guard that stopped the run (``non_finite``, ``joint_limit``, ``object_error``,
    ``internal_force``, ``grasp_lost``), ``solver`` or ``interrupted`` (``should_stop``); empty
    for a complete run."""
    stop_time_s: float | None = None
    station: Station | None = dc.field(default=None, repr=False, compare=False)
    """The station that ran (``analysis.logs.derive_logs`` computes arrays with it)."""
    object_motion: Callable | None = dc.field(default=None, repr=False, compare=False)
    """t -> the desired object (p, v, a), for ``p_obj_d`` (None without an object path)."""
    controller_path: str = "blocks"
    """How the controller ran each tick (``control.controller.CONTROLLER_PATHS``)."""

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]

    def __contains__(self, key: str) -> bool:
        return key in self.arrays

    @property
    def t(self) -> np.ndarray:
        """Sample times [s]."""
        return self.arrays["t"]


def collect_logs(built: DualArmDiagram, context) -> dict[str, np.ndarray]:
    """Read every logger into N x k arrays with a shared time vector ``t`` (the raw logs:
    ``analysis.logs.derive_logs`` adds the arrays computed from them)."""
    arrays = built.read_logs(context)
    n = min(len(a) for a in arrays.values())
    return {k: v[:n] for k, v in arrays.items()}


def ticks_every_step(scenario: Scenario) -> bool:
    """Whether every plant step is a control tick whose torque the plant applies at once
    (control period = plant step, no control delay): then a fused controller's tick can run
    the guards that the Simulator monitor otherwise runs after every step."""
    h = scenario.station.plant_config.time_step
    return (abs(scenario.control_period - h) <= 1e-12 * h
            and scenario.control_delay_ticks == 0)


StopRequest = Callable[[], "bool | str | None"]
"""``should_stop()``: falsy to go on; True, or a short reason such as ``"SIGINT"``, to stop."""


class StopWatch:
    """The guards, then the caller's stop request: after every plant step as the Simulator
    monitor, or inside every tick of a fused controller (``arm_tick``) when every plant step
    is a tick, so that no Python runs between the ticks while the run is healthy.

    ``trip`` is the guard trip or the ``interrupted`` stop, whichever came first.
    """

    def __init__(self, guards: GuardMonitor, should_stop: StopRequest | None, diagram) -> None:
        self.guards = guards
        self.should_stop = should_stop
        self._diagram = diagram
        self.trip: Trip | None = None
        self._ok = EventStatus.Succeeded()
        self._simulator: Simulator | None = None

    def __call__(self, root_context: Context) -> EventStatus:
        """Succeeded, or ReachedTermination with the trip's reason."""
        status = self.guards(root_context)
        if self.trip is None:
            self.trip = self.guards.trip
            if self.trip is None:
                if not self._stop_requested(root_context.get_time()):
                    return status
        return EventStatus.ReachedTermination(self._diagram, self.trip.reason)

    def arm_tick(self, fused: FusedController, simulator: Simulator) -> None:
        """Run the guards and the stop request in ``fused``'s tick (``set_guards``); no
        Simulator monitor until a tick trips, then ``after_tick`` ends the run at the end of
        that step, after its logs are written, as the full monitor would."""
        self._simulator = simulator
        poll = self._poll if self.should_stop is not None else None
        fused.set_guards(self.guards.tick_guards(self._tripped, poll))

    def _tripped(self, code: int, t: float, x: np.ndarray, tick: np.ndarray) -> None:
        if self.trip is None:
            self.trip = self.guards.tick_trip(code, t, x, tick)
            self._simulator.set_monitor(self.after_tick)

    def _poll(self, t: float) -> None:
        if self.trip is None and self._stop_requested(t):
            self._simulator.set_monitor(self.after_tick)

    def after_tick(self, root_context: Context) -> EventStatus:
        """The Simulator monitor once a tick has tripped (``arm_tick``)."""
        if self.trip is None:
            return self._ok
        return EventStatus.ReachedTermination(self._diagram, self.trip.reason)

    def _stop_requested(self, t: float) -> bool:
        why = self.should_stop() if self.should_stop is not None else None
        if not why:
            return False
        what = why if isinstance(why, str) else "stop requested"
        self.trip = Trip("interrupted", what, t)
        return True


def simulate(
    scenario: Scenario,
    progress: Callable[[float, float], None] | None = None,
    validate: bool = True,
    should_stop: StopRequest | None = None,
    allow_unstable: bool = False,
    controller_path: str = "auto",
) -> Logs:
    """Run ``scenario`` for its duration (or until a guard trips) and return its logs.

    The scenario is validated first (``feasibility.validate_scenario``; ``validate=False`` for a
    caller that just did). ``progress(t, duration)`` is called about every 0.5 s of
    simulated time. ``should_stop()`` is polled after every plant step (keep it cheap: a flag
    read, or throttled by the caller); when it returns True or a reason string the run ends
    early with ``stopped_by = "interrupted"`` and
    ``stop_reason = "interrupted: <reason> at t = <time> s"``. ``controller_path``:
    ``make_diagram``'s (the logs are the same on every path).
    """
    if validate:
        # allow_unstable: run a squeeze loop that fails its stability check (guards stop it).
        validate_scenario(scenario, "scenario", allow_unstable=allow_unstable)
    built = make_diagram(scenario, controller_path)
    scenario = built.scenario  # every distribution drawn (stochastic.resolve)
    simulator = Simulator(built.diagram)
    context = simulator.get_mutable_context()
    built.prepare_context(context)  # seeded noise, offset start (diagram.prepare_context)
    monitor = StopWatch(GuardMonitor(built, scenario, context), should_stop, built.diagram)
    fused = built.controller.tick_system
    if fused is not None and ticks_every_step(scenario):
        monitor.arm_tick(fused, simulator)
    else:
        simulator.set_monitor(monitor)
    start, cpu_start = time.perf_counter(), time.thread_time()
    step = 0.5
    t = 0.0
    error = None
    # A diverging run overflows in the controllers before the non_finite guard stops it on
    # the inf/NaN that results: the guard's stop reason, not numpy's warnings, is what the
    # user sees.
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            simulator.Initialize()
            while monitor.trip is None and t < scenario.duration - 1e-12:
                t = min(scenario.duration, t + step)
                status = simulator.AdvanceTo(t)
                if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
                    break
                if progress is not None:
                    progress(t, scenario.duration)
    except RUN_ERRORS as err:
        message = " ".join(str(err).split()) or type(err).__name__
        error = (f"{type(err).__name__}: {message[:300]}", context.get_time())
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu_start
    stopped = monitor.trip is not None or error is not None
    if stopped and progress is not None:
        progress(context.get_time(), scenario.duration)  # where it stopped
    arrays = collect_logs(built, simulator.get_context())
    logs = Logs(arrays=arrays, wall_time_s=wall, cpu_time_s=cpu, station=built.station,
                object_motion=built.object_motion, controller_path=built.controller.path)
    if monitor.trip is not None:
        trip = monitor.trip
        logs.complete, logs.stop_reason = False, trip.reason
        logs.stopped_by, logs.stop_time_s = trip.guard, trip.time
    elif error is not None:
        logs.complete, logs.stopped_by, logs.stop_time_s = False, "solver", error[1]
        logs.stop_reason = f"solver: {error[0]} at t = {error[1]:.6g} s"
    return logs
