r"""Reference trajectories: q_ref(t), v_ref(t), a_ref(t) with analytic derivatives.

A reference describes a displacement δ(t) in the tangent space (size nv) around a base
configuration (by default the model's neutral one), q_ref = base ⊕ δ =
``pin.integrate(model, base, δ)``. For revolute, prismatic and continuous joints (the
groups Rⁿ and SO(2), which commute) v_ref = δ̇ and a_ref = δ̈ exactly. On vector-space
models whose neutral configuration is zero, q_ref = δ: the paper's eq. 25 is written so.

Each reference evaluates a whole time grid in one vectorised call (:meth:`sample`), so a
simulation pays nothing per step for it. :func:`default_reference` is a sinusoid fitted
inside each joint's range (the URDF's position and velocity limits): the command line's
default, and a reference any example or design can start from.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..checks import as_vector, per_joint, positive_number, real_number, real_option
from ..exceptions import InvalidInputError, ReferenceWarning
from ..model.cache import Memo, model_digest
from ..model.configuration import unit_configuration
from ..model.dynamics import dof_names
from .limits import limited_range, limited_speed

#: The share of each joint's effort limit the default reference's own torque may take (the
#: rest is the feedback's, e.g. to remove the initial error); over it the centres move.
EFFORT_SHARE = 0.5
#: Instants of the reference sampled for its load, centres tried per joint, and the
#: amplitude's steps (times EFFORT_SHRINK each, then 0).
EFFORT_SAMPLES, EFFORT_CENTRES, EFFORT_STEPS, EFFORT_SHRINK = 64, 9, 20, 0.8
#: The effort fits found, by model content and reference (a search takes up to a second).
_FITS = Memo(8)


@dataclass
class Reference:
    """Base class: subclasses implement :meth:`displacement`.

    Attributes:
        base: the configuration the displacement is applied to (size nq), or None for
            the model's neutral configuration.
    """

    def displacement(self, t: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """δ(t), δ̇(t), δ̈(t), each of shape (len(t), nv)."""
        raise NotImplementedError

    def sample(self, model: pin.Model, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_ref (len(t), nq), v_ref and a_ref (len(t), nv) on the time grid ``t`` [s].

        Raises:
            InvalidInputError: ``t`` is not finite real numbers; ``base`` has another size
                or (continuous joints) a (cos, sin) pair that is not a unit vector.
        """
        if not isinstance(model, pin.Model):
            raise InvalidInputError(f"{type(self).__name__}: model must be a pinocchio.Model; "
                                    f"got {type(model).__name__}")
        owner = type(self).__name__
        t = np.atleast_1d(real_option(owner, "t", t))
        with np.errstate(over="ignore", invalid="ignore"):
            delta, rate, accel = self.displacement(t, model.nv)
        for name, values in (("its displacement", delta), ("v_ref", rate), ("a_ref", accel)):
            finite = np.isfinite(values)
            if not finite.all():
                k, i = np.argwhere(~finite)[0]
                raise InvalidInputError(
                    f"{owner}: {name} is not finite at t = {t[k]:g} s, joint {int(i)} "
                    f"({values[k, i]}): its parameters overflow float64 ({self!r})")
        base = getattr(self, "base", None)
        if base is None and model.nq == model.nv and not pin.neutral(model).any():
            return delta, rate, accel
        q0 = pin.neutral(model) if base is None else unit_configuration(
            model, type(self).__name__, "base", as_vector("base", base, model.nq))
        q_ref = np.array([pin.integrate(model, q0, d) for d in delta])
        return q_ref, rate, accel

    def at(self, model: pin.Model, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_ref, v_ref, a_ref at one instant ``t`` [s] (vectors)."""
        q_ref, v_ref, a_ref = self.sample(model, [t])
        return q_ref[0], v_ref[0], a_ref[0]


def _per_joint(name: str, value, nv: int) -> np.ndarray:
    return per_joint("reference", name, value, nv)


def _check_options(owner: str, reference, names) -> None:
    """Each named field: a finite real number or a vector of them; ``base`` None or reals."""
    for name in names:
        real_option(owner, name, getattr(reference, name))
    if reference.base is not None:
        real_option(owner, "base", reference.base)


def _time(owner: str, name: str, value, positive: bool = False) -> float:
    number = real_number(owner, name, value, f"{name} > 0" if positive else "finite", "s")
    if not math.isfinite(number) or (positive and not number > 1e-150):  # 1/T² finite
        floor = " and >= 1e-150, so that 1/duration^2 is finite" if positive else ""
        raise InvalidInputError(f"{owner}: {name} must be {'> 0' if positive else 'finite'} "
                                f"[s]{floor}; got {value!r}")
    return number


@dataclass
class SinusoidReference(Reference):
    """δ_i(t) = offset_i + amplitude_i sin(2π frequency_i t + phase_i), per joint.

    Units: offset and amplitude [rad] or [m], frequency [Hz], phase [rad].
    """

    offset: object = 0.0
    amplitude: object = 0.0
    frequency: object = 0.0
    phase: object = 0.0
    base: object = None

    def __post_init__(self):
        _check_options("SinusoidReference", self, ("offset", "amplitude", "frequency", "phase"))

    def displacement(self, t, nv):
        """See :meth:`Reference.displacement`."""
        offset = _per_joint("offset", self.offset, nv)
        amplitude = _per_joint("amplitude", self.amplitude, nv)
        omega = 2 * math.pi * _per_joint("frequency", self.frequency, nv)
        angle = np.outer(t, omega) + _per_joint("phase", self.phase, nv)
        sine, cosine = np.sin(angle), np.cos(angle)
        return offset + amplitude * sine, amplitude * omega * cosine, -amplitude * omega**2 * sine


@dataclass
class QuinticReference(Reference):
    """A smooth point-to-point move: zero velocity and acceleration at both ends.

    δ(t) = start + (goal − start) p(τ), τ = clip((t − t_start) / duration, 0, 1),
    p(τ) = 10τ³ − 15τ⁴ + 6τ⁵. Units: start, goal [rad] or [m]; t_start, duration [s].
    """

    start: object = 0.0
    goal: object = 0.0
    duration: float = 1.0
    t_start: float = 0.0
    base: object = None

    def __post_init__(self):
        _check_options("QuinticReference", self, ("start", "goal"))
        _time("QuinticReference", "duration", self.duration, positive=True)
        _time("QuinticReference", "t_start", self.t_start)

    def displacement(self, t, nv):
        """See :meth:`Reference.displacement`."""
        duration = _time("QuinticReference", "duration", self.duration, positive=True)
        t_start = _time("QuinticReference", "t_start", self.t_start)
        start, goal = _per_joint("start", self.start, nv), _per_joint("goal", self.goal, nv)
        p, dp, ddp = smoothstep(t, t_start, duration)
        span = goal - start
        return start + span * p, span * dp, span * ddp


def smoothstep(t, t_start: float, duration: float):
    """The quintic step p(τ) = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − t_start)/duration clipped to [0, 1].

    Returns p, dp/dt [1/s] and d²p/dt² [1/s²], each (n, 1): from 0 to 1 at rest at both
    ends (τ clipped: the derivatives vanish outside, as their factors τ and 1 − τ do).
    """
    tau = np.clip((np.asarray(t, dtype=float) - t_start) / duration, 0.0, 1.0)[:, None]
    return (tau**3 * (10 - 15 * tau + 6 * tau**2), 30 * tau**2 * (1 - tau) ** 2 / duration,
            60 * tau * (1 - tau) * (1 - 2 * tau) / duration**2)


def default_reference(model: pin.Model, amplitude=0.3, frequency=0.2, *, phase=0.0,
                      initial_error=0.1, margin: float = 0.05, lower=None,
                      upper=None, effort_share=EFFORT_SHARE) -> SinusoidReference:
    r"""A sinusoid inside each joint's range: the default reference of ``nftsmc-pin simulate``.

    q_ref,i(t) = c_i + a_i sin(2π f t + φ_i), with per joint, for a range [lo, hi] (the
    URDF's position limits, or ``lower``/``upper``) of width w = hi − lo, a margin
    m = ``margin`` w at each end and e_i = \|initial_error_i\|:

    * centre c_i: the neutral configuration q_n,i when the band q_n,i ± (a + e_i) lies in
      [lo + m, hi − m] (then the run is the one about q = 0 it always was), else the
      middle (lo + hi) / 2;
    * amplitude a_i = min(a, r_i − e_i, (1 − margin) v_max,i / (2π f)), r_i the room
      min(c_i − lo, hi − c_i) − m and v_max,i the velocity limit, and at least 0: the
      band q_ref(t) ± e_i, hence q0 = q_ref(0) + initial_error, stays inside the range
      for any phase, and \|v_ref\| <= a_i 2π f under the velocity limit.

    **Effort.** When the reference's own torque takes more than ``effort_share`` of an
    effort limit (load_i = max_t \|τ_ff,i\| / τ_max,i > share, τ_ff the inverse dynamics
    along it with the URDF's damping and Coulomb friction, :func:`reference_load`), the
    centres move: in greedy rounds (at most nv), of EFFORT_CENTRES centres per joint, evenly
    where its band c ± (a_i + e_i) still fits [lo + m, hi − m], the one move that lowers
    Σ_i max(0, load_i − share) most is taken (over the joints a centre can help: not those
    whose damping and friction b_i a_i 2π f + f_c,i alone take more than the share); then the
    amplitude of every joint still over the share shrinks (times EFFORT_SHRINK per step, 0
    after EFFORT_STEPS), but a joint over it even at rest keeps its amplitude (then no
    reference fits the limits). A :class:`~nftsmc_pin.exceptions.ReferenceWarning` says what
    moved, in one line. A reference within the share is the one above, bit for bit.

    A joint without position limits (continuous, infinite, lower = upper, see
    :func:`~nftsmc_pin.sim.limits.limited_range`) keeps c = q_n and a (velocity limit
    still applied). A range narrower than 2 (e_i + m) gives a_i = 0 and leaves q0 outside
    it: the run core then refuses q0, naming the joint (use a smaller initial error).

    Args:
        model: the robot (its limits and neutral configuration).
        amplitude: a [rad] or [m], scalar or per dof (reduced where the range is narrow).
        frequency: f [Hz], scalar or per dof.
        phase: φ [rad], scalar or per dof.
        initial_error: the offset of q0 from q_ref(0) the run will use [rad] (scalar or
            per dof): the room kept for it.
        margin: the fraction of each range kept free at each end (0 <= margin < 0.5).
        lower: the lower end of another box to stay inside (per dof, e.g. a robust
            design's region); None: the URDF's lower limits.
        upper: its upper end; None: the URDF's upper limits.
        effort_share: the share of each effort limit the reference's own torque may take
            (default EFFORT_SHARE = 0.5, the rest left to the feedback); None: no effort rule.

    Returns:
        A :class:`SinusoidReference` about the neutral configuration (``offset`` c − q_n,
        per-joint ``amplitude``).
    """
    nv = model.nv
    owner = "default_reference"
    a, f = per_joint(owner, "amplitude", amplitude, nv), per_joint(owner, "frequency",
                                                                     frequency, nv)
    error = np.abs(per_joint(owner, "initial_error", initial_error, nv))
    margin = real_number(owner, "margin", margin, "0 <= margin < 0.5", "")
    if not 0 <= margin < 0.5:
        raise InvalidInputError(f"{owner}: margin must be >= 0 and < 0.5 (a fraction of each "
                                f"range); got {margin!r}")
    share = (None if effort_share is None
             else positive_number(owner, "effort_share", effort_share))
    neutral = pin.neutral(model)
    low, high = _box(model, lower, upper)
    offset, amp, sign = np.zeros(nv), np.abs(a), np.where(a < 0, -1.0, 1.0)
    omega = 2 * math.pi * np.abs(f)
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        if joint.nv != 1:
            continue
        i = joint.idx_v
        speed = float(model.velocityLimit[i])
        if limited_speed(speed) and omega[i] > 0:
            amp[i] = min(amp[i], (1 - margin) * speed / omega[i])
        if joint.nq != 1 or not limited_range(low[i], high[i]):
            continue
        q_n, m = neutral[joint.idx_q], margin * (high[i] - low[i])
        room = min(q_n - low[i], high[i] - q_n) - m
        centre = q_n if room >= amp[i] + error[i] else 0.5 * (low[i] + high[i])
        room = min(centre - low[i], high[i] - centre) - m
        offset[i], amp[i] = centre - q_n, max(0.0, min(amp[i], room - error[i]))
    reference = SinusoidReference(offset=offset, amplitude=sign * amp, frequency=frequency,
                                  phase=phase)
    if share is None:
        return reference
    q_n = _neutral_per_dof(model, neutral, low, high)
    room = margin * (high - low) + error + amp  # the band's half-width and margin, per dof
    return _held_by_effort(model, reference, share, (low + room - q_n, high - room - q_n),
                           lambda off, am: SinusoidReference(offset=off, amplitude=sign * am,
                                                             frequency=frequency, phase=phase))


def reference_load(model: pin.Model, reference: Reference,
                   samples: int = EFFORT_SAMPLES) -> np.ndarray:
    r"""Per dof: the share of its effort limit the reference's own torque takes.

    load_i = max_k \|τ_ff,i(t_k)\| / τ_max,i, with the feed-forward torque of the reference
    τ_ff = RNEA(q_ref, v_ref, a_ref) + b v_ref + f_c sign(v_ref) [N m or N] (the URDF's
    damping b and Coulomb friction f_c, which the simulated plant applies), sampled at
    ``samples`` instants over one period of its slowest joint (1 s without a frequency).
    Joints without an effort limit (0 or not finite) get 0.
    """
    frequency = np.abs(np.broadcast_to(getattr(reference, "frequency", 0.0), (model.nv,)))
    period = 1.0 / frequency[frequency > 0].min() if np.any(frequency > 0) else 1.0
    q, v, a = reference.sample(model, np.arange(samples) * (period / samples))
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[k], v[k], a[k]) for k in range(samples)])
    tau += np.asarray(model.damping) * v + np.asarray(model.friction) * np.sign(v)
    effort = np.asarray(model.effortLimit, dtype=float)
    limited = np.isfinite(effort) & (effort > 0)
    return np.where(limited, np.abs(tau).max(axis=0) / np.where(limited, effort, 1.0), 0.0)


def _held_by_effort(model, reference, share, bounds, build):
    """``reference`` if its load is within ``share``, else one moved for effort.

    Centres moved, then amplitudes shrunk (:func:`_fit_effort`), said in one
    :class:`ReferenceWarning` (see :func:`default_reference`). The search is remembered per
    model content and reference (:data:`_FITS`).
    """
    load = reference_load(model, reference)
    if load.max() <= share:
        return reference
    offset0 = np.broadcast_to(reference.offset, (model.nv,)).astype(float)
    amp0 = np.abs(np.broadcast_to(reference.amplitude, (model.nv,))).astype(float)
    parts = (offset0, amp0, reference.frequency, reference.phase, share, *bounds)
    key = (model_digest(model), *(np.asarray(p, dtype=float).tobytes() for p in parts))
    offset, amp, best = _FITS.get(key, lambda: _fit_effort(model, reference, share, bounds,
                                                           build, load))
    warnings.warn(_moved_for_effort(model, load, best, share, (offset0, offset), (amp0, amp)),
                  ReferenceWarning, stacklevel=3)
    return build(offset.copy(), amp.copy())


def _fit_effort(model, reference, share, bounds, build, load):
    """Offsets, amplitudes and their load, fitted to ``share``.

    The centres searched, then the amplitudes of the joints still over ``share`` shrunk
    (EFFORT_SHRINK per step, 0 after EFFORT_STEPS); a joint over it even at rest keeps its
    amplitude (the limits cannot hold it; the warning says so).
    """
    offset0 = np.broadcast_to(reference.offset, (model.nv,)).astype(float)
    amp = np.abs(np.broadcast_to(reference.amplitude, (model.nv,))).astype(float)
    counted = _friction_floor(model, reference, amp) <= share  # the joints a centre can help
    offset, best = _search_centres(model, build, offset0, amp, bounds, load,
                                   lambda found: _excess(found[counted], share))
    full = amp.copy()
    for step in range(EFFORT_STEPS + 1):
        over = best > share
        if not over.any():
            break
        amp[over] = 0.0 if step == EFFORT_STEPS else EFFORT_SHRINK * amp[over]
        best = reference_load(model, build(offset, amp))
    if np.any(best > share):  # shrunk to rest and still over: the shrinking did not help
        amp = np.where(best > share, full, amp)
        best = reference_load(model, build(offset, amp))
    return offset, amp, best


def _search_centres(model, build, offset, amp, bounds, load, excess):
    """Offsets and their load, with centres moved in greedy rounds.

    Of every dof's EFFORT_CENTRES centres (evenly where its band fits its range), the one
    move that lowers ``excess`` most, until none lowers it (at most nv moves); ties go to
    the earlier dof and the nearer centre.
    """
    best, found = load, excess(load)
    for _ in range(model.nv):
        if found <= 0:
            break
        chosen = None
        for i in np.flatnonzero(bounds[0] <= bounds[1]):
            for centre in sorted(np.linspace(bounds[0][i], bounds[1][i], EFFORT_CENTRES),
                                 key=lambda c, i=i: abs(c - offset[i])):
                trial = offset.copy()
                trial[i] = centre
                trial_load = reference_load(model, build(trial, amp))
                if excess(trial_load) < found - 1e-9:
                    chosen, best, found = trial, trial_load, excess(trial_load)
        if chosen is None:
            break
        offset = chosen
    return offset, best


def _friction_floor(model, reference, amp) -> np.ndarray:
    """Per dof: (b a 2π f + f_c) / τ_max, what damping and friction take of its limit.

    A moving joint's share whatever its centre; 0 for a joint at rest or without a limit.
    """
    omega = 2 * math.pi * np.abs(np.broadcast_to(reference.frequency, (model.nv,)))
    effort = np.asarray(model.effortLimit, dtype=float)
    limited = np.isfinite(effort) & (effort > 0) & (amp * omega > 0)
    floor = np.asarray(model.damping) * amp * omega + np.asarray(model.friction)
    return np.where(limited, floor / np.where(limited, effort, 1.0), 0.0)


def _excess(load: np.ndarray, share: float) -> float:
    """Σ_i max(0, load_i − share): what the centres' search lowers."""
    return float(np.maximum(load - share, 0.0).sum())


def _moved_for_effort(model, load, best, share, offsets, amplitudes) -> str:
    """One line: which joints' centre and amplitude moved, and the loads before and after."""
    names = dof_names(model)
    worst, after = int(np.argmax(load)), int(np.argmax(best))
    moves = [f"centre of '{names[i]}' {offsets[0][i]:.3g} -> {offsets[1][i]:.3g}"
             for i in np.flatnonzero(offsets[0] != offsets[1])]
    moves += [f"amplitude of '{names[i]}' {amplitudes[0][i]:.3g} -> {amplitudes[1][i]:.3g}"
              for i in np.flatnonzero(amplitudes[0] != amplitudes[1])]
    held = ("" if best.max() <= share else
            f"; the effort limits cannot hold it under {share:g} of them")
    return (f"default_reference: moved for effort: its own torque (inverse dynamics, damping "
            f"and friction) took {load[worst]:.3g} of the effort limit of '{names[worst]}' "
            f"(more than {share:g}): {', '.join(moves) or 'nothing moved'} "
            f"(offsets from the neutral configuration, rad or m); now at most "
            f"{best[after]:.3g} of a limit ('{names[after]}'){held}")


def _neutral_per_dof(model: pin.Model, neutral: np.ndarray, low: np.ndarray,
                     high: np.ndarray) -> np.ndarray:
    """Per dof: the neutral position of a one-dof joint with a range to stay in, else NaN.

    NaN marks the dofs whose centre the effort search leaves where it is: a joint of several
    coordinates, or one without a position range (continuous, infinite or beyond 1e10,
    lower >= upper: :func:`~nftsmc_pin.sim.limits.limited_range`), which keeps c = q_n.
    """
    values = np.full(model.nv, np.nan)
    for joint in model.joints[1:]:
        i = joint.idx_v
        if joint.nq == joint.nv == 1 and limited_range(low[i], high[i]):
            values[i] = neutral[joint.idx_q]
    return values


def _box(model: pin.Model, lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """Per dof: the position range to stay inside (URDF limits unless given), NaN if none."""
    low, high = np.full(model.nv, np.nan), np.full(model.nv, np.nan)
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        if joint.nq == joint.nv == 1:
            low[joint.idx_v] = model.lowerPositionLimit[joint.idx_q]
            high[joint.idx_v] = model.upperPositionLimit[joint.idx_q]
    if lower is not None:
        low = per_joint("default_reference", "lower", lower, model.nv)
    if upper is not None:
        high = per_joint("default_reference", "upper", upper, model.nv)
    return low, high
