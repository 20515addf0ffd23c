"""Chunks of runs: what one engine task (a worker's share, or a batch) executes.

A study's runs are grouped by what they share (:func:`group_tasks`): runs of one controller
whose sampled values differ only in per-run keys (initial error, disturbance, friction,
noise, seed) and in the plant's (payload, mass scale) can be advanced together by the
batched simulator (:mod:`.batched`), in parallel dynamics calls if they share their plant,
with one ABA per run if not. Groups of at least ``min_batch`` runs are cut into *batched*
chunks; the other runs (sampled gains or references: each run its own controller) go into
*serial* chunks, and so do the runs of laws of your own (the batched simulator compiles
only the library's laws). A chunk loads the URDF once and pickles the scenario once,
whatever its number of runs, so the per-task cost of an engine (pickling, re-reading the
robot file) is paid once per chunk, not once per run.

Every chunk gives the same rows as running its tasks one by one with
:func:`~nftsmc_pin.study.runs.run_task`: the batched simulator's arithmetic is the serial one.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import pinocchio as pin

from ..controllers.registry import is_library_law
from ..exceptions import NftsmcError
from ..sim.batched import simulate_batch
from .runs import Task, row_of, run_task, scenario_of
from .scenario import Scenario

#: Sample keys runs sharing a plant may differ in.
PER_RUN_KEYS = ("sample", "seed", "initial_error", "disturbance.", "friction.", "noise.")
#: Sample keys a batch's runs may differ in: the per-run ones and the plant's (each run on
#: its own plant then, one ``pin.aba`` per run); every other sampled key (gains,
#: reference) must be shared by the runs of one batch.
BATCH_KEYS = (*PER_RUN_KEYS, "plant.")

#: Runs in a group below which batching saves nothing (measured with one OpenMP thread on
#: the paper's arm, 2 s runs: one run 0.03-0.04 s batched or serial, two runs about even,
#: four runs 0.06 s batched against 0.10-0.14 s serial).
MIN_BATCH = 2

#: Runs per serial chunk: one, so that each finished run reaches the results file at once
#: (an interruption loses only the runs in flight); the robot file is still read once per
#: worker process, not per run (:func:`nominal_model_of`), and the rest of a task's cost
#: (pickling a scenario of plain data, about a millisecond) vanishes against a run.
SERIAL_CHUNK = 1


@dataclass(frozen=True)
class Chunk:
    """Runs one task executes: ``batched`` (one plant, advanced together) or serially.

    Attributes:
        tasks: the runs (picklable; their scenario dicts are shared objects, pickled once).
        batched: advance them together with the batched simulator.
        threads: OpenMP threads of a batched chunk (1 inside a worker process).
    """

    tasks: tuple[Task, ...]
    batched: bool = False
    threads: int | None = None


def batch_key(task: Task) -> tuple:
    """What runs must share to be batched: the controller and the sampled gains, reference."""
    shared = tuple(sorted((k, str(v)) for k, v in task.sample.items()
                          if not k.startswith(BATCH_KEYS)))
    return task.controller, shared


def plant_key(task: Task) -> tuple:
    """The sampled plant values of ``task`` (empty if the plant is not sampled)."""
    return tuple(sorted((k, str(v)) for k, v in task.sample.items() if k.startswith("plant.")))


def compiled(task: Task) -> bool:
    """Whether the task's law is one of the library's (the batched simulator compiles those)."""
    return is_library_law(task.scenario.get("controller"))


def group_tasks(tasks: list[Task]) -> list[list[Task]]:
    """``tasks`` grouped by :func:`batch_key`, in first-seen order."""
    groups: dict = {}
    for task in tasks:
        groups.setdefault(batch_key(task), []).append(task)
    return list(groups.values())


def plan_chunks(tasks: list[Task], *, workers: int = 1, batch_size: int = 128,
                min_batch: int = MIN_BATCH, batch: bool = True,
                threads: int | None = None) -> list[Chunk]:
    """Cut ``tasks`` into chunks for ``workers`` parallel executors.

    Groups of at least ``min_batch`` runs sharing a plant become batched chunks of at most
    ``batch_size`` runs, and of about an equal share per worker (``batch``: whether the
    robot suits the batched simulator, nq = nv); the rest become serial
    chunks of :data:`SERIAL_CHUNK` run(s) (at most; fewer if that leaves fewer than four
    chunks per worker), so that the workers stay busy to the end and an interruption loses
    few runs.
    """
    if not tasks:
        return []
    batched, serial = [], []
    for group in group_tasks(tasks):
        if batch and len(group) >= min_batch and compiled(group[0]):
            size = batch_size
            if workers > 1:  # two chunks per worker or more, so that a worker slowed by
                # others' load does not hold the study up alone
                size = min(size, max(min_batch, math.ceil(len(group) / (2 * workers))))
            batched += [Chunk(tuple(group[i:i + size]), True, threads)
                        for i in range(0, len(group), size)]
        else:
            serial += group
    size = max(1, min(SERIAL_CHUNK, math.ceil(len(serial) / (4 * workers))))
    return batched + [Chunk(tuple(serial[i:i + size])) for i in range(0, len(serial), size)]


def shares_plants(tasks: list[Task], min_batch: int = MIN_BATCH) -> bool:
    """Whether most runs are in groups of ``min_batch`` or more that share a plant."""
    if not tasks:
        return False
    batchable = sum(len(g) for g in group_tasks(tasks)
                    if len(g) >= min_batch and compiled(g[0]))
    return batchable >= len(tasks) / 2


def iter_chunk(chunk: Chunk, nominal: pin.Model | None = None) -> Iterator[dict]:
    """The rows of ``chunk``'s runs, as they finish (a batched chunk's all at once).

    ``nominal`` is the study's robot if the caller has it; else it is loaded once here.
    """
    if not chunk.tasks:
        return
    if nominal is None:
        try:
            nominal = nominal_model_of(chunk.tasks[0])  # once per chunk, or per process
        except Exception:  # the robot file fails: each run records the error
            nominal = None
    if nominal is None or not chunk.batched or nominal.nq != nominal.nv:
        for task in chunk.tasks:
            yield run_task(task, nominal)
        return
    yield from _batched_rows(chunk, nominal)


def nominal_model_of(task: Task) -> pin.Model:
    """The task's robot, loaded once per process and file content (see the model cache)."""
    return Scenario(**task.scenario).cached_nominal_model()


