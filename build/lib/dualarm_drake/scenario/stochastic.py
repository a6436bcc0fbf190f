"""Seeded uncertainty in a scenario: drawing its distributions (pure data, no Drake systems).

A scenario's ``Scalar`` / ``Vector`` fields may hold Drake's stochastic schema types
(``!Uniform``, ``!Gaussian``, ``!UniformDiscrete``, ``!UniformVector``, ...), as in Drake's
``examples/hardware_sim``. ``resolve(scenario)`` draws every one of them, in the schema's field
order, from one ``RandomGenerator(scenario.random_seed)`` and returns a scenario holding
numbers only: that resolved scenario is what is built, run and written to ``scenario.yaml``,
so ``dualarm run`` on it replays the run exactly. ``draw_scenarios`` makes the M scenarios of
a Monte Carlo study (seed S + i for sample i). The sensor noise's samples are a separate
stream derived from ``random_seed`` (``noise_seed``; ``station.noise`` uses it).
"""

from __future__ import annotations

import copy
import dataclasses as dc
import math

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common import schema as S

from dualarm_drake.scenario.schema import Scenario, ScenarioError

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


def noise_active(scenario: Scenario) -> bool:
    """Whether the (resolved) scenario adds anything to the wrist-sensor readings."""
    cfg = scenario.sensor_noise
    return bool(np.any(np.asarray(cfg.stddev) != 0) or np.any(np.asarray(cfg.bias) != 0))


def offset_active(scenario: Scenario) -> bool:
    """Whether the (resolved) scenario starts the arms away from q_start."""
    o = scenario.initial_offset
    return bool(np.any(np.asarray(o.q_a) != 0) or np.any(np.asarray(o.q_b) != 0))
