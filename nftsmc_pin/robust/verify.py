r"""Monte Carlo check of a design's guarantee on plants drawn inside its budget.

``verify(design, n, seed)`` runs ``n`` closed loops on the design's reference, in groups
of up to 8 runs sharing a plant (advanced together by the batched simulator): first the
budget's vertices (extreme masses and payload, the highest friction, the external torque
at a corner of its box held constant, the initial error at a corner), then plants drawn
uniformly inside the budget with a bounded constant-plus-sine external torque. Per joint
it reports the worst |s| after the predicted reaching time against s*, the worst |e| after
the predicted settling time against the |e| bound, the worst |e| at any time against the
invariant region, the peak torque against the effort limits, the largest |Δu| measured in
closed loop against Δ̄ (the bound's conservatism is Δ̄ ÷ that), and divergences.

Δu is measured exactly at each control instant: with the logged state (q_k, v_k) and
torque τ_k, Δu_k = ABA_plant(q_k, v_k, τ'_k + τ_ext(t_k) + τ_f(v_k)) − ABA_nominal(q_k, v_k,
τ'_k), τ' = τ − τ_feed the torque less the URDF's joint dynamics the law fed forward
(``joint_dynamics``, at the surface's velocity v_r), τ_f the run's own friction: a_cmd =
M̂⁻¹(τ' − n̂) is the nominal model's forward dynamics of τ'. The plant's URDF joint dynamics
are left out with the feed: what the feed leaves of them, −b (v − v_r) − F_c (tanh(v/v_s) −
tanh(v_r/v_s)), opposes every joint's motion off its surface (it damps s) and is not part of
the Δu the switching must dominate. On a robot without URDF damping or friction τ' = τ.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..checks import jsonable
from ..exceptions import InvalidInputError, SimulationDivergedError
from ..model.configuration import AngleChart
from ..sim.batched import simulate_batch
from ..sim.disturbance import ConstantTorque, Friction, MeasurementNoise, SinusoidTorque, SumTorque
from ..sim.forces import plant_friction_rows
from ..sim.loop import simulate
from ..sim.metrics import metrics
from ..study.engines import ProcessEngine, SerialEngine, default_workers, worker_shared


@dataclass
class VerifyReport:
    """What ``verify`` found, per joint (arrays of length nv) and overall.

    Attributes:
        runs, diverged: runs made, and how many diverged.
        worst_s: the largest |s| after the reaching time, over the runs.
        s_ultimate: the design's bound on it.
        worst_e: the largest |e| after the settling time, over the runs [rad].
        e_ultimate: the design's bound on it [rad].
        worst_e_any: the largest |e| at any time [rad], against ``e_region``.
        peak_torque: the largest |τ| [N m], against ``effort_limit``.
        max_delta_u: the largest |Δu| measured in closed loop [rad/s^2], against ``delta_u``.
        region_exits: runs whose state left the region the bound was computed on.
        checked: the run was long enough to check s (and e) after their times.
        failures: the reasons the verification failed (empty: passed).
        worst_runs: per joint, the index of the run with the largest |s| after reaching.
        rows: one summary per run (parameters, worst values, and the run's IAE, effort,
            torque variation and high-frequency share of torque power summed or maxed over
            joints: :func:`nftsmc_pin.sim.metrics.metrics`).
    """

    runs: int
    diverged: int
    worst_s: np.ndarray
    s_ultimate: np.ndarray
    worst_e: np.ndarray
    e_ultimate: np.ndarray
    worst_e_any: np.ndarray
    e_region: np.ndarray
    peak_torque: np.ndarray
    effort_limit: np.ndarray
    max_delta_u: np.ndarray
    delta_u: np.ndarray
    region_exits: int
    checked: np.ndarray
    worst_runs: np.ndarray
    failures: list = field(default_factory=list)
    rows: list = field(default_factory=list, repr=False)

    @property
    def passed(self) -> bool:
        """True when no run broke the guarantee."""
        return not self.failures

    @property
    def conservatism(self) -> np.ndarray:
        """Δ̄ ÷ the largest |Δu| measured, per joint (>= 1 when the bound held)."""
        return self.delta_u / np.maximum(self.max_delta_u, 1e-300)

    def median(self, key: str) -> float:
        """The median of a per-run figure over the finished runs.

        ``key`` is ``"iae"``, ``"effort"``, ``"torque_variation"`` or ``"high_frequency_share"``.
        """
        values = [r[key] for r in self.rows if not r["diverged"]]
        return float(np.median(values)) if values else math.nan

    def to_dict(self) -> dict:
        """JSON-able data (the ``verify`` entry of a design's JSON), without the run rows."""
        names = [n for n in self.__dataclass_fields__ if n != "rows"]
        medians = {key: self.median(key) for key in ("iae", "effort", "torque_variation",
                                                     "high_frequency_share")}
        return jsonable({**{n: getattr(self, n) for n in names}, "passed": self.passed,
                         "conservatism": self.conservatism, "median": medians})

    def summary(self) -> str:
        """A few lines: worst values against bounds, and the verdict."""
        def row(values, fmt="{:.4g}"):
            return "[" + ", ".join(fmt.format(float(x)) for x in np.atleast_1d(values)) + "]"

        lines = [f"verify: {self.runs} runs ({self.diverged} diverged, {self.region_exits} left "
                 "the region)",
                 f"  worst |s| after reaching {row(self.worst_s)}  vs s* {row(self.s_ultimate)}",
                 f"  worst |e| after settling {row(self.worst_e)}  vs {row(self.e_ultimate)}",
                 f"  worst |e| at any time    {row(self.worst_e_any)}  vs {row(self.e_region)}",
                 f"  peak |τ| [N m]           {row(self.peak_torque, '{:.1f}')}",
                 f"  max |Δu| measured        {row(self.max_delta_u)}  vs Δ̄ "
                 f"{row(self.delta_u)} (Δ̄ ÷ max {row(self.conservatism, '{:.2f}')})"]
        lines.append("  verdict: " + ("PASSED" if self.passed
                                      else "FAILED: " + "; ".join(self.failures)))
        return "\n".join(lines)


def draw_runs(design, n: int, seed: int, runs_per_plant: int = 8) -> list[dict]:
    """The ``n`` run specifications, in groups that share a plant (mass scale and payload).

    The first groups are the budget's vertices (extreme masses and payload, the highest
    friction, the external torque at a corner of its box held constant, the initial error
    at a corner, a new corner per run), then plants drawn uniformly inside the budget, whose
    runs draw their friction, initial error and a constant-plus-sine external torque
    (|τ_ext,i| <= d_i) uniformly. Up to ``runs_per_plant`` runs share a plant, fewer when
    needed to reach every vertex; a group runs as one batch (``simulate_batch``).
    """
    budget, model = design.budget, design.model
    nv = model.nv
    rng = np.random.default_rng(seed)
    d = budget.per_joint("disturbance", nv)
    e0, ed0 = budget.per_joint("initial_error", nv), budget.per_joint("initial_rate", nv)
    vertices = budget.vertices(model, rng)
    per_plant = max(1, min(runs_per_plant, n // len(vertices)))
    specs = []
    for index in range(n):
        group = index // per_plant
        if group < len(vertices):
            params = vertices[group]
            viscous, coulomb = budget.sample_friction(nv, rng, vertex=True)
            signs = rng.choice((-1.0, 1.0), size=(3, nv))
            constant, amplitude, frequency = signs[0] * d, np.zeros(nv), np.ones(nv)
            e_init, ed_init = signs[1] * e0, signs[2] * ed0
            kind = "vertex"
        else:
            if index % per_plant == 0:
                interior = budget.sample_parameters(model, 1, rng)[0]
            params = interior
            viscous, coulomb = budget.sample_friction(nv, rng)
            share = rng.random(nv)
            constant = share * d * rng.uniform(-1, 1, nv)
            amplitude = (1 - share) * d * rng.uniform(-1, 1, nv)
            frequency = rng.uniform(0.1, 5.0, nv)
            e_init, ed_init = rng.uniform(-1, 1, nv) * e0, rng.uniform(-1, 1, nv) * ed0
            kind = "interior"
        specs.append({"index": index, "group": group, "kind": kind, "parameters": params,
                      "viscous": viscous, "coulomb": coulomb, "constant": constant,
                      "amplitude": amplitude, "frequency": frequency, "e0": e_init,
                      "ed0": ed_init, "noise_seed": int(rng.integers(2**31))})
    return specs


def run_conditions(spec: dict, design):
    """(disturbance, friction, noise, q0, v0) of one run specification of :func:`draw_runs`."""
    budget = design.budget
    disturbance = SumTorque([ConstantTorque(spec["constant"]),
                             SinusoidTorque(spec["amplitude"], spec["frequency"])])
    friction = Friction(viscous=spec["viscous"], coulomb=spec["coulomb"])
    noise = (MeasurementNoise(budget.noise_q, budget.noise_v, spec["noise_seed"])
             if budget.noise_q or budget.noise_v else None)
    q_ref0, v_ref0, _ = design.reference.at(design.model, 0.0)
    q0 = pin.integrate(design.model, q_ref0, spec["e0"])  # q_ref0 + e0 on vector spaces
    return disturbance, friction, noise, q0, v_ref0 + spec["ed0"]


def run_group(specs: list[dict], design=None) -> list[dict]:
    """The runs of one plant, advanced together by the batched simulator.

    On a model with continuous joints (which the batched engine does not take), one by one
    by ``simulate``.

    ``design`` None: the design the worker process was given (:func:`worker_shared`).
    """
    design = design if design is not None else worker_shared()
    plant = design.budget.plant(design.model, specs[0]["parameters"])
    conditions = [run_conditions(spec, design) for spec in specs]
    if plant.nq == plant.nv:
        results = simulate_batch(plant, design.controller(), design.reference,
                                 [c[3] for c in conditions], [c[4] for c in conditions],
                                 design.duration, design.dt,
                                 disturbances=[c[0] for c in conditions],
                                 frictions=[c[1] for c in conditions],
                                 noises=[c[2] for c in conditions], threads=1)
    else:  # continuous joints: the batched engine takes vector spaces only; one run at a time
        results = [_one_run(plant, design, *c) for c in conditions]
    return [_row(spec, result, design, plant, cond[0], cond[1])
            for spec, result, cond in zip(specs, results, conditions, strict=True)]


def _one_run(plant, design, disturbance, friction, noise, q0, v0):
    """One run of :func:`run_group` by ``simulate``: its Result, or the divergence."""
    try:
        return simulate(plant, design.controller(), design.reference, q0, v0, design.duration,
                        design.dt, disturbance=disturbance, friction=friction, noise=noise,
                        joint_dynamics=True)
    except SimulationDivergedError as exc:
        return exc


def _angles(design, result) -> np.ndarray:
    """The run's joint coordinates x (T, nv) of the design's region (its q on vector spaces).

    On continuous joints x = x_ref + e: the reference's unwrapped angles, as the design
    took them, plus the tangent error q ⊖ q_ref.
    """
    chart = AngleChart(design.model)
    if chart.identity:
        return result.q
    return chart.angles(design.reference.sample(design.model, result.t)[0]) + result.e


def _row(spec, result, design, plant, disturbance, friction) -> dict:
    """A run's worst values against the guarantee, Δu measured, and its metrics."""
    model, g = design.model, design.guarantee
    nv = model.nv
    row = {"index": spec["index"], "kind": spec["kind"],
           "parameters": np.asarray(spec["parameters"]).tolist()}
    if isinstance(result, Exception):
        return {**row, "diverged": True, "error": str(result)}
    t = result.t
    s_abs, e_abs = np.abs(result.s), np.abs(result.e)
    worst_s = np.array([s_abs[t >= g.reaching_time[i], i].max(initial=0.0) for i in range(nv)])
    worst_e = np.array([e_abs[t >= g.e_time[i], i].max(initial=0.0) for i in range(nv)])
    # Δu at each instant, exactly: plant forward dynamics minus the nominal one, both of the
    # torque less the URDF joint dynamics the law fed forward; the plant's own URDF joint
    # dynamics out too: what the feed leaves of them opposes the motion off the surface
    ext = disturbance.torque(t, nv)
    v = result.v
    viscous, coulomb, smoothing = plant_friction_rows(plant, friction, joint_dynamics=False)
    tau_f = -viscous * v - coulomb * np.tanh(v / smoothing)  # the run's own friction
    q_t, v_t = np.ascontiguousarray(result.q.T), np.ascontiguousarray(v.T)
    feed = np.zeros_like(result.tau)
    design.controller().add_joint_dynamics(result.v_ref, feed, result.e)
    delta = (pin.abaInParallel(1, pin.ModelPool(plant, 1), q_t, v_t,
                               np.ascontiguousarray((result.tau - feed + ext + tau_f).T))
             - pin.abaInParallel(1, pin.ModelPool(model, 1), q_t, v_t,
                                 np.ascontiguousarray((result.tau - feed).T))).T
    quality = metrics(result)
    x = _angles(design, result)
    region = ((x < g.q_low - 1e-9) | (x > g.q_high + 1e-9)
              | (np.abs(v) > g.v_bound + 1e-9)).any()
    return {**row, "diverged": False, "worst_s": worst_s, "worst_e": worst_e,
            "worst_e_any": e_abs.max(axis=0), "peak_torque": np.abs(result.tau).max(axis=0),
            "max_delta_u": np.abs(delta).max(axis=0), "left_region": bool(region),
            "iae": float(quality.iae.sum()), "effort": float(quality.effort.sum()),
            "torque_variation": float(quality.torque_variation.sum()),
            "high_frequency_share": float(quality.high_frequency_share.max())}


def verify(design, n: int = 200, seed: int = 0, *, workers: int | None = None,
           engine: str = "processes", progress=None) -> VerifyReport:
    """Check ``design``'s guarantee on ``n`` plants inside its budget (vertices first).

    Args:
        design: a :class:`~nftsmc_pin.robust.Design`.
        n: runs (>= 1); the first are the budget's vertices.
        seed: the draws' seed.
        workers: processes (default: the usable cores); each takes a group of runs that
            share a plant and advances them together (``simulate_batch``, one thread).
        engine: "processes" or "serial".
        progress: called as ``progress(done, n)``.

    Returns:
        The :class:`VerifyReport`; ``passed`` is False when any run broke the guarantee.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError(f"verify: n must be an integer >= 1; got {n!r}")
    if engine not in ("processes", "serial"):
        raise InvalidInputError(f"verify: engine must be 'processes' or 'serial'; got {engine!r}")
    specs = draw_runs(design, n, seed)
    groups: dict[int, list] = {}
    for spec in specs:
        groups.setdefault(spec["group"], []).append(spec)
    workers = workers or default_workers()
    use_processes = engine == "processes" and workers > 1 and len(groups) > 1
    pool = ProcessEngine(workers, shared=design) if use_processes else SerialEngine()
    run = run_group if use_processes else functools.partial(run_group, design=design)
    rows = []
    try:
        for group_rows in pool.imap_unordered(run, list(groups.values())):
            rows.extend(group_rows)
            if progress is not None:
                progress(len(rows), n)
    finally:
        pool.close()
    rows.sort(key=lambda r: r["index"])
    return _report(design, rows)


def _report(design, rows: list[dict]) -> VerifyReport:
    g = design.guarantee
    nv = design.model.nv
    done = [r for r in rows if not r["diverged"]]

    def worst(key):
        return (np.max([r[key] for r in done], axis=0) if done else np.full(nv, math.nan))

    worst_s, worst_e = worst("worst_s"), worst("worst_e")
    worst_runs = (np.array([done[i]["index"] for i in np.argmax([r["worst_s"] for r in done],
                                                                 axis=0)])
                  if done else np.full(nv, -1))
    report = VerifyReport(
        runs=len(rows), diverged=len(rows) - len(done), worst_s=worst_s,
        s_ultimate=g.s_ultimate, worst_e=worst_e, e_ultimate=g.e_ultimate,
        worst_e_any=worst("worst_e_any"), e_region=g.e_region, peak_torque=worst("peak_torque"),
        effort_limit=g.effort_limit, max_delta_u=worst("max_delta_u"), delta_u=g.delta_u,
        region_exits=sum(r.get("left_region", False) for r in done),
        checked=(g.reaching_time < design.duration) & (g.e_time < design.duration),
        worst_runs=worst_runs, rows=rows)
    failures = report.failures
    if report.diverged:
        failures.append(f"{report.diverged} run(s) diverged")
    if done:
        for name, value, limit in (("|s| after reaching", worst_s, g.s_ultimate),
                                   ("|e| after settling", worst_e, g.e_ultimate),
                                   ("|e| at any time", report.worst_e_any, g.e_region),
                                   ("|Δu| (the sampled bound)", report.max_delta_u, g.delta_u),
                                   ("peak torque", report.peak_torque, g.effort_limit)):
            bad = value > limit * (1 + 1e-9)
            if bad.any():
                failures.append(f"{name} exceeded on joints {np.flatnonzero(bad).tolist()} "
                                f"(worst {np.round(value[bad], 6).tolist()} > "
                                f"{np.round(limit[bad], 6).tolist()})")
    if not report.checked.all():
        failures.append("the run is shorter than the predicted reaching or settling time on "
                        f"joints {np.flatnonzero(~report.checked).tolist()}: nothing checked")
    if report.region_exits:
        failures.append(f"{report.region_exits} run(s) left the region the bound covers")
    return report
