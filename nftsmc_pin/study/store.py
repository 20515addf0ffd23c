"""The results file of a study: one JSON line per finished run, appended as it finishes.

Appending and flushing each row as soon as its run ends means an interrupted study
(Ctrl-C, a killed worker or process) loses at most the runs in flight. On resume, the
rows already in the file are read back and only the missing (sample, controller) pairs
are run again; a line cut short by a crash is ignored (its run is redone). The first
line records the study's definition, so resuming a different study into the same file
is refused.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .._validation import jsonable
from ..exceptions import InvalidInputError


class ResultsFile:
    """Append-only JSON-lines store of a study's rows."""

    def __init__(self, path: str | os.PathLike, header: dict, *, resume: bool):
        self.path = Path(path)
        self.rows: dict[tuple[int, str], dict] = {}
        if self.path.exists() and resume:
            self._read(header)
        elif self.path.exists() and self.path.stat().st_size:
            raise InvalidInputError(f"{self.path} exists: pass resume=True (--resume) to "
                                    "continue that study, or choose another output folder")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with self.path.open("w") as stream:
                stream.write(json.dumps({"study": jsonable(header)}) + "\n")
        self._stream = self.path.open("a")

    def _read(self, header: dict) -> None:
        lines = self.path.read_text().splitlines()
        if not lines:
            raise InvalidInputError(f"{self.path} is empty: not a study's results file")
        try:
            stored = json.loads(lines[0])["study"]
        except (ValueError, KeyError, TypeError):
            raise InvalidInputError(f"{self.path}: not a study's results file") from None
        if stored != jsonable(header):
            raise InvalidInputError(f"{self.path} holds another study (different scenario, "
                                    "seed, runs or controllers); refusing to resume into it")
        for line in lines[1:]:
            try:
                row = json.loads(line)
            except ValueError:  # a line cut short by a crash: its run is redone
                continue
            self.rows[(row["sample"], row["controller"])] = row
        # Rewrite the file without the broken line(s), atomically, before appending to it.
        temporary = self.path.with_name(self.path.name + ".tmp")
        with temporary.open("w") as stream:
            stream.write(lines[0] + "\n")
            for row in self.rows.values():
                stream.write(json.dumps(row) + "\n")
        os.replace(temporary, self.path)

    def append(self, row: dict) -> None:
        """Record one finished run, on disk before this returns."""
        self.rows[(row["sample"], row["controller"])] = row
        self._stream.write(json.dumps(jsonable(row)) + "\n")
        self._stream.flush()
        os.fsync(self._stream.fileno())

    def close(self) -> None:
        """Close the file (rows are already on disk)."""
        self._stream.close()
