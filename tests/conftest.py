"""Shared fixtures: the paper's arm, three example-robot-data robots, a full disk, a FIFO,
SIGINT's default handler."""

from __future__ import annotations

import errno
import io
import os
import signal
import threading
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


@pytest.fixture(scope="session", autouse=True)
def _ctrl_c_raises():
    """SIGINT's default handler (KeyboardInterrupt) for the session, if SIGINT was ignored.

    A shell starts a background job (``pytest ... &`` in a script) with SIGINT ignored;
    the robot loop's Ctrl-C handling then stays out of the way (it takes over SIGINT only
    from Python's default handler), so the tests that press Ctrl-C would test nothing and
    fail, or pass only after a test that had set the handler (an in-process CLI run). The
    handler found is put back at the end.
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) != signal.SIG_IGN):
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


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


class Fifo:
    """A named pipe no one writes to, and a guard so that a reader blocked on it fails, not hangs.

    ``open()`` of a FIFO for reading blocks until a writer comes: :meth:`call` runs the
    code under test in a thread and, if it is still running after ``seconds``, opens the
    FIFO for writing (which releases the reader's ``open``) and fails the test.
    """

    def __init__(self, path):
        self.path = path
        os.mkfifo(path)

    def call(self, function, seconds: float = 20.0):
        """``function()``'s value; its exception is raised here; a block fails the test."""
        outcome = {}

        def target():
            try:
                outcome["value"] = function()
            except BaseException as exc:  # re-raised in the test's thread
                outcome["error"] = exc

        thread = threading.Thread(target=target, daemon=True)
        thread.start()
        thread.join(seconds)
        if thread.is_alive():
            self.release()
            thread.join(5.0)
            pytest.fail(f"still blocked on the FIFO {self.path} after {seconds:g} s")
        if "error" in outcome:
            raise outcome["error"]
        return outcome.get("value")

    def release(self) -> None:
        """Open the FIFO for writing and close it: a reader blocked in open() reads EOF."""
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_NONBLOCK)
        except OSError:  # no reader: nothing to release
            return
        os.close(fd)


@pytest.fixture
def fifo(tmp_path):
    """A FIFO ``tmp_path/fifo.toml`` (see :class:`Fifo`); released after the test."""
    pipe = Fifo(tmp_path / "fifo.toml")
    yield pipe
    pipe.release()
