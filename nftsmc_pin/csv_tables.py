"""The one reader of CSV tables of numbers (a run's ``Result.to_csv``, a robot's log).

A table is a header row of column names, then rows of numbers. :func:`read_csv_columns`
streams the file row by row and keeps only the columns its caller picks from the header,
so a large log costs the memory of those columns alone. Its rules, the same for every
table the library reads:

* the file: a regular file of at most ``limit`` bytes (:func:`~nftsmc_pin.checks.open_limited`),
  UTF-8 (a leading byte-order mark dropped);
* the header: its cells stripped of spaces; no column named twice;
* the rows: each has as many cells as the header; blank lines at the end of the file are
  ignored, a blank line between rows is refused (a row lost?); a picked cell that is not a
  number is refused naming its row and column. Row numbers count the file's rows as a
  spreadsheet does: the header is row 1.
"""

from __future__ import annotations

import csv
import io
from array import array
from collections.abc import Callable

import numpy as np

from .checks import open_limited
from .exceptions import InvalidInputError


def read_csv_columns(path, what: str, pick: Callable[[list[str]], list[int]],
                     limit: int) -> tuple[list[str], np.ndarray]:
    """The header and the picked columns of the CSV table ``path``, as floats (N, k).

    Args:
        path: the file.
        what: what the table is, for messages ("log", "recorded trajectory").
        pick: ``pick(header)`` returns the indices of the columns to keep (it raises the
            caller's own error for a header it cannot use).
        limit: the largest file read [bytes].

    Raises:
        InvalidInputError: the file (missing, not regular, too large, not UTF-8), an empty
            file, a column named twice, a row of another length, a blank row between rows,
            a picked cell that is not a number, or no rows of data; each names the row.
    """
    with open_limited(path, what, "CSV file", limit) as stream:
        text = io.TextIOWrapper(stream, encoding="utf-8-sig", newline="")
        try:
            rows = csv.reader(text)
            header = [cell.strip() for cell in next(rows, [])]
            if not any(header):
                raise InvalidInputError(f"{what} file {path} is empty: it needs a header row "
                                        "of column names")
            _unique(path, what, header)
            picks = list(pick(header))
            values = _rows(path, what, rows, header, picks)
        except UnicodeDecodeError as exc:
            raise InvalidInputError(f"{what} file {path} is not a text (UTF-8) CSV file "
                                    f"({exc.reason}); save it as UTF-8") from None
    return header, values


def _unique(path, what: str, header: list[str]) -> None:
    """Refuse a header that names a column twice (which one is meant?)."""
    seen = set()
    for k, column in enumerate(header):
        if column in seen:
            raise InvalidInputError(f"{what} file {path}: the header names column {column!r} "
                                    f"twice (again as column {k + 1})")
        seen.add(column)


def _rows(path, what: str, rows, header: list[str], picks: list[int]) -> np.ndarray:
    """The picked cells of every row as floats; a bad row or cell named."""
    flat, blank = array("d"), None
    for row in rows:
        if not any(cell.strip() for cell in row):
            blank = blank or rows.line_num
            continue
        if blank is not None:
            raise InvalidInputError(f"{what} file {path}: row {blank} is empty (a row lost?); "
                                    "remove it")
        if len(row) != len(header):
            raise InvalidInputError(f"{what} file {path}: row {rows.line_num} has {len(row)} "
                                    f"cells; the header has {len(header)}")
        try:
            flat.extend(float(row[i]) for i in picks)
        except ValueError:
            bad = next(i for i in picks if not _is_number(row[i]))
            raise InvalidInputError(f"{what} file {path}: row {rows.line_num}, column "
                                    f"{header[bad]!r}: {row[bad][:40]!r} is not a number"
                                    ) from None
    if not flat:
        raise InvalidInputError(f"{what} file {path} has no rows of data (only its header)")
    return np.frombuffer(flat, dtype=float).reshape(-1, len(picks)).copy()


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True
