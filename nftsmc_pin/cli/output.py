"""What the command line writes: checked outputs, tables with units, progress, warnings.

Helpers of :mod:`nftsmc_pin.cli`: output folders and files are checked before the work
starts, failures keep what was computed, tables carry their units, progress bars finish
cleanly, and warnings print as one line each, once per cause.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path

import pinocchio as pin

from ..exceptions import InvalidInputError, RunFailedError, SimulationDivergedError
from ..files import write_text
from ..model.dynamics import dof_names
from ..viz.meshcat_server import import_meshcat

#: The files that mark a folder as holding a finished result: the summaries of ``paper``,
#: ``simulate`` and ``montecarlo``, ``tune``'s report and a study's results file.
RESULT_FILES = ("summary.json", "tune.json", "runs.jsonl")


def output_folder(text: str, option: str = "--out", *, overwrite: bool = False,
                  resumable: bool = False) -> Path:
    """Create (if needed) and check the output folder before any work is done.

    Args:
        text: the folder, as typed.
        option: the option that gave it, for messages.
        overwrite: ``--overwrite``: a folder holding a finished result (one of
            :data:`RESULT_FILES`) is written over; without it such a folder is refused.
        resumable: the command can continue a study there (``montecarlo --resume``): the
            refusal says so.

    Raises:
        InvalidInputError: an empty path, a dangling symbolic link, a file, a folder that
            cannot be created or written to, or one holding a finished result.
    """
    path = _checked_path(text, option)
    if path.exists() and not path.is_dir():
        raise InvalidInputError(f"{option} {text}: is a file, not a folder; give a folder "
                                "for the results")
    _make_folder(path, option, text, "the folder")
    check_writable(path, option, text)
    if not overwrite:
        _refuse_finished(path, option, text, resumable)
    return path


def _checked_path(text: str, option: str, file: bool = False) -> Path:
    """``text`` as a path, unless it is empty or a symbolic link to nothing (or under one).

    ``file``: the path is a file to write, which may be a link to a file still to be made
    (its target is written); its folders may not be dangling links.

    Raises:
        InvalidInputError: naming the option, and the link's target.
    """
    if not text.strip():
        example = "a file name" if file else f"a folder, e.g. {option} results/run"
        raise InvalidInputError(f"{option} {text!r}: an empty path (it would write into the "
                                f"current folder); give {example}")
    path = Path(text)
    for link in (*([] if file else [path]), *path.parents):
        if link.is_symlink() and not link.exists():
            raise InvalidInputError(
                f"{option} {text}: {link} is a dangling symbolic link (to {os.readlink(link)}, "
                "which does not exist); create its target, or give another path")
    return path


def _make_folder(folder: Path, option: str, text: str, what: str) -> None:
    """``mkdir -p folder``, or one line naming the option and the system's reason."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError(f"{option} {text}: cannot create {what}: "
                                f"{exc.strerror or exc}") from exc


def _refuse_finished(folder: Path, option: str, text: str, resumable: bool) -> None:
    """Refuse a folder that holds a finished result: name it and the ways out.

    Raises:
        InvalidInputError: one of :data:`RESULT_FILES` is in ``folder``.
    """
    found = [name for name in RESULT_FILES if (folder / name).exists()]
    if not found:
        return
    if (folder / "runs.jsonl").is_dir():
        raise InvalidInputError(f"{option} {text}: {folder / 'runs.jsonl'} is a folder, not a "
                                f"study's results file; move it away, or give another "
                                f"{option}")
    resume = (", or continue its study with --resume" if resumable and "runs.jsonl" in found
              else "")
    raise InvalidInputError(f"{option} {text} holds a finished result ({', '.join(found)}); "
                            f"give another folder with {option} OTHER, or replace it with "
                            f"--overwrite{resume}")


def check_writable(folder: Path, option: str, text: str) -> None:
    """Refuse a folder this process cannot write a file in (tried, not guessed).

    Raises:
        InvalidInputError: naming the option and the system's reason.
    """
    try:  # os.access misses read-only mounts and is wrong for root: try a real file
        probe = folder / f".nftsmc-pin-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InvalidInputError(f"{option} {text}: cannot write in {folder}: "
                                f"{exc.strerror or exc}") from exc


