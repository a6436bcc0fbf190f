"""Seeded uncertainty in a scenario: drawing its distributions, sensor noise, initial offsets.

A scenario's ``Scalar`` / ``Vector`` fields (scenario.py) may hold Drake's stochastic schema
types (``!Uniform``, ``!Gaussian``, ``!UniformDiscrete``, ``!UniformVector``, ...), as in
Drake's ``examples/hardware_sim``. ``resolve(scenario)`` draws every one of them, in the
schema's field order, from one ``RandomGenerator(scenario.random_seed)`` and returns a
scenario holding numbers only: that resolved scenario is what is built, run and written to
``scenario.yaml``, so ``dualarm run`` on it replays the run exactly. ``draw_scenarios`` makes
the M scenarios of a Monte Carlo study (seed S + i for sample i).

The sensor noise's sample sequence is not part of the resolved scenario's numbers; it is a
function of ``random_seed`` (a separate Drake RandomGenerator stream, ``noise_seed``), so it
replays too.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import math

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common import schema as S

from dualarm_drake.scenario import Scenario, ScenarioError

SEED_MAX = 2**32 - 1
"""Drake's RandomGenerator takes a 32-bit seed."""


def is_distribution(value) -> bool:
    """True for a Drake scalar or vector distribution that is not yet drawn."""
    return isinstance(value, S.Distribution | S.DistributionVector)


def _check_params(value, path: str) -> None:
    """Distribution parameters that Drake would sample without complaint but are wrong."""
    if isinstance(value, S.Gaussian) and not value.stddev >= 0:
        raise ScenarioError(f"{path}: !Gaussian stddev must be >= 0, got {value.stddev:g}")
    if isinstance(value, S.Uniform) and not value.min <= value.max:
        raise ScenarioError(f"{path}: !Uniform needs min <= max, got min {value.min:g}, "
                            f"max {value.max:g}")
    if isinstance(value, S.UniformDiscrete) and len(value.values) == 0:
        raise ScenarioError(f"{path}: !UniformDiscrete needs at least one value")
    if isinstance(value, S.GaussianVectorX):
        if len(value.stddev) not in (1, len(value.mean)):
            raise ScenarioError(f"{path}: !GaussianVector stddev must have 1 or "
                                f"{len(value.mean)} entries, got {len(value.stddev)}")
        if not np.all(np.asarray(value.stddev) >= 0):
            raise ScenarioError(f"{path}: !GaussianVector stddev must be >= 0")
    if isinstance(value, S.UniformVectorX):
        lo, hi = np.asarray(value.min), np.asarray(value.max)
        if lo.shape != hi.shape:
            raise ScenarioError(f"{path}: !UniformVector min and max must have the same "
                                f"length, got {lo.size} and {hi.size}")
        if not np.all(lo <= hi):
            raise ScenarioError(f"{path}: !UniformVector needs min <= max in every entry")


def _walk(obj, prefix: str, visit) -> None:
    """Call ``visit(owner, field_name, value, dotted_path)`` on every non-dataclass field."""
    for f in dc.fields(obj):
        value = getattr(obj, f.name)
        path = f"{prefix}{f.name}"
        if dc.is_dataclass(value):
            _walk(value, path + ".", visit)
        else:
            visit(obj, f.name, value, path)


def resolve(scenario: Scenario, drawn: dict | None = None) -> Scenario:
    """A copy of ``scenario`` with every distribution replaced by a draw (numbers only).

    Draws come from ``RandomGenerator(scenario.random_seed)`` in the schema's field order,
    so the same scenario always resolves to the same numbers. A scenario without
    distributions is returned unchanged (the same object). ``drawn``, if given, receives
    ``{dotted field: drawn value}``.
    """
    found: list[str] = []
    _walk(scenario, "", lambda _o, _n, v, p: found.append(p) if is_distribution(v) else None)
    if not found:
        return scenario
    check_seed(scenario.random_seed)
    out = copy.deepcopy(scenario)
    generator = RandomGenerator(int(scenario.random_seed))

    def visit(owner, name, value, path):
        if not is_distribution(value):
            return
        _check_params(value, path)
        sample = value.Sample(generator)
        if isinstance(value, S.Distribution):
            sample = float(sample)
            if not math.isfinite(sample):
                raise ScenarioError(f"{path}: the draw is not finite ({sample})")
        else:
            sample = [float(x) for x in np.asarray(sample).ravel()]
        setattr(owner, name, sample)
        if drawn is not None:
            drawn[path] = sample

    _walk(out, "", visit)
    return out


