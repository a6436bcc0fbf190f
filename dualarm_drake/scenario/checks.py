"""The schema's checks of a scenario: types, dimensions, signs, names, timing.

``check_scenario(scenario, source)`` raises ``ScenarioError`` with one line that names the
source (file and scenario name, or ``--scenario_text``), the dotted field and what is wrong::

    diagrams/x.yaml[msmic_tanh]: controller.epsilon: must be positive, got -1

- types: every field has its schema's type (``check_yaml_types`` does the same on the raw YAML
  before it is parsed, so the message can name the field instead of Drake's "could not
  convert string to float");
- dimensions: 3-vectors (gravity, bases, disturbance direction), one entry per joint of an
  arm (q_start_a/b), N_WRENCH-vectors (impedance, arm A [x y z rx ry rz] then arm B), one
  per joint of the pair (Lambda, switching_gain, the super-twisting k1 and k2: joints A1..An
  then B1..Bn);
- signs: every number finite; durations, time steps, masses, sizes, eta, epsilon, Lambda, the
  super-twisting k1 and k2 and the impedance mass M_m positive; the other gains non-negative
  (``_check_values``);
- names: the controller's law (its tag), the super-twisting discretisation, trajectory kind
  and offset, the plant's contact model and approximation, disturbance arm; the old
  ``station.time_step`` / ``station.discrete_contact_approximation`` are refused with their
  new names under ``station.plant_config``;
- timing: control_period a positive integer multiple of station.plant_config.time_step;
  duration at least two control periods (three samples: what the metrics need).

What needs the controller's model (reach, the squeeze loop's stability) is
``model.feasibility``'s.
"""

from __future__ import annotations

import dataclasses as dc
import math
import re
import typing
from collections.abc import Callable, Sequence

import numpy as np

from dualarm_drake.laws.registry import IMPEDANCE_LAWS
from dualarm_drake.laws.sliding_mode import SlidingModeConfig
from dualarm_drake.laws.super_twisting import DISCRETISATIONS, SuperTwisting
from dualarm_drake.robot.catalog import ARM_DESCRIPTIONS
from dualarm_drake.robot.iiwa import ARMS
from dualarm_drake.robot.layouts import N_WRENCH
from dualarm_drake.scenario.lcm_urls import channel_problem, lcm_url_problem
from dualarm_drake.scenario.schema import (
    GRASPS,
    MODEL_BACKENDS,
    PAD_GEOMETRIES,
    RENAMED_KEYS,
    Scenario,
    ScenarioError,
)
from dualarm_drake.scenario.stochastic import resolve
from dualarm_drake.scenario.yaml_io import Tagged

TRAJECTORY_KINDS = ("circle", "hold", "joint_sine")


JOINT_SINE_OFFSETS = ("q_start", "zero")


WELD_APPROXIMATIONS = ("sap", "lagged")
"""Discrete contact approximations that support weld constraints (docs/DESIGN.md §1)."""


ALL_APPROXIMATIONS = ("tamsi", "sap", "similar", "lagged")


CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
"""Drake's MultibodyPlantConfig.contact_model names."""


TIME_STEP = "station.plant_config.time_step"


AXIS_NAMES = tuple(f"{arm}.{ax}" for arm in "AB" for ax in ("x", "y", "z", "rx", "ry", "rz"))


PERIOD_REL_TOL = 1e-9


MIN_DURATION_PERIODS = 2


MAX_DURATION_S = 300.0
"""The longest run [s]: five minutes of simulated time (30 times the paper's 10 s
experiments), 300 000 samples at 1 kHz, which the run holds in memory until it ends (about
3 kB a sample: 0.9 GB) and writes as a log of about 0.35 GB; the partial result of a run
stopped by SIGTERM near its end is then written well inside a batch scheduler's 30 s grace
(docs/usage.md, "Input bounds", has the measured times). A longer experiment is a series of
runs; the bound keeps a typo (``duration: 1e9``) from filling the memory."""


MAX_LOG_SAMPLES = 300_000
"""Samples a log may hold (duration / control_period): ``MAX_DURATION_S`` at 1 kHz."""


MAX_PLANT_STEPS = 3_000_000
"""Plant steps a run may take (duration / time_step): ``MAX_DURATION_S`` at 0.1 ms, ten
times the paper's rate (a time step of 1e-300 s is refused here, not simulated forever)."""


