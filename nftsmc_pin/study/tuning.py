r"""Gain tuning: the gains that minimise a cost over a set of sampled scenarios.

The cost of a gain vector x is the mean, over ``n_scenarios`` samples of the study (drawn
once from the seed, the same for every x), of

.. math::

    J = w_i \sum_j \mathrm{IAE}_j + w_e \sum_j \int \tau_j^2\,dt
        + w_c \sum_j \mathrm{TV}(\tau_j)/T,

(IAE [rad s], control effort [N² m² s] and the chattering index [N m/s] of
:mod:`nftsmc_pin.sim.metrics`); a run that fails costs ``failure_cost``. The default,
:class:`Cost` ``()``, is w_i = 1, w_e = w_c = 0: tracking alone, because tracking is what
the laws are for and IAE needs no exchange rate, whereas a fair price of a N m of effort or
of torque variation in rad s depends on the robot and is the user's to set.

An IAE-only cost would reward an unstable sampled boundary layer (a torque switching ±K
every period tracks well, at a chattering IAE does not see), so candidates are kept inside
each law's sampled-data limit. For a law with ``sampling_ratio(dt)`` (SMC and TSMC:
r = dt K/φ, whose layer, s_{k+1} ≈ (1 − κ r) s_k with κ = (M⁻¹M̂)_ii the plant's gain on
joint i, is stable for κ r < 2) every candidate has r <= ``sampling_ratio``: 1 by default,
where the nominal layer is deadbeat and a plant down to half the model's inertia (κ < 2)
stays stable. The search box is first cut to the smallest box holding every admissible
point (exact for a ratio monotone in each gain, as dt K/φ is), and a constraint of
``scipy.optimize.differential_evolution`` keeps out the rest, so a candidate beyond the
limit is never run. NFTSMC and computed torque have no such ratio: their candidates are
not constrained. ``differential_evolution`` searches the box, its population evaluated on
the chosen engine (its ``workers=`` map).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution

from ..checks import positive_number
from ..controllers.registry import (
    default_gains,
    gain_names,
    law_class,
    law_label,
    law_spec,
    same_law,
)
from ..exceptions import InvalidInputError, NftsmcError, RunFailedError
from ..sim.metrics import Metrics, metrics
from .engines import make_engine
from .samples import Study, apply_sample, draw_samples
from .scenario import Scenario

#: The default largest sampled-data ratio of a candidate, r = dt K/φ <= 1: the nominal
#: layer is deadbeat (s_{k+1} = (1 - r) s_k = 0), and a plant down to half the model's
#: inertia (κ = (M⁻¹M̂)_ii < 2, κ r < 2) stays stable.
SAMPLING_RATIO = 1.0
#: The ratio at and beyond which the sampled boundary layer is unstable (``simulate`` warns).
STABILITY_LIMIT = 2.0
#: An optimum within this fraction of its range's width from a bound "sits on" the bound.
BOUND_TOLERANCE = 0.02


@dataclass(frozen=True)
class Cost:
    """J = iae Σ IAE + effort Σ ∫τ² dt + chattering Σ TV(τ)/T, per run (weights >= 0).

    Units: IAE [rad s], effort [N² m² s], TV(τ)/T [N m/s], so ``effort`` is in rad s per
    N² m² s and ``chattering`` in rad s per N m/s. The default ``Cost()`` is tracking
    alone (iae = 1, effort = chattering = 0): tracking is what the laws are for and needs
    no exchange rate, while a fair price of torque in rad s depends on the robot (its
    torque scale), so it is the user's to set. Chattering from an unstable sampled
    boundary layer, which an IAE-only cost would reward, is kept out by :func:`tune`'s
    sampled-data limit instead.
    """

    iae: float = 1.0
    effort: float = 0.0
    chattering: float = 0.0

    def __post_init__(self):
        for name in ("iae", "effort", "chattering"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.integer, np.floating))
                    and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
                raise InvalidInputError(f"Cost: the weight {name} must be a finite number "
                                        f">= 0; got {value!r}")

    def __call__(self, m: Metrics) -> float:
        """The cost of one run's metrics."""
        return float(self.iae * m.iae.sum() + self.effort * m.effort.sum()
                     + self.chattering * m.torque_variation.sum())


