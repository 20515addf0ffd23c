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
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import EngineNotice, InvalidInputError, WorkerDiedError
from ..scenario import CONTROLLERS, Scenario, read_toml
from .chunks import (
    BATCH_KEYS,
    MIN_BATCH,
    Chunk,
    iter_chunk,
    plan_chunks,
    run_chunk,
    shares_plants,
)
from .engines import ENGINES, BatchedEngine, SerialEngine, default_workers, make_engine
from .runs import Task
from .samples import check_ranges, draw_samples, flatten_ranges
from .store import ResultsFile, file_sha256, result_versions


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
        engine: "auto", "serial", "processes", "dask", "batched", or an engine object.
            ``auto`` batches the runs that can be batched (in worker processes, each
            batching its chunks, when there are several cores; in this process otherwise)
            and sends the others to worker processes one by one; it says which in
            one :class:`~nftsmc_pin.exceptions.EngineNotice`. Runs can be batched when they
            share controller gains and reference: their plants may differ (sampled
            payload, mass scale), then each gets its own ABA. ``batched`` runs the runs it
            cannot batch serially, with a notice.
        workers: worker processes (processes, dask's LocalCluster).
        address: a Dask scheduler's address (engine "dask"); None starts a LocalCluster.
        batch_size: most runs advanced together by the batched simulator.
        out: a folder for ``runs.jsonl`` (each run appended as it finishes; the folder is
            locked for this study); None keeps the rows in memory only.
        resume: continue the study already in ``out``, running only the missing runs.
        progress: called as ``progress(done, total)`` after each finished run.

    Returns:
        The table (failed runs included, with their status and error).

    Raises:
        InvalidInputError: bad arguments, or ``out`` holds another study.
        StudyLockedError: another study is running in ``out``.
        ResultsWriteError: the results file could not be written (what is on disk is whole).
        EngineUnavailableError: the engine could not start (no Dask scheduler at ``address``).
    """
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown or not controllers:
        raise InvalidInputError(f"unknown controller(s) {unknown}; choose from "
                                f"{sorted(CONTROLLERS)}")
    if isinstance(engine, str) and engine not in ENGINES:
        raise InvalidInputError(f"unknown engine {engine!r}; choose from {ENGINES}")
    base = asdict(study.scenario)
    nominal = study.scenario.nominal_model()
    samples = draw_samples(study.ranges, n, seed, nominal.nv)
    scenarios = {name: _for_controller(base, study.scenario, name) for name in controllers}
    tasks = [Task(scenarios[name], name, sample) for sample in samples for name in controllers]
    store = None
    if out is not None:
        store = ResultsFile(Path(out) / "runs.jsonl", study_header(study, n, seed, controllers),
                            resume=resume, expected={task.key: task.sample for task in tasks})
    try:
        rows: dict = {} if store is None else store.rows
        pending = [task for task in tasks if task.key not in rows]
        done = len(tasks) - len(pending)
        reason = _not_batchable(study, nominal)  # None: the batched simulator can run them
        unbatchable = _sampled(study, BATCH_KEYS, False)
        runner = _engine_for(engine, pending, study, reason, unbatchable, workers=workers,
                             address=address, batch_size=batch_size)
        if store is not None:
            store.start()
        try:
            for row in _rows(runner, pending, nominal, batch_size, unbatchable, reason):
                if store is None:
                    rows[(row["sample"], row["controller"])] = row
                else:
                    store.append(row)
                done += 1
                if progress is not None:
                    progress(done, len(tasks))
        except BrokenProcessPool as exc:
            kept = (f"the {len(rows)} finished run(s) are in {store.path}: --resume continues"
                    if store is not None else "no output folder: the finished runs are lost")
            raise WorkerDiedError(f"a worker process died during the study (killed, or out of "
                                  f"memory?); {kept}") from exc
        finally:
            runner.close()
    finally:
        if store is not None:
            store.close()
    order = {name: i for i, name in enumerate(controllers)}
    table = sorted(rows.values(), key=lambda r: (r["sample"], order[r["controller"]]))
    return StudyTable(rows=table, controllers=tuple(controllers))


def study_header(study: Study, n: int, seed: int, controllers: Sequence[str]) -> dict:
    """The study's definition by content, the first line of its results file."""
    scenario = asdict(study.scenario)
    scenario["urdf"] = str(Path(scenario["urdf"]).resolve())  # for the reader; not compared
    return {"scenario": scenario, "urdf_sha256": file_sha256(study.scenario.urdf),
            "ranges": {k: list(v) for k, v in study.ranges.items()}, "n": n, "seed": seed,
            "controllers": list(controllers), "versions": result_versions()}


def _for_controller(base: dict, scenario: Scenario, name: str) -> dict:
    """The scenario data for controller ``name``: its gains only if it is the study's own."""
    return {**base, "controller": name, "gains": base["gains"] if name == scenario.controller
            else {}}


def _sampled(study: Study, prefixes: tuple[str, ...], inside: bool) -> list[str]:
    """The sampled keys that start (``inside``) or do not start with one of ``prefixes``."""
    return sorted(k for k in study.ranges if k.startswith(prefixes) == inside)


def _not_batchable(study: Study, nominal) -> str | None:
    """Why the batched simulator cannot run this study's runs, or None if it can."""
    if getattr(study.scenario, "plant_engine", "pinocchio") != "pinocchio":
        return "MuJoCo steps the plant (the batched simulator is Pinocchio's)"
    if nominal.nq != nominal.nv:
        return "the robot does not suit the batched simulator (nq != nv)"
    return None


def _engine_for(engine, pending: list[Task], study: Study, reason: str | None,
                unbatchable: list[str], *, workers, address, batch_size) -> SerialEngine:
    """The engine that runs ``pending``: ``engine`` itself, or auto's choice (said once).

    ``reason`` is why the batched simulator cannot run the study (None: it can), and
    ``unbatchable`` the sampled keys that give runs their own controller or reference.
    """
    batchable = reason is None
    if engine != "auto":
        return make_engine(engine, workers=workers, address=address, batch_size=batch_size)
    cores = workers or default_workers()
    shared = batchable and shares_plants(pending)
    plants = _sampled(study, ("plant.",), True)
    what = (f"each run on its own plant, {', '.join(plants)} sampled: one ABA per run"
            if plants else "the runs share their plant")
    if len(pending) < 2:
        choice, said = "serial", f"serial ({len(pending)} run to do)"
    elif shared and cores > 1 and len(pending) >= 2 * MIN_BATCH:
        choice, said = "processes", f"processes, {cores} workers, each batching its chunks ({what})"
    elif shared:
        choice, said = "batched", f"batched ({what})"
    else:
        why = (f"the runs cannot be batched: {', '.join(unbatchable)} sampled"
               if unbatchable and batchable else reason)
        choice, said = (("processes", f"processes, {cores} workers, one run per task ({why})")
                        if cores > 1 else ("serial", f"serial (one core; {why})"))
    warnings.warn(f"engine auto: {said}", EngineNotice, stacklevel=3)
    return make_engine(choice, workers=workers, address=address, batch_size=batch_size)


def _rows(engine: SerialEngine, pending: list[Task], nominal, batch_size: int,
          unbatchable: list[str], reason: str | None) -> Iterator[dict]:
    """Rows of ``pending`` on ``engine``, as they finish.

    ``reason`` and ``unbatchable`` are as :func:`_engine_for` takes them.
    """
    batchable = reason is None
    if not pending:
        return
    if isinstance(engine, BatchedEngine):
        chunks = plan_chunks(pending, batch_size=engine.batch_size, min_batch=engine.min_batch,
                             batch=batchable, threads=engine.threads)
        alone = sum(len(c.tasks) for c in chunks if not c.batched)
        if alone:
            keys = ", ".join(unbatchable)
            why = (f"cannot be batched: {reason}" if not batchable
                   else f"each have their own controller or reference ({keys} sampled)"
                   if unbatchable and engine.min_batch <= 2
                   else f"are in groups of fewer than {engine.min_batch} runs with the same "
                        f"controller and reference" + (f" ({keys} sampled)" if keys else ""))
            warnings.warn(f"engine batched: {alone} of {len(pending)} runs {why}; they run "
                          "serially in this process", EngineNotice, stacklevel=3)
        for chunk in chunks:
            yield from iter_chunk(chunk, nominal)
    elif type(engine) is SerialEngine:
        yield from iter_chunk(Chunk(tuple(pending)), nominal)
    else:  # worker processes or a Dask cluster: one task per chunk
        chunks = plan_chunks(pending, workers=engine.workers, batch_size=batch_size,
                             batch=batchable, threads=1)
        for rows in engine.imap_unordered(run_chunk, chunks):
            yield from rows
