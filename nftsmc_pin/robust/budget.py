r"""The uncertainty budget a robust design is made for, and the plants inside it.

A budget says how far the robot may be from the controller's nominal model and what acts
on it that the controller does not know:

* a link-mass scale range, for all moving bodies together or one range per body
  (masses and rotational inertias scaled alike, centres of mass fixed:
  :func:`nftsmc_pin.model.perturb.scale_inertias`);
* a payload mass range [kg] at a frame (:func:`nftsmc_pin.model.perturb.add_payload`);
* viscous [N m s/rad] and Coulomb [N m] friction ranges, per joint or for all;
* a bound on the external torque per joint [N m], :math:`|\tau_{ext,i}| \le d_i`;
* optionally measurement noise (simulated by ``verify``, *not* covered by the bound);

plus the operating region the guarantee is stated for: the joint-position box (default:
the URDF limits) and the initial tracking error (:math:`|e_i(0)| \le e_{0,i}`,
:math:`|\dot e_i(0)| \le \dot e_{0,i}`), from which the design derives the speed region.

Every physical parameter enters M(q) and n(q, v) linearly, so the budget's extreme
plants are the vertices of its parameter box (:meth:`Uncertainty.vertices`); the bound is
also evaluated on plants drawn inside the box (:meth:`Uncertainty.sample_plants`),
because M⁻¹ makes Δu a rational, not a linear, function of the parameters.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..checks import _got, _short, jsonable, real_array
from ..exceptions import BudgetError
from ..model.perturb import add_payload, scale_inertias
from ..sim.limits import limited_range

#: More vertices than this are sampled instead of enumerated (2^k grows fast).
MAX_VERTICES = 256


def _urdf_box(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Uncertainty.q_box` of the URDF's ranges, per dof (read per joint: nq != nv)."""
    lo, hi = np.full(model.nv, -np.pi), np.full(model.nv, np.pi)
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        v = slice(joint.idx_v, joint.idx_v + joint.nv)
        if joint.nq != joint.nv:  # a continuous joint (the design refuses other kinds)
            lo[v], hi[v] = -np.inf, np.inf
            continue
        for k in range(joint.nv):
            low, high = float(lower[joint.idx_q + k]), float(upper[joint.idx_q + k])
            if limited_range(low, high):
                lo[joint.idx_v + k], hi[joint.idx_v + k] = low, high
    return lo, hi


def _range(name: str, value, *, low: float | None = None, strict: bool = False) -> tuple:
    """(lo, hi) floats from a number or a pair; lo <= hi, lo >= ``low`` (> if ``strict``)."""
    array = real_array(value)  # None for a bool, text, or an integer beyond a double's range
    if array is None:
        raise BudgetError(f"Uncertainty: {name} must be a number or a (low, high) pair; "
                          f"got {_got(value)}")
    if array.ndim == 0:
        array = np.array([array, array])
    if array.shape != (2,):
        raise BudgetError(f"Uncertainty: {name} must be a number or a (low, high) pair; "
                          f"got {value!r}")
    lo, hi = float(array[0]), float(array[1])
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise BudgetError(f"Uncertainty: {name} must be finite; got ({lo}, {hi})")
    if lo > hi:
        raise BudgetError(f"Uncertainty: {name} is an inverted range: low {lo:g} > high {hi:g}")
    if low is not None and (lo <= low if strict else lo < low):
        relation = ">" if strict else ">="
        raise BudgetError(f"Uncertainty: {name} must be {relation} {low:g}; got low = {lo:g}")
    return lo, hi


def _ranges(name: str, value, *, low: float | None = None, strict: bool = False):
    """One (lo, hi) pair, or a list of pairs (one per joint or body)."""
    array = np.asarray(value, dtype=object)
    if array.ndim == 2:
        return [_range(f"{name}[{i}]", pair, low=low, strict=strict)
                for i, pair in enumerate(value)]
    return _range(name, value, low=low, strict=strict)


def _widest(mass_scale) -> float:
    """The largest |s − 1| of a mass-scale range or list of ranges."""
    pairs = mass_scale if isinstance(mass_scale, list) else [mass_scale]
    return max(abs(x - 1.0) for pair in pairs for x in pair)


def _nonneg(name: str, value):
    array = real_array(value)
    if array is None:
        raise BudgetError(f"Uncertainty: {name} must be a number >= 0 or one per joint; "
                          f"got {_got(value)}")
    if array.ndim > 1 or not np.isfinite(array).all() or (array < 0).any():
        raise BudgetError(f"Uncertainty: {name} must be finite and >= 0 (a number or one per "
                          f"joint); got {value!r}")
    return array


