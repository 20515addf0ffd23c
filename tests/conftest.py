"""Shared fixtures: the paper's arm and three example-robot-data robots; a full disk."""

from __future__ import annotations

import errno
import io
import os
from pathlib import Path

import numpy as np
import pytest

import nftsmc_pin as nf

#: name -> how to find its URDF. The double pendulum has continuous joints (nq = 4, nv = 2).
ROBOTS = {
    "two_link": nf.paper_urdf,
    "ur5": lambda: nf.example_robot_urdf("ur5"),
    "panda": lambda: nf.example_robot_urdf("panda"),
    "double_pendulum": lambda: nf.example_robot_urdf("double_pendulum"),
}


@pytest.fixture(scope="session")
def two_link_model():
    return nf.load_model(nf.paper_urdf())


@pytest.fixture(scope="session", params=sorted(ROBOTS))
def robot_model(request):
    """Each robot in turn (the Panda with its fingers locked)."""
    lock = ("panda_finger_joint1", "panda_finger_joint2") if request.param == "panda" else ()
    return nf.load_model(ROBOTS[request.param](), lock_joints=lock)


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


def pytest_addoption(parser):
    parser.addoption("--full-size", action="store_true",
                     help="run the tests marked 'slow' at full size (by default, and in CI, "
                          "they run at a reduced size)")


@pytest.fixture(scope="session")
def full_size(request) -> bool:
    """True with --full-size: slow studies run as documented instead of reduced."""
    return request.config.getoption("--full-size")


class _FullStream:
    """A file on a full disk: each write stores half of its data, then fails with ENOSPC.

    It has no ``fileno``, so that every writer (PIL's PNG encoder too) goes through
    ``write``.
    """

    def __init__(self, stream):
        self._stream = stream

    def write(self, data):
        self._stream.write(data[: len(data) // 2])
        self._stream.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def fileno(self):
        raise io.UnsupportedOperation("fileno")

    def __getattr__(self, name):
        return getattr(self._stream, name)

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        self._stream.close()


@pytest.fixture
def full_disk(monkeypatch):
    """``full_disk(*names, at="write")``: the disk fills while a file of one of ``names``
    (any file if none) is written by :func:`nftsmc_pin.files.written_whole`.

    ``at="write"``: each write stores part of its data and fails with ENOSPC; ``at="sync"``:
    the writes succeed and ``fsync`` fails with ENOSPC (the disk filled under the cache;
    every file then fails, whatever ``names``).
    """
    import nftsmc_pin.files as files

    real = files._open

    def matches(path) -> bool:
        name = Path(path).name  # the temporary file: .<name>.<pid>.<random>.part
        return not names or any(name == n or name.startswith(f".{n}.") for n in names)

    def install(*wanted, at="write"):
        nonlocal names
        names = wanted
        if at == "sync":
            def sync(_fd):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

            monkeypatch.setattr(files, "_sync", sync)
            return
        monkeypatch.setattr(files, "_open", lambda path, mode, **options: (
            _FullStream(real(path, mode, **options)) if matches(path)
            else real(path, mode, **options)))

    names = ()
    return install
