"""Where a study's runs execute: in this process, on local cores, or on a Dask cluster.

Every engine offers the same two calls:

* ``imap_unordered(fn, items)``: results as they finish (a study appends each row to its
  results file at once, so an interruption loses only the runs in flight);
* ``map(fn, items)``: results in order, the ``workers=`` callable of
  ``scipy.optimize.differential_evolution``.

``fn`` and the items must be picklable for ``processes`` and ``dask``. A Monte Carlo
study sends them *chunks* of runs (:mod:`nftsmc_pin.study.chunks`), each advanced by the
batched simulator where its runs share a plant. The ``batched`` engine is not a map: it
advances many runs of the same plant together in this process
(:mod:`nftsmc_pin.sim.batched`); its ``map`` (used by tuning) is the serial one. ``auto``
is resolved by :func:`nftsmc_pin.study.montecarlo.monte_carlo` from the study (batched where
runs share a plant, processes where they do not); as a map engine it means ``processes``
on a machine with several cores, ``serial`` otherwise.

Worker processes never outlive the study: each asks the kernel to kill it when its parent
dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux), and elsewhere a watchdog thread exits
it within a second of the parent's death, so a study killed with SIGKILL or SIGTERM leaves
no orphans behind.
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator

from ..exceptions import EngineUnavailableError, InvalidInputError, MissingExtraError
from ..processes import start_method
from ..processes import usable_cpus as default_workers  # the cores this process may use
from .chunks import MIN_BATCH
from .store import release_inherited_locks

ENGINES = ("auto", "serial", "processes", "dask", "batched")

#: Seconds to wait for a Dask scheduler at a given address before giving up.
DASK_CONNECT_TIMEOUT = 5.0

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class SerialEngine:
    """Runs one after another in this process."""

    name = "serial"
    workers = 1

    def imap_unordered(self, fn: Callable, items: Iterable) -> Iterator:
        """Results of ``fn(item)`` as they finish (here: in order)."""
        for item in items:
            yield fn(item)

    def map(self, fn: Callable, items: Iterable) -> list:
        """Results of ``fn(item)``, in order."""
        return [fn(item) for item in items]

    def close(self) -> None:
        """Nothing to release."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class BatchedEngine(SerialEngine):
    """Marks a study for batched execution in this process; as a map engine it is serial.

    Args:
        batch_size: most runs advanced together.
        threads: OpenMP threads of the parallel dynamics (default 1: on a machine whose
            cores are shared, OpenMP's spinning threads collapse, measured 20 s against
            1.2 s for 64 runs; the ``processes`` engine with batched chunks is the
            parallel form).
        min_batch: smallest group of runs sharing a plant worth batching; smaller groups
            (runs on their own plants) run serially, with a notice.
    """

    name = "batched"

    def __init__(self, batch_size: int = 128, threads: int | None = 1,
                 min_batch: int | None = None):
        for name, value in (("batch_size", batch_size), ("min_batch", min_batch)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or value < 1):
                raise InvalidInputError(f"{name} must be an integer >= 1; got {value!r}")
        self.batch_size, self.threads = batch_size, threads
        self.min_batch = MIN_BATCH if min_batch is None else min_batch


#: What the process that started this worker gave every worker (``ProcessEngine(shared=)``).
_SHARED = {}


def worker_shared():
    """In a worker of a :class:`ProcessEngine`, the object its ``shared`` argument gave."""
    return _SHARED.get("value")


def _die_with_parent(parent: int, shared=None) -> None:
    """Worker initializer: exit when the study's process dies; drop its inherited locks."""
    release_inherited_locks()
    _SHARED["value"] = shared
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
        if armed:
            if os.getppid() != parent:  # the parent died before the signal was armed
                os._exit(1)
            return
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name="nftsmc-parent-watchdog").start()


def _watch_parent(parent: int) -> None:
    """Exit this process within a second of its parent's death (where prctl is missing)."""
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(1)


