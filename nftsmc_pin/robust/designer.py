r"""Robust gains from an uncertainty budget, and the guarantee they carry.

:func:`design` bounds the lumped uncertainty Δu (:mod:`.bound`) over the budget and the
invariant region of the law (:mod:`.laws`), chooses the switching gain above the bound
(the paper's ρ > ‖Δu‖, with a fixed point because Δu grows with a_cmd, which grows with
the switching gain), and states per joint what that buys: the reaching condition, the
ultimate bound s* on |s| and the time to reach it, the resulting bound on |e|, the
sampled-data condition at dt, and the peak torque against the URDF's effort limits.
docs/design.md gives the derivations.
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np
import pinocchio as pin

from ..checks import flag, positive_number
from ..controllers import kernels, layout
from ..exceptions import DesignError, InvalidInputError
from ..model.configuration import AngleChart
from ..model.dynamics import joint_of_dof
from ..sim.reference import Reference, SinusoidReference
from . import fit, laws
from .bound import DeltaBound, compute_bound, local_ascent, tube_torque
from .budget import Uncertainty
from .guarantee import Design, Guarantee

#: The band |s| <= s* the first pass assumes after reaching, as a share of the initial
#: |s|, and the factor on a found s* that the next pass assumes when it was more.
SETTLED_GUESS, SETTLED_GROWTH = 0.25, 1.25
#: The iterations of the switching gain's fixed point, and the gain past which it stops
#: [rad/s^2] (a joint asked for 1e9 rad/s^2 within one period is beyond any actuator).
MAX_ITERATIONS, MAX_GAIN = 1000, 1e9


def default_reference(model: pin.Model, budget: Uncertainty) -> SinusoidReference:
    """0.2 rad sinusoids at 0.25 Hz around the middle of the region's joint box, phased.

    A joint whose box has no end (a continuous joint) is centred on its neutral angle.
    """
    lo, hi = budget.q_box(model)
    nv = model.nv
    bounded = np.isfinite(lo) & np.isfinite(hi)
    middle = 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0))
    return SinusoidReference(offset=middle, amplitude=0.2, frequency=0.25,
                             phase=np.linspace(0.0, np.pi, nv, endpoint=False))


def design(model: pin.Model, law: str, budget: Uncertainty, *, dt: float,
           reference: Reference | None = None, duration: float = 4.0, bandwidth: float = 5.0,
           margin: float = 0.2, sampling_ratio: float = 0.5, j: int | None = None,
           tolerance: float = 0.1, n_states: int = 2000, n_interior: int = 8, seed: int = 0,
           strict: bool = False, fit_limits: bool = False, fit_choices=None,
           boundary_layer: bool = False) -> Design:
    r"""Gains of ``law`` robust to ``budget``, and what they guarantee.

    Args:
        model: the nominal model: vector-space and continuous joints (a continuous joint's
            region is sampled in its angle, :class:`~nftsmc_pin.model.configuration.AngleChart`).
        law: "nftsmc", "smc" or "tsmc".
        budget: the :class:`~nftsmc_pin.robust.Uncertainty`.
        dt: the control period [s].
        reference: the trajectory designed for (default :func:`default_reference`).
        duration: the run length of ``verify`` and of the reference's bounds [s].
        bandwidth: ω [rad/s], the speed of the sliding surface (:func:`.laws.surface_gains`).
        margin: m, the switching gain is (1 + m) times the bound (NFTSMC: ρ = Δ̄_sd, δ = m Δ̄_sd).
        sampling_ratio: r = dt K/φ of SMC and TSMC (their layer φ = dt K / r), <= 1.
        j: NFTSMC's sign order: None (the exact sign, for which the analysis holds) or an
            even order (the paper's smooth sign: the reaching analysis is then lost).
        tolerance: the ultimate bounds are approached, not reached: s* and |e| are stated
            (1 + tolerance) above their limits.
        n_states: states sampled in the region for the bound.
        n_interior: plants drawn inside the budget's box besides its vertices.
        seed: the sampling seed.
        strict: raise :class:`~nftsmc_pin.exceptions.DesignError` instead of returning a
            design whose guarantee is partly lost.
        fit_limits: when the stated peak torque exceeds the effort limits, search a slower
            surface and a smaller margin, then the largest share of the budget, for a design
            within them (:mod:`.fit`; ``info["fit"]`` says what was changed).
        fit_choices: with ``fit_limits``, the (bandwidth, margin) factors tried, in order
            (None: :data:`.fit.CHOICES`).
        boundary_layer: NFTSMC with the exact sign only: give its switching term a boundary
            layer φ at its sampled band (:meth:`_Designing._nftsmc_bounds`), the default
            gains' choice; the other gains are the layer-free design's.

    Returns:
        The :class:`Design`.

    Raises:
        DesignError: no gains can dominate the budget (the a_cmd-proportional part of Δu is
            too large: ρ((1+m) Ē) >= 1), or with ``strict``, a lost guarantee.
        InvalidInputError: bad arguments (unknown law, dt, a malformed budget).
    """
    _check_arguments(model, law, budget, dt, duration, bandwidth, margin, tolerance,
                     sampling_ratio, j)
    strict, fit_limits = flag("design", "strict", strict), flag("design", "fit_limits",
                                                                 fit_limits)
    boundary_layer = flag("design", "boundary_layer", boundary_layer)
    if boundary_layer and (law != "nftsmc" or j is not None):
        raise InvalidInputError("design: boundary_layer applies to nftsmc with the exact sign "
                                f"(j=None) only; got {law} with j = {j!r}")
    if fit_limits:
        options = {"dt": dt, "reference": reference, "duration": duration,
                   "bandwidth": bandwidth, "margin": margin, "sampling_ratio": sampling_ratio,
                   "j": j, "tolerance": tolerance, "n_states": n_states,
                   "n_interior": n_interior, "seed": seed, "boundary_layer": boundary_layer}
        found = fit.fit_limits(design, model, law, budget, options,
                               fit.CHOICES if fit_choices is None else fit_choices)
        if strict and found.guarantee.lost:
            raise DesignError("design: the guarantee is lost on this budget: "
                              + "; ".join(found.guarantee.lost))
        return found
    started = time.perf_counter()
    run = _Designing(model, law, budget, dt=dt, reference=reference, duration=duration,
                     bandwidth=bandwidth, margin=margin, sampling_ratio=sampling_ratio, j=j,
                     tolerance=tolerance, n_states=n_states, n_interior=n_interior, seed=seed,
                     boundary_layer=boundary_layer)
    run.iterate()
    guarantee = run.guarantee()
    info = run.summary_info(time.perf_counter() - started)
    if strict and guarantee.lost:
        raise DesignError("design: the guarantee is lost on this budget: "
                          + "; ".join(guarantee.lost))
    final = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in run.gains.items()}
    return Design(law=law, model=model, budget=budget, gains=final, guarantee=guarantee, dt=dt,
                  duration=duration, reference=run.reference, bound=run.bound, info=info)


def _check_arguments(model, law, budget, dt, duration, bandwidth, margin, tolerance,
                     sampling_ratio, j) -> None:
    """Refuse what :func:`design` cannot design for, naming the argument."""
    if law not in laws.LAWS:
        raise InvalidInputError(f"design: law must be one of {laws.LAWS}; got {law!r}")
    if not isinstance(model, pin.Model):
        raise InvalidInputError(f"design: model must be a pinocchio.Model; got "
                                f"{type(model).__name__}")
    AngleChart(model, "design")  # refuses spherical, planar and free joints, named
    if not isinstance(budget, Uncertainty):
        raise InvalidInputError(f"design: budget must be an Uncertainty; got "
                                f"{type(budget).__name__}")
    for name, value in (("dt", dt), ("duration", duration), ("bandwidth", bandwidth),
                        ("margin", margin), ("tolerance", tolerance),
                        ("sampling_ratio", sampling_ratio)):
        positive_number("design", name, value)
    if sampling_ratio > 1:
        raise InvalidInputError(f"design: sampling_ratio must be <= 1 (the analysis of the "
                                f"sampled boundary layer); got {sampling_ratio!r}")
    if law != "nftsmc" and j is not None:
        raise InvalidInputError(f"design: j applies to nftsmc only; got j = {j!r} for {law}")
    budget.check(model)
    steps = round(duration / dt)
    if steps < 2 or abs(steps * dt - duration) > 1e-9 * duration:
        raise InvalidInputError(f"design: duration ({duration} s) must be a whole number (>= 2) "
                                f"of control periods dt ({dt} s)")


class _Designing:
    """One design in progress: its fixed inputs, the gains it builds and what it finds.

    :meth:`iterate` widens the band of |s| until the ultimate bound s* lies inside it (at
    most six times): per pass, the invariant region of the band (:meth:`_region`), the bound
    Δ̄ on it (:func:`~.bound.compute_bound`), the law's fixed part of a_cmd, the switching
    gain as a fixed point (:meth:`_fixed_point`), and the law's ultimate bounds
    (:meth:`_nftsmc_bounds`, :meth:`_layer_bounds`).
    """

    def __init__(self, model, law, budget, *, dt, reference, duration, bandwidth, margin,
                 sampling_ratio, j, tolerance, n_states, n_interior, seed, boundary_layer=False):
        self.boundary_layer = boundary_layer
        self.model, self.law, self.budget, self.nv = model, law, budget, model.nv
        self.dt, self.duration, self.bandwidth, self.margin = dt, duration, bandwidth, margin
        self.sampling_ratio, self.j, self.tolerance = sampling_ratio, j, tolerance
        self.n_states, self.n_interior, self.seed = n_states, n_interior, seed
        self.reference = reference if reference is not None else default_reference(model, budget)
        t = np.arange(round(duration / dt) + 1) * dt
        q_ref, v_ref, a_ref = self.reference.sample(model, t)
        self.chart = AngleChart(model)
        self.q_ref = self.chart.angles(q_ref)  # q_ref itself on vector-space models
        self.v_ref, self.a_ref = v_ref, a_ref
        self.ref_v = np.abs(v_ref).max(axis=0)
        self.ref_a = np.abs(a_ref).max(axis=0)
        self.ref_jerk = np.abs(np.diff(a_ref, axis=0)).max(axis=0) / dt
        self.box_lo, self.box_hi = budget.q_box(model)
        self.e0 = budget.per_joint("initial_error", self.nv)
        self.ed0 = budget.per_joint("initial_rate", self.nv)
        self.gains = laws.surface_gains(law, bandwidth, self.e0, j)
        self.s_initial = (laws.surface_parts(law, self.gains, self.e0, "e")
                          + laws.surface_parts(law, self.gains, self.ed0, "ed"))
        # R of |g(ė)| <= S + R: from rest (ė(0) = 0) and while |s| reaches the band, s keeps
        # its sign and so does e, so |g(ė)| = |s − f(e)| <= S; once in it, |s| <= s* gives
        # |g(ė)| <= S + s*. The general bound R = S where ė(0) != 0 or the sign is smooth.
        self.rate_extra = np.where((self.ed0 > 0) | (law == "nftsmc" and j is not None),
                                   np.inf, 0.0)
        self.s_settled = SETTLED_GUESS * self.s_initial  # s* assumed; checked by each pass
        self.notes, self.lost = [], []
        self.bound = self.region = self.e_floor = None
        self.ascended = False

    # -- the passes -------------------------------------------------------------------------
    def iterate(self) -> None:
        """Widen the band of |s| until s* lies inside it; the last pass's findings are kept."""
        law, s_band = self.law, self.s_initial.copy()
        for outer in range(6):
            e_region, ed_region = self._region(s_band)
            provisional, a_fixed = self._fixed_part(e_region, ed_region, s_band)
            switching, delta, effective = self._fixed_point(a_fixed, e_region, ed_region)
            if not self.ascended:
                q_lo, q_hi, v_bound = self.region
                local_ascent(self.model, self.budget, self.bound,
                             self.ref_a + a_fixed + switching, q_lo, q_hi, v_bound,
                             seed=self.seed + 1)
                self.ascended = True
                switching, delta, effective = self._fixed_point(a_fixed, e_region, ed_region)
            kappa_lo, kappa_hi = self.bound.kappa_range
            self.a_law = a_fixed + switching
            self.a_total = self.ref_a + self.a_law
            if law == "nftsmc":
                found = self._nftsmc_bounds(switching, effective, ed_region, kappa_hi)
            else:
                found = self._layer_bounds(switching, effective, kappa_lo, kappa_hi)
            e_ultimate = (1 + self.tolerance) * laws.inverse(law, self.gains,
                                                             found["s_ultimate"], "e", self.nv)
            if law == "tsmc":
                self.e_floor = np.maximum(e_ultimate / (1 + self.tolerance),
                                          provisional.gains["eps"])
            self.found = {**found, "delta_u": delta, "delta_u_sd": effective,
                          "switching": switching, "e_ultimate": e_ultimate,
                          "e_region": e_region, "ed_region": ed_region}
            s_ultimate = found["s_ultimate"]
            if self._consistent(s_ultimate, s_band) or outer == 5:
                if not self._consistent(s_ultimate, s_band):
                    self.lost.append("region: s* still grew out of the band |s| <= S after 6 "
                                     "passes; the bound was computed on the last pass's band")
                break
            if law == "nftsmc" and self.j is not None:  # no bound to widen the region with
                self.lost.append(
                    f"region: the paper's-model band s* = {np.round(s_ultimate, 4).tolist()}"
                    f" exceeds the initial |s| {np.round(self.s_initial, 4).tolist()}; the "
                    "bound was computed on the initial error's region only")
                break
            s_band = np.maximum(s_band, s_ultimate)  # the band is wider than the initial |s|
            self.s_settled = np.maximum(self.s_settled, SETTLED_GROWTH * s_ultimate)

    def _rate_rest(self, s_band) -> np.ndarray:
        """R in |g(ė)| <= S + R, the rate bound of the band |s| <= S (see :meth:`_region`)."""
        return np.minimum(s_band, np.maximum(self.s_settled, self.rate_extra))

    def _consistent(self, s_ultimate, s_band) -> bool:
        """Whether s* lies in the band, and within the |s| the rate bound assumed after reaching."""
        rest = self._rate_rest(s_band)
        inside = s_ultimate <= s_band * (1 + 1e-9)
        settled = (s_ultimate <= rest * (1 + 1e-9)) | (rest >= s_band)
        return bool((inside & settled).all())

    def _region(self, s_band):
        """The invariant bounds on |e| and |ė| of the band, and the bound Δ̄ on its region.

        Δ̄ is sampled anew when the region grew out of the last one (with room to spare).
        """
        law, gains, nv = self.law, self.gains, self.nv
        e_region = laws.inverse(law, gains, s_band, "e", nv)
        ed_region = laws.inverse(law, gains, s_band + self._rate_rest(s_band), "ed", nv)
        for part, limit in (("e", e_region), ("ed", ed_region)):
            if not laws.increasing(law, gains, limit, part):
                raise DesignError(f"design: the {law} surface is not increasing in |{part}| on "
                                  "the region, so |s| does not confine the error")
        q_lo = np.maximum(self.box_lo, self.q_ref.min(axis=0) - e_region)
        q_hi = np.minimum(self.box_hi, self.q_ref.max(axis=0) + e_region)
        v_bound = self.ref_v + ed_region
        region = self.region
        inside = region is not None and ((q_lo >= region[0] - 1e-12).all()
                                         and (q_hi <= region[1] + 1e-12).all()
                                         and (v_bound <= region[2] + 1e-12).all())
        if not inside:
            if region is not None:  # the band grew: sample a region with room to spare
                grow = 0.25 * e_region
                q_lo = np.maximum(self.box_lo, q_lo - grow)
                q_hi = np.minimum(self.box_hi, q_hi + grow)
                v_bound = v_bound + 0.25 * ed_region
            self.region = (q_lo, q_hi, v_bound)
            self.bound, _ = compute_bound(self.model, self.budget, q_lo, q_hi, v_bound,
                                          n_states=self.n_states, n_interior=self.n_interior,
                                          seed=self.seed)
            self.ascended = False
        return e_region, ed_region

    def _fixed_part(self, e_region, ed_region, s_band):
        """The law without its switching gain, and the bound on its |a_cmd − a_ref|."""
        law, gains, model = self.law, self.gains, self.model
        cls = laws.controller_class(law)
        if law == "nftsmc":
            g_max = gains["k2"] * gains["beta"] * ed_region ** (gains["beta"] - 1)
            gains["K"] = np.minimum(self.bandwidth / (gains["k2"] * gains["beta"]),
                                    0.5 / (g_max * self.dt))
            provisional = cls(model, **{**gains, "rho": 0.0, "delta": 0.0})
        else:
            provisional = cls(model, **{**gains, "K": 0.0, "phi": 1.0})
        a_fixed = laws.law_bound(law, provisional, e_region, ed_region, s_band)
        if law == "tsmc":
            self.e_floor = 0.1 * e_region if self.e_floor is None else self.e_floor
            self.e_floor = np.maximum(self.e_floor, provisional.gains["eps"])
        return provisional, a_fixed

    def _sampled(self, a_law, delta, e_region, ed_region):
        """The sampled-data perturbation of ṡ's bracket over one period [rad/s^2]."""
        law, gains, dt, ref_jerk = self.law, self.gains, self.dt, self.ref_jerk
        accel = a_law + delta + dt * ref_jerk  # |ë| within a period
        if law == "smc":
            return dt * (ref_jerk + gains["lam"] * accel)
        if law == "tsmc":
            alpha, beta, e_floor = gains["alpha"], gains["beta"], self.e_floor
            return dt * (ref_jerk + alpha * beta * e_floor ** (beta - 1) * accel
                         + alpha * beta * (1 - beta) * e_floor ** (beta - 2) * ed_region**2)
        k1, k2, gamma, beta = gains["k1"], gains["k2"], gains["gamma"], gains["beta"]
        hold_e = ((dt * ed_region) ** (gamma - 1) if np.all(gamma <= 2)
                  else (gamma - 1) * e_region ** (gamma - 2) * dt * ed_region)
        return dt * ref_jerk + (2 ** (beta - 1) * (dt * accel) ** (2 - beta)
                                * (1 + k1 * gamma * e_region ** (gamma - 1))
                                + ed_region ** (2 - beta) * k1 * gamma * hold_e) / (k2 * beta)

    def _fixed_point(self, a_fixed, e_region, ed_region):
        """σ = (1 + m) Δ_eff(σ): the switching gain over the perturbation it must beat."""
        bound, margin, ref_a = self.bound, self.margin, self.ref_a
        if bound.kappa.min() <= 0:
            raise DesignError("design: on some sampled plant (M⁻¹M̂)_ii <= 0: the plant "
                              "turns a joint's own command around, no sliding-mode gain "
                              "can help; narrow the budget")
        switching = new = previous = np.zeros(self.nv)  # previous: the one before
        for _ in range(MAX_ITERATIONS):
            a_law = a_fixed + switching
            with np.errstate(over="ignore", invalid="ignore"):  # a gain running away: below
                delta = bound.value(ref_a + a_law)  # the bound on |Δu|
                extra = self._sampled(a_law, delta, e_region, ed_region)
                effective = bound.effective(ref_a + a_fixed, switching, extra)
                new = (1 + margin) * effective
            if not np.isfinite(new).all() or new.max() > MAX_GAIN:
                break
            if np.abs(new - switching).max() <= 1e-8 * (1 + new.max()):
                return new, delta, effective
            previous, switching = switching, new
        else:  # no settling: the last change is the one between the last two
            raise self._no_fixed_point(previous, new)
        raise self._no_fixed_point(switching, new)

    def _no_fixed_point(self, last, new) -> DesignError:
        """Why σ = (1 + m) Δ_eff(σ) has no solution, as its iteration found it.

        The coupling (spectral radius >= 1), else the sampled-data term outgrowing the gain
        (past :data:`MAX_GAIN`), else no settling; each named with its figure.
        """
        radius = _coupling_radius(self.bound, self.margin)
        if radius >= 1:
            return DesignError(
                "design: no switching gain dominates this budget: the coupling of the joints' "
                f"switching terms through M⁻¹M̂ − I grows faster than the gains (spectral "
                f"radius {radius:.3g}, needs < 1); narrow the mass or payload range, lower "
                "margin, or use a nominal model nearer the plant")
        if not np.isfinite(new).all() or new.max() > MAX_GAIN:
            dof = int(np.argmax(np.where(np.isfinite(new), new, np.inf)))
            joint = self.model.names[joint_of_dof(self.model, dof)]
            return DesignError(
                f"design: no switching gain dominates this budget: the gain it needs runs past "
                f"{MAX_GAIN:.0e} rad/s^2 on joint {joint!r} (the "
                f"perturbation of one sampling period dt = {self.dt:g} s grows with the gain "
                f"faster than the gain; the joints' coupling, spectral radius {radius:.3g}, "
                f"is not the cause); shorten dt, narrow the budget, or lower margin")
        return DesignError(
            f"design: the switching gain did not settle in {MAX_ITERATIONS} iterations (last "
            f"change {np.abs(new - last).max():.3g} rad/s^2 on {new.max():.3g}); lower margin "
            "or narrow the budget")

    # -- the laws' ultimate bounds ------------------------------------------------------------
    def _nftsmc_bounds(self, switching, effective, ed_region, kappa_hi) -> dict:
        """NFTSMC's ρ, δ, sampled-data figure, s* and reaching time (an estimate)."""
        gains, dt = self.gains, self.dt
        gains["rho"], gains["delta"] = effective.copy(), self.margin * effective
        g_max = gains["k2"] * gains["beta"] * ed_region ** (gains["beta"] - 1)
        sampling = g_max * dt * gains["K"] * kappa_hi
        if self.j is None:
            s_ultimate = g_max * dt * kappa_hi * (switching + effective)
            if self.boundary_layer:
                gains["phi"] = s_ultimate = _layer(g_max * dt * kappa_hi, switching, gains["K"],
                                                   s_ultimate)
                sampling = sampling + g_max * dt * kappa_hi * switching / s_ultimate
        else:
            s_ultimate = _paper_model_band(switching, gains["K"], self.j, effective)
        controller = laws.controller_class(self.law)(self.model, **gains)
        reaching_time = _reaching_estimate(controller, self.e0, self.ed0, effective,
                                           s_ultimate, dt, self.duration)
        return {"sampling": sampling, "sampling_ok": sampling <= 1.0,
                "reaching": switching > effective, "s_ultimate": s_ultimate,
                "reaching_time": reaching_time}

    def _layer_bounds(self, switching, effective, kappa_lo, kappa_hi) -> dict:
        """SMC's and TSMC's K, φ, sampled-data figure, s* and reaching time."""
        dt, tolerance, ratio = self.dt, self.tolerance, self.sampling_ratio
        K = switching
        phi = dt * K / ratio
        self.gains["K"], self.gains["phi"] = K.copy(), phi
        s_inf = phi * effective / K
        s_ultimate = (1 + tolerance) * s_inf
        sampling = ratio * kappa_hi  # the plant's dt κ K/φ, at its largest
        rate = kappa_lo * np.maximum(K - effective, 1e-300)
        t_out = np.maximum(0.0, self.s_initial - phi) / rate
        contraction = 1 - kappa_lo * ratio
        inside = phi > s_ultimate
        with np.errstate(divide="ignore", invalid="ignore"):
            steps_in = np.where(
                inside, np.ceil(np.log(tolerance * s_inf / np.maximum(phi - s_inf, 1e-300))
                                / np.log(np.maximum(contraction, 1e-300))), 0.0)
        return {"sampling": sampling, "sampling_ok": sampling <= 1.0,
                "reaching": effective < K, "s_ultimate": s_ultimate,
                "reaching_time": t_out + dt * (steps_in + 1)}

    # -- what it all guarantees -------------------------------------------------------------
    def guarantee(self) -> Guarantee:
        """The :class:`~.guarantee.Guarantee` of the last pass, with what is lost and why."""
        found, law = self.found, self.law
        e_time = found["reaching_time"] + laws.settle_time(
            law, self.gains, found["s_ultimate"], found["e_region"], found["e_ultimate"],
            self.nv)
        self.peak = tube_torque(self.model, self.chart, (self.q_ref, self.v_ref, self.a_ref),
                                found["e_region"], found["ed_region"], self.a_law,
                                n_states=max(self.n_states, 2000), seed=self.seed + 2)
        effort = np.array(self.model.effortLimit, dtype=float)
        self.effort = np.where(effort > 0, effort, np.inf)
        q_lo, q_hi, v_bound = self.region
        return Guarantee(
            delta_u=found["delta_u"], delta_u_sd=found["delta_u_sd"],
            switching=found["switching"], reaching=found["reaching"],
            s_ultimate=found["s_ultimate"], reaching_time=found["reaching_time"],
            e_ultimate=found["e_ultimate"], e_time=e_time, s_initial=self.s_initial,
            e_region=found["e_region"], ed_region=found["ed_region"], q_low=q_lo, q_high=q_hi,
            v_bound=v_bound, sampling=found["sampling"], sampling_ok=found["sampling_ok"],
            peak_torque=self.peak, effort_limit=self.effort, lost=self._losses(),
            notes=self._notes())

    def _losses(self) -> list[str]:
        """Which parts of the guarantee do not hold, and why."""
        found, lost = self.found, self.lost
        reaching, sampling_ok = found["reaching"], found["sampling_ok"]
        if not reaching.all():
            lost.append(f"reaching: switching gain <= Δ̄ + sampling on joints "
                        f"{np.flatnonzero(~reaching).tolist()}")
        if not sampling_ok.all():
            lost.append(f"sampled-data condition fails on joints "
                        f"{np.flatnonzero(~sampling_ok).tolist()}")
        if self.law == "nftsmc" and self.j is not None:
            lost.append(f"reaching analysis: with sign_{self.j} in the surface the law does not "
                        "cancel f'(e)ė (docs/theory.md), so s* here is the paper's model's, not "
                        "a bound")
        too_much = self.peak > self.effort
        if too_much.any():
            lost.append(f"torque: the law may ask {np.round(self.peak[too_much], 1).tolist()} "
                        f"N m on joints {np.flatnonzero(too_much).tolist()}, beyond the effort "
                        f"limits {self.effort[too_much].tolist()} (clipped torques void the "
                        "bound)")
        q_lo, q_hi, _ = self.region
        e_region, box_lo, box_hi, q_ref = found["e_region"], self.box_lo, self.box_hi, self.q_ref
        clipped = (q_lo <= box_lo + 1e-12) & (q_ref.min(axis=0) - e_region < box_lo) | \
                  (q_hi >= box_hi - 1e-12) & (q_ref.max(axis=0) + e_region > box_hi)
        if clipped.any():
            lost.append(f"region: reference ± the error bound leaves the joint box on joints "
                        f"{np.flatnonzero(clipped).tolist()}")
        wraps = self.chart.continuous & (e_region >= np.pi)
        if wraps.any():
            lost.append(f"region: the error bound reaches π on continuous joints "
                        f"{np.flatnonzero(wraps).tolist()}, where q ⊖ q_ref wraps around")
        if not np.isfinite(found["reaching_time"]).all():
            lost.append("reaching time: |s| did not settle within the run in the worst-case "
                        "scalar simulation")
        return lost

    def _notes(self) -> list[str]:
        """How rigorous each part of the guarantee is."""
        notes, bound = self.notes, self.bound
        if self.budget.noise_q or self.budget.noise_v:
            notes.append("measurement noise is simulated by verify but not covered by the bound")
        notes.append(f"Δ̄ is a sampled supremum ({bound.n_plants} plants incl. the budget's "
                     f"vertices, {bound.n_states} states, local ascent gain "
                     f"{np.round(bound.ascent_gain, 4).tolist()}), not a proof")
        if self.law == "tsmc":
            notes.append("TSMC's sampled-data term is evaluated for |e| >= the ultimate error: "
                         "below it |e|^(β−1) is singular and the term is a heuristic")
        if self.law == "nftsmc":
            notes.append("the reaching time is an estimate (worst-case scalar simulation from "
                         "the corners of the initial error with Δu = Δ̄ sign(s)), not a bound")
        return notes

    def summary_info(self, seconds: float) -> dict:
        """How the design was computed (its options, samples, ascent gain, timing)."""
        kappa_lo, kappa_hi = self.bound.kappa_range
        bound = self.bound
        return {"bandwidth": self.bandwidth, "margin": self.margin, "tolerance": self.tolerance,
                "sampling_ratio": self.sampling_ratio if self.law != "nftsmc" else None,
                "seed": self.seed, "plants": bound.n_plants, "states": bound.n_states,
                "ascent_gain": bound.ascent_gain,
                "coupling_radius": _coupling_radius(bound, self.margin),
                "kappa_range": [kappa_lo, kappa_hi], "a_cmd_bound": self.a_total,
                "seconds": seconds}


def _coupling_radius(bound: DeltaBound, margin: float) -> float:
    """Spectral radius of (1 + m) max_samples |E_ik| / κ_i (k != i): the fixed point needs < 1."""
    ratio = bound.e_abs / bound.kappa[:, :, None]
    ratio[:, np.arange(ratio.shape[1]), np.arange(ratio.shape[1])] = 0.0
    return float(np.abs(np.linalg.eigvals((1 + margin) * ratio.max(axis=0))).max())


def _layer(scale, switching, K, band) -> np.ndarray:
    r"""NFTSMC's boundary layer φ: the exact sign's sampled band s*, widened where needed.

    With ``scale`` = Ḡ dt κ_max, σ = ρ + δ and s* = Ḡ dt κ_max (σ + Δ_eff), inside
    |s| <= φ the switching term is linear, −σ s/φ, and over one period
    s_{k+1} = (1 − a κ (σ/φ + K)) s_k + a κ p with 0 <= a <= Ḡ dt and |p| <= Δ_eff; with
    Ḡ dt κ_max (σ/φ + K) <= 1 the factor lies in [0, 1] and |s| <= φ stays so (σ > Δ_eff).
    Outside the layer the term is the exact sign's, whose overshoot is at most s* <= φ. So
    φ = max(s*, Ḡ dt κ_max σ / (1 − Ḡ dt κ_max K)) keeps s* = φ as the ultimate bound.
    """
    room = np.maximum(1.0 - scale * K, 1e-12)
    return np.maximum(band, (1.0 + 1e-9) * scale * switching / room)  # the condition's < 1


def _paper_model_band(switching, K, j, delta_sd) -> np.ndarray:
    """The largest |s| where (ρ+δ) sign_j(s) + K s <= Δ̄ (the paper's model's s*)."""
    from ..controllers.signs import sign_j

    x = np.geomspace(1e-9, 1e6, 20001)[:, None]
    h = switching * sign_j(x, j) + K * x
    below = h <= delta_sd
    band = np.where(below.any(axis=0), x[::-1][np.argmax(below[::-1], axis=0), 0], 0.0)
    return np.where(below[-1], np.inf, band)


def _reaching_estimate(controller, e0, ed0, delta_sd, s_target, dt, duration):
    """The time after which |s| <= s_target in a sampled scalar worst case, per joint [s].

    Per joint, from the four corners (±e0, ±ė0), with ë = a_cmd − a_ref + Δ̄ sign(s) held
    over each period (the disturbance pushing s away from 0): the last instant |s| exceeds
    the target, plus one period; inf if it still does at the end of ``duration``. The
    periods run compiled (:func:`_reaching_loop`) for the library's kernels.
    """
    nv = len(e0)
    corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
    e = np.ascontiguousarray(corners[:, :1] * e0[None, :])
    ed = np.ascontiguousarray(corners[:, 1:] * ed0[None, :])
    out = np.zeros((layout.N_ROWS, 4, nv))
    steps = round(duration / dt)
    kernel, law, gains = controller.batch_kernel()
    target = np.broadcast_to(np.asarray(s_target, dtype=float), (nv,)).copy()
    delta = np.broadcast_to(np.asarray(delta_sd, dtype=float), (nv,)).copy()
    if kernel is kernels.control_batch:
        last = _reaching_loop(law, gains, e, ed, delta, target, float(dt), steps, out)
    else:
        last = _reaching_python(controller, e, ed, delta, target, dt, steps, out)
    return np.where(last >= steps * dt, np.inf, last)


def _reaching_python(controller, e, ed, delta_sd, s_target, dt, steps, out):
    """:func:`_reaching_loop` in Python, for a law whose kernel is not the library's."""
    nv = e.shape[1]
    zeros = np.zeros((1, nv))
    codes, alive = np.zeros(4, dtype=np.int64), np.ones(4, dtype=np.bool_)
    hits, last = np.zeros(4, dtype=np.int64), np.zeros(nv)
    for k in range(steps):
        controller.control_batch(e, zeros, ed, zeros, zeros, out, codes, alive, hits)
        s = out[layout.S]
        last = np.where((np.abs(s) > s_target).any(axis=0), (k + 1) * dt, last)
        acc = out[layout.A_CMD] + delta_sd * np.sign(s)
        e = e + dt * ed + 0.5 * dt * dt * acc
        ed = ed + dt * acc
    return last


def _reaching_loop_source(law, gains, e, ed, delta_sd, s_target, dt, steps, out):
    """The periods of :func:`_reaching_estimate`, compiled: the last instant |s| > target.

    The arithmetic is :func:`_reaching_python`'s, element by element.
    """
    n, nv = e.shape
    zeros = np.zeros((1, nv))
    codes, alive = np.zeros(n, dtype=np.int64), np.ones(n, dtype=np.bool_)
    hits, last = np.zeros(n, dtype=np.int64), np.zeros(nv)
    for k in range(steps):
        kernels.control_batch(law, e, zeros, ed, zeros, zeros, gains, out, codes, alive, hits)
        for i in range(nv):
            for c in range(n):
                if abs(out[layout.S, c, i]) > s_target[i]:
                    last[i] = (k + 1) * dt
                    break
        for c in range(n):
            for i in range(nv):
                acc = out[layout.A_CMD, c, i] + delta_sd[i] * np.sign(out[layout.S, c, i])
                e[c, i] = e[c, i] + dt * ed[c, i] + 0.5 * dt * dt * acc
                ed[c, i] = ed[c, i] + dt * acc
    return last


_reaching_loop_source.__qualname__ = f"_reaching_loop_{kernels._DIGEST}"
_reaching_loop = nb.njit(**layout.OPTIONS)(_reaching_loop_source)
