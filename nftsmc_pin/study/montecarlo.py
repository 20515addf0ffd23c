"""Monte Carlo robustness studies: every controller on the same sampled plants and conditions.

:func:`monte_carlo` draws ``n`` samples of a study's ranges (:mod:`.samples`), runs each
controller on each sample with the chosen engine (:mod:`.engines`), appends every finished
run to the results file (:mod:`.store`) and returns the table, one row per (sample,
controller), sorted. The same seed gives the same samples, and so the same table, on every
engine and worker count.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import InvalidInputError, NftsmcError
from ..scenario import CONTROLLERS, Scenario, read_toml
from .batched import simulate_batch
from .engines import BatchedEngine, make_engine
from .runs import Task, row_of, run_task, scenario_of
from .samples import check_ranges, draw_samples, flatten_ranges
from .store import ResultsFile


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


@dataclass
class StudyTable:
    """The rows of a study, one per (sample, controller), sorted by sample then controller."""

    rows: list[dict]
    controllers: tuple[str, ...]

    @property
    def columns(self) -> list[str]:
        """Every column name, in first-seen order."""
        names: dict[str, None] = {}
        for row in self.rows:
            names.update(dict.fromkeys(row))
        return list(names)

    def select(self, controller: str | None = None, status: str | None = None) -> list[dict]:
        """The rows of one controller and/or status."""
        return [r for r in self.rows if (controller is None or r["controller"] == controller)
                and (status is None or r["status"] == status)]

    def column(self, name: str, controller: str | None = None) -> list:
        """One column's values (None where a row lacks it), optionally of one controller."""
        return [row.get(name) for row in self.select(controller)]

    def totals(self, metric: str) -> dict[str, list[float]]:
        """Per controller, ``metric`` (e.g. "iae") summed over joints, for its finished runs."""
        totals = {}
        for name in self.controllers:
            values = []
            for row in self.select(name, status="ok"):
                joints = [v for k, v in row.items()
                          if k.startswith(f"{metric}_") and k[len(metric) + 1:].isdigit()]
                if joints and all(v is not None for v in joints):
                    values.append(float(sum(joints)))
            totals[name] = values
        return totals

    def summary(self) -> dict:
        """Per controller: runs by status, and mean and quantiles of IAE and effort (Σ joints)."""
        summary = {}
        iae, effort = self.totals("iae"), self.totals("effort")
        for name in self.controllers:
            rows = self.select(name)
            entry = {"runs": len(rows), **{status: sum(r["status"] == status for r in rows)
                                           for status in ("ok", "diverged", "error")}}
            for key, values in (("iae", iae[name]), ("effort", effort[name])):
                if values:
                    p10, median, p90 = np.quantile(values, [0.1, 0.5, 0.9]).tolist()
                    entry[key] = {"mean": float(np.mean(values)), "p10": p10, "median": median,
                                  "p90": p90, "max": max(values)}
            summary[name] = entry
        return summary

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the table as CSV (lists such as per-joint initial errors as 'a;b')."""
        path = Path(path)
        columns = self.columns
        with path.open("w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(columns)
            for row in self.rows:
                writer.writerow([";".join(map(str, v)) if isinstance(v, list) else
                                 ("" if v is None else v) for v in (row.get(c) for c in columns)])
        return path


def monte_carlo(
    study: Study | str | os.PathLike,
    controllers: Sequence[str] = ("nftsmc", "tsmc", "smc"),
    n: int = 100,
    seed: int = 0,
    *,
    engine="serial",
    workers: int | None = None,
    address: str | None = None,
    batch_size: int = 128,
    out: str | os.PathLike | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> StudyTable:
    """Run every controller on ``n`` sampled conditions; one row per run.

    Args:
        study: a :class:`Study` or the path of its TOML file.
        controllers: keys of :data:`nftsmc_pin.scenario.CONTROLLERS`; the study's
            ``[gains]`` apply to its own ``controller`` only, the others keep the paper's.
        n: number of samples (each run by every controller).
        seed: the samples' seed.
        engine: "serial", "processes", "dask", "batched", or an engine object.
        workers: worker processes (processes, dask's LocalCluster).
        address: a Dask scheduler's address (engine "dask"); None starts a LocalCluster.
        batch_size: runs advanced together by the batched engine.
        out: a folder for ``runs.jsonl`` (each run appended as it finishes); None keeps the
            rows in memory only.
        resume: continue the study already in ``out``, running only the missing runs.
        progress: called as ``progress(done, total)`` after each finished run.

    Returns:
        The table (failed runs included, with their status and error).
    """
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown or not controllers:
        raise InvalidInputError(f"unknown controller(s) {unknown}; choose from "
                                f"{sorted(CONTROLLERS)}")
    base = asdict(study.scenario)
    nominal = study.scenario.nominal_model()
    samples = draw_samples(study.ranges, n, seed, nominal.nv)
    tasks = [Task(_for_controller(base, study.scenario, name), name, sample)
             for sample in samples for name in controllers]
    header = {"scenario": base, "ranges": {k: list(v) for k, v in study.ranges.items()},
              "n": n, "seed": seed, "controllers": list(controllers)}
    store = ResultsFile(Path(out) / "runs.jsonl", header, resume=resume) if out else None
    rows: dict = {} if store is None else store.rows
    pending = [task for task in tasks if task.key not in rows]
    done = len(tasks) - len(pending)
    engine = make_engine(engine, workers=workers, address=address, batch_size=batch_size)
    try:
        finished = (_batched_rows(pending, engine) if isinstance(engine, BatchedEngine)
                    else engine.imap_unordered(run_task, pending))
        for row in finished:
            if store is None:
                rows[(row["sample"], row["controller"])] = row
            else:
                store.append(row)
            done += 1
            if progress is not None:
                progress(done, len(tasks))
    finally:
        engine.close()
        if store is not None:
            store.close()
    order = {name: i for i, name in enumerate(controllers)}
    table = sorted(rows.values(), key=lambda r: (r["sample"], order[r["controller"]]))
    return StudyTable(rows=table, controllers=tuple(controllers))


def _for_controller(base: dict, scenario: Scenario, name: str) -> dict:
    """The scenario data for controller ``name``: its gains only if it is the study's own."""
    return {**base, "controller": name, "gains": base["gains"] if name == scenario.controller
            else {}}


#: Sample keys a batch's runs may differ in; every other sampled key (plant, gains,
#: reference, ...) must be shared by the runs of one batch.
_PER_RUN_KEYS = ("sample", "seed", "initial_error", "disturbance.", "friction.", "noise.")


def _batched_rows(tasks: list[Task], engine: BatchedEngine):
    """Rows of ``tasks`` run in batches of runs that share plant, controller and reference."""
    groups: dict = {}
    for task in tasks:
        shared = tuple(sorted((k, str(v)) for k, v in task.sample.items()
                              if not k.startswith(_PER_RUN_KEYS)))
        groups.setdefault((task.controller, shared), []).append(task)
    for group in groups.values():
        scenario = scenario_of(group[0])
        nominal = scenario.nominal_model()
        if (nominal.nq != nominal.nv  # the batched simulator needs nq = nv: run one by one
                or getattr(scenario, "plant_engine", "pinocchio") != "pinocchio"):  # MuJoCo too
            yield from (run_task(task) for task in group)
            continue
        for start in range(0, len(group), engine.batch_size):
            chunk = group[start:start + engine.batch_size]
            try:
                runs = [scenario_of(task).prepare(nominal) for task in chunk]
            except Exception:  # a bad sample: let run_task record each run's own error
                yield from (run_task(task) for task in chunk)
                continue
            first = runs[0]
            try:
                results = simulate_batch(
                    first.plant, first.controller, first.reference, [r.q0 for r in runs],
                    [r.v0 for r in runs], scenario.duration, scenario.dt,
                    substeps=scenario.substeps, disturbances=[r.disturbance for r in runs],
                    frictions=[r.friction for r in runs], noises=[r.noise for r in runs],
                    actuator_limit=scenario.actuator_limit, threads=engine.threads)
            except (NftsmcError, ValueError):  # options the batch refuses: each run records its own
                yield from (run_task(task) for task in chunk)
                continue
            for task, result in zip(chunk, results, strict=True):
                if isinstance(result, Exception):
                    yield row_of(task, status="diverged", error=str(result))
                else:
                    yield row_of(task, status="ok", result=result)
