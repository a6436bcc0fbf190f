"""The tracking controller's per-tick path in one callback (``controller_path: fused``).

The block diagram (``controller_path: blocks``) evaluates each of the paper's blocks in its
own Python callback: the model, the wrist sensing (eq. 13-16), the trajectory (eq. 17-18),
the impedance's references (eq. 7, 21-23) and its admittance step (eq. 21), and the
sliding-mode law (eq. 24-29). Each crossing from Drake into Python costs more than the
block's compiled arithmetic. ``FusedController`` calls the same kernels, built from the
same block objects' parameters, from one periodic update: the shared blocks' in one compiled
pass (``tick_refs``), then the law's own kernel (whichever law it is: the law's block
supplies it), then the admittance step (``tick_admittance``). It keeps what the blocks'
ports served (torque, held values, sensing bundle, model evaluation) in its discrete state,
so Drake serves them to the plant, the loggers and the guards without Python. No equation
is written twice: the tick only calls the blocks' kernels, in the order the block diagram's
data flow implies, on the same inputs.
``tests/test_fused.py`` checks that both paths give the same logs, bit for bit.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Callable

import numba as nb
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context

from dualarm_drake.base.scratch import scratch
from dualarm_drake.base.systems import TickSystem
from dualarm_drake.control import kernels as K
from dualarm_drake.control.impedance import ObjectImpedance
from dualarm_drake.control.model import ModelEvaluator
from dualarm_drake.control.sensing import SENSING_PARAMS, WristSensing
from dualarm_drake.control.trajectory import ObjectTrajectory
from dualarm_drake.laws.base import model_value
from dualarm_drake.model.model_kernel import PARAM_WIDTH, model_eval
from dualarm_drake.robot.layouts import (
    N_ARM,
    N_WRENCH,
    SENSING,
    TARGETS,
    TARGETS_SIZE,
    layouts_for,
)
from dualarm_drake.station.wrist import (
    WRENCH_SIZE,
    pick_wrenches,
    reaction_forces_value,
)


def tick_layout(n_arm: int, law_state: int = 0) -> dict[str, int]:
    """``FusedController``'s one discrete state vector for arms of ``n_arm`` joints: what the
    law, the sensing, the impedance and the model evaluation of the block diagram hold or
    serve, in this order (``tick_offsets`` is its compiled twin), then the law's own state
    (``law_state`` entries, where it has one)."""
    lay = layouts_for(n_arm)
    out = {"torque": lay.n_q, "held": lay.HELD.size, "bundle": lay.SENSING.size,
           "xi": lay.XI.size, "model": lay.MODEL.size}
    if law_state:
        out["law"] = law_state
    return out


def tick_slices(n_arm: int, law_state: int = 0) -> dict[str, slice]:
    """``tick_layout``'s fields as slices of the tick vector."""
    out, lo = {}, 0
    for name, n in tick_layout(n_arm, law_state).items():
        out[name] = slice(lo, lo + n)
        lo += n
    return out


TICK_LAYOUT = tick_layout(N_ARM)
"""The iiwa14's ``tick_layout``."""
TICK_SLICES = tick_slices(N_ARM)
TICK_SIZE = sum(TICK_LAYOUT.values())
_F_EI, _F_EI_END = SENSING.slice("F_eI").start, SENSING.slice("F_eI").stop
_TARGETS = K.SAMPLE.offset(TARGETS.names[0])  # where the tools' targets start in a sample
_SENSING_SIZE, _XI_SIZE = SENSING.size, 2 * N_WRENCH
_IMP_FIXED = K.IMP_SIZE - 2 * N_ARM  # impedance_params without q_rest (its last field)


