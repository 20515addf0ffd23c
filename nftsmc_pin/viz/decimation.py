"""Reduce a long curve to what a figure can show, keeping every extreme.

A 20 s run at 10 kHz has 200 000 samples per curve; a figure 1000 pixels wide shows at most
one vertical stroke per pixel column. Drawing all the samples costs seconds and shows
nothing more. Plain subsampling (every k-th sample) would hide a chattering band: a torque
that switches sign every period would be drawn as whatever the k-th samples happen to be.

:func:`decimation_indices` splits the time axis into ``columns`` equal buckets (one per
pixel column, or finer) and keeps, in each bucket, the first and the last sample and the
samples where the curve is smallest and largest (the "M4" reduction). A line through the
kept samples, drawn at that width, covers in every bucket exactly the vertical range
[min, max] of the original and joins its neighbours where the original does, so the
picture is the same to within the bucket width while the point count is at most
4 × ``columns``. :func:`column_envelope` gives the bucket-wise minimum, maximum and mean
directly, for figures that draw a band and its moving mean.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import InvalidInputError


def _check(t, y, columns) -> tuple[np.ndarray, np.ndarray, int]:
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.ndim != 1 or y.shape != t.shape:
        raise InvalidInputError(f"decimation needs t and y of the same 1-D shape; got t "
                                f"{t.shape} and y {y.shape}")
    if isinstance(columns, bool) or not isinstance(columns, int | np.integer) or columns < 1:
        raise InvalidInputError(f"columns must be an integer >= 1; got {columns!r}")
    if not np.isfinite(t).all():
        raise InvalidInputError("decimation needs finite times t")
    if t.size > 1 and (np.diff(t) < 0).any():
        raise InvalidInputError("decimation needs non-decreasing times t")
    return t, y, int(columns)


def _buckets(t: np.ndarray, columns: int) -> np.ndarray:
    """Start index of each non-empty bucket of [t[0], t[-1]] cut into ``columns`` parts."""
    span = t[-1] - t[0]
    if span <= 0:
        return np.zeros(1, dtype=np.intp)
    edges = t[0] + span * np.arange(1, columns) / columns
    starts = np.concatenate(([0], np.searchsorted(t, edges, side="left")))
    return np.unique(starts[starts < t.size])


def decimation_indices(t, y, columns: int) -> np.ndarray:
    """Indices of the samples of ``y(t)`` that a ``columns``-wide drawing needs.

    Args:
        t: sample times (N,), non-decreasing [any unit].
        y: sample values (N,).
        columns: buckets across [t[0], t[-1]], e.g. the axes' width in pixels.

    Returns:
        Increasing indices into t and y: all of them (``arange(N)``) when N <= 4 ×
        ``columns`` or when y has a NaN (matplotlib breaks lines at NaNs, which a
        reduction would move); otherwise, per bucket, the first and the last sample and
        the first occurrences of the bucket's minimum and maximum.

    Raises:
        InvalidInputError: t and y of different or non-1-D shapes, t not finite or
            decreasing, columns not an integer >= 1.
    """
    t, y, columns = _check(t, y, columns)
    n = t.size
    if n <= 4 * columns or np.isnan(y).any():
        return np.arange(n)
    starts = _buckets(t, columns)
    counts = np.diff(np.append(starts, n))
    index = np.arange(n)
    lows = np.repeat(np.minimum.reduceat(y, starts), counts)
    highs = np.repeat(np.maximum.reduceat(y, starts), counts)
    first_low = np.minimum.reduceat(np.where(y == lows, index, n), starts)
    first_high = np.minimum.reduceat(np.where(y == highs, index, n), starts)
    keep = np.concatenate((starts, starts + counts - 1, first_low, first_high))
    return np.unique(keep)


def decimate(t, y, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t[i], y[i])`` for the indices ``i`` of :func:`decimation_indices`."""
    index = decimation_indices(t, y, columns)
    return np.asarray(t)[index], np.asarray(y)[index]


def column_envelope(t, y, columns: int) -> tuple[np.ndarray, ...]:
    """Per bucket: its centre time, and the minimum, maximum and mean of y over it.

    The buckets are those of :func:`decimation_indices` (``columns`` equal parts of
    [t[0], t[-1]], empty ones dropped). The mean is the plain average of the bucket's
    samples: on a uniform grid, a moving average over windows of (t[-1] − t[0]) / columns.

    Returns:
        (t_mid, y_min, y_max, y_mean), each of the number of non-empty buckets.

    Raises:
        InvalidInputError: as :func:`decimation_indices`, and for y with a NaN.
    """
    t, y, columns = _check(t, y, columns)
    if t.size == 0:
        return (np.empty(0),) * 4
    if np.isnan(y).any():
        raise InvalidInputError("column_envelope needs y without NaN")
    starts = _buckets(t, columns)
    counts = np.diff(np.append(starts, t.size))
    t_mid = 0.5 * (t[starts] + t[starts + counts - 1])
    mean = np.add.reduceat(y, starts) / counts
    return (t_mid, np.minimum.reduceat(y, starts), np.maximum.reduceat(y, starts), mean)
