"""Robots loaded once per process, keyed by the content of their file.

Studies run thousands of runs of a few robots: each worker process loads a robot (or
compiles its MuJoCo model) on its first run and reuses it. The key is the file's resolved
path, the SHA-256 of its bytes and the options the object was built with, so a changed
file is a new key and the cache never serves a stale robot. The few most recent objects
are kept (:data:`SIZE`); the cache is safe to use from several threads.
"""

from __future__ import annotations

import hashlib
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from ..checks import ROBOT_FILE_LIMIT, open_limited
from ..exceptions import InvalidInputError

T = TypeVar("T")

#: How many objects the cache keeps (the oldest is forgotten first).
SIZE = 8


class Memo:
    """The most recent ``size`` objects by hashable key, each made once; thread-safe.

    An error the maker raises is passed on and nothing is kept.
    """

    def __init__(self, size: int):
        self.size = size
        self._items: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key, build: Callable[[], T]) -> T:
        """The object ``build()`` made for ``key``, made now if not kept."""
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = build()
        with self._lock:
            self._items[key] = value
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value

    def clear(self) -> None:
        """Forget every object."""
        with self._lock:
            self._items.clear()


_CACHE = Memo(SIZE)


#: Digests already taken, by the file's resolved path and status (device, inode, size,
#: modification time [ns]); see :func:`file_sha256`.
_DIGESTS = Memo(64)

#: A file modified less than this long before its digest is taken is hashed again next
#: time [s]: a file rewritten within the clock's tick keeps its modification time, so only
#: a status older than that tells the content apart ("racy" timestamps).
SETTLED = 2.0


def file_sha256(path: str | os.PathLike, limit: int = ROBOT_FILE_LIMIT,
                what: str = "robot") -> str | None:
    """SHA-256 of a file's bytes (hex), or None if it cannot be read (its user will say why).

    None too for what is not a regular file (a FIFO, a device: never read) or is larger
    than ``limit`` bytes (by default :data:`~nftsmc_pin.checks.ROBOT_FILE_LIMIT`). Read by
    chunks of 1 MiB. A study asks for its files' digests on every run: a digest is kept by
    the file's status and taken again only when the status changes (or was too recent to
    be trusted, :data:`SETTLED`), so a 2 GiB recording is not read once per run.
    """
    try:
        with open_limited(os.path.expanduser(path) if isinstance(path, str) else path, what,
                          limit=limit) as stream:
            status = os.fstat(stream.fileno())
            if time.time() - status.st_mtime < SETTLED:
                return _digest(stream)
            key = (str(Path(path).expanduser().resolve()), status.st_dev, status.st_ino,
                   status.st_size, status.st_mtime_ns)
            return _DIGESTS.get(key, lambda: _digest(stream))
    except (InvalidInputError, OSError):
        return None


def _digest(stream) -> str:
    digest = hashlib.sha256()
    while chunk := stream.read(1 << 20):
        digest.update(chunk)
    return digest.hexdigest()


def cached(kind: str, path: str | os.PathLike, options: tuple, build: Callable[[], T],
           limit: int = ROBOT_FILE_LIMIT, what: str = "robot") -> T:
    """The object ``build()`` made for ``path`` with ``options``, made once per content.

    Args:
        kind: what is cached (``"model"``, ``"mujoco"``), part of the key.
        path: the robot file whose content is the key.
        options: hashable options it was built with (locked joints, plant options).
        build: makes the object; an error it raises is passed on, nothing cached.
        limit: the file's cap [bytes] (see :func:`file_sha256`).
        what: what the file is, for messages.
    """
    return remembered((kind, str(Path(path).expanduser().resolve()),
                       file_sha256(path, limit, what), options), build)


def remembered(key: tuple, build: Callable[[], T]) -> T:
    """The object ``build()`` made for the hashable ``key``, made once (see :func:`cached`)."""
    return _CACHE.get(key, build)


def model_digest(model) -> str:
    """SHA-256 (hex) of a model's whole content (Pinocchio's own serialisation).

    Equal digests, equal dynamics: joints (types, axes, parents), placements, inertias,
    armature, limits, damping, friction and gravity are all in it.
    """
    return hashlib.sha256(model.saveToString().encode()).hexdigest()


def clear() -> None:
    """Forget every cached object."""
    _CACHE.clear()
