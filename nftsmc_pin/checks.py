"""Argument checks shared by the library (sizes, finiteness, gains); its input files' reader.

:func:`read_text` is the one reader of the library's text inputs: regular files only, of a
bounded size.

These run on the slow paths only: constructors, and the diagnosis after a fast path
found something wrong.
"""

from __future__ import annotations

import errno
import math
import numbers
import os
import stat
from decimal import Decimal

import numpy as np

from .exceptions import InvalidGainError, InvalidInputError, NonFiniteInputError


def _kind(value) -> str:
    """What ``value`` is when it is not real numbers, for messages (``text``, ...)."""
    if value is None:
        return "None"
    if isinstance(value, bool | np.bool_):
        return "a boolean"
    try:
        kind = np.asarray(value).dtype.kind
    except (TypeError, ValueError):
        return "a ragged sequence"
    return {"b": "booleans", "c": "complex", "U": "text", "S": "bytes",
            "O": "not real numbers", "M": "dates", "m": "time spans",
            "V": "raw records"}.get(kind, "not real numbers")


def _huge_integer(value) -> bool:
    """Whether ``value`` is a Python integer of more than 20 digits (shown as ``%.3g``)."""
    return isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**20


def _got(value) -> str:
    """``repr(value)`` (shortened) and what it is: ``'ab' (text, not real numbers)``."""
    if _huge_integer(value) and not math.isfinite(float(Decimal(value))):
        return f"{_short(value)}, beyond the range of a double (1.8e308)"
    kind = _kind(value)
    suffix = "" if kind == "None" else f" ({kind}, not real numbers)"
    return f"{_short(value)}{suffix}"


