"""What a scenario needs of the controller's model to run: reach and squeeze-loop stability.

``validate_scenario`` runs the schema's checks (``scenario.checks``), then follows the circle
by inverse kinematics of each tool pose every ``IK_SAMPLE_S`` (and every ``IK_MAX_ANGLE_STEP``
of circle angle), and checks the squeeze loop's discrete stability margin
(``squeeze_loop_margins``, docs/DESIGN.md §6). ``load_scenario`` reads a scenario and runs
all of it: the entry point of every command, script and study.
"""

from __future__ import annotations

import dataclasses as dc
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dualarm_drake.model import squeeze_loop as SL
from dualarm_drake.model.dynamics import DualArmModel, task_space_dynamics
from dualarm_drake.model.path import circle_point, quintic
from dualarm_drake.robot import iiwa as P
from dualarm_drake.robot.iiwa import ARMS, JOINT_NAMES
from dualarm_drake.robot.ik import ik_dls
from dualarm_drake.robot.kinematics import damped_pinv
from dualarm_drake.scenario.checks import (
    AXIS_NAMES,
    Where,
    _Checker,
    check_scenario,
)
from dualarm_drake.scenario.loading import read_scenario
from dualarm_drake.scenario.schema import Scenario, ScenarioError
from dualarm_drake.scenario.stochastic import resolve

IK_SAMPLE_S = 0.1


IK_MAX_ANGLE_STEP = 0.1


def validate_scenario(scenario: Scenario, source: str | Where = "scenario",
                      reach: bool = True, allow_unstable: bool = False) -> None:
    """Raise ScenarioError naming ``source``, the field and the problem; None if runnable.

    The schema's checks (``scenario.checks.check_scenario``), then what needs the
    controller's model: ``reach=False`` skips the inverse-kinematics workspace check;
    ``allow_unstable`` skips the squeeze loop's discrete stability check (the run-time
    guards then stop a diverging run). ``source`` is a label (``diagrams/x.yaml[name]``) or
    a ``Where`` (``load_scenario`` uses that to blame ``--scenario_text`` for overrides).
    """
    where = source if callable(source) else (lambda _path, s=source: s)
    scenario = check_scenario(scenario, where)
    check = _Checker(where)
    if reach:
        _check_reach(scenario, check)
    if not allow_unstable:
        rows = squeeze_loop_margins(scenario)
        if rows and rows[0].limit <= 0:
            lim = squeeze_limit(resolve(scenario))
            raise UnstableScenarioError(
                f"{where('control_period')}: the squeeze loop: "
                f"{no_stable_mass_advice(scenario, lim)} (--allow-unstable runs it anyway and "
                "the guards stop it)")
        for row in rows:
            if not row.ratio < row.limit:  # NaN (no number to compare) is unstable too
                label = where("impedance.M_m")
                raise UnstableScenarioError(
                    f"{label}: impedance.M_m[{row.index}]: the squeeze loop "
                    f"on {row.axis} is unstable at the control period: K_eId M_X / M_m = "
                    f"{row.K_eId:g} x {row.M_X:.3g} kg / {row.M_m:g} kg = {row.ratio:.3g} >= "
                    f"{row.limit:.3g} (needs M_m > {row.M_m_min:.3g} kg, or K_eId < "
                    f"{row.K_eId_max:.3g}; --allow-unstable runs it anyway and the guards "
                    "stop it)")


def load_scenario(
    scenario_file: str | Path | None = None,
    scenario_name: str | None = None,
    scenario_text: str | Sequence[str] = "{}",
    validate: bool = True,
    allow_unstable: bool = False,
    text_label: str = "--scenario_text",
) -> Scenario:
    """Read a scenario (``scenario.loading.read_scenario``) and check it whole
    (``validate_scenario``; ``validate=False`` skips that, for tools that inspect a bad
    scenario; ``allow_unstable`` skips only the squeeze loop's stability check).
    ``text_label`` names ``scenario_text`` in errors (a run folder's scenario.yaml)."""
    scenario, where = read_scenario(scenario_file, scenario_name, scenario_text, text_label)
    if validate:
        validate_scenario(scenario, where, allow_unstable=allow_unstable)
    return scenario


