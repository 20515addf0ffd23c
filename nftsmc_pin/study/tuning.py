r"""Gain tuning: the gains that minimise a cost over a set of sampled scenarios.

The cost of a gain vector x is the mean, over ``n_scenarios`` samples of the study (drawn
once from the seed, the same for every x), of

.. math::

    J = \sum_j \mathrm{IAE}_j + w_e \sum_j \int \tau_j^2\,dt
        + w_c \sum_j \mathrm{TV}(\tau_j)/T,

(IAE, control effort and the chattering index of :mod:`nftsmc_pin.sim.metrics`); a run that
fails costs ``failure_cost``. ``scipy.optimize.differential_evolution`` searches the
bounds, its population evaluated on the chosen engine (its ``workers=`` map).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.optimize import differential_evolution

from ..controllers.registry import default_gains, gain_names, law_class, law_spec, same_law
from ..exceptions import InvalidInputError, NftsmcError, RunFailedError
from ..sim.metrics import Metrics, metrics
from .engines import make_engine
from .samples import Study, apply_sample, draw_samples
from .scenario import Scenario


@dataclass(frozen=True)
class Cost:
    """J = iae Σ IAE + effort Σ ∫τ² dt + chattering Σ TV(τ)/T, per run (weights >= 0)."""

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
) -> TuneResult:
    """Minimise ``cost`` over ``bounds`` of ``controller``'s gains with differential evolution.

    Args:
        controller: the law whose gains are tuned: a registered name (``"smc"``), a law of
            your own (its class, or ``"module:Class"``, which worker processes import).
        study: the scenario and its sample ranges (a :class:`Study` or a TOML path).
        bounds: ``{gain: (low, high)}`` for the tuned gains (scalars, the same on every
            joint); the other gains keep the study's (when the study is of this law) or
            the law's defaults.
        cost: a function of one run's :class:`~nftsmc_pin.sim.metrics.Metrics`, e.g. :class:`Cost`.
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

    Returns:
        The best gains and cost, the baseline (starting) gains and cost, and the history.
    """
    if not isinstance(study, Study):
        study = Study.from_toml(study)
    spec, names, fixed, limits = _tuned_gains(controller, study, bounds)
    nominal = study.scenario.nominal_model()
    samples = draw_samples(study.ranges, n_scenarios, seed, nominal.nv)
    objective = Objective(asdict(study.scenario), spec, names, fixed, samples, cost,
                          failure_cost)
    start = np.array([float(np.mean(fixed[n])) if n in fixed else np.mean(limits[i])
                      for i, n in enumerate(names)])
    inside = all(lo <= x <= hi for x, (lo, hi) in zip(start, limits, strict=True))
    baseline_cost, baseline_failed, first_error = objective.outcome(start)
    search = _Search(objective, len(samples), callback)
    result = search.run(limits, start if inside else None, maxiter=maxiter, popsize=popsize,
                        seed=seed, engine=make_engine(engine, workers=workers, address=address))
    tally = search.tally
    if inside:  # the starting gains are a candidate too
        tally["runs"] += len(samples)
        tally["failed"] += baseline_failed
        tally["first"] = first_error or tally["first"]
    if tally["failed"] == tally["runs"]:
        raise RunFailedError(
            f"every one of the {tally['runs']} runs inside the bounds failed "
            f"({tally['runs'] // len(samples)} gain vectors x {len(samples)} scenarios), so no "
            f"gains were found; the first failure: {tally['first']}")
    best = objective.gains(result.x)
    if inside and baseline_cost <= result.fun:  # never report worse than where we started
        best, best_cost = objective.gains(start), baseline_cost
    else:  # (a start outside the bounds is not a candidate: the result stays inside them)
        best_cost = float(result.fun)
    return TuneResult(gains=best, cost=best_cost, baseline_gains=objective.gains(start),
                      baseline_cost=baseline_cost, history=search.history,
                      evaluations=int(result.nfev), message=str(result.message),
                      runs=tally["runs"], failed_runs=tally["failed"],
                      first_error=tally["first"], generations=int(result.nit))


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
        self.tally = {"runs": 0, "failed": 0, "first": ""}  # of the candidates in the bounds
        self.history: list[float] = []

    def record(self, intermediate_result) -> None:
        """After each generation (scipy passes the new-style result by this name)."""
        self.history.append(float(intermediate_result.fun))
        if self.callback is not None:
            self.callback(len(self.history), self.history[-1])

    def run(self, limits, x0, *, maxiter, popsize, seed, engine):
        """Scipy's result of the search (the engine closed after it)."""
        try:
            base_map = engine.map if engine.name in ("processes", "dask") else map

            def evaluate(_func, population):
                # differential evolution hands us its wrapper of ``objective`` (no extra
                # args); evaluating ``objective.outcome`` instead counts the failed runs too.
                outcomes = list(base_map(self.objective.outcome, population))
                for _, failed, first in outcomes:
                    self.tally["runs"] += self.samples
                    self.tally["failed"] += failed
                    self.tally["first"] = self.tally["first"] or first
                return [cost for cost, _, _ in outcomes]

            # "deferred" updating on every engine: the same seed then gives the same search
            # whether the population is evaluated here or on workers.
            return differential_evolution(
                self.objective, limits, maxiter=maxiter, popsize=popsize, seed=seed,
                polish=False, x0=x0, callback=self.record, workers=evaluate,
                updating="deferred")
        finally:
            engine.close()


