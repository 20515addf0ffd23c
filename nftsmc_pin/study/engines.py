"""Where a study's runs execute: in this process, on local cores, or on a Dask cluster.

Every engine offers the same two calls:

* ``imap_unordered(fn, items)``: results as they finish (a study appends each row to its
  results file at once, so an interruption loses only the runs in flight);
* ``map(fn, items)``: results in order, the ``workers=`` callable of
  ``scipy.optimize.differential_evolution``.

``fn`` and the items must be picklable for ``processes`` and ``dask``. The ``batched``
engine is not a map: it advances many runs of the same plant together
(:mod:`nftsmc_pin.study.batched`); :func:`nftsmc_pin.study.montecarlo.monte_carlo` groups
runs for it, and its ``map`` (used by tuning) is the serial one.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator

from ..exceptions import InvalidInputError, MissingExtraError

ENGINES = ("serial", "processes", "dask", "batched")


def default_workers() -> int:
    """The cores this process may use (the default number of workers and threads)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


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
    """Marks a study for batched execution; as a map engine it is serial."""

    name = "batched"

    def __init__(self, batch_size: int = 128, threads: int | None = None):
        if batch_size < 1:
            raise InvalidInputError(f"batch_size must be >= 1; got {batch_size!r}")
        self.batch_size, self.threads = batch_size, threads


class ProcessEngine(SerialEngine):
    """Runs on ``workers`` local processes (default: the usable cores)."""

    name = "processes"

    def __init__(self, workers: int | None = None):
        self.workers = workers or default_workers()
        # fork keeps start-up cheap (the compiled kernels are inherited); spawn elsewhere.
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        self._pool = concurrent.futures.ProcessPoolExecutor(
            self.workers, mp_context=multiprocessing.get_context(method))

    def imap_unordered(self, fn, items):
        """Results as the workers finish them."""
        futures = [self._pool.submit(fn, item) for item in items]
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
        """Stop the worker processes."""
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
            self._client = Client(address)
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
    """An engine by name (one of :data:`ENGINES`), or ``engine`` itself if already one."""
    if isinstance(engine, SerialEngine):
        return engine
    if engine == "serial":
        return SerialEngine()
    if engine == "processes":
        return ProcessEngine(workers)
    if engine == "dask":
        return DaskEngine(address, workers)
    if engine == "batched":
        return BatchedEngine(batch_size)
    raise InvalidInputError(f"unknown engine {engine!r}; choose from {ENGINES}")
