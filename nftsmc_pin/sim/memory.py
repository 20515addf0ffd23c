"""Will a run's log fit in memory? Checked before the run starts, not found out by the OOM killer.

:func:`simulate <nftsmc_pin.sim.loop.simulate>` keeps, per recorded instant, the log row
(q, v, τ, s), the reference (t, q_ref, v_ref) and, when it returns, the Result's copies
(q, v, τ, s, e); per control period of the current chunk, the reference, the external
torque at the RK4 stages and the noise. :func:`log_bytes` adds these up (float64) and
:func:`check_log_memory` compares the total with the memory available now: Linux's
``MemAvailable`` (``/proc/meminfo``), lowered to the room left under the cgroup's
``memory.max`` when the process runs in a container with a limit.
"""

from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path

from ..checks import byte_size
from ..exceptions import InsufficientMemoryError

#: The share of the available memory a run may plan to use.
MEMORY_SHARE = 0.9


def log_bytes(n_rec: int, nq: int, nv: int, chunk: int, substeps: int, disturbance: bool,
              noise: bool, runs: int = 1) -> int:
    """The bytes ``runs`` runs allocate: their recorded rows and one chunk of sampled inputs."""
    per_row = (nq + 3 * nv) + (1 + nq + nv) + (nq + 4 * nv)  # log, reference, Result copies
    per_step = (1 + nq + 2 * nv) + (3 * substeps * nv if disturbance else 0) + (
        2 * nv if noise else 0)
    return 8 * runs * (n_rec * per_row + chunk * per_step)


def available_memory() -> int | None:
    """The bytes this process can still allocate without swapping or being killed, or None."""
    candidates = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                candidates.append(int(line.split()[1]) * 1024)
                break
    except (OSError, ValueError, IndexError):
        pass
    if not candidates:
        with contextlib.suppress(ValueError, OSError, AttributeError):
            candidates.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    try:  # cgroup v2: the container's limit, minus what it already uses
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            current = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
            candidates.append(max(0, int(limit) - current))
    except (OSError, ValueError):
        pass
    return min(candidates) if candidates else None


def check_log_memory(n_rec: int, steps: int, every: int, nq: int, nv: int, chunk: int,
                     substeps: int, disturbance: bool, noise: bool,
                     available: int | None = None, runs: int = 1) -> None:
    """Raise :class:`InsufficientMemoryError` if the run would not fit in memory.

    Args:
        n_rec: the instants the run records.
        steps: its control periods N.
        every: its ``record_every``.
        nq: the plant's configuration size.
        nv: its velocity size.
        chunk: the control periods sampled at a time.
        substeps: RK4 steps per period.
        disturbance: whether an external torque is sampled.
        noise: whether measurement noise is drawn.
        available: the memory to compare with [bytes]; by default :func:`available_memory`
            (no check when it is unknown).
        runs: how many such runs are held at once (the batched simulator's batch).
    """
    needed = log_bytes(n_rec, nq, nv, chunk, substeps, disturbance, noise, runs)
    if available is None:
        available = available_memory()
    if available is None or needed <= MEMORY_SHARE * available:
        return
    chunk_bytes = log_bytes(0, nq, nv, chunk, substeps, disturbance, noise, runs)
    per_row = (needed - chunk_bytes) / max(n_rec, 1)
    room = MEMORY_SHARE * available / 2 - chunk_bytes  # suggest a log in half the room
    if room > per_row:
        fits = max(every + 1, math.ceil(steps / (room // per_row)))
        hint = f"record_every={fits} or more (every {fits}-th instant) fits in half of it"
    else:
        hint = "no record_every fits; free memory or run shorter pieces"
    batch = f"{runs} runs, each " if runs > 1 else ""
    raise InsufficientMemoryError(
        f"simulate: {batch}recording {n_rec} instants ({steps} control periods, record_every = "
        f"{every}) needs about {byte_size(needed)} of memory, but {byte_size(available)} are "
        f"available; {hint}", needed=needed, available=available)