def output_file(text: str, option: str, given: str | None = None, *,
                overwrite: bool = False) -> Path:
    """Check a file to be written (``--html``, ``design --out``) before the work.

    Its folder is made and must be writable; a file already there is refused unless
    ``overwrite`` (``--overwrite``). ``given`` is what the user typed when ``text`` is
    derived from it (``FILE_<name>.html``).

    Raises:
        InvalidInputError: an empty path, a dangling symbolic link, a folder, a file under
            a file, an existing file (without ``overwrite``), an unwritable folder.
    """
    given = text if given is None else given
    _checked_path(given, option, file=True)
    path = _checked_path(text, option, file=True)
    if path.is_symlink():  # a link to the file to write: its target is written
        path = Path(os.path.realpath(path))
    if Path(given).is_dir() or path.is_dir():
        raise InvalidInputError(f"{option} {given}: is a folder; give a file name (e.g. "
                                f"{Path(given) / 'run.html'})")
    folder = path.parent
    if folder.exists() and not folder.is_dir():
        raise InvalidInputError(f"{option} {given}: {folder} is a file, not a folder")
    _make_folder(folder, option, given, str(folder))
    if path.is_file() and not overwrite:  # a device (/dev/stdout) is not a result
        raise InvalidInputError(f"{option} {given}: {path} exists (a finished result); give "
                                f"another file with {option} OTHER, or replace it with "
                                "--overwrite")
    if path.exists() and not os.access(path, os.W_OK):
        raise InvalidInputError(f"{option} {given}: the file exists and is not writable")
    check_writable(folder, option, given)
    return path


def check_viewer_outputs(args: argparse.Namespace, html_files: list[Path]) -> None:
    """``--html``/``--meshcat`` need meshcat: say so before the run, not after it."""
    if not (html_files or getattr(args, "meshcat", False)):
        return
    import_meshcat()  # MissingExtraError: pip install "nftsmc-pin[viz]"


def html_path(path: str, name: str, count: int) -> Path:
    """``--html FILE`` for one run; ``FILE_<controller>.html`` for each of several."""
    path = Path(path)
    if count == 1:
        return path
    return path.with_name(f"{path.stem}_{name.lower()}{path.suffix or '.html'}")


def write_json(path: Path, value, indent: int = 2) -> Path:
    """Write ``value`` as indented JSON (no NaN) to ``path``, whole; return it.

    Raises:
        ResultsWriteError: the file could not be written (a full disk), ``path`` named; no
            truncated file is left (:func:`nftsmc_pin.files.written_whole`).
    """
    return write_text(path, json.dumps(value, indent=indent, allow_nan=False) + "\n")


