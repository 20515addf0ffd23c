r"""Will a study fit in memory, and how long will it take? Said before its work starts.

Memory. A study of n samples and L controllers holds, at once, the n drawn samples (their
generators at the peak of the drawing), the n L tasks and the n L rows of its table. Their
sizes, measured with ``tracemalloc`` on the paper's arm (2026, CPython 3.12), are about
:data:`SAMPLE_BYTES` per sample, :data:`TASK_BYTES` per task (built twice: before and after
the gains are chosen) and :data:`ROW_BYTES` + :data:`ROW_BYTES_PER_JOINT` nv per row
(3.4 kB for nv = 2). :func:`check_study_memory` compares

.. math::

    B(n) = n\,S + n L\,(2 T + R_0 + R_1 n_v)

with :data:`~nftsmc_pin.sim.memory.MEMORY_SHARE` of the available memory and refuses, with
the largest n that fits, a study that would not: ``--runs 1000000000`` is refused in
milliseconds instead of drawing 2.6 GB of seeds and dying.

Time. :func:`probe_seconds` times one run of the study on this machine: it runs the first
pending task and stops it after :data:`PROBE_SECONDS` of computing, extrapolating from the
control periods done (its progress reports); a run shorter than that is run twice and
timed the second time (the first loads the compiled kernels). The study's work is then
about t_run × runs / workers (the batched engine is faster per run: an upper estimate);
:func:`say_duration` says it in one :class:`~nftsmc_pin.exceptions.WorkNotice` line when it
is over :data:`LONG_SECONDS`. Studies whose work is surely shorter (fewer than
:data:`FASTEST_STEP` seconds per RK4 step and :data:`FASTEST_RUN` per run) are not probed.
"""

from __future__ import annotations

import time
import warnings

from ..checks import byte_size
from ..exceptions import InsufficientMemoryError, WorkNotice
from ..sim.memory import MEMORY_SHARE, available_memory
from .runs import Task, scenario_of

#: Bytes of one drawn sample at the peak of the drawing (its SeedSequence child and dict).
SAMPLE_BYTES = 1600
#: Bytes of one task (the scenario dict is shared by the tasks of a controller).
TASK_BYTES = 300
#: Bytes of one row, and per joint of the robot (nine metrics per joint).
ROW_BYTES, ROW_BYTES_PER_JOINT = 1500, 1000
#: A study whose work is estimated over this many seconds is said before it starts.
LONG_SECONDS = 60.0
#: Seconds of computing the probe of one run may take before it extrapolates.
PROBE_SECONDS = 0.2
#: Lower bounds of the cost of an RK4 step and of a run [s]: a study below both is not
#: probed (measured: 12 us per RK4 step and some ms per run on the paper's 2-link arm).
FASTEST_STEP, FASTEST_RUN = 2e-6, 2e-4


def study_bytes(n: int, controllers: int, nv: int) -> int:
    """B(n): the bytes a study of ``n`` samples and ``controllers`` laws holds at once."""
    per_row = 2 * TASK_BYTES + ROW_BYTES + ROW_BYTES_PER_JOINT * nv
    return n * SAMPLE_BYTES + n * controllers * per_row


def check_study_memory(n, controllers: int, nv: int, available: int | None = None) -> None:
    """Refuse (:class:`InsufficientMemoryError`) a study whose samples and rows do not fit.

    Args:
        n: the samples (anything but an integer >= 1 is left to the study's own check).
        controllers: the laws run on each sample.
        nv: the robot's velocity size.
        available: the memory to compare with [bytes]; by default
            :func:`~nftsmc_pin.sim.memory.available_memory` (no check when unknown).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        return
    needed = study_bytes(n, controllers, nv)
    if available is None:
        available = available_memory()
    if available is None or needed <= MEMORY_SHARE * available:
        return
    fits = int(MEMORY_SHARE * available // study_bytes(1, controllers, nv))
    hint = (f"at most {fits} samples fit (--runs {fits}); run the rest as other studies "
            "with other seeds" if fits >= 1 else "free memory")
    raise InsufficientMemoryError(
        f"monte_carlo: {n} samples x {controllers} controller(s) need about {byte_size(needed)} "
        f"of memory for their samples and rows, but {byte_size(available)} are available; {hint}",
        needed=needed, available=available)


class _Stop(Exception):
    """Raised by the probe's progress callback to end the run it times."""


def probe_seconds(task: Task, nominal=None) -> float | None:
    """The seconds one run of ``task`` takes here, or None if the probe run fails.

    Runs the task, stopping it after :data:`PROBE_SECONDS` of computing: t_first + N
    (t_k - t_first) / (k - k_first) from its progress reports (k periods done at t_k, of N,
    reported every 1 % of the run). Its warnings are left unsaid (the study's runs say them).
    """
    elapsed = None
    for _attempt in range(2):  # the first run of a process loads the compiled kernels
        seen: list[tuple[float, int, int]] = []
        start = time.perf_counter()

        def progress(k: int, steps: int, seen=seen, start=start) -> None:
            seen.append((time.perf_counter() - start, k, steps))
            if seen[-1][0] > PROBE_SECONDS and k > seen[0][1]:
                raise _Stop

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                scenario_of(task).run(progress=progress, nominal=nominal)
        except _Stop:
            (first, k_first, steps), (last, k, _) = seen[0], seen[-1]
            return first + steps * (last - first) / (k - k_first)
        except Exception:  # the study's run records why; no estimate then
            return None
        elapsed = time.perf_counter() - start
        if elapsed > PROBE_SECONDS:
            break
    return elapsed


def _lasting(seconds: float) -> str:
    """``seconds`` in words: 5 min, 2.5 h, 28 h, 3 days."""
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    if seconds < 48 * 3600:
        hours = seconds / 3600
        return f"{hours:.1f} h" if hours < 10 else f"{hours:.0f} h"
    return f"{seconds / 86400:.0f} days"


def say_duration(pending: list[Task], workers: int, nominal=None, resumable: bool = True,
                 stacklevel: int = 3) -> float | None:
    """Say in one :class:`WorkNotice` line how long ``pending`` will take, when long.

    Returns the estimate [s], or None when the study is surely short (not probed) or the
    probe failed.
    """
    if not pending:
        return None
    scenario = pending[0].scenario
    steps = round(float(scenario["duration"]) / float(scenario["dt"]))
    floor = len(pending) * (steps * (scenario.get("substeps") or 1) * FASTEST_STEP
                            + FASTEST_RUN) / workers
    if floor < LONG_SECONDS:
        return None
    per_run = probe_seconds(pending[0], nominal)
    if per_run is None:
        return None
    total = per_run * len(pending) / workers
    if total > LONG_SECONDS:
        then = "; Ctrl-C stops it, --resume (resume=True) goes on" if resumable else \
            "; Ctrl-C stops it (with an output folder, --resume would go on)"
        warnings.warn(f"this study will take about {_lasting(total)} ({len(pending)} runs of "
                      f"about {per_run:.2g} s each here, on {workers} worker(s)){then}",
                      WorkNotice, stacklevel=stacklevel)
    return total