MAX_CONTROL_DELAY_TICKS = 1000
"""The longest torque delay [control periods]: 1 s at 1 kHz, far beyond any delay the loop
survives (the studies use 1); Drake's DiscreteTimeDelay allocates one torque vector a tick
when the diagram is built, so a delay of 1e9 would fill the memory before the first step."""


MAX_MODEL_SCALE = 100.0
"""The largest model error's mass scale (``model_error``): the controller's model a hundred
times the plant's is far past any error a study asks about (0.7..1.3), and finite."""


MAX_PINV_DAMPING = 1.0
"""The largest ``impedance.pinv_sigma0`` and ``pinv_lambda_max``: the arms' Jacobian
singular values are of order 1 m/rad, so a bigger threshold or damping replaces the
pseudo-inverse by a scaled transpose everywhere (and their squares overflow near 1e154)."""


MAX_OBJECT_MASS_KG = 1000.0
"""The heaviest cube [kg]: beyond it no arm pair of the catalog could lift it (an iiwa14
carries 14 kg); the bound keeps the cube's weight and inertia finite numbers."""


# A callable giving the source label for a dotted field path (where the value came from).
Where = Callable[[str], str]


def _check_disturbance_routing(s: Scenario, c: _Checker) -> None:
    """``disturbance.known_to_impedance`` needs an enabled disturbance and the impedance."""
    d = s.disturbance
    if not d.known_to_impedance:
        return
    if not d.enabled:
        c.fail("disturbance.known_to_impedance", "is true but the disturbance is not enabled",
               blame=("disturbance.enabled",))
    law = s.law
    if not law.uses_impedance or s.trajectory.kind == "joint_sine":
        c.fail("disturbance.known_to_impedance", "needs the impedance in the loop "
               f"({', '.join(IMPEDANCE_LAWS)} on a circle or hold), got controller "
               f"'{law.name}' with trajectory '{s.trajectory.kind}'",
               blame=("controller", "trajectory.kind"))


def _joint_range(n: int) -> str:
    """``A1..An, B1..Bn`` for arms of n joints (the order of every joint vector)."""
    return f"A1..A{n}, B1..B{n}"


def check_scenario(scenario: Scenario, source: str | Where = "scenario") -> Scenario:
    """The schema's checks: every field's type, then (distributions drawn with the
    scenario's ``random_seed``) every value, the disturbance's routing and the cameras.
    Returns the resolved scenario; raises a one-line ScenarioError naming ``source`` and the
    field. Reach and squeeze-loop stability need the model: ``model.feasibility``."""
    where = source if callable(source) else (lambda _path, s=source: s)
    check = _Checker(where)
    check.types(scenario, Scenario, "")
    try:
        scenario = resolve(scenario)
    except ScenarioError as err:
        raise ScenarioError(f"{where(str(err).split(':')[0])}: {err}") from err
    _check_values(scenario, check)
    _check_disturbance_routing(scenario, check)
    _check_cameras(scenario, check)
    _check_lcm_names(scenario, check)
    return scenario


def _check_lcm_names(s: Scenario, c: _Checker) -> None:
    """Every bus's ``lcm_url`` and every channel (with each bus's suffix) of ``lcm``
    (``scenario.lcm_urls``): a scenario file is untrusted input, and LCM's ``file://``
    writes a file wherever its URL says."""
    cfg = s.lcm
    channels = {"status_channel": cfg.status_channel, "command_channel": cfg.command_channel,
                "telemetry_channel": cfg.telemetry_channel,
                "object_pose_channel": cfg.object_pose_channel,
                **{f"wrench_channels[{k}]": name
                   for k, name in enumerate(cfg.wrench_channels)}}
    for bus, params in cfg.lcm_buses.items():
        where = f"lcm.lcm_buses.{bus}"
        problem = lcm_url_problem(params.lcm_url)
        if problem is not None:
            c.fail(f"{where}.lcm_url", problem)
        for field, name in channels.items():
            problem = channel_problem(name, params.channel_suffix)
            if problem is not None:
                c.fail(f"lcm.{field}", problem, blame=(f"{where}.channel_suffix",))