@dataclass
class TuneResult:
    """What :func:`tune` found.

    Attributes:
        gains: the best gains found (the controller's keyword arguments).
        cost: their cost.
        baseline_gains, baseline_cost: the starting gains and their cost.
        history: the best cost after each generation.
        evaluations: how many gain vectors were evaluated.
        message: the optimiser's closing message.
        runs: how many runs the evaluations made (evaluations x scenarios).
        failed_runs: how many of them failed (each cost ``failure_cost``).
        first_error: the message of the first failed run ("" if none failed).
        generations: how many generations the optimiser ran (it may stop before
            ``maxiter`` once the population has converged).
        sampling_limit: the largest sampled-data ratio a candidate may have (dt K/φ for
            SMC and TSMC), or None for a law without ``sampling_ratio`` (NFTSMC, computed
            torque): no candidate beyond it was run.
        sampling_ratio: the ratio of ``gains`` (None likewise).
        baseline_sampling_ratio: the ratio of ``baseline_gains`` (None likewise); beyond
            ``sampling_limit`` they were no candidate.
        searched_bounds: ``{gain: (low, high)}``, the ranges searched: the bounds cut to
            the points that keep the limit.
        on_bounds: ``{gain: "lower" | "upper"}``, the tuned gains that sit on (within
            :data:`BOUND_TOLERANCE` of the width of) a bound of their range: the optimum
            may lie beyond it, widen it.
        warnings: ``{category name: count}``, the warnings the runs raised, by kind (each
            kind is issued once, after the search, with its first message and count).
    """

    gains: dict
    cost: float
    baseline_gains: dict
    baseline_cost: float
    history: list = field(default_factory=list)
    evaluations: int = 0
    message: str = ""
    runs: int = 0
    failed_runs: int = 0
    first_error: str = ""
    generations: int = 0
    sampling_limit: float | None = None
    sampling_ratio: float | None = None
    baseline_sampling_ratio: float | None = None
    searched_bounds: dict = field(default_factory=dict)
    on_bounds: dict = field(default_factory=dict)
    warnings: dict = field(default_factory=dict)

    @property
    def on_limit(self) -> bool:
        """Whether ``gains`` sit on the sampled-data limit (within :data:`BOUND_TOLERANCE`)."""
        return (self.sampling_limit is not None and self.sampling_ratio is not None
                and self.sampling_ratio >= (1 - BOUND_TOLERANCE) * self.sampling_limit)


class Objective:
    """The cost of a gain vector over the fixed scenarios; picklable for other processes."""

    def __init__(self, scenario: dict, controller: str, names: Sequence[str],
                 fixed: dict, samples: list[dict], cost: Callable[[Metrics], float],
                 failure_cost: float):
        self.scenario, self.controller, self.names = scenario, controller, list(names)
        self.fixed, self.samples, self.cost = fixed, samples, cost
        self.failure_cost = failure_cost

    def gains(self, x) -> dict:
        """The gains of vector ``x``: the fixed ones plus the tuned ``names``."""
        return {**self.fixed, **{n: float(v) for n, v in zip(self.names, x, strict=True)}}

    def __call__(self, x) -> float:
        """Mean cost over the samples (``failure_cost`` for a failing run or bad gains)."""
        return self.outcome(x)[0]

    def outcome(self, x) -> tuple[float, int, str]:
        """The mean cost, the number of failed runs and the first failure's message.

        A run that fails, by an error of the library's or of a law of your own, costs
        ``failure_cost``.
        """
        try:  # bad gains, or a robot that does not load, fail every sample alike
            base = Scenario(**{**self.scenario, "controller": self.controller,
                               "gains": self.gains(x)})
            nominal = base.cached_nominal_model()  # the samples share it (once per process)
        except NftsmcError as exc:
            return self.failure_cost, len(self.samples), str(exc)
        total, failed, first = 0.0, 0, ""
        for sample in self.samples:
            try:
                value = self.cost(metrics(apply_sample(base, sample).run(nominal=nominal)))
                if not math.isfinite(value):
                    raise NftsmcError(f"the cost is {value}")
            except NftsmcError as exc:
                value, failed = self.failure_cost, failed + 1
                first = first or str(exc)
            except Exception as exc:  # a law of your own failed: the run fails, said
                value, failed = self.failure_cost, failed + 1
                first = first or f"{type(exc).__name__}: {exc}"
            total += value
        return total / len(self.samples), failed, first

    def evaluate(self, x) -> tuple[float, int, str, dict]:
        """:meth:`outcome` and the warnings its runs raised, ``{category: [count, first message]}``.

        The warnings are recorded, not shown, so that a search can issue each kind once.
        """
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            cost, failed, first = self.outcome(x)
        kinds: dict = {}
        for w in caught:
            kinds.setdefault(w.category, [0, str(w.message)])[0] += 1
        return cost, failed, first, kinds