class Progress:
    """Progress of long runs on stderr: a rewritten line on a terminal, a few lines otherwise."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self._last: dict[str, int] = {}

    def __call__(self, name: str, k: int, n: int) -> None:
        """Report step k of n of the run ``name``."""
        if not self.enabled:
            return
        percent = 100 * k // n
        step = 1 if self.tty else 25
        if percent // step == self._last.get(name, -1) // step and k < n:
            return
        self._last[name] = percent
        end = "\r" if self.tty and k < n else "\n"
        print(f"  {name}: {percent:3d} % of {n} steps", end=end, file=sys.stderr, flush=True)


def written_line(out: Path, paths: list[Path]) -> str:
    """``written to OUT/: a, b`` with the full path of every file outside ``out``."""
    inside = [p.name for p in paths if Path(p).resolve().parent == out.resolve()]
    outside = [str(p) for p in paths if Path(p).resolve().parent != out.resolve()]
    text = f"written to {out}/: " + ", ".join(inside)
    return text + ("; and " + ", ".join(outside) if outside else "")


def diverged(exc: SimulationDivergedError, out: Path, stem: str) -> RunFailedError:
    """Save the run a divergence stopped (``OUT/<stem>.npz`` and ``.csv``); say where."""
    if exc.result is None or not len(exc.result.t):
        return RunFailedError(f"{exc} (nothing was recorded before it)")
    written = [exc.result.save(out / f"{stem}.npz"), exc.result.to_csv(out / f"{stem}.csv")]
    return RunFailedError(f"{exc}; the run up to that instant is in "
                          + " and ".join(map(str, written)))


def metrics_table(model: pin.Model, m) -> str:
    """Per-joint IAE, effort, peak torque and convergence time, with units and a sum row."""
    header = ("joint", "IAE [rad s]", "effort [N^2 m^2 s]", "peak |tau| [N m]",
              f"|e| < {m.tolerance:g} rad from [s]")
    rows = []
    for i, name in enumerate(dof_names(model)):
        converged = m.convergence_time[i]
        rows.append((name, f"{m.iae[i]:.4g}", f"{m.effort[i]:.4g}", f"{m.peak_torque[i]:.4g}",
                     f"{converged:.3g}" if math.isfinite(converged) else "not reached"))
    rows.append(("sum over joints", f"{m.iae.sum():.4g}", f"{m.effort.sum():.4g}", "", ""))
    widths = [max(len(r[c]) for r in [header, *rows]) for c in range(len(header))]
    lines = ["  ".join([row[0].ljust(widths[0])]
                       + [cell.rjust(w) for cell, w in zip(row[1:], widths[1:], strict=True)])
             .rstrip() for row in [header, *rows]]
    if any(model.joints[j].shortname().startswith("JointModelP")
           for j in range(1, model.njoints)):
        lines.append("prismatic joints: m for rad, N for N m")
    return "\n".join(lines)


class Bar:
    """A progress bar on stderr (tqdm) fed as ``bar(done, total)``; warnings go above it."""

    active: Bar | None = None  # the bar on screen, for the warnings' printer

    def __init__(self, label: str):
        self.label, self.bar = label, None

    def __call__(self, done: int, total: int) -> None:
        """Show ``done`` of ``total`` (the bar appears on the first call)."""
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: worker processes can then be forked
        if self.bar is None:
            self.bar = tqdm(total=total, initial=max(done - 1, 0), desc=self.label,
                            file=sys.stderr, leave=True,
                            bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
            Bar.active = self
        self.bar.update(done - self.bar.n)
        if done >= total:
            self.close()

    def write(self, text: str) -> None:
        """Print a line above the bar."""
        self.bar.write(text, file=sys.stderr)

    def close(self, stopped_early: bool = False) -> None:
        """Finish the bar; ``stopped_early``: the work ended before ``total`` (say so)."""
        if self.bar is None:
            return
        if stopped_early and self.bar.n < self.bar.total:
            self.bar.set_postfix_str(f"stopped after {self.bar.n} of {self.bar.total}",
                                     refresh=False)
            self.bar.total = self.bar.n
        self.bar.close()
        self.bar = None
        if Bar.active is self:
            Bar.active = None


def tqdm_progress(label: str, quiet: bool):
    """A :class:`Bar` on stderr fed as ``update(done, total)``, or None when quiet."""
    return None if quiet else Bar(label)


def cell(value, width: int) -> str:
    """A table cell: 4 significant digits, or a dash where there is no value."""
    return f"{'-':>{width}}" if value is None else f"{value:>{width}.4g}"


class WarningPrinter:
    """Warnings as one line each (``nftsmc-pin: Category: message``), once per cause.

    The cause is the category and the message with its numbers left out, so the same
    warning about other gains (``tune``'s population) prints once; the count of the
    repeats is printed at the end. While a progress bar is on screen the line goes above it.
    """

    def __init__(self):
        self.seen: dict[tuple[str, str], int] = {}
        self.pid = os.getpid()  # forked workers (engine "processes") inherit the printer

    def __call__(self, message, category, *_args, **_kwargs) -> None:
        """Print the warning on one line, unless its cause was printed already."""
        cause = (category.__name__, re.sub(r"[-+]?\d[\d.e+-]*", "#", str(message)))
        self.seen[cause] = self.seen.get(cause, 0) + 1
        if self.seen[cause] > 1:
            return
        line = f"nftsmc-pin: {category.__name__}: {message}".replace("\n", " ")
        if os.getpid() != self.pid:  # a worker: its copy of the bar is stale, print plainly
            print(f"\r{line}", file=sys.stderr, flush=True)
        elif Bar.active is not None:
            Bar.active.write(line)
        else:
            print(line, file=sys.stderr, flush=True)

    def repeats(self) -> None:
        """Say how many times each printed warning came again."""
        for (name, _), count in self.seen.items():
            if count > 1:
                print(f"nftsmc-pin: {name}: the warning above came {count - 1} more time(s), "
                      "for other values", file=sys.stderr)


def one_line(exc: BaseException) -> str:
    """An error's message on one line."""
    return " ".join(str(exc).split())