class _Checker:
    """Raises one-line ScenarioErrors ``<source>: <field>: <problem>``."""

    def __init__(self, where: Where) -> None:
        self.where = where

    def fail(self, path: str, problem: str, blame: Sequence[str] = ()) -> typing.NoReturn:
        """Raise for ``path``; ``blame`` lists other fields the problem also depends on."""
        labels = [self.where(p) for p in (path, *blame)]
        # An override of any field involved is the likely culprit: name it first.
        label = next((x for x in labels if x == "--scenario_text"), labels[0])
        raise ScenarioError(f"{label}: {path}: {problem}")

    # ---------------------------------------------------------------- types

    def types(self, value, hint, path: str) -> None:
        """Check ``value`` (dataclass instance, or raw YAML data) against the type ``hint``."""
        if dc.is_dataclass(hint):
            if isinstance(value, dict):
                items = value.items()
            elif isinstance(value, hint):
                items = ((f.name, getattr(value, f.name)) for f in dc.fields(hint))
            else:
                self.fail(path.rstrip(".") or "scenario",
                          f"must be a mapping of keys, got {_show(value)}")
            self._fields(items, typing.get_type_hints(hint), path)
            return
        if _is_drake_struct(hint):
            # Drake's bound config structs (MultibodyPlantConfig) list their fields in
            # __fields__, which is also what yaml_load_typed reads.
            fields = {f.name: f.type for f in hint.__fields__}
            if isinstance(value, dict):
                items = value.items()
            elif isinstance(value, hint):
                items = ((name, getattr(value, name)) for name in fields)
            else:
                self.fail(path.rstrip(".") or "scenario",
                          f"must be a mapping of keys, got {_show(value)}")
            self._fields(items, fields, path)
            return
        path = path.rstrip(".")
        origin = typing.get_origin(hint)
        if origin is typing.Union:
            self.union(value, hint, path)
        elif origin is list:
            if isinstance(value, (str, bytes, dict)) or not isinstance(
                value, (Sequence, np.ndarray)
            ):
                self.fail(path, f"must be a list of numbers, got {_show(value)}")
            (inner,) = typing.get_args(hint)
            for i, item in enumerate(value):
                self.types(item, inner, f"{path}[{i}]")
        elif origin is dict:  # cameras: a mapping of names to Drake CameraConfigs
            if not isinstance(value, dict):
                self.fail(path, f"must be a mapping of names, got {_show(value)}")
            _, inner = typing.get_args(hint)
            for key, item in value.items():
                self.types(item, inner, f"{path}.{key}.")
        elif hint is float:
            if not _is_number(value):
                self.fail(path, f"must be a number, got {_show(value)}")
        elif hint is int:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                self.fail(path, f"must be an integer, got {_show(value)}")
        elif hint is bool:
            if not isinstance(value, (bool, np.bool_)):
                self.fail(path, f"must be true or false, got {_show(value)}")
        elif hint is str:
            if not isinstance(value, str):
                self.fail(path, f"must be a string, got {_show(value)}")

    def union(self, value, hint, path: str) -> None:
        """A number/list (the Union's first member) or a Drake distribution (``schema.Scalar``,
        ``schema.Vector``): a tagged YAML mapping ``!Uniform {...}`` or a parsed schema object;
        or one of a union of config dataclasses (``controller``), tagged with its class name."""
        members = typing.get_args(hint)
        if all(dc.is_dataclass(m) for m in members):
            if isinstance(value, members):
                self.types(value, type(value), path + ".")
                return
            tags = {m.__name__: m for m in members}
            if not isinstance(value, Tagged) or value.tag not in tags:
                got = f"!{value.tag}" if isinstance(value, Tagged) else _show(value)
                self.fail(path, f"must be one of {', '.join('!' + n for n in tags)}, got {got}")
            self.types(dict(value), tags[value.tag], path + ".")
            return
        plain, *distributions = members
        if isinstance(value, tuple(distributions)):
            return
        if type(value).__module__.startswith("pydrake"):
            return  # parsed by yaml_load_typed already (e.g. a Transform's Rotation wrapper)
        names = [d.__name__.split("\U0001d4e3")[0] for d in distributions]  # drop 𝓣..𝓤
        if isinstance(value, Tagged):
            if value.tag not in names:
                self.fail(path, f"unknown distribution !{value.tag} (known here: "
                          f"{', '.join('!' + n for n in names)})")
            return
        self.types(value, plain, path)

    def _fields(self, items, hints: dict, path: str) -> None:
        for key, item in items:
            if key not in hints:
                moved = RENAMED_KEYS.get(f"{path}{key}")
                if moved is not None:
                    self.fail(f"{path}{key}", f"renamed: use {moved} (Drake's "
                              "MultibodyPlantConfig, applied with AddMultibodyPlant)")
                known = ", ".join(sorted(hints))
                head = str(key).split(":", 1)[0]
                # '{duration:1}' is the key "duration:1" in YAML: say so.
                hint = (f"; YAML needs a space after ':' (write '{head}: ...')"
                        if ":" in str(key) and head in hints else "")
                # A config with no fields (GravityCompensation) has nothing to list.
                known = f"known keys here: {known}" if known else "nothing can be set here"
                self.fail(f"{path}{key}", f"unknown key ({known}){hint}")
            self.types(item, hints[key], f"{path}{key}.")

    # ---------------------------------------------------------------- values

    def finite(self, path: str, x) -> float:
        x = float(x)
        if not math.isfinite(x):
            self.fail(path, f"must be finite, got {_num(x)}")
        return x

    def positive(self, path: str, x, why: str = "") -> float:
        x = self.finite(path, x)
        if not x > 0:
            self.fail(path, f"must be positive{why}, got {_num(x)}")
        return x

    def non_negative(self, path: str, x, why: str = "") -> float:
        x = self.finite(path, x)
        if not x >= 0:
            self.fail(path, f"must be >= 0{why}, got {_num(x)}")
        return x

    def at_most(self, path: str, x: float, limit: float, unit: str = "") -> None:
        if not x <= limit:
            self.fail(path, f"must be at most {_num(limit)}{unit}, got {_num(x)}")

    def nyquist(self, path: str, omega: float, period: float, name: str) -> None:
        """A sine's ``omega`` [rad/s] below the Nyquist rate of its sampling ``period``."""
        limit = math.pi / period
        if not abs(omega) <= limit:
            self.fail(path, f"must be within ±pi / {name} = ±{limit:.4g} rad/s (faster is "
                      f"aliased by the {_num(period)} s sampling), got {_num(omega)}",
                      blame=(name,))

    def vector(self, path: str, v, n: int, what: str = "") -> np.ndarray:
        """``v`` as a length-``n`` finite array."""
        if len(v) != n:
            self.fail(path, f"must have {n} entries{what}, got {len(v)}")
        out = np.asarray([float(x) for x in v])
        for i, x in enumerate(out):
            self.finite(f"{path}[{i}]", x)
        return out

    def one_of(self, path: str, x: str, options: Sequence[str], what: str = "") -> None:
        if x not in options:
            self.fail(path, f"unknown {what or 'value'} '{x}' (known: {', '.join(options)})")

    def entries(self, path: str, v: np.ndarray, names: Sequence[str], strict: bool,
                why: str) -> None:
        """Every entry > 0 (``strict``) or >= 0; the message names the entry."""
        for i, x in enumerate(v):
            if not (x > 0 if strict else x >= 0):
                rule = "positive" if strict else ">= 0"
                self.fail(f"{path}[{i}]", f"must be {rule} ({names[i]}{why}), got {_num(x)}")