def real_array(value) -> np.ndarray | None:
    """``value`` as a float64 array if it holds real numbers only, else None.

    Real numbers are Python and NumPy integers and floats (any precision). Refused (None):
    ``None``, booleans, complex numbers (even with a zero imaginary part: NumPy would drop
    it with only a warning), strings (NumPy would parse ``"1.5"``), ragged or other objects.
    """
    if value is None or isinstance(value, bool | np.bool_ | str | bytes):
        return None
    if isinstance(value, list | tuple) and _holds_bool_or_none(value):
        return None  # NumPy would read [1.0, True] as [1.0, 1.0] and [1, None] as objects
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # ragged nested sequences
        return None
    kind = array.dtype.kind
    if kind == "O":
        if not all(isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_)
                   for x in array.flat):
            return None
    elif kind not in "iuf":
        return None
    try:
        return np.asarray(array, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        return None


def _holds_bool_or_none(values) -> bool:
    for x in values:
        if x is None or isinstance(x, bool | np.bool_):
            return True
        if isinstance(x, list | tuple) and _holds_bool_or_none(x):
            return True
    return False


def as_vector(name: str, value, size: int) -> np.ndarray:
    """Return ``value`` as a contiguous float64 vector of length ``size``.

    Raises:
        InvalidInputError: the value is not real numbers (None, booleans, complex numbers,
            text) or has another shape.
        NonFiniteInputError: the value contains NaN or infinity.
    """
    if (type(value) is np.ndarray and value.dtype == np.float64 and value.flags.c_contiguous
            and value.flags.writeable):  # the common case, kept cheap (manifold hot path)
        array = value
    else:
        array = real_array(value)
        if array is None:
            raise InvalidInputError(f"{name} must be a numeric vector of size {size}; got "
                                    f"{_got(value)}")
        array = np.ascontiguousarray(array)
        if not array.flags.writeable:  # the compiled kernels take writable arrays only
            array = array.copy()
    if array.shape != (size,):
        raise InvalidInputError(f"{name} must have shape ({size},); got shape {array.shape}")
    if not np.isfinite(array).all():
        bad = np.flatnonzero(~np.isfinite(array)).tolist()
        raise NonFiniteInputError(f"{name} is not finite at index {bad}: {array.tolist()}")
    return array


def _short(value, limit: int = 120) -> str:
    """``repr(value)`` on one line, cut at ``limit`` characters; a huge integer as ``%.3g``."""
    if _huge_integer(value):  # never hundreds of digits in a message
        return f"{Decimal(value):.3g} (an integer of {Decimal(value).adjusted() + 1} digits)"
    if isinstance(value, list | tuple) and any(_huge_integer(x) for x in value):
        text = ", ".join(_short(x, limit) for x in value)
        text = f"[{text}]" if isinstance(value, list) else f"({text})"
        return text if len(text) <= limit else text[:limit] + "..."
    text = " ".join(repr(value.item() if isinstance(value, np.generic) else value).split())
    return text if len(text) <= limit else text[:limit] + "..."


def _scalar(value):
    """A 0-d NumPy array as its scalar (``np.array(1e-3)`` is the number 1e-3)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value[()]
    return value


def real_number(owner: str, name: str, value, constraint: str, unit: str = "") -> float:
    """``value`` as a Python float if it is one real number (NumPy scalars included).

    A float of less than double precision (``np.float32(1e-3)``) is read as its shortest
    decimal (0.001), the value its writer meant, not its binary neighbour
    (0.0010000000474974513).

    Raises:
        InvalidInputError: None, a bool, a complex number, text, an array...
    """
    where = f"{owner}: " if owner else ""
    unit = f" [{unit}]" if unit else ""
    value = _scalar(value)
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f"{where}{name} must be a real number with {constraint}{unit}; "
                                f"got {_short(value)} ({type(value).__name__})")
    if isinstance(value, np.floating) and value.dtype.itemsize < 8:
        return float(str(value))
    try:
        return float(value)
    except OverflowError:  # a huge Python integer
        return math.inf if value > 0 else -math.inf


def positive_number(owner: str, name: str, value, unit: str = "") -> float:
    """``value`` as a float if it is one finite real number > 0 (NumPy scalars included).

    The one check of "a positive finite number" (periods, durations, tolerances, bandwidths):
    a float32 is read as its shortest decimal, as :func:`real_number` does.

    Raises:
        InvalidInputError: ``{owner}: {name} must be a finite number > 0 [{unit}]; got ...``
            for None, a bool, text, an array, NaN, infinity, zero or a negative number.
    """
    try:
        number = real_number(owner, name, value, f"{name} > 0", unit)
    except InvalidInputError:
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        where = f"{owner}: " if owner else ""
        kind = "" if isinstance(_scalar(value), numbers.Real) and not isinstance(
            value, bool | np.bool_) else f" ({type(value).__name__})"
        unit_text = f" [{unit}]" if unit else ""
        raise InvalidInputError(f"{where}{name} must be a finite number > 0{unit_text}; got "
                                f"{_short(value)}{kind}")
    return number


def integer(owner: str, name: str, value, minimum: int, maximum: int | None = None) -> int:
    """``value`` as a Python int in [minimum, maximum].

    NumPy integers are accepted; bools and floats (even 2.0) are refused, so that nothing
    is truncated.

    Raises:
        InvalidInputError: not an integer, or out of range.
    """
    where = f"{owner}: " if owner else ""
    bounds = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
    value = _scalar(value)
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise InvalidInputError(f"{where}{name} must be an integer {bounds}; got "
                                f"{_short(value)} ({type(value).__name__})")
    value = int(value)
    if value < minimum or (maximum is not None and value > maximum):
        raise InvalidInputError(f"{where}{name} must be an integer {bounds}; got {value}")
    return value


def flag(owner: str, name: str, value) -> bool:
    """``value`` as a bool: True or False (a NumPy bool too); anything else refused.

    Raises:
        InvalidInputError: "{owner}: {name} must be True or False; got {value!r}".
    """
    if not isinstance(value, bool | np.bool_):
        where = f"{owner}: " if owner else ""
        raise InvalidInputError(f"{where}{name} must be True or False; got {value!r}")
    return bool(value)


def gain_vector(owner: str, name: str, value, nv: int) -> np.ndarray:
    """Normalise a gain given as a scalar or a length-``nv`` array to a length-``nv`` vector.

    Raises:
        InvalidGainError: the gain is not real numbers (None, a bool, a complex number,
            text), not finite, or of another length.
    """
    array = real_array(value)
    if array is None:
        raise InvalidGainError(
            f"{owner}: {name} must be a number or an array of length nv = {nv}; "
            f"got {_got(value)}"
        )
    if array.ndim == 0:
        array = np.full(nv, float(array))
    elif array.shape != (nv,):
        raise InvalidGainError(
            f"{owner}: {name} must be a scalar or an array of length nv = {nv}; "
            f"got shape {array.shape}"
        )
    if not np.isfinite(array).all():
        raise InvalidGainError(f"{owner}: {name} must be finite; got {array.tolist()}")
    return np.ascontiguousarray(array)


def require(owner: str, name: str, values: np.ndarray, ok: np.ndarray, constraint: str,
            error=InvalidGainError) -> None:
    """Raise ``error`` naming the first entry of ``values`` where ``ok`` fails."""
    if ok.all():
        return
    index = int(np.flatnonzero(~ok)[0])
    same = np.array_equal(values, np.full(values.shape, values.flat[0]), equal_nan=True)
    shown = name if values.size == 1 or same else f"{name}[{index}]"
    raise error(f"{owner}: {shown} must satisfy {constraint}; got {values[index]:g}")


def per_joint(owner: str, name: str, value, nv: int, finite: bool = True) -> np.ndarray:
    """A scalar or length-nv option as a length-nv float vector (no sign constraint).

    Raises:
        InvalidInputError: another shape, or not real numbers.
        NonFiniteInputError: NaN or infinity (unless ``finite`` is false).
    """
    array = real_option(owner, name, value, finite=finite)
    if array.ndim == 0:
        return np.full(nv, float(array))
    if array.shape != (nv,):
        raise InvalidInputError(f"{owner}: {name} must be a scalar or have nv = {nv} entries; "
                                f"got shape {array.shape}")
    return array


def real_option(owner: str, name: str, value, finite: bool = True) -> np.ndarray:
    """A scalar or 1-D option of real numbers, its size not yet known (checked in use).

    Raises:
        InvalidInputError: not real numbers, or more than one dimension.
        NonFiniteInputError: NaN or infinity (unless ``finite`` is false).
    """
    array = real_array(value)
    if array is None:
        raise InvalidInputError(f"{owner}: {name} must be a number or a vector of numbers "
                                f"(one per joint); got {_got(value)}")
    if array.ndim > 1:
        raise InvalidInputError(f"{owner}: {name} must be a scalar or a vector (one per "
                                f"joint); got shape {array.shape}")
    if finite and not np.isfinite(array).all():
        raise NonFiniteInputError(f"{owner}: {name} must be finite; got {array.tolist()}")
    return array


def jsonable(value):
    """Plain data that ``json.dumps(..., allow_nan=False)`` takes.

    Lists for arrays and tuples, Python numbers for NumPy scalars, strings for paths, None
    for NaN and infinity.
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def effort_limits(owner: str, name: str, model, value, error=InvalidInputError):
    """Torque limits from ``value``: None, ``"urdf"`` or positive numbers [N m] or [N].

    ``"urdf"`` takes ``model.effortLimit``, where 0 (urdfdom's value for a joint without
    ``<limit>``) means unlimited. Returns a length-nv array with inf where unlimited, or
    None when there is no limit at all.

    Raises:
        error: another string, a wrong size, a non-positive limit (the class given).
    """
    if value is None:
        return None
    if isinstance(value, str):
        if value != "urdf":
            raise error(f"{owner}: {name} must be None, 'urdf' or positive numbers; "
                        f"got {value!r}")
        effort = np.array(model.effortLimit, dtype=np.float64)
        limit = np.where(effort > 0.0, effort, np.inf)
    else:
        try:
            limit = per_joint(owner, name, value, model.nv, finite=False)
        except InvalidInputError as exc:
            raise error(str(exc)) from None
        require(owner, name, limit, limit > 0.0, f"{name} > 0", error=error)  # NaN fails
    return None if np.isinf(limit).all() else limit


# -- text inputs ------------------------------------------------------------------------------

#: The largest scenario, study or design file read [bytes] (they are a few kB).
TEXT_FILE_LIMIT = 16 * 2**20
#: The largest robot file (URDF, MJCF) read [bytes]: published ones are at most a few MB.
ROBOT_FILE_LIMIT = 256 * 2**20
#: The largest results file a resumed study reads [bytes]: two million rows of about 1 kB
#: (read whole, it takes about three times that in memory).
RUNS_FILE_LIMIT = 2 * 2**30

_NOT_REGULAR = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def byte_size(size: float, binary: bool = False) -> str:
    """``size`` bytes in words, the one formatter of the library's messages.

    Decimal (memory: ``13.9 TB``, ``220 kB``, ``512 B``) or, with ``binary``, in the largest
    binary unit that keeps it >= 1 (file caps, powers of two: ``16 MiB``, ``300 bytes``).
    """
    if binary:
        for unit, power in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
            if size >= 2**power:
                return f"{size / 2**power:.3g} {unit}"
        return f"{size} bytes"
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if size < 1000:
            return f"{size:.3g} {unit}"
        size /= 1000
    return f"{size:.3g} PB"


def open_regular(path, what: str, kind: str = "file", error=InvalidInputError):
    """``path`` opened for reading (binary) if it is a regular file; anything else refused at once.

    A FIFO, a device (``/dev/zero``, ``/dev/urandom``), a socket or a folder is refused
    before any byte is read: the file is opened without blocking (``O_NONBLOCK``: a FIFO
    without a writer would block ``open`` forever) and checked with ``fstat`` on the
    open descriptor (so no other file can be swapped in between the check and the read).

    Args:
        path: the file.
        what: what the file is, for messages ("scenario", "URDF", ...).
        kind: what a file of that kind is ("TOML file"), for messages.
        error: the exception class raised.

    Raises:
        error: the file is missing, a loop of symbolic links, a folder or not a regular
            file, or cannot be opened (its reason).
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{what} file not found: {path}") from None
    except (TypeError, ValueError):  # not a path, or a NUL character in it
        raise error(f"{what} file {_short(path)} is not a path ({type(path).__name__})"
                    ) from None
    except OSError as exc:
        reason = ("a loop of symbolic links" if exc.errno == errno.ELOOP
                  else exc.strerror or str(exc))
        raise error(f"{what} file {path} cannot be read: {reason}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error(f"{what} file {path} is a folder, not a {kind}")
        for test, name in _NOT_REGULAR:
            if test(mode):
                raise error(f"{what} file {path} is {name}, not a regular file: refused, "
                            "as reading it could block or never end")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path, what: str, kind: str = "file", limit: int = TEXT_FILE_LIMIT,
               error=InvalidInputError) -> bytes:
    """The bytes of the regular file ``path``, of at most ``limit`` bytes, read whole.

    :func:`open_regular` refuses what is not a regular file at once; a file larger than
    ``limit`` is refused before it is read, and at most ``limit`` + 1 bytes are read (a
    file growing meanwhile is caught too).

    Raises:
        error: as :func:`open_regular`, or the file is larger than ``limit`` (both sizes
            in the message).
    """
    with open_regular(path, what, kind, error) as stream:
        try:
            size = os.fstat(stream.fileno()).st_size
            # read(n) allocates n bytes at once: ask for the file's size (and one byte to see
            # it grow), the rest up to the limit only if it did
            raw = b"" if size > limit else stream.read(size + 1)
            if size < len(raw) <= limit:  # it grew, or its size says nothing (/proc)
                parts, total = [raw], len(raw)
                while total <= limit and (chunk := stream.read(min(1 << 20, limit + 1 - total))):
                    parts.append(chunk)
                    total += len(chunk)
                raw = b"".join(parts)
        except OSError as exc:
            raise error(f"{what} file {path} cannot be read: {exc.strerror or exc}") from None
    if size > limit or len(raw) > limit:
        raise _too_large(path, what, kind, limit, max(size, len(raw)), error)
    return raw


def _too_large(path, what: str, kind: str, limit: int, size: int, error):
    return error(f"{what} file {path} is {byte_size(size, binary=True)}, more than the "
                 f"{byte_size(limit, binary=True)} a {kind} may have here: is it the right file?")


def open_limited(path, what: str, kind: str = "file", limit: int = TEXT_FILE_LIMIT,
                 error=InvalidInputError):
    """:func:`open_regular`, refusing (unread) a file larger than ``limit`` bytes.

    For files read by parts (a CSV table streamed row by row, a digest by chunks).

    Raises:
        error: as :func:`read_bytes`.
    """
    stream = open_regular(path, what, kind, error)
    size = os.fstat(stream.fileno()).st_size
    if size > limit:
        stream.close()
        raise _too_large(path, what, kind, limit, size, error)
    return stream


def read_text(path, what: str, kind: str = "file", limit: int = TEXT_FILE_LIMIT,
              error=InvalidInputError, decode_error=None) -> str:
    """The UTF-8 text of the regular file ``path``, of at most ``limit`` bytes, read whole.

    The one reader of the library's text inputs (scenarios, studies, designs, robot files;
    results files through :func:`read_bytes`): a FIFO or a device is refused at once, a
    file over ``limit`` unread, and a leading byte-order mark (EF BB BF, which some
    Windows editors write) is dropped.

    Raises:
        error: as :func:`read_bytes`.
        decode_error: (default ``error``) the bytes are not UTF-8 (the first bad byte and
            its offset in the message).
    """
    raw = read_bytes(path, what, kind, limit, error)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = exc.object[exc.start:exc.start + 1]
        raise (decode_error or error)(f"{what} file {path} is not a text (UTF-8) {kind}: "
                                      f"byte {exc.start} is {bad!r}; save it as UTF-8") from None
