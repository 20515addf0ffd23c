r"""The gains a law gets on a robot when none are given: a robust design with a stated budget.

The rule (one for every robot): the law's :func:`~.designer.design` on the model with the
budget of :func:`default_budget` at the control period ``dt`` (1 ms by default), fitted to
the URDF's effort limits (:mod:`.fit`): a surface twice as fast where it fits, then the
design's own, a smaller margin or a surface half as fast, then the largest share of the
budget whose guaranteed peak torque fits (slower surfaces only when nothing fits; a study's
budget keeps the fastest surface that covers :data:`ENOUGH` of it, :data:`STUDY_STAGES`;
SMC's and TSMC's layers at r = :data:`SAMPLING_SHARE` times the lowest mass scale; NFTSMC's
exact sign smoothed inside the band s* its guarantee states, sat(s/φ) with φ at s*
(``boundary_layer``, docs/design.md: the exact sign's period-2 chatter at 1 kHz leaves the
error to K s alone inside that band, 1.5e-3 rad on the SO-101); when even the
nominal plant's design does not fit, its gains are used all the same and a
:class:`~nftsmc_pin.exceptions.DefaultGainsWarning` says that its guarantee does not hold;
where the design cannot run at all, the law keeps its fixed defaults and the warning says
why). The design runs on a reduced sample of
states (:data:`STATES`) and is remembered per model content (the digest of its joints,
inertias, limits, damping and friction), law and dt, so a second controller on the same
robot costs nothing.

The default budget describes what a robot met for the first time is likely to differ by:

* every body's mass and inertia within ±10 % of the URDF's;
* an unknown torque of 1 % of each joint's effort limit (none where the URDF gives none),
  at most :data:`ACCELERATION` times the joint's own inertia M̂_ii (a light joint's 1 % can
  be thousands of rad/s^2);
* the URDF's joint damping and Coulomb friction, which our plants apply and the laws model
  (``joint_dynamics=True``), wrong by up to 10 % (:data:`FRICTION_ERROR`);
* the region of the default run: |e(0)| <= 0.1 rad about its reference, 0.3 rad sines at
  0.2 Hz inside the joints' ranges (:func:`~nftsmc_pin.sim.reference.default_reference`).

Why a design rather than the paper's 2-link gains: the laws act on accelerations, so what a
gain buys depends on the robot's inverse inertia. The paper's ρ + δ = 0.8 rad/s² beats a
disturbance of 0.8 N m on a 1 kg m² joint and 0.008 N m on a 0.01 kg m² wrist. The design
chooses each joint's switching gain above the bound of what the budget can do to it.
docs/any_urdf.md reports what the rule gives on real arms.
"""

from __future__ import annotations

import dataclasses
import hashlib
import warnings

import numpy as np
import pinocchio as pin

from ..controllers.suited import DT
from ..exceptions import DefaultGainsWarning, DesignError, NftsmcError
from ..model.cache import model_digest, remembered
from ..model.dynamics import mass_matrix
from ..sim.reference import default_reference
from .budget import Uncertainty
from .designer import design
from .fit import CHOICES as SLOW_CHOICES
from .fit import fits, peak_ratio