def run_chunk(chunk: Chunk) -> list[dict]:
    """The rows of ``chunk`` as a list: what a worker process or Dask task returns."""
    return list(iter_chunk(chunk))


def _batched_rows(chunk: Chunk, nominal) -> Iterator[dict]:
    """Rows of a chunk of runs that share plant, controller and reference."""
    tasks = chunk.tasks
    scenario = scenario_of(tasks[0])
    try:
        runs = [scenario_of(task).prepare(nominal) for task in tasks]
    except Exception:  # a bad sample: let run_task record each run's own error
        yield from (run_task(task, nominal) for task in tasks)
        return
    first = runs[0]
    plants = None if len({plant_key(task) for task in tasks}) == 1 else [r.plant for r in runs]
    try:
        results = simulate_batch(
            first.plant, first.controller, first.reference, [r.q0 for r in runs],
            [r.v0 for r in runs], scenario.duration, scenario.dt,
            substeps=scenario.substeps, disturbances=[r.disturbance for r in runs],
            frictions=[r.friction for r in runs], noises=[r.noise for r in runs],
            actuator_limit=scenario.actuator_limit, threads=chunk.threads, plants=plants,
            allow_outside_limits=scenario.allow_outside_limits)
    except (NftsmcError, ValueError):  # options the batch refuses: each run records its own
        yield from (run_task(task, nominal) for task in tasks)
        return
    for task, result in zip(tasks, results, strict=True):
        if isinstance(result, Exception):
            yield row_of(task, status="diverged", error=str(result))
        else:
            yield row_of(task, status="ok", result=result)
