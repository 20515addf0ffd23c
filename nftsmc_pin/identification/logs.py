"""The logs identification reads: the library's run files and CSV files of a real robot.

A :class:`Log` is samples on a uniform time grid: t [s], q [rad] (nq = nv: revolute and
prismatic joints), optionally v [rad/s], and τ [N m], the torque commanded at t and held
until the next sample (a zero-order hold), each joint's column in the model's order.

A CSV log has a header row naming the columns ``t``, ``q.<joint>``, optionally
``v.<joint>``, and ``tau.<joint>``, the joints named as in the URDF (the columns of
:meth:`nftsmc_pin.Result.to_csv`; other columns are ignored, the columns of joints the
model has not, such as joints locked by ``lock_joints``, too), then one row per sample.
It is read as a stranger's file, by :func:`nftsmc_pin.csv_tables.read_csv_columns` (its
rules: a regular UTF-8 file of at most :data:`LOG_FILE_LIMIT`, no column named twice, rows
as long as the header, no blank row between rows), every cell a finite number, t increasing
on a uniform grid (:data:`JITTER`), every error one line naming the file and the column
or the row. Messages name its rows as a spreadsheet does (the header is row 1, sample k
is row k + 2).

**Gaps.** A log may miss samples: a robot loop logs one row per state the robot answered,
and a real robot's log drops rows too. A step of k whole periods (k ≥ 2, each within
:data:`JITTER` of k times the period, :func:`period`) is a gap; :func:`segments` splits
the log there into uniformly sampled stretches, which the filter treats separately (no derivative is
taken across a gap). Any other step (between periods, or off by more than the jitter) is
irregular sampling and is refused.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..csv_tables import read_csv_columns
from ..exceptions import InvalidInputError
from ..model.dynamics import dof_names
from ..sim.result import Result

#: The largest log file read [bytes] (a 60 s log of a 7-joint arm at 1 kHz is about 30 MB).
LOG_FILE_LIMIT = 256 * 2**20

#: The largest spread of a sampling step from a whole number of periods, relative to the period.
JITTER = 0.05

#: The fewest samples a log may have.
MIN_SAMPLES = 50


@dataclass
class Log:
    """Samples of a robot moving, in the model's joint order.

    Attributes:
        t: (N,) sample times [s], uniform.
        q: (N, nv) joint positions [rad] or [m].
        v: (N, nv) joint velocities [rad/s], or None (then derived from q).
        tau: (N, nv) commanded torques [N m], each held until the next sample.
        source: where the log comes from (a file name), for messages.
        first_row: the file's row of sample 0 (a CSV log: 2), or None: messages name
            samples (from 0).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray | None
    tau: np.ndarray
    source: str = "log"
    first_row: int | None = None

    def at(self, k: int) -> str:
        """Sample ``k`` in messages: ``"row 7"`` of a CSV log, else ``"sample 5"``."""
        return f"sample {k}" if self.first_row is None else f"row {k + self.first_row}"

    @property
    def dt(self) -> float:
        """The sampling period [s]: :func:`period` of t."""
        return period(self.t)


def period(t: np.ndarray) -> float:
    """The sampling period [s]: the median of the steps under 1.5 times their 10 % quantile.

    The steps of gaps are left out even when most steps are gaps (a log that dropped every
    other row), while a stray short step does not set the period.
    """
    steps = np.diff(np.asarray(t, dtype=float))
    return float(np.median(steps[steps < 1.5 * np.quantile(steps, 0.1)]))


def _vector_space(model: pin.Model) -> None:
    if model.nq != model.nv:
        raise InvalidInputError(f"identify: the robot {model.name!r} has nq = {model.nq} != "
                                f"nv = {model.nv} (continuous or multi-dof joints): identification "
                                "reads revolute and prismatic joints only")


def checked(log: Log, model: pin.Model) -> Log:
    """``log`` checked: sizes, finite values, a uniform increasing time grid, enough samples.

    Raises:
        InvalidInputError: naming the log and what is wrong.
    """
    _vector_space(model)
    n = len(log.t)
    if n < MIN_SAMPLES:
        raise InvalidInputError(f"{log.source}: {n} samples; identification needs at least "
                                f"{MIN_SAMPLES}")
    arrays = {"t": (log.t, (n,)), "q": (log.q, (n, model.nv)), "tau": (log.tau, (n, model.nv))}
    if log.v is not None:
        arrays["v"] = (log.v, (n, model.nv))
    for name, (array, shape) in arrays.items():
        if np.shape(array) != shape:
            raise InvalidInputError(f"{log.source}: {name} has shape {np.shape(array)}; the "
                                    f"robot needs {shape}")
        bad = ~np.isfinite(array)
        if bad.any():
            row = int(np.argwhere(bad)[0][0])
            raise InvalidInputError(f"{log.source}: {name} is not finite at {log.at(row)} "
                                    f"(t = {log.t[row]!r})")
    steps = np.diff(log.t)
    if (steps <= 0).any():
        row = int(np.argmax(steps <= 0)) + 1
        raise InvalidInputError(f"{log.source}: t does not increase at {log.at(row)} "
                                f"(t = {log.t[row]:g} s after {log.t[row - 1]:g} s)")
    median = period(log.t)
    periods = np.maximum(np.round(steps / median), 1.0)
    off = np.abs(steps - periods * median) / median  # a gap of k periods is k steps of jitter
    if off.max() > JITTER:
        row = int(np.argmax(off)) + 1
        raise InvalidInputError(f"{log.source}: the sampling step before {log.at(row)} is "
                                f"{steps[row - 1]:g} s, {steps[row - 1] / median:.3g} times "
                                f"the period {median:g} s (steps must be whole periods within "
                                f"{100 * JITTER:g} %): resample the log onto a uniform time grid")
    return log