#: Mass and inertia spread of the default budget [-].
MASS_SPREAD = 0.1
#: The unknown torque of the default budget, as a share of each joint's effort limit [-].
DISTURBANCE_SHARE = 0.01
#: How far the URDF's damping and friction may be off what the plant has, as a share [-].
FRICTION_ERROR = 0.1
#: The initial error the default gains' guarantee covers [rad] (the default run's).
INITIAL_ERROR = 0.1
#: The (bandwidth, margin) factors the fit tries first, on the design's own 5 rad/s and 0.2:
#: not slower than half of it, so that the default run's 0.1 rad error is gone within its
#: 5 s (e^(−2.5 t) is 4e-5 after 4 s), the budget's share shrinking instead; slower
#: surfaces (:data:`.fit.CHOICES`) only when nothing fits (for a study: below :data:`ENOUGH`).
CHOICES = ((2.0, 1.0), (1.0, 1.0), (1.0, 0.5), (0.5, 1.0), (0.5, 0.5))
#: For a study's budget, the share below which slower surfaces are tried too (the larger
#: share wins); the default run's gains keep the faster surface unless nothing fits with it.
ENOUGH = 0.25
#: For the default run's gains, the share the faster surfaces must cover to be kept; below
#: it, slower surfaces are tried and the larger share wins.
DEFAULT_ENOUGH = 0.05
#: A study's surfaces, tried stage after stage while the share covered is below
#: :data:`ENOUGH`: the design's 5 rad/s (the margin halved before the budget shrinks), then
#: 2.5 rad/s, then :data:`.fit.CHOICES` down to 1.25 rad/s. A boundary layer's steady error
#: under a disturbance Δ, dt Δ / (r λ), does not depend on the switching gain the share sets,
#: so a study keeps the faster surface and lets the share shrink, down to :data:`ENOUGH`.
STUDY_STAGES = (((1.0, 1.0), (1.0, 0.5)), ((0.5, 1.0), (0.5, 0.5)), None)
#: SMC's and TSMC's sampled layer r = dt K/φ, as a share of the lowest mass scale of the
#: budget (0.855 for ±10 %): r κ <= 1 holds on every plant, κ = (M⁻¹M̂)_ii <= 1 / that scale,
#: and the layer's steady error dt Δ / (r λ) is 1.7 times smaller than at the design's r = 0.5.
SAMPLING_SHARE = 0.95
#: The largest acceleration [rad/s^2] the default budget's unknown torque may give a joint's
#: own inertia: d_i <= ACCELERATION M̂_ii at the default reference's start. 1 % of the effort
#: limit is 1.6e4 rad/s^2 on the SO-100's jaw (35 N m on 2.2e-5 kg m^2).
ACCELERATION = 5.0
#: States and interior plants sampled by the default design (a full design samples 2000, 8).
STATES, INTERIOR = 400, 4


def default_budget(model: pin.Model, initial_error: float = INITIAL_ERROR,
                   joint_dynamics: bool = True) -> Uncertainty:
    """The budget the default gains are designed for (see the module docstring).

    With ``joint_dynamics=False`` (a law that does not feed the URDF's friction forward),
    the whole of the URDF's damping and Coulomb friction is unknown to the law.
    """
    effort = np.asarray(model.effortLimit, dtype=float)
    effort = np.where(np.isfinite(effort) & (effort > 0), effort, 0.0)
    share = FRICTION_ERROR if joint_dynamics else 1.0
    return Uncertainty(mass_scale=(1.0 - MASS_SPREAD, 1.0 + MASS_SPREAD),
                       viscous=[(0.0, share * max(float(b), 0.0)) for b in model.damping],
                       coulomb=[(0.0, share * max(float(f), 0.0)) for f in model.friction],
                       disturbance=np.minimum(DISTURBANCE_SHARE * effort,
                                              ACCELERATION * _own_inertia(model)),
                       initial_error=initial_error)


def _own_inertia(model: pin.Model) -> np.ndarray:
    """M̂_ii [kg m^2] at the start of the default reference (where its run starts)."""
    q0 = default_reference(model).sample(model, np.zeros(1))[0][0]
    return np.diag(mass_matrix(model, model.createData(), q0)).copy()


def suited_design(model: pin.Model, law: str, dt: float = DT, joint_dynamics: bool = True):
    """The :class:`~.guarantee.Design` of the default gains of ``law`` on ``model`` (remembered).

    A failure is remembered too: the same model asks the design once.

    Raises:
        DesignError: the law cannot be designed on this model (the message says why).
        InvalidInputError: a law without design rules, a model with a joint that is neither
            vector-space nor continuous (spherical, planar, free).
    """
    key = ("suited-design", model_digest(model), law, float(dt), bool(joint_dynamics))
    found = remembered(key, lambda: _design_or_error(model, law, dt, joint_dynamics))
    if isinstance(found, Exception):
        raise found
    return found


def _design_or_error(model, law, dt, joint_dynamics, conditions=None):
    try:
        return _design(model, law, dt, joint_dynamics, conditions)
    except (NftsmcError, np.linalg.LinAlgError) as exc:
        return exc


