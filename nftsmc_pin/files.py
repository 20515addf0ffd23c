"""Files written whole: the one way the library writes a file (results, tables, figures, pages).

:func:`written_whole` opens a new temporary file in the destination's folder
(``.<name>.<pid>.<random>.part``), hands it to the writer, flushes it and ``fsync``-s it, and
renames it over the destination (``os.replace``, atomic on POSIX). So a reader, a crash or a
full disk sees the old file or the new one, never a truncated one; a failed write removes
its temporary file and raises :class:`~nftsmc_pin.exceptions.ResultsWriteError` naming the
destination and the system's reason ("No space left on device"). A destination that is a
symbolic link is written through: its target is replaced, the link stays. A replaced file
keeps its permission bits (not its owner or its other hard links: a new file takes its
place). A destination that is not a regular file (a device, a FIFO), or a path under
``/dev/`` or ``/proc/self/fd/`` (``/dev/stdout`` redirected to a file too), is written in
place.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path

from .exceptions import NftsmcError, ResultsWriteError

#: The opener of temporary files (tests replace it to simulate a full disk).
_open = open
#: Flushes a file's data to its device (tests replace it to simulate a full disk).
_sync = os.fsync


#: Paths that name a process's streams, not files: written in place.
_STREAMS = ("/dev/", "/proc/self/fd/")


def _mode_of(target: Path) -> int | None:
    """The permission bits of the existing file ``target`` (None if there is none)."""
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        return None


def temporary_name(path: Path) -> Path:
    """A fresh hidden name beside ``path`` for the file being written."""
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")


@contextlib.contextmanager
def written_whole(path: str | os.PathLike, binary: bool = False, **options) -> Iterator:
    """A stream whose contents become the file ``path`` when the block ends, whole.

    Args:
        path: the destination (its folder must exist).
        binary: a binary stream (``"xb"``), else text (``"x"``).
        **options: passed to :func:`open` (``encoding``, ``newline``).

    Raises:
        ResultsWriteError: the file could not be written (``path`` and the reason named);
            the destination is then as it was.
    """
    path = Path(path)
    # /dev/stdout and /proc/self/fd/N link to whatever the stream is (a redirected file
    # too): written in place, never replaced, as devices and FIFOs are
    special = str(path.absolute()).startswith(_STREAMS)
    target = Path(os.path.realpath(path)) if path.is_symlink() and not special else path
    device = special or (target.exists() and not target.is_file())
    mode = _mode_of(target) if not device else None
    temporary = None if device else temporary_name(target)
    try:
        with _open(target if device else temporary, ("w" if device else "x")
                   + ("b" if binary else ""), **options) as stream:
            yield stream
            stream.flush()
            if not device:
                if mode is not None:  # a replaced file keeps its permissions
                    os.chmod(temporary, mode)
                _sync(stream.fileno())
        if not device:
            os.replace(temporary, target)
    except BaseException as exc:
        if temporary is not None:
            with contextlib.suppress(OSError):
                temporary.unlink()
        if isinstance(exc, OSError) and not isinstance(exc, NftsmcError):
            raise ResultsWriteError(f"could not write {path}: {exc.strerror or exc}") from exc
        raise


def write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` as the file ``path``, whole (:func:`written_whole`); return the path."""
    with written_whole(path, encoding=encoding) as stream:
        stream.write(text)
    return Path(path)
