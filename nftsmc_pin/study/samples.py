"""Sampling the conditions of a study: which plant, disturbance and start each run gets.

A study file is a scenario (:mod:`nftsmc_pin.scenario`) plus a ``[sample]`` table whose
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

Sample i is a flat dict of dotted keys (``"plant.payload"``), drawn from
``numpy.random.default_rng(seed)`` in one fixed order, so the same seed gives the same
samples whatever the engine or the number of workers. Each sample also carries a ``seed``
of its own for the scenario's random parts (noise, random torque).
"""

from __future__ import annotations

import copy
from dataclasses import asdict

import numpy as np

from ..exceptions import InvalidInputError
from ..scenario import Scenario

#: Keys drawn once per joint (a per-joint vector) rather than once per run.
PER_JOINT_KEYS = frozenset({"initial_error"})


def flatten_ranges(table: dict, prefix: str = "") -> dict[str, tuple[float, float]]:
    """``{"plant": {"payload": [0, 1]}}`` -> ``{"plant.payload": (0.0, 1.0)}``, checked."""
    flat = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_ranges(value, prefix=f"{name}."))
            continue
        try:
            low, high = (float(x) for x in value)
        except (TypeError, ValueError):
            raise InvalidInputError(f"[sample] {name} must be a range [low, high]; "
                                    f"got {value!r}") from None
        if not low <= high:
            raise InvalidInputError(f"[sample] {name}: low must be <= high; got {value!r}")
        flat[name] = (low, high)
    return flat


def draw_samples(ranges: dict[str, tuple[float, float]], n: int, seed: int, nv: int) -> list[dict]:
    """``n`` samples from uniform ``ranges``; the same (ranges, n, seed, nv), the same samples."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError(f"the number of runs must be an integer >= 1; got {n!r}")
    rng = np.random.default_rng(seed)
    columns = {}
    for name in sorted(ranges):  # a fixed order: the draws do not depend on dict order
        low, high = ranges[name]
        width = nv if name.split(".")[-1] in PER_JOINT_KEYS else None
        shape = (n,) if width is None else (n, width)
        columns[name] = rng.uniform(low, high, size=shape)
    seeds = np.random.SeedSequence(seed).generate_state(n, dtype=np.uint32)
    samples = []
    for i in range(n):
        sample = {"sample": i, "seed": int(seeds[i])}
        for name, column in columns.items():
            value = column[i]
            sample[name] = value.tolist() if np.ndim(value) else float(value)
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