def _span(log: Log, first: int, last: int) -> str:
    """``"samples 3 to 9"``, or ``"rows 5 to 11"`` of a CSV log."""
    word, shift = ("samples", 0) if log.first_row is None else ("rows", log.first_row)
    return f"{word} {first + shift} to {last + shift}"


def segments(log: Log) -> list[Log]:
    """The stretches of ``log`` between its gaps (module text), each uniformly sampled.

    Each stretch's ``source`` names its samples: ``"run 0, samples 120 to 251"``, or its
    rows in a CSV file: ``"log.csv, rows 122 to 253"``.
    """
    steps = np.diff(log.t)
    median = period(log.t)
    cuts = np.flatnonzero(steps > (1.0 + JITTER) * median) + 1
    if not len(cuts):
        return [log]
    out = []
    for start, stop in zip(np.r_[0, cuts], np.r_[cuts, len(log.t)], strict=True):
        part = slice(int(start), int(stop))
        out.append(Log(t=log.t[part], q=log.q[part], v=None if log.v is None else log.v[part],
                       tau=log.tau[part], first_row=None if log.first_row is None
                       else log.first_row + int(start),
                       source=f"{log.source}, {_span(log, int(start), int(stop) - 1)}"))
    return out


def from_result(result: Result, model: pin.Model, source: str = "run") -> Log:
    """The :class:`Log` of a run of the library (its true state and applied torque).

    Raises:
        InvalidInputError: the run is of another robot (its joint names or sizes).
    """
    _vector_space(model)
    names = dof_names(model)
    if result.has_joint_names:
        order = _order(source, result.dof_names, names, "run's joints")
        q, v, tau = result.q[:, order], result.v[:, order], result.tau[:, order]
    elif result.v.shape[1] == model.nv and result.q.shape[1] == model.nq:
        q, v, tau = result.q, result.v, result.tau
    else:
        raise InvalidInputError(f"{source}: the run has nv = {result.v.shape[1]}; the robot "
                                f"{model.name!r} has nv = {model.nv}")
    log = Log(t=np.asarray(result.t, float), q=np.asarray(q, float), v=np.asarray(v, float),
              tau=np.asarray(tau, float), source=source)
    return checked(log, model)


def _order(source: str, found: list[str], names: list[str], what: str) -> list[int]:
    missing = [name for name in names if name not in found]
    if missing:
        raise InvalidInputError(f"{source}: no {what} {missing} (it has {found}): the "
                                "robot's joints must all be logged")
    return [found.index(name) for name in names]


def read_log(path: str | os.PathLike, model: pin.Model) -> Log:
    """A log file: a run saved by :meth:`nftsmc_pin.Result.save` (.npz), or a CSV log.

    Raises:
        InvalidInputError: the file is missing, not a regular file, too large, not a run or
            not a CSV log of this robot (the column or row named).
    """
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return from_result(Result.load(path), model, str(path))
    return read_csv_log(path, model)


def read_csv_log(path: str | os.PathLike, model: pin.Model) -> Log:
    """A CSV log (the module's format), checked as a stranger's file.

    Raises:
        InvalidInputError: see the module's description.
    """
    _vector_space(model)
    names, columns = dof_names(model), {}

    def pick(header: list[str]) -> list[int]:
        if "t" not in header:
            raise InvalidInputError(f"{path}: the log has no column t (its header: "
                                    f"{header[:8]}{' ...' if len(header) > 8 else ''})")
        columns["t"] = [header.index("t")]
        for kind in ("q", "v", "tau"):
            have = [f"{kind}.{name}" in header for name in names]
            if kind == "v" and not any(have):
                continue
            if not all(have):
                absent = [f"{kind}.{n}" for n, h in zip(names, have, strict=True) if not h]
                raise InvalidInputError(f"{path}: the log has no column {absent[0]} (a log "
                                        f"needs t, q.<joint>, tau.<joint> for the joints "
                                        f"{names})" + _strangers(header, names))
            columns[kind] = [header.index(f"{kind}.{name}") for name in names]
        return [i for index in columns.values() for i in index]

    _, values = read_csv_columns(path, "log", pick, LOG_FILE_LIMIT)
    block, start = {}, 0
    for kind, index in columns.items():
        block[kind], start = values[:, start:start + len(index)], start + len(index)
    log = Log(t=block["t"][:, 0], q=block["q"], v=block.get("v"), tau=block["tau"],
              source=str(path), first_row=2)
    return checked(log, model)


def _strangers(header: list[str], names: list[str]) -> str:
    """A hint naming the q./v./tau. columns of joints the robot has not (misnamed?)."""
    odd = [c for c in header if c.partition(".")[0] in ("q", "v", "tau") and "." in c
           and c.partition(".")[2] not in names]
    return f"; it has columns of joints the robot has not: {odd[:6]} (misnamed?)" if odd else ""