def _design(model, law, dt, joint_dynamics, conditions=None):
    budget = (default_budget(model, joint_dynamics=joint_dynamics) if conditions is None
              else study_budget(model, conditions))
    reference = (default_reference(model) if conditions is None or
                 conditions.get("reference") is None else conditions["reference"])
    duration = 5.0 if conditions is None else conditions.get("duration", 5.0)
    options = {"dt": dt, "reference": reference, "duration": duration, "n_states": STATES,
               "n_interior": INTERIOR, "fit_limits": True}  # the design's own otherwise
    if law != "nftsmc":
        options["sampling_ratio"] = SAMPLING_SHARE * min(1.0, _lowest_scale(budget))
    else:  # the default run's: its exact sign smoothed inside its sampled band; a study's
        # sampled payloads and disturbances are constant torques, which the exact sign's
        # chatter averages away and the layer would leave a steady error for (any_urdf.md)
        options["boundary_layer"] = conditions is None
    try:
        found = (_default_fit(model, law, budget, options) if conditions is None
                 else _study_fit(model, law, budget, options))
        if not fits(found):  # the nominal plant's design: the robot's own, still
            found = design(model, law, budget.scaled(0.0), **{**options, "fit_limits": False})
            found.info["beyond_limits"] = peak_ratio(found)
            found.info["fit"] = {"share": 0.0, "covers": "nothing: even the nominal plant's "
                                 "design exceeds the effort limits"}
        return found
    except DesignError as exc:
        raise DesignError(f"no default gains for {law} on {model.name}: {exc}") from None


def _default_fit(model, law, budget, options):
    """The default run's fit: :data:`CHOICES`, then slower surfaces if it covers too little.

    The faster surface is kept if it fits covering at least :data:`DEFAULT_ENOUGH` of the
    budget; else the slower surfaces are tried and the design that fits with the larger
    share wins (a surface that fits only the nominal plant has no switching gain to speak
    of: on the UR10 TSMC's 2.5 rad/s at share 0 ended 1.8e-3 rad off, 1.25 rad/s covering all
    of the budget 1.6e-7).
    """
    found = design(model, law, budget, **options, fit_choices=CHOICES)
    if not fits(found) or _share(found) < DEFAULT_ENOUGH:
        slower = design(model, law, budget, **options)
        if fits(slower) and (not fits(found) or _share(slower) > _share(found)):
            found = slower
    return found


def _study_fit(model, law, budget, options):
    """A study's fit: :data:`STUDY_STAGES` while the share is below :data:`ENOUGH`.

    The first stage whose share reaches :data:`ENOUGH` is kept; else the largest share.
    """
    best = None
    for choices in STUDY_STAGES:
        found = design(model, law, budget, **options,
                       fit_choices=SLOW_CHOICES if choices is None else choices)
        if best is None or (fits(found) and (not fits(best) or _share(found) > _share(best))):
            best = found
        if fits(best) and _share(best) >= ENOUGH:
            break
    return best


def _lowest_scale(budget: Uncertainty) -> float:
    """The lowest mass-scale factor of the budget (per body or for all)."""
    return float(min(low for low, _ in budget.mass_scale_pairs))


def _share(found) -> float:
    return found.info.get("fit", {}).get("share", 1.0)


def suited_gains(model: pin.Model, law: str, dt: float = DT,
                 joint_dynamics: bool = True) -> dict:
    """The default gains of ``law`` on ``model`` (copies: changing them changes nothing here).

    A design whose stated peak torque exceeds the effort limits even on the nominal plant
    still gives its gains, the robot's own, with one :class:`DefaultGainsWarning` (its
    guarantee does not hold; the paper's 2-link gains would be further off the robot).
    """
    return _said(*gains_and_note(model, law, dt, joint_dynamics))


def gains_and_note(model: pin.Model, law: str, dt: float = DT, joint_dynamics: bool = True,
                   conditions: dict | None = None) -> tuple[dict, str | None]:
    """The default rule (installed for the laws, :mod:`~nftsmc_pin.controllers.suited`).

    The gains of :func:`suited_gains`, or of :func:`study_gains` for a study's
    ``conditions``, and the note a law built with them says (None: nothing to say), so
    that it is said at the line that built the law.

    Raises:
        DesignError: as :func:`suited_design`.
    """
    if conditions is None:
        found = suited_design(model, law, dt, joint_dynamics)
    else:
        key = ("study-design", model_digest(model), law, float(dt), repr(sorted(
            (k, content_key(v)) for k, v in conditions.items())))
        found = remembered(key, lambda: _design_or_error(model, law, dt, True, conditions))
        if isinstance(found, Exception):
            raise found
    gains = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in found.gains.items()}
    ratio = found.info.get("beyond_limits")
    note = None if ratio is None else (
        f"the {law} gains designed for {model.name}'s nominal plant are used, but the peak "
        f"torque that design states is {ratio:.3g} times the effort limits, so its guarantee "
        "does not hold (the run's torques may stay within them: check them, or clip with "
        "torque_limit='urdf')")
    return gains, note