class SampledLimit:
    r"""A law's sampled-data ratio of a gain vector, and the search box that keeps it.

    For a law with ``sampling_ratio(dt)`` (SMC and TSMC: r = dt max_j K_j/φ_j, whose
    boundary layer is stable for r < 2), a gain vector is admissible when r <= ``cap``.
    Gains the law refuses count as admissible (r = 0): their runs fail and say why.

    Args:
        spec: the law (a registered name or ``"module:Class"``).
        nominal: the controllers' model.
        dt: the control period [s].
        gains_of: the gains of a vector of tuned values (:meth:`Objective.gains`).
        cap: the largest admissible r.
    """

    def __init__(self, spec: str, nominal, dt: float, gains_of: Callable, cap: float):
        self.cls, self.label = law_class(spec), law_label(spec)
        self.nominal, self.dt, self.gains_of, self.cap = nominal, dt, gains_of, cap

    @classmethod
    def of(cls, spec: str, nominal, dt: float, gains_of: Callable,
           cap: float) -> SampledLimit | None:
        """The limit of law ``spec``, or None if it has no ``sampling_ratio``."""
        if not callable(getattr(law_class(spec), "sampling_ratio", None)):
            return None
        return cls(spec, nominal, dt, gains_of, cap)

    def ratio(self, x) -> float:
        """The ratio r of the tuned values ``x`` (0 for gains the law refuses)."""
        try:
            return float(self.cls(self.nominal, **self.gains_of(x)).sampling_ratio(self.dt))
        except Exception:  # refused gains (by a law of your own too): their runs say why
            return 0.0

    def admits(self, x) -> bool:
        """Whether ``x`` keeps the limit."""
        return self.ratio(x) <= self.cap

    def constraint(self) -> NonlinearConstraint:
        """r(x) <= cap, for differential evolution (which runs only the vectors keeping it)."""
        return NonlinearConstraint(self.ratio, -np.inf, self.cap)

    def box(self, names: list, limits: list) -> tuple[list, np.ndarray]:
        """The smallest box holding every admissible point of ``limits``, and its best corner.

        The corner of least r is admissible and, for an r monotone in each gain (dt K/φ
        is), the admissible values of gain i, the others at that corner, form the box's
        side i (the end of the crossing found by bisection is the admissible one).

        Raises:
            InvalidInputError: no admissible point; the message names the gains and the
                bounds to change.
        """
        corners = [np.array(c) for c in itertools.product(*limits)]
        ratios = [self.ratio(c) for c in corners]
        corner, least = corners[int(np.argmin(ratios))], float(min(ratios))
        if least > self.cap:
            raise InvalidInputError(self._refusal(names, limits, corner, least))
        box = []
        for i, (low, high) in enumerate(limits):
            far, probe = (high if corner[i] == low else low), corner.copy()

            def along(value, i=i, probe=probe):
                probe[i] = value
                return self.admits(probe)

            edge = far if along(far) else _crossing(along, corner[i], far)
            box.append((float(min(corner[i], edge)), float(max(corner[i], edge))))
        if any(low >= high for low, high in box):  # one admissible value of a gain: r = cap
            raise InvalidInputError(self._refusal(names, limits, corner, least))
        return box, corner

    def _refusal(self, names: list, limits: list, corner: np.ndarray, least: float) -> str:
        """One line: no admissible point; which bound of which gain to move, and how far."""
        gains = self.gains_of(corner)
        at = ", ".join(f"{n} = {_shown(v)}" for n, v in gains.items()
                       if n in names or n in ("K", "phi"))
        moves = []
        for i, (name, (low, high)) in enumerate(zip(names, limits, strict=True)):
            side = "lower" if corner[i] == low else "upper"
            probe = corner.copy()
            probe[i] = high if side == "lower" else low
            if self.ratio(probe) == least:
                continue  # this gain does not change r
            probe[i] = corner[i] * (self.cap / least if side == "lower" else least / self.cap)
            far = (f" to {probe[i]:.4g} or {'less' if side == 'lower' else 'more'}"
                   if self.admits(probe) else "")
            moves.append(f"{'lower' if side == 'lower' else 'raise'} {name}'s {side} "
                         f"bound {corner[i]:g}{far}")
        fix = (" or ".join(moves) if moves else
               f"none of {', '.join(names)} changes it: bound the gains that set it too (K, phi)")
        return (f"no gains inside the bounds keep {self.label}'s sampled-data ratio "
                f"dt K/phi <= {self.cap:g} (at dt = {self.dt:g} s): the least is {least:.4g}, "
                f"at {at}; {fix}, or allow a larger sampling ratio (below "
                f"{STABILITY_LIMIT:g})")