_YAML11_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")
"""Numbers such as ``1e-3`` that YAML 1.1 (PyYAML) leaves as strings: no dot before the e."""


def _is_drake_struct(hint) -> bool:
    """A pydrake-bound struct serialized field by field (e.g. MultibodyPlantConfig)."""
    return isinstance(hint, type) and isinstance(getattr(hint, "__fields__", None), tuple)


def _is_number(x) -> bool:
    """An int/float (not a bool), or a YAML 1.1 exponent string such as ``1e-3``."""
    if isinstance(x, (bool, np.bool_)):
        return False
    if isinstance(x, (int, float, np.integer, np.floating)):
        return True
    return isinstance(x, str) and _YAML11_FLOAT.fullmatch(x.strip()) is not None


def _show(x) -> str:
    return repr(x) if isinstance(x, str) else str(x)


def _num(x: float) -> str:
    return f"{x:g}"


def check_yaml_types(data: dict, source: str) -> None:
    """Raise ScenarioError naming the first key of raw YAML ``data`` with a wrong type."""
    _Checker(lambda _path: source).types(data, Scenario, "")


RENDERER_CLASSES = ("", "RenderEngineVtk")
"""What ``dualarm render`` builds: Drake's VTK engine, which renders headless here."""


MAX_IMAGE_SIDE = 4096


def validate_cameras(scenario: Scenario, source: str) -> None:
    """Only the ``cameras`` checks of ``validate_scenario`` (``dualarm render``)."""
    _check_cameras(scenario, _Checker(lambda _path: source))