class UnstableScenarioError(ScenarioError):
    """A scenario whose squeeze loop violates its discrete stability condition."""


SQUEEZE_RATIO_LIMIT = 2.0
"""The limit on r = K_eId M_X / M_m where the one-tick map does not model the loop (a control
delay): 9 % on the safe side of the derived and measured limit 2.19 at a 1 ms control period
and plant step (docs/DESIGN.md §6, its home)."""
SQUEEZE_SAFETY = 0.9
"""The limit is the derived one (``squeeze_loop.critical_ratio`` at the scenario's control
period and plant step) times this."""


@dc.dataclass
class SqueezeMargin:
    """One force-controlled impedance axis at q_start: r = K_eId M_X / M_m against the limit."""

    index: int
    axis: str
    K_eId: float
    M_m: float
    M_X: float
    """The controller model's task-space mass on this axis, (J^+T M J^+)_ii at q_start [kg]."""
    limit: float = SQUEEZE_RATIO_LIMIT
    """The limit on r at the scenario's control period (``squeeze_limit``)."""
    switching: str | None = None
    """Where MSMIC's tanh switches like sgn at this period: why, and what would hold
    (``switching_advice``); the limit is then derived with its slope left out."""

    @property
    def ratio(self) -> float:
        return self.K_eId * self.M_X / self.M_m

    @property
    def M_m_min(self) -> float:
        """The M_m at which r reaches the limit."""
        return self.K_eId * self.M_X / self.limit if self.limit > 0 else float("inf")

    @property
    def K_eId_max(self) -> float:
        """The K_eId at which r reaches the limit, at this M_m."""
        return self.limit * self.M_m / self.M_X

    @property
    def margin(self) -> float:
        """How many times r fits under the limit (> 1: stable)."""
        return self.limit / self.ratio


@dc.dataclass(frozen=True)
class SqueezeLimit:
    """The squeeze loop's limit on r for a scenario (``squeeze_limit``)."""

    limit: float
    """The limit on r = K_eId M_X / M_m; 0 when no M_m is stable."""
    derived: float | None = None
    """The map's r at spectral radius 1 (None: not derived, or no r is stable)."""
    motion_radius: float | None = None
    """The map's spectral radius with no force feedback (and, where ``switching_scale`` < 1,
    with the switching's slope left out): >= 1, the servo alone diverges."""
    switching_scale: float = 1.0
    """Below 1: MSMIC's tanh slope K^2 / epsilon makes the servo alone unstable at this
    period, so the tanh flips every tick as sgn would (the torque chatters; its saturation
    bounds it) and the limit is derived with the slope left out, as SMIC's sgn; the factor
    on the slope that would hold (``squeeze_loop.largest_stable_scale``)."""


def squeeze_limit(scenario: Scenario) -> SqueezeLimit:
    """The limit on r = K_eId M_X / M_m for ``scenario``'s control period and plant step:
    ``SQUEEZE_SAFETY`` x the r at which the one-tick map (``model.squeeze_loop``, the plant
    stepped ``control_period / time_step`` times under the held torque) reaches spectral
    radius 1 (docs/DESIGN.md §6 has its values). A tanh too steep for the period (the servo
    alone unstable with it) switches like sgn: its slope is left out and ``switching_scale``
    says so. Limit 0 when the servo alone diverges even then (``motion_radius`` >= 1). Where
    the map does not model the loop (a control delay), and for a loop stable up to r = 20,
    the rule ``SQUEEZE_RATIO_LIMIT``."""
    try:
        loop = SL.squeeze_loop(scenario)
    except ValueError:
        return SqueezeLimit(SQUEEZE_RATIO_LIMIT)
    switching = 1.0
    motion = SL.motion_radius(loop)
    if motion >= 1.0 and np.any(loop.tanh_gain):
        switching = SL.largest_stable_scale(loop, "tanh_gain")
        loop = SL.without_switching(loop)
        motion = SL.motion_radius(loop)
    if motion >= 1.0:
        return SqueezeLimit(0.0, None, motion, switching)
    try:
        derived = SL.critical_ratio(loop, lo=0.05, hi=20.0)
    except ValueError:  # stable at r = 20 (no real loop is) or unstable at r = 0.05
        stable_high = SL.spectral_radius(loop, 20.0) < 1.0
        return SqueezeLimit(SQUEEZE_RATIO_LIMIT if stable_high else 0.0, None, motion,
                            switching)
    return SqueezeLimit(SQUEEZE_SAFETY * derived, derived, motion, switching)