def content_key(value) -> str:
    """A text that differs whenever ``value``'s data does: arrays by a SHA-256 of their bytes.

    ``repr`` would not do as a key: NumPy abbreviates an array of more than 1000 entries
    (``[0., 0.01, ..., 3.]``) and rounds to 8 digits, so two recordings of one length and
    ends would have one key. A dataclass (a reference) is keyed on its compared fields.
    """
    if isinstance(value, np.ndarray):
        data = np.ascontiguousarray(value)
        return (f"array{data.shape}{data.dtype.str}:"
                f"{hashlib.sha256(data.tobytes()).hexdigest()}")
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = ", ".join(f"{f.name}={content_key(getattr(value, f.name))}"
                           for f in dataclasses.fields(value) if f.compare)
        return f"{type(value).__qualname__}({fields})"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k!r}: {content_key(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return type(value).__name__ + "[" + ", ".join(map(content_key, value)) + "]"
    return repr(value)


def _said(gains: dict, note: str | None) -> dict:
    if note is not None:
        warnings.warn(note, DefaultGainsWarning, stacklevel=3)
    return gains


def study_budget(model: pin.Model, conditions: dict) -> Uncertainty:
    r"""A study's conditions read as a budget: the default one widened by what it varies.

    ``conditions`` holds the scenario's ``plant``, ``disturbance``, ``friction`` and
    ``initial_error`` and the study's sampled ``ranges`` (dotted keys, ``"plant.payload"``).
    Each quantity is the sampled range when sampled, else the scenario's value:
    ``plant.mass_scale`` and ``plant.payload`` (at ``plant.payload_frame``) replace the
    default's; the largest |constant|, |step| and |sine| torques plus 3 times the random
    one's standard deviation add to its disturbance bound; ``friction.viscous`` and
    ``friction.coulomb`` add to its friction; the initial error is the largest |e(0)|.
    """
    ranges, plant = conditions.get("ranges", {}), conditions.get("plant", {})
    values = default_budget(model).to_dict()

    def span(key, fixed):
        if key in ranges:
            return tuple(float(np.max(np.abs(np.asarray(x, dtype=float))))
                         if key != "plant.mass_scale" else float(x) for x in ranges[key])
        return None if fixed is None else (float(np.max(np.abs(fixed))),) * 2

    scale = span("plant.mass_scale", plant.get("mass_scale"))
    if scale is not None:
        values["mass_scale"] = (min(scale), max(scale))
    payload = span("plant.payload", plant.get("payload"))
    if payload is not None:
        values.update(payload=(0.0, max(payload)), payload_frame=plant.get("payload_frame"))
    torque = [span(f"disturbance.{k}", conditions.get("disturbance", {}).get(k))
              for k in ("constant", "step", "sine", "random")]
    extra = sum(max(t) * (3.0 if k == 3 else 1.0) for k, t in enumerate(torque) if t)
    values["disturbance"] = (np.asarray(values["disturbance"], dtype=float) + extra).tolist()
    for name in ("viscous", "coulomb"):
        added = span(f"friction.{name}", conditions.get("friction", {}).get(name))
        if added is not None:
            values[name] = [(0.0, hi + max(added)) for _, hi in values[name]]
    error = span("initial_error", conditions.get("initial_error"))
    values["initial_error"] = max(error) if error is not None else INITIAL_ERROR
    return Uncertainty.from_dict(values)


def study_gains(model: pin.Model, law: str, dt: float, conditions: dict) -> dict:
    """The gains of ``law`` designed for a study's conditions (:func:`study_budget`).

    Fitted to the effort limits as the default rule, on the study's reference and duration;
    remembered per model and conditions.

    Raises:
        DesignError: as :func:`suited_design`.
    """
    return _said(*gains_and_note(model, law, dt, conditions=conditions))