def _shown(value) -> str:
    """A gain for a message: a number, or a list of them (one per joint)."""
    return f"{float(value):g}" if np.ndim(value) == 0 else str(np.asarray(value).tolist())


def _crossing(admits: Callable[[float], bool], good: float, bad: float) -> float:
    """The value nearest ``bad`` on [good, bad] that ``admits`` (bisection to the last bit)."""
    for _ in range(2100):  # enough halvings for any two floats
        middle = 0.5 * (good + bad)
        if middle in (good, bad):
            break
        good, bad = (middle, bad) if admits(middle) else (good, middle)
    return good


def tune(
    controller,
    study: Study | str,
    bounds: dict[str, tuple[float, float]],
    *,
    cost: Callable[[Metrics], float] = Cost(),
    n_scenarios: int = 4,
    seed: int = 0,
    maxiter: int = 20,
    popsize: int = 8,
    engine="serial",
    workers: int | None = None,
    address: str | None = None,
    failure_cost: float = 1e6,
    callback: Callable[[int, float], None] | None = None,
    sampling_ratio: float = SAMPLING_RATIO,
) -> TuneResult:
    """Minimise ``cost`` over ``bounds`` of ``controller``'s gains with differential evolution.

    Every candidate keeps the law's sampled-data limit: for SMC and TSMC,
    dt K/φ <= ``sampling_ratio`` (see the module's docstring); a candidate beyond it is
    never run, and bounds with no such point are refused before any run.

    Args:
        controller: the law whose gains are tuned: a registered name (``"smc"``), a law of
            your own (its class, or ``"module:Class"``, which worker processes import).
        study: the scenario and its sample ranges (a :class:`Study` or a TOML path).
        bounds: ``{gain: (low, high)}`` for the tuned gains (scalars, the same on every
            joint); the other gains keep the study's (when the study is of this law) or
            the law's fixed defaults (``FIXED_GAINS``, the paper's: a tuned gain set is a
            point of one family, not gains designed for the robot).
        cost: a function of one run's :class:`~nftsmc_pin.sim.metrics.Metrics`; the
            default :class:`Cost` ``()`` is Σ IAE alone (tracking; see :class:`Cost` why).
        n_scenarios: samples the cost is averaged over.
        seed: seed of the samples and of the optimiser.
        maxiter: differential evolution's number of generations.
        popsize: its population factor (population = popsize x number of gains).
        engine: where the population is evaluated (see
            :func:`~nftsmc_pin.study.engines.make_engine`; "batched" evaluates serially).
        workers: processes or Dask workers of that engine.
        address: a Dask scheduler's address.
        failure_cost: the cost of a run that fails (diverges, bad gains).
        callback: called as ``callback(generation, best_cost)`` after each generation.
        sampling_ratio: the largest sampled-data ratio of a candidate, 0 < r < 2 (1: the
            nominal layer deadbeat, stable on plants down to half the model's inertia; a
            study whose plants are lighter, κ = (M⁻¹M̂)_ii up to κ_max, needs
            r < 2/κ_max); ignored for a law without ``sampling_ratio``.

    Returns:
        The best gains and cost, the baseline (starting) gains and cost, the history, the
        limit and the gains' ratios, and the gains that sit on a bound of their range.

    Raises:
        InvalidInputError: bad bounds or ``sampling_ratio``; bounds without an admissible
            point (the message names the gains and bounds to change).
        RunFailedError: every run of every candidate failed.
    """
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    spec, names, fixed, limits = _tuned_gains(controller, study, bounds)
    cap = _sampling_cap(sampling_ratio)
    nominal = study.scenario.nominal_model()
    samples = draw_samples(study.ranges, n_scenarios, seed, nominal.nv)
    objective = Objective(asdict(study.scenario), spec, names, fixed, samples, cost,
                          failure_cost)
    limit = SampledLimit.of(spec, nominal, study.scenario.dt, objective.gains, cap)
    box, corner = (limits, None) if limit is None else limit.box(names, limits)
    start = np.array([float(np.mean(fixed[n])) if n in fixed else np.mean(limits[i])
                      for i, n in enumerate(names)])
    inside = (all(lo <= x <= hi for x, (lo, hi) in zip(start, box, strict=True))
              and (limit is None or limit.admits(start)))
    baseline = objective.evaluate(start)
    search = _Search(objective, len(samples), callback)
    # a candidate that keeps the limit among the first ones: scipy then never ends on none
    result = search.run(box, _inward(start if inside else corner, box),
                        None if limit is None else limit.constraint(), maxiter=maxiter,
                        popsize=popsize, seed=seed,
                        engine=make_engine(engine, workers=workers, address=address))
    return _result(search, result, start, inside, baseline, limit,
                   dict(zip(names, limits, strict=True)), dict(zip(names, box, strict=True)))