@dataclass
class Uncertainty:
    """An uncertainty budget and the operating region of a robust design.

    Attributes:
        mass_scale: (low, high) factor on every moving body's mass and inertia, or a list of
            one (low, high) per body (``model.njoints - 1`` of them) [-], low > 0.
        payload: (low, high) point mass [kg] at ``payload_frame``, low >= 0.
        payload_frame: the frame carrying the payload; None: the model's last frame.
        payload_offset: the payload's position in that frame [m].
        viscous: (low, high) viscous friction [N m s/rad], for all joints or one pair each.
        coulomb: (low, high) Coulomb friction [N m], for all joints or one pair each.
        disturbance: bound d on |τ_ext| per joint [N m] (a number or one per joint).
        noise_q, noise_v: measurement-noise standard deviations [rad], [rad/s]; simulated by
            :meth:`~nftsmc_pin.robust.Design.verify` but not covered by the bound.
        q_range: (low, high) joint-position box of the region, each a number or one per
            dof (nv; a continuous joint's angle θ) [rad]; None: the URDF limits.
        initial_error: bound on |e(0)| per joint [rad] the guarantee covers.
        initial_rate: bound on |ė(0)| per joint [rad/s].
    """

    mass_scale: object = (1.0, 1.0)
    payload: object = (0.0, 0.0)
    payload_frame: str | None = None
    payload_offset: tuple = (0.0, 0.0, 0.0)
    viscous: object = (0.0, 0.0)
    coulomb: object = (0.0, 0.0)
    disturbance: object = 0.0
    noise_q: float = 0.0
    noise_v: float = 0.0
    q_range: object = None
    initial_error: object = 0.05
    initial_rate: object = 0.0

    def __post_init__(self):
        self.mass_scale = _ranges("mass_scale", self.mass_scale, low=0.0, strict=True)
        self.payload = _range("payload", self.payload, low=0.0)
        self.viscous = _ranges("viscous", self.viscous, low=0.0)
        self.coulomb = _ranges("coulomb", self.coulomb, low=0.0)
        self.disturbance = _nonneg("disturbance", self.disturbance)
        self.initial_error = _nonneg("initial_error", self.initial_error)
        self.initial_rate = _nonneg("initial_rate", self.initial_rate)
        for name in ("noise_q", "noise_v"):
            value = getattr(self, name)
            number = real_array(value)  # refuses True, which would be a 1 rad noise
            if number is None or number.ndim or not (math.isfinite(number) and number >= 0):
                raise BudgetError(f"Uncertainty: {name} must be a number >= 0; got "
                                  f"{_got(value) if number is None else _short(value)}")
            setattr(self, name, float(number))
        offset = real_array(self.payload_offset)
        if offset is None or offset.shape != (3,) or not np.isfinite(offset).all():
            raise BudgetError(f"Uncertainty: payload_offset must be 3 finite numbers [m]; "
                              f"got {self.payload_offset!r}")
        self.payload_offset = tuple(offset.tolist())

    # -- per-model views ---------------------------------------------------------------------
    def check(self, model: pin.Model) -> None:
        """Check the budget against ``model``: sizes, the payload frame, physical bodies.

        Raises:
            BudgetError: a per-body or per-joint list of the wrong length, an unknown
                frame, a q_range that is inverted or outside the model's size.
        """
        if isinstance(self.mass_scale, list) and len(self.mass_scale) != model.njoints - 1:
            raise BudgetError(f"Uncertainty: mass_scale has {len(self.mass_scale)} ranges; the "
                              f"model has {model.njoints - 1} moving bodies")
        for name in ("viscous", "coulomb"):
            value = getattr(self, name)
            if isinstance(value, list) and len(value) != model.nv:
                raise BudgetError(f"Uncertainty: {name} has {len(value)} ranges; the model has "
                                  f"nv = {model.nv} joints")
        for name in ("disturbance", "initial_error", "initial_rate"):
            value = getattr(self, name)
            if value.ndim == 1 and value.shape != (model.nv,):
                raise BudgetError(f"Uncertainty: {name} has {value.size} entries; the model "
                                  f"has nv = {model.nv} joints")
        if self.payload_frame is not None and not model.existFrame(self.payload_frame):
            known = ", ".join(f.name for f in model.frames)
            raise BudgetError(f"Uncertainty: payload_frame {self.payload_frame!r} is not a "
                              f"frame of the model (frames: {known})")
        self.q_box(model)

    def per_joint(self, name: str, nv: int) -> np.ndarray:
        """``disturbance``, ``initial_error`` or ``initial_rate`` as a length-nv vector."""
        value = getattr(self, name)
        return np.full(nv, float(value)) if value.ndim == 0 else value.astype(float)

    def friction_high(self, nv: int) -> tuple[np.ndarray, np.ndarray]:
        """The upper viscous b̄ and Coulomb F̄ per joint: |τ_f,i| <= b̄_i |v_i| + F̄_i."""
        return self._high(self.viscous, nv), self._high(self.coulomb, nv)

    @staticmethod
    def _high(value, nv):
        return (np.array([hi for _, hi in value]) if isinstance(value, list)
                else np.full(nv, value[1]))

    @staticmethod
    def _low(value, nv):
        return (np.array([lo for lo, _ in value]) if isinstance(value, list)
                else np.full(nv, value[0]))

    def q_box(self, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
        """The joint-position box (low, high) of the region, per dof (size nv) [rad or m].

        In the coordinates x of :class:`~nftsmc_pin.model.configuration.AngleChart` (q on
        vector-space joints, the angle θ on continuous ones). By default each joint's URDF
        range; a joint without one (infinite, lower >= upper, or beyond 1e10:
        :func:`~nftsmc_pin.sim.limits.limited_range`) gets [−π, π], a continuous joint
        (−inf, inf): its angle has no end, the region is the reference's ± the error bound.
        """
        nv = model.nv
        if self.q_range is None:
            return _urdf_box(model)
        try:
            lo, hi = (np.broadcast_to(np.asarray(x, dtype=float), (nv,)).copy()
                      for x in self.q_range)
        except (TypeError, ValueError) as exc:
            raise BudgetError(f"Uncertainty: q_range must be (low, high), each a number or "
                              f"nv = {nv} numbers; got {self.q_range!r}") from exc
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or (lo > hi).any():
            raise BudgetError(f"Uncertainty: q_range must be finite with low <= high; got "
                              f"low = {lo.tolist()}, high = {hi.tolist()}")
        return lo, hi

    def scaled(self, fraction: float) -> Uncertainty:
        """The budget shrunk towards the nominal plant: every range and bound times ``fraction``.

        Mass scales become 1 + f (s − 1); payload, friction and disturbance ranges f times
        theirs; measurement noise, the region and the initial errors are kept (they are the
        operating conditions, not the plant's uncertainty). ``fraction`` in [0, 1].
        """
        if not (isinstance(fraction, int | float) and not isinstance(fraction, bool)
                and 0.0 <= fraction <= 1.0):
            raise BudgetError(f"Uncertainty.scaled: fraction must be in [0, 1]; got {fraction!r}")
        f = float(fraction)

        def shrink(value, around=0.0):
            if isinstance(value, list):
                return [shrink(pair, around) for pair in value]
            return tuple(around + f * (x - around) for x in value)

        values = self.to_dict()
        values.update(mass_scale=shrink(self.mass_scale, 1.0), payload=shrink(self.payload),
                      viscous=shrink(self.viscous), coulomb=shrink(self.coulomb),
                      disturbance=f * np.asarray(self.disturbance, dtype=float))
        return Uncertainty.from_dict(values)

    def describe_share(self, full: Uncertainty, fraction: float) -> str:
        """One line: what share of ``full`` this (its :meth:`scaled` part) covers, in units."""
        parts = []
        if full.payload[1] > 0:
            parts.append(f"{self.payload[1]:.3g} kg of the {full.payload[1]:.3g} kg payload")
        spread = _widest(full.mass_scale)
        if spread > 0:
            parts.append(f"masses within ±{100 * fraction * spread:.3g} % of the "
                         f"±{100 * spread:.3g} %")
        for name, unit in (("disturbance", "N m"), ("viscous", "N m s/rad"), ("coulomb", "N m")):
            top = float(np.max(np.asarray(getattr(full, name), dtype=float)))
            if top > 0:
                parts.append(f"{100 * fraction:.0f} % of the {name} (up to {fraction * top:.3g} "
                             f"of {top:.3g} {unit})")
        return "; ".join(parts) if parts else "the nominal plant only"

    # -- plants ----------------------------------------------------------------------------
    @property
    def mass_scale_pairs(self) -> list:
        """The mass-scale ranges as (low, high) pairs, one per body or one for every body."""
        return self.mass_scale if isinstance(self.mass_scale, list) else [self.mass_scale]

    def _parameter_box(self, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the parameter vector: mass scale(s), then payload."""
        pairs = self.mass_scale_pairs
        return (np.array([*(r[0] for r in pairs), self.payload[0]]),
                np.array([*(r[1] for r in pairs), self.payload[1]]))

    def plant(self, model: pin.Model, parameters) -> pin.Model:
        """The plant of one parameter vector (mass scale(s), payload) as a model copy."""
        parameters = np.asarray(parameters, dtype=float)
        scales = parameters[:-1] if isinstance(self.mass_scale, list) else parameters[0]
        plant = scale_inertias(model, scales)
        if parameters[-1] != 0.0:
            plant = add_payload(plant, parameters[-1], self.payload_frame, self.payload_offset)
        return plant

    def vertices(self, model: pin.Model, rng: np.random.Generator | None = None) -> np.ndarray:
        """The corners of the parameter box (repeated corners merged), one row each.

        With more than :data:`MAX_VERTICES` corners, that many are drawn at random
        (``rng``), the all-low and all-high corners always included.
        """
        lo, hi = self._parameter_box(model)
        free = np.flatnonzero(hi > lo)
        if 2 ** len(free) <= MAX_VERTICES:
            rows = []
            for bits in itertools.product((0, 1), repeat=len(free)):
                row = lo.copy()
                row[free] = np.where(np.array(bits, dtype=bool), hi[free], lo[free])
                rows.append(row)
            return np.array(rows)
        rng = rng or np.random.default_rng(0)
        bits = rng.integers(0, 2, size=(MAX_VERTICES - 2, len(lo))).astype(bool)
        rows = np.where(bits, hi, lo)
        return np.vstack([lo, hi, rows])

    def sample_parameters(self, model: pin.Model, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` parameter vectors drawn uniformly inside the box."""
        lo, hi = self._parameter_box(model)
        return lo + (hi - lo) * rng.random((n, len(lo)))

    def sample_friction(self, nv: int, rng: np.random.Generator, vertex: bool = False):
        """Viscous and Coulomb coefficients per joint: uniform, or the highest at a vertex."""
        vlo, vhi = self._low(self.viscous, nv), self._high(self.viscous, nv)
        clo, chi = self._low(self.coulomb, nv), self._high(self.coulomb, nv)
        if vertex:
            return vhi, chi
        return vlo + (vhi - vlo) * rng.random(nv), clo + (chi - clo) * rng.random(nv)

    def to_dict(self) -> dict:
        """The budget as JSON-able data (the ``budget`` entry of a design's JSON)."""
        keys = ("mass_scale", "payload", "payload_frame", "payload_offset", "viscous",
                "coulomb", "disturbance", "noise_q", "noise_v", "q_range", "initial_error",
                "initial_rate")
        return jsonable({k: getattr(self, k) for k in keys})

    @classmethod
    def from_identification(cls, estimate, confidence: float = 0.99, *, widen: float = 1.0,
                            relative: bool = False, **fields) -> Uncertainty:
        """The budget of an identification: its intervals at ``confidence``, widened.

        ``estimate`` is an :class:`~nftsmc_pin.identification.Identification` or its JSON (the
        file ``nftsmc-pin identify --out`` writes, as a dict). Each identified parameter's
        range is θ̂ ± widen · z σ (z the normal quantile of ``confidence``), clipped at its
        physical bound (:func:`~nftsmc_pin.identification.budget_fields`): ``payload``,
        ``payload_frame`` and ``payload_offset`` (the centre of mass), per-joint
        ``viscous`` and ``coulomb``, ``mass_scale``. ``fields`` set the rest (the
        disturbance, the region) or override any of them. With ``relative``, the payload
        and friction ranges are (0, hi − lo), about the model that carries their low ends,
        :meth:`~nftsmc_pin.identification.Identification.nominal_model` (a design for it
        compensates what was measured instead of bounding it).

        Raises:
            InvalidInputError: not an identification; BudgetError: a bad field.
        """
        from ..identification.result import budget_fields

        return cls.from_dict({**budget_fields(estimate, confidence, widen, relative), **fields})

    @classmethod
    def from_dict(cls, values: dict) -> Uncertainty:
        """The inverse of :meth:`to_dict`."""
        known = {"mass_scale", "payload", "payload_frame", "payload_offset", "viscous",
                 "coulomb", "disturbance", "noise_q", "noise_v", "q_range", "initial_error",
                 "initial_rate"}
        unknown = sorted(set(values) - known)
        if unknown:
            raise BudgetError(f"Uncertainty: unknown budget key(s) {unknown}; known: "
                              f"{sorted(known)}")
        return cls(**values)
