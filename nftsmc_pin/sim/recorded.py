r"""A reference from a recorded joint trajectory: samples (t_k, q_k), derivatives by a spline.

:class:`RecordedReference` fits, per joint, one spline δ(t) to the samples and takes
q_ref = δ, v_ref = δ̇ and a_ref = δ̈ from that one spline: the three are consistent with each
other (v_ref is exactly the derivative of q_ref, a_ref of v_ref), and a_ref is continuous.
Which spline is said by ``noise`` σ_j [rad], the standard deviation of the recording's
noise on joint j:

* σ = 0 (the default): the quintic spline through every sample (FITPACK's ``splrep``,
  k = 5, s = 0), C4. Right for clean data (a simulated run, Result.to_csv's output).
* σ > 0: the cubic smoothing spline (Reinsch's), the minimiser of

  .. math::

      \sum_k \bigl(\delta_j(t_k) - q_{k,j}\bigr)^2
      + \lambda_j \int \ddot\delta_j(t)^2 \, dt ,

  C2 (a_ref continuous, linear between samples), with λ_j chosen so that the RMS
  residual over the N samples is σ_j (the discrepancy principle: the spline departs from
  the samples by as much as their noise, not more).

A sensor's recording needs its noise: a derivative of an interpolant carries the noise
amplified by 1/Δt (v) and 1/Δt² (a). A finite difference (or a Savitzky-Golay filter) of
the samples would too, and would give derivatives that are not those of q_ref, with no
continuous a_ref between them. A smoothing spline is natural (δ̈ = 0 at its ends): over
the first and last few tenths of a second, a_ref bends towards 0.

Outside the recorded span [t_0, t_N] the reference is refused by default
(``outside="refuse"``: sampling it there raises, naming the instant and the span; run for
a shorter duration); ``outside="hold"`` holds the end positions with v_ref = a_ref = 0
(v_ref and a_ref then jump unless the recording starts and ends at rest). A run starts at
t = 0 and reads its reference at the run's own time: a recording whose times start
elsewhere (a logger's clock, a log from 12.3 s) is refused from its first instant; give it
as ``RecordedReference(t - t[0], q)``, or subtract t_0 from the file's ``t`` column.

:meth:`RecordedReference.from_csv` reads a table with a ``t`` column and one
``q.<joint>`` column per joint, the URDF's names (what
:meth:`~nftsmc_pin.sim.result.Result.to_csv` writes; its other columns are ignored): the
names are then checked against the model the reference is sampled on. A continuous joint's
pair ``q.<joint>.0``, ``q.<joint>.1`` (cos θ, sin θ) is read as its angle
θ = unwrap(atan2(sin θ, cos θ)) [rad] (continuous across ±π). The file is read row by row,
keeping only those columns, up to :data:`RECORDING_FILE_LIMIT` (a minute of a 6-dof run's
``result.csv`` at 1 kHz is about 50 MB).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..checks import RUNS_FILE_LIMIT, per_joint
from ..csv_tables import read_csv_columns
from ..exceptions import InvalidInputError
from ..model.cache import file_sha256
from .reference import Reference, _check_options
from .waypoints import (
    check_joints,
    check_model,
    check_table,
    check_times,
    column_name,
    evaluate,
    taylor,
)

if TYPE_CHECKING:
    from scipy.interpolate import PPoly

#: How far past the recorded span an instant may be and still count as inside [s] (rounding).
SPAN_TOLERANCE = 1e-9
#: What a recorded reference does outside its span.
OUTSIDE = ("refuse", "hold")
#: The largest recording read [bytes]: the cap of a study's results file (2 GiB), as a log
#: of a long run is of that order; only the ``t`` and ``<column>.`` cells are kept.
RECORDING_FILE_LIMIT = RUNS_FILE_LIMIT

#: What a recording is, in messages.
WHAT = "recorded trajectory"


@dataclass
class RecordedReference(Reference):
    """A recorded trajectory, smoothed within its noise (module docstring).

    Attributes:
        t: the recorded instants t_0 < ... < t_N [s], at least 6, finite.
        q: (N + 1, nv) positions [rad] or [m], one column per joint (a 1-D list: one joint),
            displacements about ``base`` (about the neutral configuration: the joint
            angles the URDF's joints read).
        noise: σ, the recording's noise [rad] (scalar or per joint, >= 0): the RMS
            residual of the smoothing spline; 0 interpolates every sample.
        outside: ``"refuse"`` (the default) or ``"hold"`` outside [t_0, t_N].
        joints: None, or the URDF's names of the columns (checked against the model).
        base: the configuration the displacements apply to (None: the neutral one).
    """

    t: object
    q: object
    noise: object = 0.0
    outside: str = "refuse"
    joints: object = None
    base: object = None
    curve: PPoly = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        owner = type(self).__name__
        _check_options(owner, self, ())
        if self.outside not in OUTSIDE:
            raise InvalidInputError(f"{owner}: outside must be one of {', '.join(OUTSIDE)}; "
                                    f"got {self.outside!r}")
        self.joints = check_joints(owner, self.joints)
        self.t = check_times(owner, "t", self.t, minimum=6)
        self.q = check_table(owner, "q", self.q, len(self.t), self.joints)
        columns = self.q.shape[1]
        sigma = per_joint(owner, "noise", self.noise, columns)
        if (sigma < 0).any():
            raise InvalidInputError(f"{owner}: noise must be >= 0 [rad]; got {sigma.tolist()}")
        fits = (_fit(self.t, self.q[:, j], s, f"{owner}: joint {column_name(self.joints, j)}")
                for j, s in enumerate(sigma))
        self.curve = taylor(self.t, [np.stack(column, axis=1)
                                     for column in zip(*fits, strict=True)])

    @classmethod
    def from_csv(cls, path, column: str = "q", **options) -> RecordedReference:
        """The reference of a CSV table: ``t`` [s] and ``<column>.<joint>`` columns.

        Args:
            path: the file (read row by row by
                :func:`nftsmc_pin.csv_tables.read_csv_columns`, with its rules; ``~`` is the
                home folder), at most :data:`RECORDING_FILE_LIMIT`.
            column: which columns: ``"q"`` (the robot's recorded positions) or any other
                prefix, e.g. ``"q_ref"`` to follow a run's reference again.
            options: ``noise``, ``outside``, ``base`` (see the class); not ``t``, ``q`` or
                ``joints``, which the file gives.

        Raises:
            InvalidInputError: the file is missing, too large or not UTF-8; no ``t`` column
                or no ``<column>.`` column, or a column named twice; a row of another length
                than the header, a blank row between rows, or a cell that is not a number
                (its row and column named); ``options`` names t, q or joints.
        """
        given = sorted({"t", "q", "joints"} & set(options))
        if given:
            raise InvalidInputError(f"RecordedReference.from_csv: the file gives t, q and the "
                                    f"joint names; drop {', '.join(given)}")
        t, q, joints = read_columns(path, column)
        return cls(t=t, q=q, joints=joints, **options)

    def displacement(self, t, nv):
        """See :meth:`Reference.displacement`: the splines, refused or held outside the span."""
        owner, columns = type(self).__name__, self.q.shape[1]
        if nv != columns:
            raise InvalidInputError(f"{owner}: q has {columns} column(s), the model nv = {nv}")
        low, high = self.t[0], self.t[-1]
        inside = (t >= low - SPAN_TOLERANCE) & (t <= high + SPAN_TOLERANCE)
        if self.outside == "refuse" and not inside.all():
            k = int(np.argmax(~inside))
            how = ("run for a shorter duration (a run of duration D follows its reference "
                   "up to D - dt)" if t[k] > high else "a run starts at t = 0: subtract "
                   f"t_0 = {low:.9g} s from the recording's times")
            raise InvalidInputError(
                f"{owner}: t = {t[k]:.9g} s is outside the recorded span [{low:.9g}, "
                f"{high:.9g}] s: {how}, or hold its ends (outside='hold'; on the command line "
                f"--reference outside=hold)")
        return evaluate(self.curve, np.clip(t, low, high) if self.outside == "refuse" else t,
                        self.curve(high))

    def sample(self, model, t):
        """See :meth:`Reference.sample`; a model with other joints is refused first."""
        check_model(type(self).__name__, model, self.q.shape[1], self.joints)
        return super().sample(model, t)

    def residual(self) -> np.ndarray:
        """Per joint, the RMS of q_ref − q over the samples [rad] (<= ``noise``)."""
        fitted = self.curve(self.t)
        return np.sqrt(np.mean((fitted - self.q) ** 2, axis=0))


def read_columns(path, column: str = "q") -> tuple[np.ndarray, np.ndarray, list[str]]:
    """``t``, the ``<column>.<joint>`` block and its joint names, from a CSV table.

    Read row by row by :func:`~nftsmc_pin.csv_tables.read_csv_columns` (its rules), only
    those cells kept; a continuous joint's ``<joint>.0``, ``<joint>.1`` pair becomes its
    unwrapped angle.

    Raises:
        InvalidInputError: see :meth:`RecordedReference.from_csv`.
    """
    path = os.path.expanduser(path) if isinstance(path, str) else path
    prefix, joints = f"{column}.", []

    def pick(header: list[str]) -> list[int]:
        picks, named = _header(path, header, prefix)
        joints.extend(named)
        return picks

    _, values = read_csv_columns(path, WHAT, pick, RECORDING_FILE_LIMIT)
    return values[:, 0], _angles(values[:, 1:], joints), _names(joints)


def _header(path, header: list[str], prefix: str) -> tuple[list[int], list[str]]:
    """The indices of ``t`` and the ``prefix`` columns, and those columns' joint labels."""
    if "t" not in header:
        raise InvalidInputError(f"{WHAT} {path} has no 't' column (its first line names "
                                f"{header[:8]})")
    index = [i for i, name in enumerate(header) if name.startswith(prefix)]
    if not index:
        raise InvalidInputError(f"{WHAT} {path} has no '{prefix}<joint>' column "
                                f"(its columns: {header[:8]})")
    return [header.index("t"), *index], [header[i][len(prefix):] for i in index]


def _pairs(joints: list[str]) -> dict[int, int]:
    """Continuous joints: the column of each ``<j>.0`` (cos) and of its ``<j>.1`` (sin)."""
    return {i: joints.index(f"{name[:-2]}.1") for i, name in enumerate(joints)
            if name.endswith(".0") and f"{name[:-2]}.1" in joints}


def _names(joints: list[str]) -> list[str]:
    """The joint names: a continuous joint's pair is one joint, ``<j>``."""
    pairs = _pairs(joints)
    return [name[:-2] if i in pairs else name for i, name in enumerate(joints)
            if i not in pairs.values()]


def _angles(q: np.ndarray, joints: list[str]) -> np.ndarray:
    """The columns of :func:`_names`: a (cos θ, sin θ) pair becomes θ, unwrapped [rad]."""
    pairs = _pairs(joints)
    return np.stack([np.unwrap(np.arctan2(q[:, pairs[i]], q[:, i])) if i in pairs else q[:, i]
                     for i in range(len(joints)) if i not in pairs.values()], axis=1)


def recording_sha256(path) -> str | None:
    """SHA-256 (hex) of a recording's bytes, or None if it cannot be read (its run says why)."""
    return file_sha256(path, RECORDING_FILE_LIMIT, WHAT)


def _fit(t: np.ndarray, y: np.ndarray, sigma: float, who: str) -> list[np.ndarray]:
    """δ and its first five derivatives at each sample (right-sided): the spline of ``sigma``.

    Raises:
        InvalidInputError: ``sigma`` is at least the RMS residual of the least-squares
            line (λ → ∞), the most any smoothing departs from the samples (``who`` said).
    """
    if sigma == 0:
        from scipy.interpolate import BSpline, splrep  # about 1 s to import: when used

        spline = BSpline(*splrep(t, y, k=5, s=0))
        return [spline(t, d) for d in range(6)]
    from scipy.optimize import brentq

    target = sigma * np.sqrt(len(t))  # the residual's norm: RMS = sigma

    def excess(log_lam: float) -> float:
        return np.linalg.norm(y - _smooth(t, y, np.exp(log_lam))[0]) - target

    low, high = -60.0, 60.0  # λ from 1e-26 to 1e26: the interpolant to the straight line
    if excess(high) <= 0:
        line = (excess(high) + target) / np.sqrt(len(t))
        raise InvalidInputError(
            f"{who}: noise {sigma:.6g} rad is more than this recording allows: its RMS "
            f"about its best straight line is {line:.6g} rad, the most any smoothing departs "
            "from the samples; give a noise below that (in rad: is it in mrad or degrees?)")
    log_lam = brentq(excess, low, high, xtol=1e-6)
    g, gamma = _smooth(t, y, np.exp(log_lam))
    h = np.diff(t)
    rate = np.diff(g) / h - h * (2 * gamma[:-1] + gamma[1:]) / 6
    jerk = np.diff(gamma) / h
    zero = np.zeros_like(t)
    return [g, np.append(rate, 0.0), gamma, np.append(jerk, 0.0), zero, zero]


def _smooth(t: np.ndarray, y: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Reinsch's cubic smoothing spline: its values g and second derivatives γ at the samples.

    (R + λ QᵀQ) γ_inner = Qᵀ y, g = y − λ Q γ_inner, γ = 0 at both ends (Green and
    Silverman's notation: Q the (N, N−2) second-difference matrix, R the tridiagonal
    (N−2, N−2) one of the cubic's curvature); QᵀQ is pentadiagonal: one banded solve.
    """
    from scipy.linalg import solve_banded

    h = np.diff(t)
    inv = 1.0 / h
    q_lo, q_mid, q_hi = inv[:-1], -inv[:-1] - inv[1:], inv[1:]  # column j: rows j, j+1, j+2
    n = len(t) - 2
    bands = np.zeros((5, n))
    bands[2] = (h[:-1] + h[1:]) / 3 + lam * (q_lo**2 + q_mid**2 + q_hi**2)
    bands[1, 1:] = h[1:-1] / 6 + lam * (q_mid[:-1] * q_lo[1:] + q_hi[:-1] * q_mid[1:])
    bands[0, 2:] = lam * q_hi[:-2] * q_lo[2:]
    bands[3, :-1] = bands[1, 1:]
    bands[4, :-2] = bands[0, 2:]
    qty = q_lo * y[:-2] + q_mid * y[1:-1] + q_hi * y[2:]
    inner = solve_banded((2, 2), bands, qty)
    correction = np.zeros_like(y)  # Q γ_inner
    correction[:-2] += q_lo * inner
    correction[1:-1] += q_mid * inner
    correction[2:] += q_hi * inner
    return y - lam * correction, np.concatenate([[0.0], inner, [0.0]])