def _inward(x0, box: list):
    """``x0`` (or None) moved 1e-12 of the box's width inside the box.

    Scipy refuses a point on a bound that its scaling rounds to just outside.
    """
    if x0 is None:
        return None
    low, high = np.array(box).T
    return np.clip(x0, low + 1e-12 * (high - low), high - 1e-12 * (high - low))


def _sampling_cap(value) -> float:
    """``sampling_ratio`` as a float in (0, 2)."""
    cap = positive_number("", "sampling_ratio", value)
    if cap >= STABILITY_LIMIT:
        raise InvalidInputError(f"sampling_ratio must be below {STABILITY_LIMIT:g}, "
                                f"where the sampled boundary layer turns unstable; got {value!r}")
    return cap


def _result(search: _Search, result, start: np.ndarray, inside: bool, baseline: tuple,
            limit: SampledLimit | None, limits: dict, box: dict) -> TuneResult:
    """The :class:`TuneResult` of a search (``inside``: the starting gains are a candidate).

    Each kind of warning the runs raised is issued once, with its count.

    Raises:
        RunFailedError: every run of the candidates failed.
    """
    objective, tally = search.objective, search.tally
    baseline_cost, baseline_failed, first_error, caught = baseline
    _merge_warnings(tally["warnings"], caught)
    for category, (count, message) in tally["warnings"].items():
        warnings.warn(f"{message} [{count} such warning(s) in the tuning's runs]", category,
                      stacklevel=3)
    if inside:  # the starting gains are a candidate too
        tally["runs"] += len(objective.samples)
        tally["failed"] += baseline_failed
        tally["first"] = first_error or tally["first"]
    if tally["failed"] == tally["runs"]:
        raise RunFailedError(
            f"every one of the {tally['runs']} runs inside the bounds failed "
            f"({tally['runs'] // len(objective.samples)} gain vectors x "
            f"{len(objective.samples)} scenarios), so no gains were found; the first "
            f"failure: {tally['first']}")
    x, best_cost = result.x, float(result.fun)
    if limit is not None and not limit.admits(x):  # scipy's guarantee, checked
        x, best_cost = None, math.inf
    if inside and baseline_cost <= best_cost:  # never report worse than the start
        x, best_cost = start, baseline_cost
    if x is None:
        raise RunFailedError("no candidate that keeps the sampled-data limit was found; "
                             "narrow the bounds to where it holds")
    ratio = (lambda _: None) if limit is None else limit.ratio
    best = objective.gains(x)
    return TuneResult(
        gains=best, cost=best_cost, baseline_gains=objective.gains(start),
        baseline_cost=baseline_cost, history=search.history,
        evaluations=int(result.nfev), message=str(result.message), runs=tally["runs"],
        failed_runs=tally["failed"], first_error=tally["first"],
        generations=int(result.nit), sampling_limit=None if limit is None else limit.cap,
        sampling_ratio=ratio(x), baseline_sampling_ratio=ratio(start),
        searched_bounds=box, on_bounds=_on_bounds(best, limits),
        warnings={c.__name__: n for c, (n, _) in tally["warnings"].items()})


