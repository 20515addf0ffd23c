"""Argument checks shared by the library (sizes, finiteness, gains).

These run on the slow paths only: constructors, and the diagnosis after a fast path
found something wrong.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .exceptions import InvalidGainError, InvalidInputError, NonFiniteInputError


def as_vector(name: str, value, size: int) -> np.ndarray:
    """Return ``value`` as a contiguous float64 vector of length ``size``.

    Raises:
        InvalidInputError: the value is not numeric or has another shape.
        NonFiniteInputError: the value contains NaN or infinity.
    """
    try:
        array = np.ascontiguousarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name} must be a numeric vector of size {size}; got {value!r}"
        ) from exc
    if array.shape != (size,):
        raise InvalidInputError(f"{name} must have shape ({size},); got shape {array.shape}")
    if not array.flags.writeable:  # the compiled kernels take writable arrays only
        array = array.copy()
    if not np.isfinite(array).all():
        bad = np.flatnonzero(~np.isfinite(array)).tolist()
        raise NonFiniteInputError(f"{name} is not finite at index {bad}: {array.tolist()}")
    return array


def gain_vector(owner: str, name: str, value, nv: int) -> np.ndarray:
    """Normalise a gain given as a scalar or a length-``nv`` array to a length-``nv`` vector.

    Raises:
        InvalidGainError: the gain is not numeric, not finite, or of another length.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidGainError(
            f"{owner}: {name} must be a number or an array of length nv = {nv}; got {value!r}"
        ) from exc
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
    shown = name if values.size == 1 or np.all(values == values[0]) else f"{name}[{index}]"
    raise error(f"{owner}: {shown} must satisfy {constraint}; got {values[index]:g}")


def per_joint(owner: str, name: str, value, nv: int) -> np.ndarray:
    """A scalar or length-nv option as a length-nv float vector (no sign constraint).

    Raises:
        InvalidInputError: another shape, or a non-numeric value.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{owner}: {name} must be a number or {nv} numbers; "
                                f"got {value!r}") from exc
    if array.ndim == 0:
        return np.full(nv, float(array))
    if array.shape != (nv,):
        raise InvalidInputError(f"{owner}: {name} must be a scalar or have nv = {nv} entries; "
                                f"got shape {array.shape}")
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
            limit = per_joint(owner, name, value, model.nv)
        except InvalidInputError as exc:
            raise error(str(exc)) from None
        require(owner, name, limit, limit > 0.0, f"{name} > 0", error=error)
    return None if np.isinf(limit).all() else limit
