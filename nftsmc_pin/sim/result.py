"""One closed-loop run as data: :class:`Result`, its arrays on the control grid and its settings.

A Result is what every loop returns (ours, the batched one, MuJoCo's) and what metrics,
figures, the viewer and studies read. :meth:`Result.save` writes it as an ``.npz`` file,
atomically; :meth:`Result.load` reads it back.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import secrets
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..exceptions import InvalidInputError

_ARRAYS = ("t", "q", "v", "tau", "q_ref", "v_ref", "e", "s")


@dataclass
class Result:
    """One closed-loop run, recorded on the control grid t_k = k dt, k = 0 .. N−1.

    A run made with ``record_every = r > 1`` holds every r-th instant only, t = 0, r dt,
    2 r dt, ... (``settings["record_every"]``; :attr:`sample_period` is r dt); the
    arrays below then have one row per recorded instant.

    Attributes:
        t: recorded control instants (N,) [s].
        q, v: plant state at t_k, (N, nq) and (N, nv) [rad], [rad/s].
        tau: torque applied over [t_k, t_k + dt), after actuator saturation (N, nv) [N m].
        q_ref, v_ref: the reference at t_k, (N, nq) and (N, nv).
        e: tracking error q_k ⊖ q_ref,k of the true state (N, nv) [rad].
        s: the controller's sliding variable at t_k (from the state it measured) (N, nv).
        q_final, v_final: the state at t_N = N dt.
        settings: what produced the run (controller, gains, dt, substeps, ...), JSON-able.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    e: np.ndarray
    s: np.ndarray
    q_final: np.ndarray
    v_final: np.ndarray
    settings: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """The control period [s]."""
        return float(self.settings["dt"])

    @property
    def record_every(self) -> int:
        """r: the run recorded every r-th control instant (1: all of them)."""
        return int(self.settings.get("record_every", 1))

    @property
    def sample_period(self) -> float:
        """The spacing of the recorded instants, r dt [s] (dt unless ``record_every`` > 1)."""
        return self.dt * self.record_every

    def save(self, path: str | os.PathLike, *, compress: bool = False) -> Path:
        """Write the run to an ``.npz`` file (NumPy's zip of ``.npy`` arrays), every sample kept.

        The arrays (``t``, ``q``, ``v``, ``tau``, ``q_ref``, ``v_ref``, ``e``, ``s``,
        ``q_final``, ``v_final``) and the settings (a JSON string) are stored as they are:
        uncompressed by default, because these samples barely compress (a 10 kHz, 20 s run
        of the paper's arm: 24 MB raw, 18.8 MB deflated) and deflating them costs most of a
        second per run. ``compress=True`` deflates each array at zlib level 1 (NumPy's
        ``savez_compressed`` uses level 6, which is no smaller on such data and half as
        slow again). Either file is read by :meth:`load` and by ``numpy.load``. The file is
        written under a temporary name and renamed when complete, so an interrupted write
        never leaves a truncated file at ``path``.

        Args:
            path: the file; ``.npz`` is appended unless the name ends with it.
            compress: deflate the arrays (smaller file, slower write).

        Returns:
            The path written.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        arrays = {name: getattr(self, name) for name in (*_ARRAYS, "q_final", "v_final")}
        arrays["settings"] = np.array(json.dumps(self.settings))
        write_npz(path, arrays, compress)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Result:
        """Read a run written by :meth:`save`, compressed or not (and files of earlier versions).

        Raises:
            InvalidInputError: the file is not a run written by :meth:`save` (an array or
                the settings is missing, or the settings are not JSON).
        """
        names = (*_ARRAYS, "q_final", "v_final", "settings")
        try:
            archive = np.load(path, allow_pickle=False)
        except ValueError as exc:  # not an .npy/.npz file (NumPy then takes it for a pickle)
            raise InvalidInputError(f"{path} is not a run written by Result.save: {exc}") from None
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise InvalidInputError(f"{path} is not a run written by Result.save: it holds one "
                                    "array, not an .npz archive")
        with archive:
            missing = [name for name in names if name not in archive.files]
            if missing:
                raise InvalidInputError(f"{path} is not a run written by Result.save: it has "
                                        f"no {', '.join(missing)} (it holds {archive.files})")
            fields = {name: archive[name] for name in names[:-1]}
            text = str(archive["settings"])
        try:
            settings = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InvalidInputError(f"{path}: its settings are not JSON ({exc})") from None
        return cls(**fields, settings=settings)

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write one row per control instant: t, then q, v, tau, q_ref, v_ref, e, s per joint."""
        path = Path(path)
        columns, blocks = ["t"], [self.t[:, None]]
        for name in _ARRAYS[1:]:
            block = getattr(self, name)
            columns += [f"{name}_{i}" for i in range(block.shape[1])]
            blocks.append(block)
        with path.open("w", newline="") as stream:
            writer = csv.writer(stream)
            writer.writerow(columns)
            writer.writerows(np.hstack(blocks).tolist())
        return path


def write_npz(path: Path, arrays: dict[str, np.ndarray], compress: bool) -> None:
    """Write ``arrays`` as ``path`` (the ``.npz`` layout of ``numpy.savez``), atomically.

    ZIP_STORED without ``compress``; ZIP_DEFLATED at zlib level 1 with it. Written to a
    new temporary file in the same folder (with the usual permissions), then renamed over
    ``path``.
    """
    compression = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    temporary = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")
    try:
        with temporary.open("xb") as stream, zipfile.ZipFile(
                stream, "w", compression=compression, compresslevel=1 if compress else None,
                allowZip64=True) as archive:
            for name, value in arrays.items():
                with archive.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            temporary.unlink()
        raise