def _check_cameras(s: Scenario, c: _Checker) -> None:
    """Each camera makes a Drake color camera, with a world-parent pose and a VTK renderer."""
    from pydrake.geometry import RenderEngineVtkParams

    for name, cam in s.cameras.items():
        path = f"cameras.{name}"
        renderer = cam.renderer_class
        if not (isinstance(renderer, RenderEngineVtkParams) or renderer in RENDERER_CLASSES):
            shown = renderer if isinstance(renderer, str) else type(renderer).__name__
            c.fail(f"{path}.renderer_class",
                   f"must be RenderEngineVtk (the renderer that works headless), got '{shown}'")
        for side in ("width", "height"):
            size = getattr(cam, side)
            if size > MAX_IMAGE_SIDE:
                c.fail(f"{path}.{side}", f"at most {MAX_IMAGE_SIDE} pixels, got {size}")
        if cam.X_PB.base_frame not in (None, "", "world"):
            c.fail(f"{path}.X_PB.base_frame",
                   f"cameras are placed in the world frame, got '{cam.X_PB.base_frame}'")
        if not cam.X_PB.IsDeterministic():
            c.fail(f"{path}.X_PB", "must be a fixed pose (no random distributions)")
        for frame in ("X_BC", "X_BD"):
            X = getattr(cam, frame)
            if X.base_frame not in (None, "") or not X.IsDeterministic():
                c.fail(f"{path}.{frame}", "must be a fixed pose with no base_frame")
        try:
            cam.MakeCameras()
        except RuntimeError as err:  # Drake lists every bad value ("Width (-3) should be...")
            c.fail(path, " ".join(str(err).split()))