def check_seed(seed) -> int:
    """``seed`` as an int in Drake's 32-bit range, or a ScenarioError naming random_seed."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not (
            0 <= seed <= SEED_MAX):
        raise ScenarioError(f"random_seed: must be an integer in 0..{SEED_MAX}, got {seed!r}")
    return int(seed)


def noise_seed(random_seed: int) -> int:
    """Seed of the sensor-noise stream: a second stream derived from ``random_seed`` (the
    first number it generates), so the noise is not the same numbers as the draws."""
    return int(RandomGenerator(check_seed(random_seed))())


def draw_scenarios(scenario: Scenario, samples: int, seed: int) -> list[tuple[int, Scenario,
                                                                             dict]]:
    """Monte Carlo draws: ``samples`` resolved copies of ``scenario`` with ``random_seed``
    ``seed + i``; each as ``(seed_i, resolved scenario, {field: drawn value})``."""
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ScenarioError(f"--samples: must be a positive integer, got {samples!r}")
    check_seed(seed)
    check_seed(seed + samples - 1)
    out = []
    for i in range(samples):
        s = copy.deepcopy(scenario)
        s.random_seed = seed + i
        drawn: dict = {}
        out.append((seed + i, resolve(s, drawn), drawn))
    return out


# ------------------------------------------------------------------------- sensor noise


def noise_active(scenario: Scenario) -> bool:
    """Whether the (resolved) scenario adds anything to the wrist-sensor readings."""
    cfg = scenario.sensor_noise
    return bool(np.any(np.asarray(cfg.stddev) != 0) or np.any(np.asarray(cfg.bias) != 0))


def add_sensor_noise(builder, scenario: Scenario, sensing) -> object:
    """Drake RandomSource (unit Gaussian, one sample per control period) -> Gain(stddev) ->
    Adder(+ bias) -> ``sensing.wrench_noise``. Returns the RandomSource (its random state is
    set from ``random_seed`` by ``set_random_state``)."""
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain, RandomSource

    cfg = scenario.sensor_noise
    source = builder.AddNamedSystem(
        "sensor_noise", RandomSource(RandomDistribution.kGaussian, 12,
                                     scenario.control_period))
    gain = builder.AddNamedSystem("sensor_noise_stddev", Gain(np.asarray(cfg.stddev, float)))
    bias = builder.AddNamedSystem("sensor_bias", ConstantVectorSource(np.asarray(cfg.bias,
                                                                                 float)))
    add = builder.AddNamedSystem("sensor_error", Adder(2, 12))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    builder.Connect(gain.get_output_port(), add.get_input_port(0))
    builder.Connect(bias.get_output_port(), add.get_input_port(1))
    builder.Connect(add.get_output_port(), sensing.wrench_noise)
    return source


def set_random_state(diagram, scenario: Scenario, root_context) -> None:
    """Seed the sensor-noise source (if any) from ``scenario.random_seed``.

    Drake's RandomSource otherwise seeds each instance from a process-wide counter, so the
    noise would depend on how many diagrams the process built before.
    """
    if not diagram.HasSubsystemNamed("sensor_noise"):
        return
    source = diagram.GetSubsystemByName("sensor_noise")
    source.SetRandomContext(source.GetMyMutableContextFromRoot(root_context),
                            RandomGenerator(noise_seed(scenario.random_seed)))


# ---------------------------------------------------------------------- initial offsets


def offset_active(scenario: Scenario) -> bool:
    """Whether the (resolved) scenario starts the arms away from q_start."""
    o = scenario.initial_offset
    return bool(np.any(np.asarray(o.q_a) != 0) or np.any(np.asarray(o.q_b) != 0))


def offset_start(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Start joints (q_a, q_b) and the cube's start pose (4x4, or None without the cube).

    Arm A starts at q_start_a + q_a. With the cube, arm B's flange must keep its pose
    relative to arm A's (the two welds hold at t = 0): damped least squares from
    q_start_b + q_b puts it there (the 7th, redundant direction keeps the offset), and the
    cube moves rigidly with arm A's flange. Without the cube arm B starts at q_start_b + q_b.
    """
    from dualarm_drake import iiwa_params as P
    from dualarm_drake.validate import ik_dls

    st, o = scenario.station, scenario.initial_offset
    base_a, base_b = np.asarray(st.base_a, float), np.asarray(st.base_b, float)
    qa0, qb0 = np.asarray(st.q_start_a, float), np.asarray(st.q_start_b, float)
    qa, qb = qa0 + np.asarray(o.q_a, float), qb0 + np.asarray(o.q_b, float)
    if not st.with_object:
        return qa, qb, None
    Xa0 = P.dh_forward_kinematics(qa0, base_a)
    Xb0 = P.dh_forward_kinematics(qb0, base_b)
    Xo0 = np.eye(4)
    Xo0[:3, 3] = 0.5 * (Xa0[:3, 3] + Xb0[:3, 3])  # station.object_pose_at_start
    Xa = P.dh_forward_kinematics(qa, base_a)
    Xb_d = Xa @ np.linalg.solve(Xa0, Xb0)
    qb, err = ik_dls(qb, base_b, Xb_d[:3, 3], Xb_d[:3, :3], P.POSITION_LIMITS)
    if err is not None:
        raise ScenarioError(f"initial_offset: arm B cannot keep its grasp with arm A offset "
                            f"by {list(np.round(o.q_a, 4))} rad ({err})")
    return qa, qb, Xa @ np.linalg.solve(Xa0, Xo0)


def set_initial_offset(station, scenario: Scenario, root_context) -> None:
    """Put the plant in ``root_context`` at the offset start (``offset_start``), at rest."""
    if not offset_active(scenario):
        return
    from pydrake.math import RigidTransform

    plant = station.plant
    ctx = plant.GetMyMutableContextFromRoot(root_context)
    qa, qb, X_WO = offset_start(scenario)
    plant.SetPositions(ctx, station.arms["iiwa_a"], qa)
    plant.SetPositions(ctx, station.arms["iiwa_b"], qb)
    if X_WO is not None and station.object_body is not None:
        plant.SetFreeBodyPose(ctx, station.object_body, RigidTransform(X_WO))