class ProcessEngine(SerialEngine):
    """Runs on ``workers`` local processes (default: the usable cores).

    The workers start as :func:`nftsmc_pin.processes.start_method` says (forked on Linux:
    cheap, with the compiled kernels inherited). ``shared``, an object every task needs
    (a design to verify), reaches each worker once, read there by :func:`worker_shared`.
    """

    name = "processes"

    def __init__(self, workers: int | None = None, shared=None):
        self.workers = workers or default_workers()
        self._pool = concurrent.futures.ProcessPoolExecutor(
            self.workers, mp_context=multiprocessing.get_context(start_method()),
            initializer=_die_with_parent, initargs=(os.getpid(), shared))

    def imap_unordered(self, fn, items):
        """Results as the workers finish them."""
        futures = self._futures = [self._pool.submit(fn, item) for item in items]
        try:
            for future in concurrent.futures.as_completed(futures):
                yield future.result()
        finally:
            for future in futures:
                future.cancel()

    def map(self, fn, items):
        """Results in order."""
        return list(self._pool.map(fn, items))

    def close(self) -> None:
        """Stop the worker processes.

        Workers still running tasks (an interrupted study, whose results would not be kept)
        are terminated rather than waited for.
        """
        if any(not future.done() for future in getattr(self, "_futures", ())):
            for process in list(getattr(self._pool, "_processes", {}).values()):
                process.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskEngine(SerialEngine):
    """Runs on a Dask cluster: a new LocalCluster, or the scheduler at ``address``.

    The same study grows from a laptop to a cluster by giving the scheduler's address
    (``tcp://host:8786``) instead of nothing. Needs the ``study`` extra.
    """

    name = "dask"

    def __init__(self, address: str | None = None, workers: int | None = None):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:
            raise MissingExtraError('the dask engine needs dask.distributed: '
                                    'pip install "nftsmc-pin[study]"') from exc
        self._cluster = None
        if address is None:
            self.workers = workers or default_workers()
            self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1,
                                         processes=True, dashboard_address=None,
                                         host="127.0.0.1")
            self._client = Client(self._cluster)
        else:
            try:
                self._client = Client(address, timeout=DASK_CONNECT_TIMEOUT)
            except Exception as exc:  # OSError, TimeoutError, ValueError for a bad address
                detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise EngineUnavailableError(
                    f"no Dask scheduler answered at {address!r} within "
                    f"{DASK_CONNECT_TIMEOUT:g} s ({detail}); is it running, and is the "
                    "address tcp://host:port?") from None
            self.workers = len(self._client.scheduler_info()["workers"])

    def imap_unordered(self, fn, items):
        """Results as the workers finish them."""
        from dask.distributed import as_completed

        futures = self._client.map(fn, list(items), pure=False)
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            self._client.cancel(futures)

    def map(self, fn, items):
        """Results in order."""
        return self._client.gather(self._client.map(fn, list(items), pure=False))

    def close(self) -> None:
        """Close the client, and the LocalCluster if this engine started it."""
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_engine(engine: str | SerialEngine = "serial", *, workers: int | None = None,
                address: str | None = None, batch_size: int = 128) -> SerialEngine:
    """An engine by name (one of :data:`ENGINES`), or ``engine`` itself if already one.

    ``"auto"`` here (a map engine, as tuning uses) is ``processes`` when more than one
    worker is available, else ``serial``; Monte Carlo studies resolve it from the study.
    """
    if isinstance(engine, SerialEngine):
        return engine
    if engine == "auto":
        engine = "processes" if (workers or default_workers()) > 1 else "serial"
    if engine == "serial":
        return SerialEngine()
    if engine == "processes":
        return ProcessEngine(workers)
    if engine == "dask":
        return DaskEngine(address, workers)
    if engine == "batched":
        return BatchedEngine(batch_size)
    raise InvalidInputError(f"unknown engine {engine!r}; choose from {ENGINES}")