def _on_bounds(gains: dict, limits: dict) -> dict:
    """``{gain: "lower" | "upper"}`` for the tuned gains within the tolerance of a bound."""
    sits = {}
    for name, (low, high) in limits.items():
        tolerance = BOUND_TOLERANCE * (high - low)
        if gains[name] - low <= tolerance:
            sits[name] = "lower"
        elif high - gains[name] <= tolerance:
            sits[name] = "upper"
    return sits


def _merge_warnings(into: dict, kinds: dict) -> None:
    """Add ``{category: [count, first message]}`` ``kinds`` to ``into``."""
    for category, (count, message) in kinds.items():
        into.setdefault(category, [0, message])[0] += count


def _tuned_gains(controller, study: Study, bounds: dict):
    """(the law's spec, the tuned gains' names, the fixed gains, the bounds as floats).

    Raises:
        InvalidInputError: an unknown law, no bounds, a gain the law has not, a malformed
            or empty range.
    """
    cls, spec = law_class(controller), law_spec(controller)
    if not bounds:
        raise InvalidInputError("bounds must name at least one gain: {name: (low, high)}")
    defaults = default_gains(cls)
    defaults.pop("torque_limit", None)  # a saturation, not a gain to tune
    own = same_law(study.scenario.controller, spec)
    fixed = {**defaults, **(study.scenario.gains if own else {})}
    names = list(bounds)
    accepted = gain_names(cls)
    takes_any = "**" in accepted
    known = [p for p in accepted if p not in ("torque_limit", "**")]
    limits = []
    for name in names:
        if name not in known and not takes_any:
            raise InvalidInputError(f"bounds: {cls.__name__} has no gain {name!r}; its gains: "
                                    f"{known}")
        try:
            low, high = (float(b) for b in bounds[name])
        except (TypeError, ValueError):
            raise InvalidInputError(f"bounds[{name!r}] must be (low, high), two numbers; got "
                                    f"{bounds[name]!r}") from None
        if not (math.isfinite(low) and math.isfinite(high) and low < high):
            raise InvalidInputError(f"bounds[{name!r}] must be finite (low, high) with "
                                    f"low < high; got {bounds[name]!r}")
        limits.append((low, high))
    return spec, names, fixed, limits


class _Search:
    """Differential evolution over the gains, its population evaluated on an engine.

    Attributes:
        tally: the runs the candidates made, how many failed, the first failure.
        history: the best cost after each generation.
    """

    def __init__(self, objective: Objective, samples: int, callback):
        self.objective, self.samples, self.callback = objective, samples, callback
        # of the candidates in the bounds; the warnings: {category: [count, first message]}
        self.tally = {"runs": 0, "failed": 0, "first": "", "warnings": {}}
        self.history: list[float] = []

    def record(self, intermediate_result) -> None:
        """After each generation (scipy passes the new-style result by this name)."""
        self.history.append(float(intermediate_result.fun))
        if self.callback is not None:
            self.callback(len(self.history), self.history[-1])

    def run(self, limits, x0, constraint, *, maxiter, popsize, seed, engine):
        """Scipy's result of the search (the engine closed after it).

        ``constraint`` (or None): scipy runs only the vectors that keep it.
        """
        try:
            base_map = engine.map if engine.name in ("processes", "dask") else map

            def evaluate(_func, population):
                # differential evolution hands us its wrapper of ``objective`` (no extra
                # args); ``objective.evaluate`` instead counts the failed runs and warnings.
                outcomes = list(base_map(self.objective.evaluate, population))
                for _, failed, first, caught in outcomes:
                    self.tally["runs"] += self.samples
                    self.tally["failed"] += failed
                    self.tally["first"] = self.tally["first"] or first
                    _merge_warnings(self.tally["warnings"], caught)
                return [cost for cost, *_ in outcomes]

            # "deferred" updating on every engine: the same seed then gives the same search
            # whether the population is evaluated here or on workers.
            return differential_evolution(
                self.objective, limits, maxiter=maxiter, popsize=popsize, seed=seed,
                polish=False, x0=x0, callback=self.record, workers=evaluate,
                updating="deferred", constraints=() if constraint is None else constraint)
        finally:
            engine.close()


