"""One run of a study, from a (scenario, controller, sample) task to one table row.

A row holds the sample's values, the run's status (``ok``, ``diverged`` or ``error``
with its message) and its metrics flattened per joint (``iae_0``, ``iae_1``, ...). A run
that fails is a row too: the study records it and goes on.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass

import pinocchio as pin

from ..exceptions import NftsmcError, SimulationDivergedError
from ..sim.metrics import PER_JOINT, metrics
from ..sim.result import Result
from .samples import apply_sample
from .scenario import Scenario


@dataclass(frozen=True)
class Task:
    """What one run needs; picklable, so it can go to another process or a Dask worker."""

    scenario: dict  # the study's base scenario, as plain data, with this run's controller
    controller: str  # the label of its rows (the controller's name in the table)
    sample: dict

    @property
    def key(self) -> tuple[int, str]:
        """(sample index, controller): the run's identity in the results file."""
        return int(self.sample["sample"]), self.controller


def scenario_of(task: Task) -> Scenario:
    """The sampled scenario of ``task``, with its controller (a name or ``module:Class``)."""
    return apply_sample(Scenario(**task.scenario), task.sample)


def metric_columns(result: Result) -> dict:
    """The metrics of ``result`` as flat columns; None where a value is infinite."""
    values = metrics(result).to_dict()
    row = {}
    for name in PER_JOINT:
        for joint, value in enumerate(values[name]):
            row[f"{name}_{joint}"] = value
    row["guard_share"] = values["guard_share"]
    return row


def row_of(task: Task, *, status: str, error: str | None = None,
           result: Result | None = None) -> dict:
    """One table row for ``task``."""
    row = {"sample": task.key[0], "controller": task.controller, "status": status,
           "error": error}
    row.update({k: v for k, v in task.sample.items() if k != "sample"})
    if result is not None:
        row.update(metric_columns(result))
    return row


def run_task(task: Task, nominal: pin.Model | None = None) -> dict:
    """Run one task to its row; never raises for a failing run (it is recorded).

    ``nominal`` (the scenario's robot, loaded once by the caller) saves re-reading the URDF.
    A law that raises an error of its own (not the library's) makes an ``error`` row with
    where it happened, like any other failure.
    """
    try:
        result = scenario_of(task).run(nominal=nominal)
    except SimulationDivergedError as exc:
        return row_of(task, status="diverged", error=str(exc))
    except NftsmcError as exc:
        return row_of(task, status="error", error=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # a bug or a library failure: keep it, with where it happened
        detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return row_of(task, status="error", error=detail)
    return row_of(task, status="ok", result=result)