def _check_values(s: Scenario, c: _Checker) -> None:
    """Dimensions, signs, names and timing of every field (module docstring)."""
    st = s.station
    c.one_of("model_backend", s.model_backend, MODEL_BACKENDS, "model backend")
    c.positive("duration", s.duration)
    c.at_most("duration", s.duration, MAX_DURATION_S, " s (five minutes of simulated time; "
              "a longer experiment is a series of runs)")
    pc = st.plant_config
    ts = c.positive(TIME_STEP, pc.time_step,
                    " (a discrete plant: the controllers tick on its steps)")
    cp = c.positive("control_period", s.control_period)
    ratio = cp / ts
    if (not math.isfinite(ratio) or round(ratio) < 1
            or abs(ratio - round(ratio)) > PERIOD_REL_TOL * ratio):
        c.fail("control_period",
               f"must be a positive integer multiple of {TIME_STEP} = {_num(ts)} s, "
               f"got {_num(cp)} s ({ratio:.6g} steps)", blame=(TIME_STEP,))
    # Fewer than three samples (t = 0, one and two periods) cannot be scored or drawn.
    if s.duration < MIN_DURATION_PERIODS * cp * (1 - PERIOD_REL_TOL):
        c.fail("duration", f"must be at least {MIN_DURATION_PERIODS} control periods "
               f"({MIN_DURATION_PERIODS} x control_period = {_num(MIN_DURATION_PERIODS * cp)} s) "
               f"so the log has the 3 samples its metrics and figures need, got "
               f"{_num(s.duration)} s", blame=("control_period",))
    for what, step, path, limit in (("log samples", cp, "control_period", MAX_LOG_SAMPLES),
                                    ("plant steps", ts, TIME_STEP, MAX_PLANT_STEPS)):
        if not s.duration / step <= limit:
            c.fail("duration", f"{_num(s.duration)} s at {path} = {_num(step)} s is "
                   f"{s.duration / step:.3g} {what}, at most {limit:.3g} (duration <= "
                   f"{_num(limit * step)} s)", blame=(path,))
    approx_path = "station.plant_config.discrete_contact_approximation"
    approx = pc.discrete_contact_approximation
    c.one_of("station.grasp", st.grasp, GRASPS, "grasp")
    if st.with_object and st.grasp == "weld" and approx not in WELD_APPROXIMATIONS:
        c.fail(approx_path,
               f"the cube's weld constraints need one of {', '.join(WELD_APPROXIMATIONS)}, "
               f"got '{approx}'", blame=("station.with_object",))
    c.one_of(approx_path, approx, ALL_APPROXIMATIONS, "contact approximation")
    c.one_of("station.plant_config.contact_model", pc.contact_model, CONTACT_MODELS,
             "contact model")
    c.one_of("station.plant_config.contact_surface_representation",
             pc.contact_surface_representation, ("polygon", "triangle"),
             "contact surface representation")
    c.positive("station.plant_config.penetration_allowance", pc.penetration_allowance)
    c.positive("station.plant_config.stiction_tolerance", pc.stiction_tolerance)
    c.non_negative("station.plant_config.sap_near_rigid_threshold",
                   pc.sap_near_rigid_threshold)
    c.vector("station.gravity", st.gravity, 3, " [m/s^2]")
    c.vector("station.base_a", st.base_a, 3, " (x, y, z) [m]")
    c.vector("station.base_b", st.base_b, 3, " (x, y, z) [m]")
    margin = s.guards.joint_limit_margin_rad if s.guards.enabled else 0.0
    c.one_of("station.arm", st.arm, tuple(ARM_DESCRIPTIONS), "arm")
    description = ARM_DESCRIPTIONS.get(st.arm, ARM_DESCRIPTIONS["iiwa14"])
    n = description.n_joints
    for arm, q in (("a", st.q_start_a), ("b", st.q_start_b)):
        path = f"station.q_start_{arm}"
        q = c.vector(path, q, n, f" (joints 1..{n}) [rad]")
        for i, (qi, lim) in enumerate(zip(q, description.position_limits, strict=True)):
            name = f"{arm.upper()}{i + 1}"
            if abs(qi) > lim:
                c.fail(f"{path}[{i}]", f"joint {name} starts at {qi:.4g} rad, outside its "
                       f"limits ±{lim:.4g} rad")
            if abs(qi) >= lim - margin:
                c.fail(f"{path}[{i}]", f"joint {name} starts at {qi:.4g} rad, within "
                       f"guards.joint_limit_margin_rad = {_num(margin)} of its limit "
                       f"±{lim:.4g} rad: the joint-limit guard would stop the run at t = 0",
                       blame=("guards.joint_limit_margin_rad",))
    c.positive("station.object_mass", st.object_mass)
    c.at_most("station.object_mass", st.object_mass, MAX_OBJECT_MASS_KG, " kg")
    c.positive("station.object_side", st.object_side)
    _check_cube_fits(s, c)
    if st.grasp == "friction":
        _check_friction_grasp(s, c)

    c.non_negative("model_error.payload_scale", s.model_error.payload_scale)
    c.positive("model_error.link_mass_scale", s.model_error.link_mass_scale,
               " (a massless link makes M singular)")
    for name in ("payload_scale", "link_mass_scale"):
        c.at_most(f"model_error.{name}", getattr(s.model_error, name), MAX_MODEL_SCALE,
                  " (the controller model's masses at most that many times the plant's)")

    tr = s.trajectory
    c.one_of("trajectory.kind", tr.kind, TRAJECTORY_KINDS, "trajectory kind")
    c.non_negative("trajectory.radius", tr.radius)
    c.positive("trajectory.period", tr.period)
    # The quintic path of a period shorter than a few ticks is a jump, not a motion; its
    # derivatives (1/period^2) overflow for a period near 0.
    if not tr.period >= MIN_DURATION_PERIODS * cp:
        c.fail("trajectory.period", f"must be at least {MIN_DURATION_PERIODS} control periods "
               f"({_num(MIN_DURATION_PERIODS * cp)} s) so the path is sampled, got "
               f"{_num(tr.period)} s", blame=("control_period",))
    c.finite("trajectory.amplitude", tr.amplitude)
    c.finite("trajectory.omega", tr.omega)
    c.nyquist("trajectory.omega", tr.omega, cp, "control_period")
    if not 0 <= tr.joint < 2 * n:
        c.fail("trajectory.joint", f"must be a joint index 0..{2 * n - 1} (0 = A1, "
               f"{n} = B1), got {tr.joint}")
    c.one_of("trajectory.offset", tr.offset, JOINT_SINE_OFFSETS, "offset")
    tracking = s.law.tracks
    if tracking and tr.kind in ("circle", "hold") and not st.with_object:
        c.fail("trajectory.kind", f"'{tr.kind}' moves the cube, but station.with_object is "
               "false (use joint_sine, or keep the cube)", blame=("station.with_object",))

    imp = s.impedance
    # Diagonal M_m, B_m, K_m: M_m must be positive definite (eq. 21 divides by it); B_m and
    # K_m only positive semi-definite, because K_m = 0 on the squeeze axis is deliberate (it
    # gives zero steady-state force error, README), and the squeeze loop's damping comes
    # from the servo even with B_m = 0.
    M_m = c.vector("impedance.M_m", imp.M_m, N_WRENCH, " (arm A x y z rx ry rz, then arm B)")
    c.entries("impedance.M_m", M_m, AXIS_NAMES, True,
              "; M_m must be positive definite: eq. 21 is solved for xi'' with M_m^-1")
    B_m = c.vector("impedance.B_m", imp.B_m, N_WRENCH, " (arm A x y z rx ry rz, then arm B)")
    c.entries("impedance.B_m", B_m, AXIS_NAMES, False,
              "; B_m must be positive semi-definite")
    K_m = c.vector("impedance.K_m", imp.K_m, N_WRENCH, " (arm A x y z rx ry rz, then arm B)")
    c.entries("impedance.K_m", K_m, AXIS_NAMES, False,
              "; K_m must be positive semi-definite (0 on the force axes is intended)")
    K_eId = c.vector("impedance.K_eId", imp.K_eId, N_WRENCH, " (arm A x y z rx ry rz, then arm B)")
    c.entries("impedance.K_eId", K_eId, AXIS_NAMES, False,
              "; a negative force gain turns the squeeze loop's feedback positive")
    c.vector("impedance.F_eId", imp.F_eId, N_WRENCH, " (arm A x y z rx ry rz, then arm B)")

    c.non_negative("impedance.null_space_gain", imp.null_space_gain)
    c.positive("impedance.pinv_sigma0", imp.pinv_sigma0)
    c.non_negative("impedance.pinv_lambda_max", imp.pinv_lambda_max)
    for name in ("pinv_sigma0", "pinv_lambda_max"):
        c.at_most(f"impedance.{name}", getattr(imp, name), MAX_PINV_DAMPING,
                  " (the Jacobian's singular values are of order 1 m/rad)")

    sm = s.controller
    if isinstance(sm, SlidingModeConfig):
        joints = description.joint_names()
        Lam = c.vector("controller.Lambda", sm.Lambda, 2 * n, f" (joints {_joint_range(n)})")
        c.entries("controller.Lambda", Lam, joints, True,
                  "; s = de + Lambda e converges only for Lambda > 0")
        k = c.vector("controller.switching_gain", sm.switching_gain, 2 * n,
                     f" (joints {_joint_range(n)})")
        c.entries("controller.switching_gain", k, joints, False, "")
        c.positive("controller.eta", sm.eta)
        c.positive("controller.epsilon", sm.epsilon, " (the tanh boundary divides by it)")
    if isinstance(sm, SuperTwisting):
        joints = description.joint_names()
        Lam = c.vector("controller.Lambda", sm.Lambda, 2 * n, f" (joints {_joint_range(n)})")
        c.entries("controller.Lambda", Lam, joints, True,
                  "; s = de + Lambda e converges only for Lambda > 0")
        for gain in ("k1", "k2"):
            k = c.vector(f"controller.{gain}", getattr(sm, gain), 2 * n,
                         f" (joints {_joint_range(n)})")
            c.entries(f"controller.{gain}", k, joints, True,
                      "; the super-twisting algorithm converges only for k1, k2 > 0")
        c.one_of("controller.discretisation", sm.discretisation, DISCRETISATIONS,
                 "discretisation")

    d = s.disturbance
    c.one_of("disturbance.arm", d.arm, ARMS, "arm")
    direction = c.vector("disturbance.direction", d.direction, 3, " (x, y, z)")
    if d.enabled and not np.linalg.norm(direction) > 0:
        c.fail("disturbance.direction", "must be a non-zero vector when the disturbance is "
               "enabled, got [0, 0, 0]", blame=("disturbance.enabled",))
    c.finite("disturbance.amplitude", d.amplitude)
    c.finite("disturbance.omega", d.omega)
    c.nyquist("disturbance.omega", d.omega, ts, TIME_STEP)

    noise = s.sensor_noise
    sensor_axes = tuple(f"{arm}.{ax}" for arm in "AB"
                        for ax in ("fx", "fy", "fz", "mx", "my", "mz"))
    std = c.vector("sensor_noise.stddev", noise.stddev, N_WRENCH,
                   " (arm A fx fy fz mx my mz, then arm B)")
    c.entries("sensor_noise.stddev", std, sensor_axes, False, "")
    c.vector("sensor_noise.bias", noise.bias, N_WRENCH, " (arm A fx fy fz mx my mz, then arm B)")
    if not 0 <= s.control_delay_ticks <= MAX_CONTROL_DELAY_TICKS:
        c.fail("control_delay_ticks", f"must be in 0..{MAX_CONTROL_DELAY_TICKS} control "
               f"periods, got {s.control_delay_ticks}")
    if not 0 <= s.random_seed < 2**32:
        c.fail("random_seed", f"must be in 0..{2**32 - 1}, got {s.random_seed}")
    c.vector("initial_offset.q_a", s.initial_offset.q_a, 7, " (joints 1..7) [rad]")
    c.vector("initial_offset.q_b", s.initial_offset.q_b, 7, " (joints 1..7) [rad]")

    g = s.guards
    c.positive("guards.max_object_error_m", g.max_object_error_m)
    c.positive("guards.max_internal_force_N", g.max_internal_force_N)
    c.non_negative("guards.joint_limit_margin_rad", g.joint_limit_margin_rad)
    c.positive("guards.max_weld_force_N", g.max_weld_force_N)
    c.positive("guards.max_grasp_slip_m", g.max_grasp_slip_m)