def squeeze_ratio_limit(scenario: Scenario) -> float:
    """``squeeze_limit(scenario).limit``."""
    return squeeze_limit(scenario).limit


def _periods(scenario: Scenario) -> str:
    return (f"at a {scenario.control_period:g} s control period with a "
            f"{scenario.station.plant_config.time_step:g} s plant step")


def switching_advice(scenario: Scenario, lim: SqueezeLimit) -> str | None:
    """None when MSMIC's tanh holds at the scenario's period; else that it switches like sgn
    there and the switching gain or epsilon at which it would hold."""
    c, ctrl = lim.switching_scale, scenario.controller
    if c >= 1.0 or not (hasattr(ctrl, "switching_gain") and hasattr(ctrl, "epsilon")):
        return None
    k, eps = max(float(x) for x in ctrl.switching_gain), float(ctrl.epsilon)
    fix = (f"controller.switching_gain <= {k * np.sqrt(c):.3g} (largest now {k:g}) or "
           f"controller.epsilon >= {eps / c:.3g} (now {eps:g})" if c > 0 else
           "no switching gain")
    return (f"the tanh term (K^2/epsilon) is too steep {_periods(scenario)}: the servo alone "
            f"is unstable with it, so it flips every tick as sgn does and the torque "
            f"chatters; it holds with {fix}")


def no_stable_mass_advice(scenario: Scenario, lim: SqueezeLimit) -> str:
    """Why no M_m is stable and what to change: the servo alone (K_eId = 0, any switching
    slope left out) diverges at the scenario's periods, so neither M_m nor K_eId helps.
    (The map's own bound on Lambda is not given: at 10 ms runs chatter below it.)"""
    return (f"no M_m is stable {_periods(scenario)}: the servo alone (K_eId = 0, no "
            f"switching slope) is unstable there (spectral radius {lim.motion_radius:.3g} of "
            f"the one-tick map), so neither M_m nor K_eId helps; use a shorter control_period "
            f"or smaller controller gains (Lambda, eta)")


def squeeze_loop_margins(scenario: Scenario) -> list[SqueezeMargin]:
    """Every impedance axis with K_eId > 0 of a scenario that runs the force loop.

    The admittance (eq. 21) feeds xi'' = K_eId (F_eId - F_eI) / M_m into the acceleration
    reference; on a rigid grasp that acceleration becomes force through the arm's task-space
    mass M_X within a tick: the loop gain per tick is r = K_eId M_X / M_m, and the limit is
    ``squeeze_limit``'s (docs/DESIGN.md §6). Empty when the loop is not run (no
    cube, IFC, joint references, gravity compensation). Distributions (a ``!Uniform`` payload
    scale) are drawn first, as the run draws them (``stochastic.resolve``, same seed).
    """
    scenario = resolve(scenario)
    if (not scenario.law.uses_impedance or not scenario.station.with_object
            or scenario.trajectory.kind not in ("circle", "hold")):
        return []
    K_eId = np.asarray(scenario.impedance.K_eId, float)
    M_m = np.asarray(scenario.impedance.M_m, float)
    if not np.any(K_eId > 0):
        return []

    st = scenario.station
    model = DualArmModel(st, scenario.model_error)
    ev = model.evaluate(np.concatenate([st.q_start_a, st.q_start_b]), np.zeros(2 * model.n_arm))
    J_pinv = damped_pinv(ev.J, scenario.impedance.pinv_sigma0,
                         scenario.impedance.pinv_lambda_max)
    M_X = np.diag(task_space_dynamics(ev, J_pinv)[0])
    lim = squeeze_limit(scenario)
    note = switching_advice(scenario, lim)
    return [SqueezeMargin(int(i), AXIS_NAMES[i], float(K_eId[i]), float(M_m[i]), float(M_X[i]),
                          lim.limit, note) for i in np.flatnonzero(K_eId > 0)]