@nb.njit(cache=True)
def tick_offsets(n: int) -> tuple[int, int, int, int, int, int, int, int, int, int]:
    """Where ``tick_layout(n)``'s held, bundle, xi and model start; where the packed
    parameters' (``pack_params``) sensing, trajectory, impedance and period start, their
    size; and the model parameters' rows (n + 1)."""
    n_q = 2 * n
    held = n_q
    bundle = held + 4 * n_q  # layouts.HELD: four joint vectors
    xi = bundle + _SENSING_SIZE
    model = xi + _XI_SIZE
    p_sensing = 2 * (n + 1) * PARAM_WIDTH
    p_traj = p_sensing + SENSING_PARAMS
    p_imp = p_traj + K.TRAJ_SIZE
    p_flags = p_imp + _IMP_FIXED + n_q
    return held, bundle, xi, model, p_sensing, p_traj, p_imp, p_flags, p_flags + 1, n + 1


def params_size(n_arm: int) -> int:
    """``pack_params``' length for arms of ``n_arm`` joints."""
    return tick_offsets(n_arm)[8]


PARAMS_SIZE = params_size(N_ARM)
"""``tick_refs``' and ``tick_admittance``'s parameters, one vector (fewer arguments cross
into compiled code): the model's (2 x (n + 1) x ``PARAM_WIDTH``), the sensing's, the
trajectory's and the impedance's, then the control period. The law's are its own. (The
iiwa14's size; ``params_size`` for another arm.)"""


def pack_params(model: np.ndarray, sensing: np.ndarray, trajectory: np.ndarray,
                impedance: np.ndarray, period: float) -> np.ndarray:
    """The shared blocks' kernel parameters as one vector (``params_size``)."""
    packed = np.concatenate([np.asarray(model, float).ravel(), sensing, trajectory, impedance,
                             [float(period)]])
    expected = params_size(np.shape(model)[1] - 1)
    if packed.size != expected:
        raise ValueError(f"fused controller: {packed.size} parameters, expected {expected}")
    return packed


