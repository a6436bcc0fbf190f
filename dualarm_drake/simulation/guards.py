"""Run-time guards: a Simulator monitor that stops a run gone wrong, with the reason and time.

``GuardMonitor`` is installed by ``simulate`` with ``Simulator.set_monitor``. Drake calls it
after ``Initialize`` and after every plant step; it reads the plant state, the applied
actuation and the sensing outputs from the diagram context, the subsystems' contexts found from
the root with ``GetMyContextFromRoot`` (nothing in the diagram changes)
and returns ``EventStatus.ReachedTermination`` when a guard trips, so ``AdvanceTo`` returns
early with every logger holding its samples up to that moment. On the fused controller path,
when every plant step is a tick, the same checks run in the tick's compiled code on its own
arrays (``tick_guards``), Python runs only when one trips, and a monitor is installed then to
end the run after the step: the same trips at the same times with the same logs
(tests/test_fused.py).

Guards (bounds from ``Scenario.guards``, ``GuardConfig``):

- ``non_finite``: a NaN/inf in the plant state or the applied torque. Checked every plant
  step and always, even with ``guards.enabled: false``: such a result is never meaningful.
- every control tick, when ``guards.enabled``:
  - ``joint_limit``: a joint within ``joint_limit_margin_rad`` of its position limit (margin 0:
    at the limit, to 1e-6 rad; the SAP plant holds joints at their limits, so reaching one
    means the controller is no longer tracking);
  - ``object_error``: the cube farther than ``max_object_error_m`` from its desired path
    (tracking controllers with an object trajectory: circle or hold);
  - ``internal_force``: the force part of either arm's internal force F_eI (eq. 16) above
    ``max_internal_force_N``;
  - ``grasp_lost``: a sensed wrist force (the weld constraint's force on the cube) above
    ``max_weld_force_N``, or the cube moved more than ``max_grasp_slip_m`` relative to a tool
    since the start (a weld that does not hold; on the friction grasp, ``station.grasp:
    friction``, the cube sliding or falling out of the pads: free fall covers the 1 cm
    default in 45 ms).

A trip's reason reads ``"<guard>: <what> at t = <time> s"``.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from pydrake.systems.framework import Context, EventStatus

from dualarm_drake.control import kernels as K
from dualarm_drake.control.fused import TickGuards, guard_params, tick_slices
from dualarm_drake.robot.arms import arm_description
from dualarm_drake.scenario.schema import Scenario

if TYPE_CHECKING:
    from dualarm_drake.simulation.diagram import DualArmDiagram

LIMIT_TOL_RAD = 1e-6
"""A joint "reaches" its limit within this (the SAP limit constraint is compliant)."""
_EMPTY = np.zeros(0)


@dc.dataclass
class Trip:
    """A tripped guard: which, what it saw, and the simulated time [s]."""

    guard: str
    what: str
    time: float

    @property
    def reason(self) -> str:
        """``"<guard>: <what> at t = <time> s"``."""
        return f"{self.guard}: {self.what} at t = {self.time:.6g} s"


class GuardMonitor:
    """``Simulator.set_monitor`` callable checking ``scenario.guards`` on ``built``'s context.

    ``trip`` holds the first tripped guard (None while the run is healthy).
    """

    def __init__(self, built: DualArmDiagram, scenario: Scenario,
                 root_context: Context) -> None:
        self.config = scenario.guards
        self.trip: Trip | None = None
        self._diagram = built.diagram
        station = built.station
        plant = self._plant = station.plant
        self._pc = plant.GetMyContextFromRoot(root_context)
        self._actuation = plant.get_actuation_input_port()
        nq = plant.num_positions()
        names = plant.GetPositionNames(add_model_instance_prefix=True, always_add_suffix=False)
        vnames = plant.GetVelocityNames(add_model_instance_prefix=True, always_add_suffix=False)
        self._joint_names = joint_names = arm_description(station.config).joint_names()
        self._torque = tick_slices(len(joint_names) // 2)["torque"]
        for k, (i, j) in enumerate(zip(station.q_index, station.v_index, strict=True)):
            names[i] = vnames[j] = joint_names[k]
        self._state_names = [f"q[{n}]" for n in names] + [f"v[{n}]" for n in vnames]
        self._nq = nq
        self._qi = np.asarray(station.q_index)
        self._upper = plant.GetPositionUpperLimits()[self._qi]
        self._lower = plant.GetPositionLowerLimits()[self._qi]
        self._period = scenario.control_period
        self._tick = -1
        # Signals are found by system and port name in the controller Diagram, so the
        # guards do not depend on how it is wired; ``armed`` lists the guards this diagram
        # can evaluate.
        controller = built.controller
        d = controller.diagram
        self._obj = station.object_body
        # One evaluation of the sensing bundle [F_A, F_B, F_eI, p_obj_est] per tick, and the
        # tool poses from the controller's shared model evaluation of this state (the next
        # control tick reuses it), not from more plant queries; found by the names the
        # controller gives, so the guards do not depend on how it is wired.
        signals = {}
        d_context = d.GetMyContextFromRoot(root_context)
        for key, port in controller.guard_signals.items():
            signals[key] = (d.GetOutputPort(port), d_context)
        self._F = signals.get("bundle") if self._obj is not None else None
        self._model = signals.get("model")
        # The desired path is a pure function of time, evaluated by the guard kernel from the
        # trajectory's parameters (its output port looks one plant step ahead for the
        # controller).
        self._p_obj_d = built.object_motion if self._obj is not None else None
        self._traj = _EMPTY
        if self._p_obj_d is not None and controller.trajectory_params is not None:
            self._traj = np.asarray(controller.trajectory_params, float)
            if self._traj.size != K.TRAJ_SIZE:
                raise ValueError("guards: the trajectory's parameters are not an object path")
        self.armed = ["non_finite"]
        if self.config.enabled:
            self.armed.append("joint_limit")
            if self._p_obj_d is not None:
                self.armed.append("object_error")
            if self._F is not None:
                self.armed += ["internal_force", "grasp_lost (weld force)"]
            if self._obj is not None:
                self.armed.append("grasp_lost (slip)")
        if self._obj is not None:
            ctx = plant.CreateDefaultContext()
            X_WO = plant.EvalBodyPoseInWorld(ctx, self._obj)
            self._p_TO = np.array([
                (plant.EvalBodyPoseInWorld(ctx, station.tools[a]).inverse() @ X_WO)
                .translation() for a in ("iiwa_a", "iiwa_b")])
            self._p_obj_index = np.arange(4, 7) + self._obj.floating_positions_start()
        self._obj_start = int(self._p_obj_index[0]) if self._obj is not None else -1
        if self._obj is None:
            self._p_TO = np.zeros((2, 3))
        # [last checked tick, the guards' quantities]: one array, which the fused tick's
        # compiled guards (``fused.tick_guards``) update as ``check`` does.
        self._state = np.zeros(1 + K.GUARD_SIZE)
        self._last_tick, self._out = self._state[:1], self._state[1:]
        self._last_tick[0] = -1.0
        g = self.config
        self._cfg = np.array([float(g.enabled), self._period,
                              g.joint_limit_margin_rad + LIMIT_TOL_RAD, g.max_object_error_m,
                              g.max_internal_force_N, g.max_weld_force_N, g.max_grasp_slip_m])
        # Bound once: the monitor runs after every plant step, so each lookup counts.
        self._x_of = plant.GetPositionsAndVelocities
        self._tau_of = self._actuation.Eval
        self._ok = EventStatus.Succeeded()

    def __call__(self, root_context: Context) -> EventStatus:
        """The monitor: Succeeded, or ReachedTermination with the trip's reason."""
        if self.trip is None:
            self.trip = self.check(root_context.get_time())
            if self.trip is None:
                return self._ok
        return EventStatus.ReachedTermination(self._diagram, self.trip.reason)

    def check(self, t: float) -> Trip | None:
        """The first guard that trips at the context's current state (time ``t``), or None:
        non-finite values every call, the bounds once per control tick (``kernels.guard_step``
        and ``kernels.guard_bounds``, one compiled pass each)."""
        pc = self._pc
        return self._check(t, self._x_of(pc), self._tau_of(pc), self._signals)

    def tick_guards(self, on_trip: Callable[[int, float, np.ndarray, np.ndarray], None],
                    poll: Callable[[float], None] | None = None) -> TickGuards:
        """``check`` as a fused controller's tick runs it (``fused.tick_guards``, compiled,
        on the plant state of time t and the tick's state, whose torque is the one applied):
        ``on_trip(code, t, x, tick)`` runs when a guard trips (``tick_trip`` gives its
        Trip), ``poll(t)`` after every healthy tick."""
        params = guard_params(self._cfg, self._obj_start, self._traj, self._p_TO,
                              self._lower, self._upper)
        return TickGuards(params, self._qi.astype(np.int64), self._state, on_trip, poll)

    def tick_trip(self, code: int, t: float, x: np.ndarray, tick: np.ndarray) -> Trip:
        """The Trip of ``tick_guards``' ``code`` on a tick's arrays."""
        return self._trip(code, x, tick[self._torque], t)

    def _signals(self) -> tuple[np.ndarray, np.ndarray]:
        """The sensing bundle and the flat model evaluation of the context's state."""
        bundle = self._F[0].Eval(self._F[1]) if self._F is not None else _EMPTY
        model = self._model[0].Eval(self._model[1]) if self._model is not None else _EMPTY
        return bundle, model

    def _check(self, t: float, x: np.ndarray, tau: np.ndarray, signals) -> Trip | None:
        out = self._out
        code = K.guard_step(x, tau, t, self._cfg, self._last_tick, out)
        if code == 0:
            return None
        if code == K.GUARD_DUE:
            bundle, model = signals()
            code = K.guard_bounds(x, t, self._qi, self._lower, self._upper, self._cfg,
                                  self._obj_start, self._traj, bundle, model, self._p_TO, out)
            if code == 0:
                return None
        return self._trip(code, x, tau, t)

    def _trip(self, code: int, x: np.ndarray, tau: np.ndarray, t: float) -> Trip:
        """The Trip of a guard kernel's code (``kernels.guard_step``), its quantities in
        ``self._out``."""
        g, out = self.config, self._out
        i = int(out[0])
        if code == 1:
            return Trip("non_finite", f"plant state {self._state_names[i]} is {x[i]}", t)
        if code == 2:
            return Trip("non_finite", f"torque[{self._joint_names[i]}] is {tau[i]}", t)
        if code == 3:
            q = x[self._qi[i]]
            within = "reached its limit" if not g.joint_limit_margin_rad else (
                f"came within guards.joint_limit_margin_rad = {g.joint_limit_margin_rad:g} "
                "of its limit")
            return Trip("joint_limit", f"joint {self._joint_names[i]} at {q:.4f} rad {within} "
                        f"(limits [{self._lower[i]:.4f}, {self._upper[i]:.4f}] rad)", t)
        if code == 4:
            return Trip("object_error", f"the cube is {out[1]:.4g} m from its desired path "
                        f"(guards.max_object_error_m = {g.max_object_error_m:g})", t)
        arm = "AB"[(code - 5) % 2]
        if code in (5, 6):
            return Trip("internal_force", f"arm {arm}'s internal force |F_eI| is "
                        f"{out[code - 3]:.4g} N (guards.max_internal_force_N = "
                        f"{g.max_internal_force_N:g})", t)
        if code in (7, 8):
            return Trip("grasp_lost", f"arm {arm}'s wrist (weld) force is "
                        f"{out[code - 3]:.4g} N (guards.max_weld_force_N = "
                        f"{g.max_weld_force_N:g})", t)
        return Trip("grasp_lost", f"the cube slipped {out[code - 3]:.4g} m relative "
                    f"to arm {arm}'s tool (guards.max_grasp_slip_m = "
                    f"{g.max_grasp_slip_m:g})", t)
