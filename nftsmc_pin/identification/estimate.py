r"""From logs of a robot moving to its payload, its friction and its links' mass scale.

:func:`identify` fits, by weighted least squares on the joint-torque regressor
(:mod:`.regressor`, :mod:`.statistics`), the residual of the nominal model,

.. math::

    \tau - \tau_\text{nominal}(q, \dot q, \ddot q) =
        Y_F(q, \dot q, \ddot q)\, T \varphi + (s - 1)\, \tau_\text{nominal}
        + \operatorname{diag}(\dot q)\, b + \operatorname{diag}(\tanh(\dot q / v_s))\, F_c,

with τ the logged commanded torque [N m], q̇, q̈ from the filter (:mod:`.filters`),
φ the payload at the frame F (m [kg], m c [kg m] and, when the log excites it, the
rotational inertia about F's origin [kg m²]), s the links' mass scale, b [N m s/rad] and
F_c [N m] each joint's viscous and Coulomb friction (the library's friction law, with the
smoothing v_s). Without ``friction``, the URDF's joint dynamics are taken as known and
subtracted. Where the filter's window of joint j holds a velocity reversal
(|S(tanh(q̇_j / v_s))| < :data:`REVERSAL`), joint j's row is left out when friction is
fitted or known: there the filtered Coulomb term is least like what the plant applied
(the friction's stiff switching acts faster than the filter resolves).

**The payload's rotational inertia** is fitted when asked (``inertia=True``) or, by
default (``"auto"``), kept when the log tells it: the inertia about the payload's centre of
mass is a valid one (principal moments ≥ 0 satisfying the triangle inequality) and each
of its entries is known to better than its largest principal moment at the confidence.
When the fit knows it that well but it is a little past the physical set (a flat tool,
estimated past its limit: no second moment below −(z σ + :data:`NEAR_PHYSICAL` times its
largest principal moment)), the nearest physical inertia is held fixed instead; farther
from it (a model mismatch) or not known that well, the payload is a point mass at its
centre of mass, noted. The held inertia's own uncertainty is not in the covariance.
Either way m and h are then refitted with that inertia about the centre of mass
(m(|c|² I − c cᵀ) added about F's origin), three times, from the mass and centre of the
last.

**The filter's bias.** The filter rounds the motion off, and the regression is not linear
in q, q̇, q̈: a wider window is quieter but biased (the estimate moves with the window,
beyond its noise, on a log without noise). The fit is therefore made again with half the
window (on every other sample), or with twice it plus one when half would be under the
floor 2p + 3 (:func:`compared_window`), and the difference d of the two estimates is added
to the covariance (d dᵀ): each interval covers the filter's bias as estimated, not only
the noise. d is not a bias alone: the narrower fit sees about 2^2.5 times the
acceleration noise, so d dᵀ holds a random rank-one part too (it widens, never narrows).

**Physically consistent**: the mass reported is max(m̂, 0) (the interval as fitted); the
centre of mass c = h / m is reported only when the mass interval excludes zero.

**Refusals** (:class:`~nftsmc_pin.exceptions.IdentificationError`, naming the parameter):
a column the log leaves at zero or in the span of the others (variance inflation over
:data:`MAX_INFLATION`); a joint's friction when it barely moved (rms speed under
:data:`MIN_SPEED`); an interval wider than the parameter's scale (the payload's mass: the
robot's moving mass; a centre-of-mass coordinate: :data:`MAX_COM_WIDTH`; the mass scale:
±0.5). The message names the joints that barely moved. A friction estimate whose interval's
half-width exceeds :data:`LOOSE` (50 %) of the estimate is kept (its budget range holds the
interval) but noted: a friction near zero, or one the log hardly excites.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..checks import flag, positive_number
from ..exceptions import IdentificationError, InvalidInputError
from ..model.dynamics import JOINT_FRICTION_SMOOTHING, dof_names
from ..sim.result import Result
from .filters import POLYORDER, STILL_RANGE, Filtered, filtered, stretch_window
from .logs import Log, checked, from_result, read_log
from .regressor import (
    PARAMETER_NAMES,
    friction_columns,
    inertia_entries,
    inertia_matrix,
    link_parameters,
    payload_map,
    point_mass_inertia,
)
from .result import Identification
from .statistics import Fit, solve, z_score

#: A joint's row is left out where |S(tanh(v / v_s))| is below this: its window holds a
#: velocity reversal, where the filtered Coulomb term is least like the plant's.
REVERSAL = 0.99

#: A column whose variance inflation exceeds this is taken as in the span of the others.
MAX_INFLATION = 1e6

#: The rms speed [rad/s] under which a joint's friction is not identified.
MIN_SPEED = 0.02

#: How far past the physical set [share of the largest principal moment] a fitted payload
#: inertia may be and still be projected onto it (beyond: a point mass, noted).
NEAR_PHYSICAL = 0.1

#: A friction interval whose half-width exceeds this share of |θ̂| is noted as loose.
LOOSE = 0.5

#: The widest interval [m] of a payload's centre-of-mass coordinate that is reported.
MAX_COM_WIDTH = 1.0


_COORDINATE = ("x", "y", "z")


def as_logs(model: pin.Model, logs) -> list[Log]:
    """Each of ``logs`` (a :class:`Log`, a :class:`~nftsmc_pin.Result`, a file) as a Log."""
    if isinstance(logs, Log | Result | str | os.PathLike):
        logs = [logs]
    out = []
    for k, item in enumerate(logs):
        if isinstance(item, Log):
            out.append(checked(item, model))
        elif isinstance(item, Result):
            out.append(from_result(item, model, f"run {k}"))
        elif isinstance(item, str | os.PathLike):
            out.append(read_log(Path(item), model))
        else:
            raise InvalidInputError(f"identify: log {k} must be a Log, a Result or a file; got "
                                    f"{type(item).__name__}")
    if not out:
        raise InvalidInputError("identify: no log given")
    return out


def identify(model: pin.Model, logs, payload_frame: str | None = None, *,
             friction: bool = False, mass_scale: bool = False, inertia="auto",
             smoothing: float = JOINT_FRICTION_SMOOTHING, window: int | None = None,
             confidence: float = 0.99) -> Identification:
    """The payload at ``payload_frame``, and optionally friction and mass scale, from logs.

    Args:
        model: the robot's nominal model (the URDF, without the payload).
        logs: a log, run or file, or a list of them (:mod:`.logs`), all of this robot.
        payload_frame: the frame the payload is fixed to; None: no payload is fitted.
        friction: fit each joint's viscous b and Coulomb F_c (else the URDF's are used).
        mass_scale: fit one scale s of every link's mass and rotational inertia.
        inertia: fit the payload's rotational inertia: True, False, or "auto" (module text).
        smoothing: v_s of the friction law's tanh(v / v_s) [rad/s].
        window: the filter's length in samples (odd); None: chosen per log (:mod:`.filters`).
        confidence: the confidence of the refusal rules' intervals (0.5 to 0.9999).

    Returns:
        The :class:`~nftsmc_pin.identification.result.Identification`.

    Raises:
        InvalidInputError: a bad argument or log (named).
        IdentificationError: the logs cannot tell a parameter (named, with why).
    """
    smoothing = positive_number("identify", "smoothing", smoothing, "rad/s")
    flag("identify", "friction", friction)
    flag("identify", "mass_scale", mass_scale)
    if inertia not in (True, False, "auto"):
        raise InvalidInputError(f"identify: inertia must be True, False or 'auto'; got {inertia!r}")
    z = z_score(confidence)
    if payload_frame is None and not (friction or mass_scale):
        raise InvalidInputError("identify: nothing to identify: give a payload frame, friction "
                                "or mass_scale")
    logs = as_logs(model, logs)
    chosen = [stretch_window(log, window) for log in logs]
    samples = [filtered(part, w, smoothing) for w, parts, _ in chosen for part in parts]
    problem = _Problem(model, samples, payload_frame, friction, mass_scale, smoothing)
    problem.notes += [note for *_, notes in chosen for note in notes]
    fit, names, full = problem.fit(inertia, z)
    _bias(problem, fit, full, chosen, smoothing)
    _refuse(problem, fit, names, z)
    problem.notes += _loose_friction(fit, names, z)
    held = problem.about_com if problem.about_com.any() else None
    if full or held is not None:
        problem.notes.append("the payload's rotational inertia is carried by nominal_model, not "
                             "by a budget (an Uncertainty holds the payload's mass and centre "
                             "of mass only): design --budget designs for a point mass")
    return Identification.from_fit(model, fit, names, payload_frame, smoothing, full,
                                   [w for w, *_ in chosen], problem.notes,
                                   duration=sum(len(s.q) for s in samples),
                                   confidence=confidence, about_com=held)


def compared_window(window: int) -> int:
    """The window the fit is compared with: half of ``window``, or twice it at the floor."""
    half = (window // 2) | 1
    return half if half >= 2 * POLYORDER + 3 else 2 * window + 1


def _bias(problem: _Problem, fit: Fit, full: bool, chosen, smoothing: float) -> None:
    """Add d dᵀ to ``fit``'s covariance, d the change of the fit with the window (module text).

    The compared window is :func:`compared_window`'s, or, when that is wider than every
    stretch of a log allows, the widest window they allow (none if that is the window).
    """
    others = []
    for w, parts, _ in chosen:
        other, longest = compared_window(w), max(len(part.t) for part in parts)
        if other > w and 3 * other > longest:  # wider than the stretches: the widest they fit
            other = (longest // 3 - 1) | 1
        if other != w:
            others.append((other, parts))
    samples = [filtered(part, w, smoothing).every(2) for w, parts in others for part in parts
               if len(part.t) >= 3 * w]
    if not samples:
        problem.notes.append("the filter's bias is not estimated: no stretch of the logs is "
                             "three compared windows long")
        return
    other = _Problem(problem.model, samples, problem.frame, problem.friction,
                     problem.mass_scale, smoothing).refit(fit, full, problem.about_com)
    bias = other.theta - fit.theta  # the filter's bias, estimated, and some noise
    fit.covariance = fit.covariance + np.outer(bias, bias)


def _nominal_and_payload(model, data, states, joint: int) -> tuple[np.ndarray, np.ndarray]:
    """RNEA's τ (N, nv) and the ``joint`` body's regressor columns (N, nv, 10), from one Y.

    τ = Y θ + armature ⊙ a (Pinocchio's regressor leaves the armature out); one regressor
    call per sample serves both.
    """
    theta, armature = link_parameters(model), np.asarray(model.armature)
    body = slice(10 * (joint - 1), 10 * joint)
    nominal, columns = [], []
    for q, v, a in zip(*states, strict=True):
        full = pin.computeJointTorqueRegressor(model, data, q, v, a)
        nominal.append(full @ theta + armature * a)
        columns.append(full[:, body].copy())
    return np.array(nominal), np.array(columns)


class _Problem:
    """The stacked regression of all logs: y (n, nv) and its column blocks."""

    def __init__(self, model, samples: list[Filtered], frame, friction, mass_scale, smoothing):
        self.model, self.frame, self.notes = model, frame, []
        self.friction, self.mass_scale = friction, mass_scale
        self.joints = dof_names(model)
        self.segments = [len(s.q) for s in samples]
        self.lag = 2 * max(s.window for s in samples)  # the filtered noise lasts a window
        q, v, a, tau = (np.vstack([getattr(s, k) for s in samples]) for k in ("q", "v", "a", "tau"))
        signs = np.vstack([s.signs for s in samples])
        data = model.createData()
        if frame is None:
            nominal = np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(len(q))])
        else:  # the regressor gives RNEA too: Y θ + armature a, to rounding
            joint, transform = payload_map(model, frame)
            nominal, self.payload = _nominal_and_payload(model, data, (q, v, a), joint)
            self.payload = self.payload @ transform
        self.y = tau - nominal
        if not friction:
            self.y -= np.array(model.damping) * v + np.array(model.friction) * signs
        blocks, self.names = [], []
        if mass_scale:
            blocks.append(nominal[:, :, None])
            self.names.append("mass_scale")
        if friction:
            viscous, coulomb = friction_columns(v, signs)
            blocks += [viscous, coulomb]
            self.names += [f"viscous.{j}" for j in self.joints]
            self.names += [f"coulomb.{j}" for j in self.joints]
        self.others = (np.concatenate(blocks, axis=2) if blocks
                       else np.zeros((len(q), model.nv, 0)))
        if friction or np.any(model.friction):  # rows of a reversal left out (module text)
            keep = (np.abs(signs) >= REVERSAL).astype(float)
            self.y *= keep
            self.others *= keep[:, :, None]
            if frame is not None:
                self.payload *= keep[:, :, None]
        self.speed = np.sqrt(np.mean(v**2, axis=0))
        self.span = q.max(axis=0) - q.min(axis=0)

    def fit(self, inertia, z: float) -> tuple[Fit, list[str], bool]:
        """The fit, its parameter names, and whether the payload's inertia is in it.

        Sets :attr:`about_com`: the rotational inertia about the centre of mass held fixed
        in a fit of m and h (zero: a point mass; the projection of a fitted one).
        """
        self.about_com = np.zeros((3, 3))
        if self.frame is None:
            return solve(self.others, self.y, self.lag, self.segments), self.names, False
        if inertia is not False:
            names = [f"payload.{n}" for n in PARAMETER_NAMES] + self.names
            fit = solve(np.concatenate([self.payload, self.others], axis=2), self.y, self.lag,
                        self.segments)
            state, why, projected = _inertia_told(fit, z)
            if state == "told":
                return fit, names, True
            if state == "projected":
                self.about_com = projected
                self.notes.append(f"{why}: its nearest physical inertia is held fixed")
            elif inertia is True:
                raise IdentificationError(f"identify: the payload's rotational inertia is not "
                                          f"identifiable from this log ({why}){self.hint()}")
            else:
                self.notes.append(f"the payload's rotational inertia is not identifiable from "
                                  f"this log ({why}): the payload is taken as a point mass")
        return self._point_mass(), [f"payload.{n}" for n in PARAMETER_NAMES[:4]] + self.names, \
            False

    def _rotational(self, theta: np.ndarray, about_com: np.ndarray) -> np.ndarray:
        """The six entries about F's origin of ``about_com`` at the centre of mass h / m."""
        m, h = theta[0], theta[1:4]
        if m <= 1e-9:
            return np.zeros(6)
        return inertia_entries(about_com + point_mass_inertia(m, h / m))

    def refit(self, fit: Fit, full: bool, about_com: np.ndarray) -> Fit:
        """``fit``'s model on these samples, with its weights (and its fixed inertia)."""
        if self.frame is None:
            return solve(self.others, self.y, self.lag, self.segments, fit.weights)
        if full:
            return solve(np.concatenate([self.payload, self.others], axis=2), self.y, self.lag,
                         self.segments, fit.weights)
        columns = np.concatenate([self.payload[:, :, :4], self.others], axis=2)
        target = self.y - self.payload[:, :, 4:] @ self._rotational(fit.theta, about_com)
        return solve(columns, target, self.lag, self.segments, fit.weights)

    def _point_mass(self) -> Fit:
        """The fit of m, h (and the rest) with :attr:`about_com` at the last centre of mass."""
        columns = np.concatenate([self.payload[:, :, :4], self.others], axis=2)
        fit = solve(columns, self.y, self.lag, self.segments)
        for _ in range(3):  # the weights kept: only the fixed inertia's place moves
            target = self.y - self.payload[:, :, 4:] @ self._rotational(fit.theta,
                                                                       self.about_com)
            fit = solve(columns, target, self.lag, self.segments, fit.weights)
        return fit

    def still(self) -> list[str]:
        """The joints that barely moved, each with its range."""
        return [f"{j} barely moved ({self.span[i]:.3g} rad)"
                for i, j in enumerate(self.joints) if self.span[i] < STILL_RANGE]

    def hint(self) -> str:
        still = self.still()
        if len(still) == len(self.joints):
            return (f"; the robot barely moved (every joint within {self.span.max():.3g} rad): "
                    "record it along an excitation (ExcitationReference)")
        return f"; {', '.join(still)}" if still else ""


def _inertia_told(fit: Fit, z: float) -> tuple[str, str, np.ndarray | None]:
    """("told" | "projected" | "none", why not, the projected inertia) of the 10-parameter fit.

    Told: a physical inertia about the centre of mass, each entry known to better than its
    largest principal moment. Projected: known that well and near a physical one; the
    nearest physical one clips the second moments σ_i = (λ_j + λ_k − λ_i) / 2 of its
    principal moments λ at zero (a body's are >= 0: the moments >= 0 and the triangle
    inequality). Near: no σ_i below −(z σ_max + :data:`NEAR_PHYSICAL` max|λ|), σ_max the
    largest standard error of the six entries; farther is a model mismatch, not a tool a
    little past its limit, and the payload is taken as a point mass (none).
    """
    m, h = fit.theta[0], fit.theta[1:4]
    if m <= z * fit.std[0]:
        return "none", "its mass is not distinguishable from zero", None
    about_com = inertia_matrix(fit.theta[4:10]) - point_mass_inertia(m, h / m)
    moments, axes = np.linalg.eigh(about_com)
    if (z * fit.std[4:10]).max() > np.abs(moments).max():
        return "none", "its entries are not known better than its largest principal moment", None
    raw = 0.5 * moments.sum() - moments
    second = np.maximum(raw, 0.0)
    if np.allclose(second, raw, rtol=0.0, atol=1e-15):
        return "told", "", None
    listed = ", ".join(f"{x:.3g}" for x in moments)
    if -raw.min() > z * fit.std[4:10].max() + NEAR_PHYSICAL * np.abs(moments).max():
        return "none", (f"the fitted rotational inertia (principal moments {listed} kg m^2) is "
                        f"far from a physical one (a second moment of {raw.min():.3g} kg m^2, "
                        "beyond its interval): the log or the model does not fit a rigid "
                        "tool"), None
    physical = second.sum() - second  # λ_i = Σσ − σ_i
    return ("projected", f"the fitted rotational inertia (principal moments {listed} kg m^2) "
            "is not a physical one", axes @ np.diag(physical) @ axes.T)


def _loose_friction(fit: Fit, names: list[str], z: float) -> list[str]:
    """A note per friction kind whose intervals' half-widths exceed :data:`LOOSE` of |θ̂|."""
    notes = []
    for kind in ("viscous", "coulomb"):
        loose = [(name.partition(".")[2], z * fit.std[k], fit.theta[k])
                 for k, name in enumerate(names) if name.startswith(f"{kind}.")
                 and z * fit.std[k] > LOOSE * abs(fit.theta[k])]
        if loose:
            notes.append(f"the {kind} friction is known only loosely at " + ", ".join(
                f"{j} (±{w:.3g} about {v:.3g})" for j, w, v in loose)
                + f": a half-width over {100 * LOOSE:g} % of the estimate; the budget carries "
                "the interval, but the estimate itself is not a measurement")
    return notes


def _refuse(problem: _Problem, fit: Fit, names: list[str], z: float) -> None:
    """Raise :class:`IdentificationError` for the first parameter the logs cannot tell."""
    order = sorted(range(len(names)), key=lambda k: fit.column_norm[k] > 1e-10 * max(
        float(fit.column_norm.max()), 1e-300))  # the columns left at zero first
    for k in order:
        told = _told(problem, fit, names, k, z)
        if told is not None:
            raise IdentificationError(f"identify: {_label(names[k])} is not identifiable from this "
                                      f"log ({told}){problem.hint()}")


def _told(problem: _Problem, fit: Fit, names: list[str], k: int, z: float) -> str | None:
    """Why parameter k cannot be told, or None."""
    name = names[k]
    if fit.column_norm[k] <= 1e-10 * fit.column_norm.max():
        return "the log leaves its regressor column at zero"
    if not fit.inflation[k] < MAX_INFLATION:
        return f"its regressor column is in the span of the others: variance inflation " \
               f"{fit.inflation[k]:.3g}"
    width = z * fit.std[k]
    if name.startswith(("viscous.", "coulomb.")):
        joint = problem.joints.index(name.partition(".")[2])
        if problem.speed[joint] < MIN_SPEED:
            return f"{name.partition('.')[2]} barely moved: rms speed " \
                   f"{problem.speed[joint]:.3g} rad/s"
    if name == "payload.m":
        moving = sum(problem.model.inertias[j].mass for j in range(1, problem.model.njoints))
        if width > moving:
            return f"its interval ±{width:.3g} kg is wider than the robot's moving mass " \
                   f"{moving:.3g} kg"
    if name.startswith("payload.mc_"):
        return _com_told(fit, names, k, z)
    if name == "mass_scale" and width > 0.5:
        return f"its interval ±{width:.3g} is wider than 0.5"
    return None


def _com_told(fit: Fit, names: list[str], k: int, z: float) -> str | None:
    """Why the centre-of-mass coordinate of column k cannot be told (mass distinct from 0)."""
    m, sm = fit.theta[0], fit.std[0]
    if m <= z * sm:
        return None  # no payload to locate: reported as such, not refused
    h = fit.theta[k]
    gradient = np.zeros(len(names))
    gradient[0], gradient[k] = -h / m**2, 1.0 / m
    width = z * math.sqrt(max(gradient @ fit.covariance @ gradient, 0.0))
    if width > MAX_COM_WIDTH:
        return f"its interval ±{width:.3g} m is wider than {MAX_COM_WIDTH:g} m"
    return None


def _label(name: str) -> str:
    """The words of a parameter's name: 'payload.mc_x' -> "the payload's x-offset"."""
    kind, _, rest = name.partition(".")
    if kind == "payload":
        if rest == "m":
            return "the payload's mass"
        if rest.startswith("mc_"):
            return f"the payload's {rest[-1]}-offset"
        return f"the payload's inertia entry {rest}"
    if kind in ("viscous", "coulomb"):
        return f"the {kind} friction of {rest}"
    return "the links' mass scale"