@nb.njit(cache=True)
def tick_refs(x: np.ndarray, index: np.ndarray, wrench: np.ndarray, t_target: float,
              params: np.ndarray, tick: np.ndarray, refs: np.ndarray,
              targets: np.ndarray, split: bool) -> None:
    """The shared blocks of one control tick on ``tick`` (``TICK_LAYOUT``, in place) and
    ``refs`` (``layouts.REFS``): ``model_eval`` (eq. 5-8) -> ``sensing_eval`` (eq. 13-16)
    -> ``object_sample`` (eq. 17-18, at ``t_target``; the tools' targets into ``targets``,
    ``layouts.TARGETS``) -> ``impedance_refs`` (eq. 7, 21-23, with this tick's xi).
    ``params``: ``pack_params``'; F_d is zero. ``split``: the model evaluation also fills
    C qdot and G (a law that reads G, ``Law.needs_split_model``). The arms' joint
    count is ``index``'s length / 4 (their positions and velocities)."""
    _, _BUNDLE, _XI, _MODEL, _P_MODEL, _P_TRAJ, _P_IMP, _P_FLAGS, _, rows = tick_offsets(
        index.shape[0] // 4)
    _P_SENSING = _P_MODEL
    model = tick[_MODEL:]
    bundle = tick[_BUNDLE:_XI]
    model_eval(x, index, params[:_P_MODEL].reshape((2, rows, PARAM_WIDTH)), split, model)
    K.sensing_eval(wrench, model, params[_P_SENSING:_P_TRAJ], bundle)
    K.object_sample(t_target, params[_P_TRAJ:_P_IMP], _TARGETS, targets)
    zero = scratch(N_WRENCH)  # F_d
    zero[:] = 0.0
    K.impedance_refs(model, targets, tick[_XI:_MODEL], bundle[_F_EI:_F_EI_END],
                     zero, params[_P_IMP:_P_FLAGS], refs)


@nb.njit(cache=True)
def tick_admittance(params: np.ndarray, tick: np.ndarray, n_arm: int) -> None:
    """``xi_step`` (eq. 21) of ``tick``'s xi in place over the control period, as
    ``ObjectImpedance`` steps its state, from this tick's F_eI; F_d is zero. ``n_arm``: the
    arms' joint count."""
    _, _BUNDLE, _XI, _MODEL, _, _, _P_IMP, _P_FLAGS, _, _ = tick_offsets(n_arm)
    xi = tick[_XI:_MODEL]
    zero = scratch(N_WRENCH)  # F_d
    zero[:] = 0.0
    K.xi_step(xi, tick[_BUNDLE + _F_EI:_BUNDLE + _F_EI_END], zero,
              params[_P_IMP:_P_FLAGS], params[_P_FLAGS], xi)


def guard_params(cfg: np.ndarray, obj_index: int, traj: np.ndarray, p_TO: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``kernels.guard_bounds``' constant arguments as one vector (``tick_guards`` reads it):
    [cfg (``kernels.GUARD_CFG_SIZE``), obj_index, len(traj), traj, p_TO (2 x 3), lower,
    upper]."""
    return np.concatenate([np.asarray(cfg, float), [float(obj_index), float(len(traj))],
                           np.asarray(traj, float), np.asarray(p_TO, float).ravel(),
                           np.asarray(lower, float), np.asarray(upper, float)])


@nb.njit(cache=True)
def tick_guards(x: np.ndarray, t: float, shared: np.ndarray, n_arm: int, gp: np.ndarray,
                q_index: np.ndarray, gs: np.ndarray) -> int:
    """The simulation's guards on one tick's arrays, as ``kernels.guard_step`` and
    ``kernels.guard_bounds`` check them on the diagram: the plant state ``x`` of time ``t``
    and ``shared`` (the tick's ``tick_layout`` fields up to the model's end, whose torque is
    the one applied). ``gp``: ``guard_params``; ``gs``: [last checked tick, the guards'
    quantities (``kernels.GUARD_SIZE``)], updated in place. Returns the guard kernels'
    code (0: healthy)."""
    n_q = 2 * n_arm
    _, bundle_at, xi_at, model_at, _, _, _, _, _, _ = tick_offsets(n_arm)
    cfg = gp[:K.GUARD_CFG_SIZE]
    code = K.guard_step(x, shared[:n_q], t, cfg, gs[:1], gs[1:])
    if code != K.GUARD_DUE:
        return code
    lo = K.GUARD_CFG_SIZE + 2
    n_traj = int(gp[lo - 1])
    traj = gp[lo:lo + n_traj]
    lo += n_traj
    p_TO = gp[lo:lo + 6].reshape((2, 3))
    lo += 6
    return K.guard_bounds(x, t, q_index, gp[lo:lo + n_q], gp[lo + n_q:lo + 2 * n_q], cfg,
                          int(gp[K.GUARD_CFG_SIZE]), traj, shared[bundle_at:xi_at],
                          shared[model_at:], p_TO, gs[1:])


@nb.njit(cache=True)
def tick_log(log: np.ndarray, at: np.ndarray, now: float, x: np.ndarray,
             shared: np.ndarray) -> None:
    """One tick of ``TickLog``'s rows (``log``: time, the plant state, the tick's logged
    fields; ``at``: [ticks so far]): the tick's own time, where the loggers sampled the
    state it reads, into row ``at``'s first column, and the state ``x`` with the tick's
    fields as this tick leaves them into row ``at`` + 1 (the next sample, of that state:
    ``controller._tracking_blocks``). Rows past the end are not written (``TickLog.read``
    refuses them); an empty ``log`` writes nothing."""
    j = at[0]
    rows = log.shape[0]
    if rows == 0:
        return
    if j < rows:
        log[j, 0] = now
    if j + 1 < rows:
        nx = x.shape[0]
        for i in range(nx):
            log[j + 1, 1 + i] = x[i]
        for i in range(log.shape[1] - 1 - nx):
            log[j + 1, 1 + nx + i] = shared[i]
    at[0] = j + 1


@nb.njit(cache=True)
def tick_finish(params: np.ndarray, shared: np.ndarray, n_arm: int, admit: bool,
                x: np.ndarray, t: float, gp: np.ndarray, q_index: np.ndarray,
                gs: np.ndarray, log: np.ndarray, log_at: np.ndarray, now: float) -> int:
    """The tick's last compiled pass: the admittance step (``tick_admittance``, where
    ``admit``), the tick's log rows (``tick_log``, at the tick's time ``now``), then the
    guards (``tick_guards``, where ``gp`` is not empty; else 0)."""
    if admit:
        tick_admittance(params, shared, n_arm)
    tick_log(log, log_at, now, x, shared)
    if gp.shape[0] == 0:
        return 0
    return tick_guards(x, t, shared, n_arm, gp, q_index, gs)


@dc.dataclass
class TickGuards:
    """The simulation's guards as the fused tick runs them (``tick_guards``): its compiled
    arguments, and the Python that runs only when needed.

    ``on_trip(code, t, x, tick)`` is called when a guard trips (``code``: the guard
    kernels'); ``poll(t)`` (optional) after every healthy tick (a stop request)."""

    params: np.ndarray
    """``guard_params``."""
    q_index: np.ndarray
    """The arms' joint positions in the plant state (int)."""
    state: np.ndarray
    """[last checked tick, quantities (``kernels.GUARD_SIZE``)]; the guards' own arrays."""
    on_trip: Callable[[int, float, np.ndarray, np.ndarray], None]
    poll: Callable[[float], None] | None = None


def next_sample_time(t: float, period: float) -> float:
    """The first time after ``t`` of a periodic event of ``period`` and offset 0, as Drake's
    LeafSystem computes it (``leaf_system_detail::GetNextSampleTime``), to the bit: where a
    run's last step ended there, the loggers sampled at its end."""
    next_k = math.ceil(t / period)
    next_t = 0.0 + next_k * period
    if next_t <= t:
        next_t = 0.0 + (next_k + 1) * period
    return next_t


class TickLog:
    """What VectorLogSinks of the plant state and of the tick's ``logged`` port would hold
    (period: the plant step, offset 0), written by the tick itself (``tick_log``): the same
    samples, bit for bit (``tests/test_fused.py``), without a logger's publish event a tick.

    The tick at time t_j reads the state of t_j + h, which the loggers sample at t_j + h
    with the tick's result: it writes that sample's values, and t_j as the time of the
    sample before (the loggers' own time value, the context's). ``read`` completes the last
    sample where the run's last step ended at the next sample time (a run that ends between
    two sample times has no sample at its end), as the loggers' publish at the end of each
    step would. ``streams`` gives one ``FindLog(context)`` object a stream, as
    ``read_arrays`` reads a VectorLogSink.

    Unlike a sink's log, which lives in its Context, a TickLog serves one run: the context
    whose ``Simulator.Initialize`` started it. Reading another context, or the same one
    after another ``Initialize``, raises (``make_diagram`` again for another run, as
    ``simulate`` does)."""

    def __init__(self, owner: FusedController, rows: np.ndarray, at: np.ndarray,
                 num_states: int, period: float) -> None:
        self._owner, self._rows, self._at = owner, rows, at
        self._nx, self._period = num_states, period

    def read(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(sample times (N), samples (N x (num_states + logged))) in the root ``context``."""
        self._owner.check_log_run(context)
        n = int(self._at[0])
        now = context.get_time()
        if n > self._rows.shape[0] - 1:
            raise RuntimeError(f"the tick's log holds {self._rows.shape[0]} samples; the run "
                               f"reached t = {now:g} s")
        if n == 0 or now == next_sample_time(float(self._rows[n - 1, 0]), self._period):
            # The last step ended at a sample time: the loggers sampled at its end.
            self._rows[n, 0] = now
            n += 1
        return self._rows[:n, 0], self._rows[:n, 1:]

    def streams(self) -> dict[str, _TickLogStream]:
        """``plant_state`` (the plant's state) and ``controller`` (the tick's ``logged``)."""
        return {"plant_state": _TickLogStream(self, slice(0, self._nx)),
                "controller": _TickLogStream(self, slice(self._nx, self._rows.shape[1] - 1))}


class _TickLogStream:
    """One stream of a ``TickLog``, read as a VectorLogSink is (``FindLog``)."""

    def __init__(self, log: TickLog, columns: slice) -> None:
        self._log, self._columns = log, columns

    def FindLog(self, context: Context) -> _TickLogStream:  # noqa: N802 (Drake's name)
        self._times, rows = self._log.read(context)
        self._data = rows[:, self._columns].T
        return self

    def sample_times(self) -> np.ndarray:
        return self._times

    def data(self) -> np.ndarray:
        return self._data


_NO_GUARDS = (np.zeros(0), np.zeros(0, np.int64), np.zeros(1 + K.GUARD_SIZE))


class FusedController(TickSystem):
    """A tracking law behind the object impedance, as the block diagram runs it, in one
    system: inputs ``state`` (the plant's [q; v]) and ``wrist_wrench`` (N_WRENCH), as the
    controller Diagram's; outputs ``tick`` (``TICK_SIZE``: the state ``TICK_LAYOUT`` lists,
    served by Drake without Python; the controller Diagram splits it into ``torque``,
    ``held``, ``bundle`` and ``model_vector``) and ``model`` (the flat model evaluation as
    the blocks' abstract ``model`` port serves it, for a second ``WristSensing``).

    The state is updated every control period at the blocks' offset. Its initial torque and
    held values are the law's; the bundle and model are computed from the initial plant
    state at initialization, as the blocks' ports would serve them. Built from the blocks
    themselves (``evaluator``, ``sensing``, ``trajectory``, ``impedance``, and the law's
    block ``law``, whose ``kernel`` and ``tick_params`` it calls), whose parameters it uses;
    F_d is zero (the impedance has no model of the disturbance), as the block diagram
    without ``F_d_input``. With ``reaction_joints`` (the station's two sensor joints, of the
    plant's ``num_joints``) it reads the plant's ``reaction_forces`` instead of
    ``wrist_wrench``, picking the two joints itself. ``set_guards`` installs the
    simulation's guards, run in the tick's compiled code on its own arrays.

    .. pydrake_system::

        name: FusedController
        input_ports:
        - state
        - wrist_wrench
        - reaction_forces (optional)
        output_ports:
        - tick
        - model
    """

    def __init__(self, evaluator: ModelEvaluator, sensing: WristSensing,
                 trajectory: ObjectTrajectory, impedance: ObjectImpedance,
                 law: TickSystem, num_states: int, period: float,
                 offset: float, reaction_joints: tuple[int, int] | None = None,
                 num_joints: int = 0) -> None:
        super().__init__()
        ev, imp = evaluator.tick_params(), impedance.tick_params()
        self._index = ev["index"]
        self._split = bool(ev["split"])  # the law reads G (as the block diagram's evaluator)
        self._n_arm = n_arm = len(self._index) // 4
        # The law's own state (a super-twisting integral, say), kept in the tick's state as
        # its block keeps it in a discrete state of its own.
        law_state = np.asarray(law.tick_state(), float)
        self.layout = tick_layout(n_arm, law_state.size)
        """The tick's fields and sizes (``tick_layout``, this law's state included)."""
        self._slices = slices = tick_slices(n_arm, law_state.size)
        self._size = size = sum(self.layout.values())
        layouts = layouts_for(n_arm)
        self._held_at, self._bundle_at = slices["held"].start, slices["bundle"].start
        self._xi_at = slices["xi"].start
        self._model_at = slices["model"].start
        self._params = pack_params(ev["params"], sensing.tick_params(), trajectory.params,
                                   imp["params"], imp["period"])
        self._law_params = law.tick_params()
        self._use_impedance = bool(imp["use"])
        self._refs = np.empty(layouts.REFS.size)
        self._targets = np.empty(TARGETS_SIZE)
        self._law_at = slices["law"].start if "law" in slices else size
        self._lookahead = trajectory.lookahead
        self._guards: TickGuards | None = None
        self._log, self._log_at = np.zeros((0, 0)), np.zeros(1, np.int64)
        self.tick_log: TickLog | None = None
        self._gp, self._gq, self._gs = _NO_GUARDS
        self._poll: Callable[[float], None] | None = None
        law_ctx = law.CreateDefaultContext()
        initial = np.zeros(size)
        initial[slices["torque"]] = law.torque.Eval(law_ctx)
        initial[slices["held"]] = law.held.Eval(law_ctx)
        initial[self._law_at:] = law_state
        self._tick_refs, self._law, self._finish = tick_refs, law.kernel, tick_finish
        self._num_states = num_states
        self._warm_up(num_states, initial[slices["held"]][layouts.HELD.slice("q_d")])
        self.state = self.DeclareVectorInputPort("state", num_states)
        self.wrist_wrench = self.DeclareVectorInputPort("wrist_wrench", WRENCH_SIZE)
        self._group = self.DeclareDiscreteState(initial)
        # Which Initialize the context's state belongs to (``TickLog``'s run check): the
        # tick log is the controller's, one run's, where a sink's log is its context's.
        self._run_group = self.DeclareDiscreteState(np.zeros(1))
        self._run, self._restarted = 0, False
        self.DeclarePeriodicDiscreteUpdateEvent(period, offset, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        # Bound once: these run every control tick.
        self._x_of, self._wrench_of = self.state.Eval, self.wrist_wrench.Eval
        self.reaction_forces = None
        if reaction_joints is not None:
            # The sensor joints' reactions picked in this tick (``wrist.pick_wrenches``, as
            # the station's ``wrist_wrench`` gives them without a sensor error): no second
            # Python system a tick.
            self.reaction_forces = self.DeclareAbstractInputPort(
                "reaction_forces", reaction_forces_value(num_joints))
            self._forces_of = self.reaction_forces.EvalAbstract
            self._ja, self._jb = (int(j) for j in reaction_joints)
            self._wrench = np.zeros(WRENCH_SIZE)
            self._wrench_of = self._pick_wrenches
        self.tick = self.DeclareStateOutputPort("tick", self._group)
        self.model_port = self.DeclareAbstractOutputPort(
            "model", lambda: model_value(n_arm), self._calc_model, {self.xd_ticket()})

    def enable_log(self, samples: int, period: float) -> TickLog:
        """Log the plant state and the tick's [torque, held, bundle] in the tick's compiled
        pass, as VectorLogSinks of period ``period`` (the plant step: the tick's own) would,
        for up to ``samples`` samples: no logger system, no publish event a tick."""
        # The logged fields [torque, held, bundle] are the tick's first three: up to xi.
        self._log = np.zeros((samples, 1 + self._num_states + self._xi_at))
        self.tick_log = TickLog(self, self._log, self._log_at, self._num_states, period)
        return self.tick_log

    def check_log_run(self, root_context: Context) -> None:
        """Raise unless ``root_context`` holds the run the tick's log holds (``TickLog``)."""
        context = self.GetMyContextFromRoot(root_context)
        if context.get_discrete_state(self._run_group).value()[0] != self._run or \
                self._restarted:
            raise RuntimeError(
                "the tick's log holds one run: this context's was replaced by a later "
                "Simulator.Initialize (build the diagram again for another run)")

    def set_guards(self, guards: TickGuards | None) -> None:
        """Run ``guards`` (``tick_guards``, compiled, in the tick's last compiled pass) after
        every tick and at initialization, with the time t the plant state x is of (a tick's
        time plus the plant step); Python runs only on a trip, or to ``poll``."""
        self._guards = guards
        self._gp, self._gq, self._gs = _NO_GUARDS if guards is None else (
            guards.params, guards.q_index, guards.state)
        self._poll = None if guards is None else guards.poll

    def _warm_up(self, num_states: int, q_start: np.ndarray) -> None:
        """Compile (or load from the cache) the tick's kernels on this controller's own
        parameters at q_start, so that no simulated tick pays for it."""
        x = np.zeros(num_states)
        x[self._index[:2 * self._n_arm]] = q_start
        self._step(x, np.zeros(WRENCH_SIZE), 0.0, np.zeros(self._size))
        # The guards' specialisation of the last pass (the kernels' own arrays' types).
        tick_guards(x, 0.0, np.zeros(self._law_at), self._n_arm,
                    guard_params(np.zeros(K.GUARD_CFG_SIZE), -1, np.zeros(0), np.zeros((2, 3)),
                                 np.zeros(2 * self._n_arm), np.zeros(2 * self._n_arm)),
                    np.arange(2 * self._n_arm, dtype=np.int64), np.zeros(1 + K.GUARD_SIZE))

    def _step(self, x: np.ndarray, wrench: np.ndarray, t: float, tick: np.ndarray,
              now: float = 0.0) -> int:
        """One tick on ``tick`` in place: the shared blocks, the law, the admittance, the
        log (``enable_log``; ``now``: the tick's time), then the guards (``set_guards``);
        returns their code."""
        # The shared kernels read ``tick_layout``'s fields up to the model's end; the law's
        # own state (after it) is the law kernel's alone.
        shared = tick[:self._law_at]
        self._tick_refs(x, self._index, wrench, t, self._params, shared, self._refs,
                        self._targets, self._split)
        self._law(tick[self._model_at:self._law_at], self._refs,
                  tick[self._bundle_at:self._xi_at], self._targets, self._law_params,
                  tick[self._law_at:], tick[:self._held_at], tick[self._held_at:self._bundle_at])
        return self._finish(self._params, shared, self._n_arm, self._use_impedance, x, t,
                            self._gp, self._gq, self._gs, self._log, self._log_at, now)

    def _update(self, context: Context, state) -> None:
        # Drake hands the update a copy of the current state: xi is this tick's until the
        # kernel steps it in place.
        tick = state.get_mutable_value(self._group)
        x = self._x_of(context)
        now = context.get_time()
        t = now + self._lookahead
        code = self._step(x, self._wrench_of(context), t, tick, now)
        if code or self._poll is not None:
            self._after(code, t, x, tick)

    def _after(self, code: int, t: float, x: np.ndarray, tick: np.ndarray) -> None:
        """The guards' Python: a trip's handler, else the poll."""
        if code:
            self._guards.on_trip(code, t, x, tick)
        elif self._poll is not None:
            self._poll(t)

    def _pick_wrenches(self, context: Context) -> np.ndarray:
        pick_wrenches(self._forces_of(context).get_value(), self._ja, self._jb, self._wrench)
        return self._wrench

    def _initialize(self, context: Context, state) -> None:
        """The bundle and model of the initial plant state (what the blocks' ports serve
        before the first tick); torque, held and xi keep their initial values."""
        tick = state.get_mutable_value(self._group)
        x = self._x_of(context)
        model = tick[self._slices["model"]]
        p = self._params
        _, _, _, _, p_model, p_traj, _, _, _, rows = tick_offsets(self._n_arm)
        model_eval(x, self._index, p[:p_model].reshape((2, rows, PARAM_WIDTH)), self._split,
                   model)
        K.sensing_eval(self._wrench_of(context), model, p[p_model:p_traj],
                       tick[self._slices["bundle"]])
        # The log's first sample, as the loggers' publish at initialization takes it.
        if self._log.shape[0]:
            # The same context again (its state says it holds this run): the loggers would
            # keep the first run's samples; this log cannot, so reading it will refuse.
            again = self._run and context.get_discrete_state(self._run_group).value()[0] \
                == self._run
            self._run += 1
            self._restarted = bool(again)
            state.get_mutable_value(self._run_group)[0] = self._run
            self._log_at[0] = 0
            self._log[0, 1:1 + x.size] = x
            self._log[0, 1 + x.size:] = tick[:self._xi_at]
        if self._guards is not None:
            t = context.get_time()
            self._after(tick_guards(x, t, tick[:self._law_at], self._n_arm, self._gp,
                                    self._gq, self._gs), t, x, tick)

    def _calc_model(self, context: Context, out: AbstractValue) -> None:
        out.get_mutable_value()[:] = context.get_discrete_state(self._group).value()[
            self._slices["model"]]