def _check_cube_fits(s: Scenario, c: _Checker) -> None:
    """The cube fits between the two bases (the arms hold it between their flanges) and its
    rigid-body inertia is physically valid (Drake's SpatialInertia check), so an impossible
    station is refused here, not by the plant at build time."""
    from pydrake.multibody.tree import SpatialInertia, UnitInertia

    st = s.station
    if not st.with_object:
        return
    gap = float(np.linalg.norm(np.subtract(st.base_b, st.base_a)))
    if not st.object_side < gap:
        c.fail("station.object_side", f"must be less than the distance between the bases "
               f"(|base_b - base_a| = {gap:.4g} m: the arms hold the cube between them), got "
               f"{_num(st.object_side)} m", blame=("station.base_a", "station.base_b"))
    side = st.object_side
    try:
        ok = SpatialInertia(st.object_mass, np.zeros(3),
                            UnitInertia.SolidBox(side, side, side)).IsPhysicallyValid()
    except RuntimeError:
        ok = False
    if not ok:
        c.fail("station.object_side", f"a {_num(side)} m cube of {_num(st.object_mass)} kg "
               "has no physically valid inertia", blame=("station.object_mass",))


def _check_friction_grasp(s: Scenario, c: _Checker) -> None:
    """The pads' contact properties and a squeeze the pads can be placed for."""
    st, f = s.station, s.station.friction
    if not st.with_object:
        c.fail("station.grasp", "a friction grasp needs the cube (station.with_object: true)",
               blame=("station.with_object",))
    for name in ("mu_static", "mu_dynamic", "pad_hydroelastic_modulus", "pad_resolution_hint"):
        c.positive(f"station.friction.{name}", getattr(f, name))
    c.one_of("station.friction.pad_geometry", f.pad_geometry, PAD_GEOMETRIES, "pad geometry")
    c.non_negative("station.friction.relaxation_time", f.relaxation_time)
    c.non_negative("station.friction.hunt_crossley_dissipation", f.hunt_crossley_dissipation)
    size = c.vector("station.friction.pad_size", f.pad_size, 3,
                    " (width, thickness, height) [m]")
    c.entries("station.friction.pad_size", size, ("width", "thickness", "height"), True, "")
    if size[0] > st.object_side or size[2] > st.object_side:
        c.fail("station.friction.pad_size", f"a pad wider than the cube's face "
               f"({_num(st.object_side)} m) is not a face contact, got {list(size)}")
    if f.mu_dynamic > f.mu_static:
        c.fail("station.friction.mu_dynamic", f"must not exceed mu_static = "
               f"{_num(f.mu_static)} (Drake's CoulombFriction), got {_num(f.mu_dynamic)}")
    squeeze, other = s.impedance.F_eId[1], s.impedance.F_eId[7]
    if not squeeze > 0 or abs(squeeze + other) > 1e-9 * abs(squeeze):
        c.fail("impedance.F_eId", "a friction grasp starts squeezed at the desired internal "
               f"force: A.y must be positive and B.y = -A.y, got A.y = {_num(squeeze)}, "
               f"B.y = {_num(other)}", blame=("station.grasp",))
