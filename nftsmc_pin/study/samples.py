"""Sampling the conditions of a study: which plant, disturbance and start each run gets.

A study file is a scenario (:mod:`nftsmc_pin.study.scenario`) plus a ``[sample]`` table whose
nested keys mirror the scenario's and give uniform ranges ``[low, high]``::

    [sample]
    initial_error = [-0.2, 0.2]       # drawn per joint [rad]
    [sample.plant]
    payload = [-2.0, 2.0]             # [kg] at the payload frame
    mass_scale = [0.8, 1.2]           # one factor for every body
    [sample.disturbance]
    sine = [0.0, 5.0]                 # [N m]
    [sample.friction]
    viscous = [0.0, 0.5]

Sample i is a flat dict of dotted keys (``"plant.payload"``), drawn from its own generator
(child i of ``numpy.random.SeedSequence(seed)``) in one fixed order, so the same seed gives
the same samples whatever the engine, the number of workers or the number of runs. Each
sample also carries a ``seed`` of its own for the scenario's random parts (noise, random
torque). A :class:`Study` is a scenario and its ranges.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..checks import _short
from ..exceptions import InvalidInputError
from .scenario import Scenario, read_toml

#: Keys drawn once per joint (a per-joint vector) rather than once per run.
PER_JOINT_KEYS = frozenset({"initial_error"})


def flatten_ranges(table: dict, prefix: str = "") -> dict[str, tuple[float, float]]:
    """``{"plant": {"payload": [0, 1]}}`` -> ``{"plant.payload": (0.0, 1.0)}``, checked.

    Raises:
        InvalidInputError: a value that is not a range [low, high] of two finite numbers
            with low <= high.
    """
    flat = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_ranges(value, prefix=f"{name}."))
            continue
        if (not isinstance(value, list | tuple) or len(value) != 2
                or not all(isinstance(x, int | float) and not isinstance(x, bool)
                           for x in value)):
            raise InvalidInputError(f"[sample] {name} must be a range [low, high] of two "
                                    f"numbers; got {_short(value)}")
        try:
            low, high = float(value[0]), float(value[1])
        except OverflowError:  # an integer of hundreds of digits
            low = high = math.inf
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            shown = ", ".join(_short(x) for x in value)
            raise InvalidInputError(f"[sample] {name} must have finite low <= high (within "
                                    f"the range of a double, 1.8e308); got [{shown}]")
        flat[name] = (low, high)
    return flat


#: The keys a ``[sample]`` section may vary (gains and reference: any of their keys).
SAMPLE_SECTIONS = {
    "plant": {"payload", "mass_scale"},
    "disturbance": {"constant", "step", "step_time", "sine", "sine_frequency", "random"},
    "friction": {"viscous", "coulomb", "smoothing"},
    "noise": {"q_std", "v_std"},
    "gains": None,
    "reference": None,
}
SAMPLE_TOP_LEVEL = {"initial_error"}


def check_ranges(ranges: dict) -> dict[str, tuple[float, float]]:
    """Validate flat ranges: known keys, finite numbers, low <= high; return them as floats."""
    checked = flatten_ranges({name: list(value) if isinstance(value, tuple) else value
                              for name, value in ranges.items()})
    for name in checked:
        section, _, key = name.rpartition(".")
        if not section:
            known = name in SAMPLE_TOP_LEVEL
        else:
            allowed = SAMPLE_SECTIONS.get(section, set())
            known = section in SAMPLE_SECTIONS and (allowed is None or key in allowed)
        if not known:
            options = sorted(SAMPLE_TOP_LEVEL) + [
                f"{s}.{k}" for s, keys in SAMPLE_SECTIONS.items() for k in sorted(keys or {"*"})]
            raise InvalidInputError(f"[sample] {name} is not a key a study can vary; "
                                    f"choose from {options}")
    return checked


def draw_samples(ranges: dict[str, tuple[float, float]], n: int, seed: int, nv: int) -> list[dict]:
    """``n`` samples from uniform ``ranges``.

    Sample i comes from its own generator, ``SeedSequence(seed).spawn`` child i, drawing the
    ranges in sorted key order: it does not depend on n, on the engine or on the workers.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError(f"the number of runs must be an integer >= 1; got {n!r}")
    samples = []
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(n)):
        rng = np.random.default_rng(child)
        sample = {"sample": i, "seed": int(child.generate_state(1, dtype=np.uint32)[0])}
        for name in sorted(ranges):
            low, high = ranges[name]
            if name.split(".")[-1] in PER_JOINT_KEYS:
                sample[name] = rng.uniform(low, high, size=nv).tolist()
            else:
                sample[name] = float(rng.uniform(low, high))
        samples.append(sample)
    return samples


def apply_sample(scenario: Scenario, sample: dict) -> Scenario:
    """A copy of ``scenario`` with the sample's values in place (the original is unchanged)."""
    values = copy.deepcopy(asdict(scenario))
    for name, value in sample.items():
        if name in ("sample", "seed"):
            continue
        *sections, key = name.split(".")
        target = values
        for section in sections:
            if not isinstance(target.get(section), dict):
                raise InvalidInputError(f"[sample] {name}: the scenario has no table [{section}]")
            target = target[section]
        if not sections and key not in values:
            raise InvalidInputError(f"[sample] {name}: not a scenario key")
        target[key] = value
    if values["noise"]:
        values["noise"]["seed"] = sample["seed"]
    if "random" in values["disturbance"]:
        values["disturbance"]["random_seed"] = sample["seed"]
    return Scenario(**values)


@dataclass
class Study:
    """A scenario and the ranges its runs are sampled from."""

    scenario: Scenario
    ranges: dict = field(default_factory=dict)

    def __post_init__(self):
        self.ranges = check_ranges(self.ranges)

    @classmethod
    def from_dict(cls, values: dict, base: Path | None = None) -> Study:
        """A scenario's keys plus a ``[sample]`` table of ranges."""
        values = dict(values)
        ranges = flatten_ranges(values.pop("sample", {}))
        return cls(Scenario.from_dict(values, base=base), ranges)

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> Study:
        """Read a study file (see :mod:`nftsmc_pin.study.samples` for the ``[sample]`` table)."""
        return cls.from_dict(read_toml(path, "study"), base=Path(path).parent)