def _check_reach(s: Scenario, c: _Checker) -> None:
    """The desired motion stays inside the joint limits and the arms' workspace."""
    if not s.law.tracks:
        return  # no desired motion
    tr = s.trajectory
    margin = s.guards.joint_limit_margin_rad if s.guards.enabled else 0.0
    if tr.kind == "joint_sine":
        q0 = np.concatenate([s.station.q_start_a, s.station.q_start_b])
        j = tr.joint
        center = q0[j] if tr.offset == "q_start" else 0.0
        amp = abs(tr.amplitude) if tr.omega != 0 else 0.0
        lim = P.POSITION_LIMITS[j % 7] - margin
        if center + amp > lim or center - amp < -lim:
            c.fail("trajectory.amplitude",
                   f"joint {JOINT_NAMES[j]} would track {center:.4g} ± {amp:.4g} rad, "
                   f"beyond its limits ±{lim:.4g} rad", blame=("trajectory.offset",
                                                              "trajectory.joint"))
        return
    if tr.kind != "circle" or tr.radius == 0:
        return  # hold: the start pose, inside the limits (checked above)
    failure = circle_reach_failure(s, margin)
    if failure is not None:
        c.fail("trajectory", failure, blame=("trajectory.radius", "station.base_a",
                                              "station.base_b", "duration"))


def circle_sample_times(s: Scenario) -> np.ndarray:
    """IK sample times: every 0.1 s and every 0.1 rad of circle angle, over the motion."""

    end = min(s.duration, s.trajectory.period)
    angle = 2 * np.pi * quintic(end, s.trajectory.period)[0]
    n = max(int(np.ceil(end / IK_SAMPLE_S)), int(np.ceil(angle / IK_MAX_ANGLE_STEP)), 1)
    return np.linspace(0.0, end, n + 1)


def circle_reach_failure(s: Scenario, margin: float = 0.0) -> str | None:
    """None if both tools can follow the circle within the joint limits, else why not."""

    st = s.station
    bases = [np.asarray(st.base_a, float), np.asarray(st.base_b, float)]
    q_start = [np.asarray(st.q_start_a, float), np.asarray(st.q_start_b, float)]
    X0 = [P.dh_forward_kinematics(q, b) for q, b in zip(q_start, bases, strict=True)]
    p0 = 0.5 * (X0[0][:3, 3] + X0[1][:3, 3])  # the cube starts at the flanges' midpoint
    lim = P.POSITION_LIMITS - margin
    q = [qs.copy() for qs in q_start]
    for t in circle_sample_times(s):
        p_obj = circle_point(t, p0, s.trajectory.radius, s.trajectory.period)[0]
        for k in range(2):
            target = p_obj + (X0[k][:3, 3] - p0)
            q[k], err = ik_dls(q[k], bases[k], target, X0[k][:3, :3], lim)
            if err is not None:
                arm = ARMS[k]
                return (f"the circle leaves arm {arm}'s workspace at t = {t:.3g} s: no "
                        f"joint angles within the limits put its tool at "
                        f"({target[0]:.3f}, {target[1]:.3f}, {target[2]:.3f}) m with its "
                        f"start orientation (closest: {err}; inverse kinematics along the "
                        f"path)")
    return None
