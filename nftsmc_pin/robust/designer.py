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

import math
import time

import numpy as np
import pinocchio as pin

from ..controllers import layout
from ..exceptions import DesignError, InvalidInputError
from ..sim.reference import Reference, SinusoidReference
from . import laws
from .bound import DeltaBound, compute_bound, local_ascent
from .budget import Uncertainty
from .guarantee import Design, Guarantee


def default_reference(model: pin.Model, budget: Uncertainty) -> SinusoidReference:
    """0.2 rad sinusoids at 0.25 Hz around the middle of the region's joint box, phased."""
    lo, hi = budget.q_box(model)
    nv = model.nv
    return SinusoidReference(offset=0.5 * (lo + hi), amplitude=0.2, frequency=0.25,
                             phase=np.linspace(0.0, np.pi, nv, endpoint=False))


def _check_number(name, value, low=0.0, strict=True):
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or (value <= low if strict else value < low):
        relation = ">" if strict else ">="
        raise InvalidInputError(f"design: {name} must be a finite number {relation} {low:g}; "
                                f"got {value!r}")


def design(model: pin.Model, law: str, budget: Uncertainty, *, dt: float,
           reference: Reference | None = None, duration: float = 4.0, bandwidth: float = 5.0,
           margin: float = 0.2, sampling_ratio: float = 0.5, j: int | None = None,
           tolerance: float = 0.1, n_states: int = 2000, n_interior: int = 8, seed: int = 0,
           strict: bool = False) -> Design:
    r"""Gains of ``law`` robust to ``budget``, and what they guarantee.

    Args:
        model: the nominal model (vector-space joints: nq = nv).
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

    Returns:
        The :class:`Design`.

    Raises:
        DesignError: no gains can dominate the budget (the a_cmd-proportional part of Δu is
            too large: ρ((1+m) Ē) >= 1), or with ``strict``, a lost guarantee.
        InvalidInputError: bad arguments (unknown law, dt, a malformed budget).
    """
    started = time.perf_counter()
    if law not in laws.LAWS:
        raise InvalidInputError(f"design: law must be one of {laws.LAWS}; got {law!r}")
    if not isinstance(model, pin.Model):
        raise InvalidInputError(f"design: model must be a pinocchio.Model; got "
                                f"{type(model).__name__}")
    if model.nq != model.nv:
        raise InvalidInputError("design: the model must have vector-space joints only (nq = nv);"
                                f" got nq = {model.nq}, nv = {model.nv}")
    if not isinstance(budget, Uncertainty):
        raise InvalidInputError(f"design: budget must be an Uncertainty; got "
                                f"{type(budget).__name__}")
    _check_number("dt", dt)
    _check_number("duration", duration)
    _check_number("bandwidth", bandwidth)
    _check_number("margin", margin)
    _check_number("tolerance", tolerance)
    _check_number("sampling_ratio", sampling_ratio)
    if sampling_ratio > 1:
        raise InvalidInputError(f"design: sampling_ratio must be <= 1 (the analysis of the "
                                f"sampled boundary layer); got {sampling_ratio!r}")
    if law != "nftsmc" and j is not None:
        raise InvalidInputError(f"design: j applies to nftsmc only; got j = {j!r} for {law}")
    budget.check(model)
    nv = model.nv
    steps = round(duration / dt)
    if steps < 2 or abs(steps * dt - duration) > 1e-9 * duration:
        raise InvalidInputError(f"design: duration ({duration} s) must be a whole number (>= 2) "
                                f"of control periods dt ({dt} s)")
    reference = reference if reference is not None else default_reference(model, budget)
    t = np.arange(steps + 1) * dt
    q_ref, v_ref, a_ref = reference.sample(model, t)
    ref_v = np.abs(v_ref).max(axis=0)
    ref_a = np.abs(a_ref).max(axis=0)
    ref_jerk = np.abs(np.diff(a_ref, axis=0)).max(axis=0) / dt
    box_lo, box_hi = budget.q_box(model)
    e0, ed0 = budget.per_joint("initial_error", nv), budget.per_joint("initial_rate", nv)
    gains = laws.surface_gains(law, bandwidth, e0, j)
    f = lambda x: laws.surface_parts(law, gains, x, "e")  # noqa: E731
    s_initial = f(e0) + laws.surface_parts(law, gains, ed0, "ed")
    notes, lost = [], []
    info = {"bandwidth": bandwidth, "margin": margin, "tolerance": tolerance,
            "sampling_ratio": sampling_ratio if law != "nftsmc" else None, "seed": seed}

    s_band = s_initial.copy()
    bound = region = None
    e_floor = None
    for _outer in range(6):
        e_region = laws.inverse(law, gains, s_band, "e", nv)
        ed_region = laws.inverse(law, gains, 2 * s_band, "ed", nv)
        for part, limit in (("e", e_region), ("ed", ed_region)):
            if not laws.increasing(law, gains, limit, part):
                raise DesignError(f"design: the {law} surface is not increasing in |{part}| on "
                                  "the region, so |s| does not confine the error")
        q_lo = np.maximum(box_lo, q_ref.min(axis=0) - e_region)
        q_hi = np.minimum(box_hi, q_ref.max(axis=0) + e_region)
        v_bound = ref_v + ed_region
        inside = region is not None and ((q_lo >= region[0] - 1e-12).all()
                                         and (q_hi <= region[1] + 1e-12).all()
                                         and (v_bound <= region[2] + 1e-12).all())
        if not inside:
            if region is not None:  # the band grew: sample a region with room to spare
                grow = 0.25 * e_region
                q_lo = np.maximum(box_lo, q_lo - grow)
                q_hi = np.minimum(box_hi, q_hi + grow)
                v_bound = v_bound + 0.25 * ed_region
            region = (q_lo, q_hi, v_bound)
            bound, _ = compute_bound(model, budget, q_lo, q_hi, v_bound, n_states=n_states,
                                     n_interior=n_interior, seed=seed)
            ascended = False
        q_lo, q_hi, v_bound = region
        if law == "nftsmc":
            g_max = gains["k2"] * gains["beta"] * ed_region ** (gains["beta"] - 1)
            gains["K"] = np.minimum(bandwidth / (gains["k2"] * gains["beta"]), 0.5 / (g_max * dt))
            provisional = laws.controller_class(law)(model, **{**gains, "rho": 0.0, "delta": 0.0})
        else:
            provisional = laws.controller_class(law)(model, **{**gains, "K": 0.0, "phi": 1.0})
        a_fixed = laws.law_bound(law, provisional, e_region, ed_region, s_band)
        if law == "tsmc":
            e_floor = 0.1 * e_region if e_floor is None else e_floor
            e_floor = np.maximum(e_floor, provisional.gains["eps"])

        def sampled(a_law, delta, gains=gains, e_region=e_region, ed_region=ed_region,
                    e_floor=e_floor):
            """The sampled-data perturbation of ṡ's bracket over one period [rad/s^2]."""
            accel = a_law + delta + dt * ref_jerk  # |ë| within a period
            if law == "smc":
                return dt * (ref_jerk + gains["lam"] * accel)
            if law == "tsmc":
                alpha, beta = gains["alpha"], gains["beta"]
                return dt * (ref_jerk + alpha * beta * e_floor ** (beta - 1) * accel
                             + alpha * beta * (1 - beta) * e_floor ** (beta - 2) * ed_region**2)
            k1, k2, gamma, beta = gains["k1"], gains["k2"], gains["gamma"], gains["beta"]
            hold_e = ((dt * ed_region) ** (gamma - 1) if np.all(gamma <= 2)
                      else (gamma - 1) * e_region ** (gamma - 2) * dt * ed_region)
            return dt * ref_jerk + (2 ** (beta - 1) * (dt * accel) ** (2 - beta)
                                    * (1 + k1 * gamma * e_region ** (gamma - 1))
                                    + ed_region ** (2 - beta) * k1 * gamma * hold_e) / (k2 * beta)

        def fixed_point(a_fixed=a_fixed, bound=bound, sampled=sampled):
            """σ = (1 + m) Δ_eff(σ): the switching gain over the perturbation it must beat."""
            if bound.kappa.min() <= 0:
                raise DesignError("design: on some sampled plant (M⁻¹M̂)_ii <= 0: the plant "
                                  "turns a joint's own command around, no sliding-mode gain "
                                  "can help; narrow the budget")
            switching = np.zeros(nv)
            for _ in range(1000):
                a_law = a_fixed + switching
                delta = bound.value(ref_a + a_law)  # the bound on |Δu|
                extra = sampled(a_law, delta)
                effective = bound.effective(ref_a + a_fixed, switching, extra)
                new = (1 + margin) * effective
                if not np.isfinite(new).all() or new.max() > 1e9:
                    break
                if np.abs(new - switching).max() <= 1e-8 * (1 + new.max()):
                    return new, delta, effective
                switching = new
            raise DesignError(
                "design: no switching gain dominates this budget: the coupling of the joints' "
                "switching terms through M⁻¹M̂ − I grows faster than the gains (spectral "
                f"radius {_coupling_radius(bound, margin):.3g}, needs < 1); narrow the mass or "
                "payload range, lower margin, or use a nominal model nearer the plant")

        switching, delta, effective = fixed_point()
        if not ascended:
            local_ascent(model, budget, bound, ref_a + a_fixed + switching, q_lo, q_hi, v_bound,
                         seed=seed + 1)
            ascended = True
            switching, delta, effective = fixed_point()
        kappa_lo, kappa_hi = bound.kappa_range
        a_law = a_fixed + switching
        a_total = ref_a + a_law

        # -- the law's gains and ultimate bounds ----------------------------------------------
        if law == "nftsmc":
            gains["rho"], gains["delta"] = effective.copy(), margin * effective
            g_max = gains["k2"] * gains["beta"] * ed_region ** (gains["beta"] - 1)
            sampling = g_max * dt * gains["K"] * kappa_hi
            sampling_ok = sampling <= 1.0
            reaching = switching > effective
            if j is None:
                s_ultimate = g_max * dt * kappa_hi * (switching + effective)
            else:
                s_ultimate = _paper_model_band(switching, gains["K"], j, effective)
            controller = laws.controller_class(law)(model, **gains)
            reaching_time = _reaching_estimate(controller, e0, ed0, effective,
                                               s_ultimate, dt, duration)
        else:
            K = switching
            phi = dt * K / sampling_ratio
            gains["K"], gains["phi"] = K.copy(), phi
            s_inf = phi * effective / K
            s_ultimate = (1 + tolerance) * s_inf
            reaching = effective < K
            sampling = sampling_ratio * kappa_hi  # the plant's dt κ K/φ, at its largest
            sampling_ok = sampling <= 1.0
            rate = kappa_lo * np.maximum(K - effective, 1e-300)
            t_out = np.maximum(0.0, s_initial - phi) / rate
            contraction = 1 - kappa_lo * sampling_ratio
            inside = phi > s_ultimate
            with np.errstate(divide="ignore", invalid="ignore"):
                steps_in = np.where(
                    inside, np.ceil(np.log(tolerance * s_inf / np.maximum(phi - s_inf, 1e-300))
                                    / np.log(np.maximum(contraction, 1e-300))), 0.0)
            reaching_time = t_out + dt * (steps_in + 1)
        e_ultimate = (1 + tolerance) * laws.inverse(law, gains, s_ultimate, "e", nv)
        if law == "tsmc":
            e_floor = np.maximum(e_ultimate / (1 + tolerance), provisional.gains["eps"])
        if (s_ultimate <= s_band * (1 + 1e-9)).all() or _outer == 5:
            break
        if law == "nftsmc" and j is not None:  # no bound to widen the region with: say so
            lost.append(f"region: the paper's-model band s* = {np.round(s_ultimate, 4).tolist()}"
                        f" exceeds the initial |s| {np.round(s_initial, 4).tolist()}; the bound "
                        "was computed on the initial error's region only")
            break
        s_band = np.maximum(s_band, s_ultimate)  # the band is wider than the initial |s|

    e_time = reaching_time + laws.settle_time(law, gains, s_ultimate, e_region, e_ultimate, nv)
    peak = bound.torque(a_total)
    effort = np.array(model.effortLimit, dtype=float)
    effort = np.where(effort > 0, effort, np.inf)
    # -- what is lost, and how rigorous the rest is -----------------------------------------
    if not reaching.all():
        lost.append(f"reaching: switching gain <= Δ̄ + sampling on joints "
                    f"{np.flatnonzero(~reaching).tolist()}")
    if not sampling_ok.all():
        lost.append(f"sampled-data condition fails on joints "
                    f"{np.flatnonzero(~sampling_ok).tolist()}")
    if law == "nftsmc" and j is not None:
        lost.append(f"reaching analysis: with sign_{j} in the surface the law does not cancel "
                    "f'(e)ė (docs/theory.md), so s* here is the paper's model's, not a bound")
    too_much = peak > effort
    if too_much.any():
        lost.append(f"torque: the law may ask {np.round(peak[too_much], 1).tolist()} N m on "
                    f"joints {np.flatnonzero(too_much).tolist()}, beyond the effort limits "
                    f"{effort[too_much].tolist()} (clipped torques void the bound)")
    clipped = (q_lo <= box_lo + 1e-12) & (q_ref.min(axis=0) - e_region < box_lo) | \
              (q_hi >= box_hi - 1e-12) & (q_ref.max(axis=0) + e_region > box_hi)
    if clipped.any():
        lost.append(f"region: reference ± the error bound leaves the joint box on joints "
                    f"{np.flatnonzero(clipped).tolist()}")
    if not np.isfinite(reaching_time).all():
        lost.append("reaching time: |s| did not settle within the run in the worst-case "
                    "scalar simulation")
    if budget.noise_q or budget.noise_v:
        notes.append("measurement noise is simulated by verify but not covered by the bound")
    notes.append(f"Δ̄ is a sampled supremum ({bound.n_plants} plants incl. the budget's vertices, "
                 f"{bound.n_states} states, local ascent gain "
                 f"{np.round(bound.ascent_gain, 4).tolist()}), not a proof")
    if law == "tsmc":
        notes.append("TSMC's sampled-data term is evaluated for |e| >= the ultimate error: "
                     "below it |e|^(β−1) is singular and the term is a heuristic")
    if law == "nftsmc":
        notes.append("the reaching time is an estimate (worst-case scalar simulation from the "
                     "corners of the initial error with Δu = Δ̄ sign(s)), not a bound")
    guarantee = Guarantee(
        delta_u=delta, delta_u_sd=effective, switching=switching, reaching=reaching,
        s_ultimate=s_ultimate, reaching_time=reaching_time, e_ultimate=e_ultimate,
        e_time=e_time, s_initial=s_initial, e_region=e_region, ed_region=ed_region,
        q_low=q_lo, q_high=q_hi, v_bound=v_bound, sampling=sampling, sampling_ok=sampling_ok,
        peak_torque=peak, effort_limit=effort, lost=lost, notes=notes)
    info.update({"plants": bound.n_plants, "states": bound.n_states,
                 "ascent_gain": bound.ascent_gain,
                 "coupling_radius": _coupling_radius(bound, margin),
                 "kappa_range": [kappa_lo, kappa_hi],
                 "a_cmd_bound": a_total, "seconds": time.perf_counter() - started})
    if strict and lost:
        raise DesignError("design: the guarantee is lost on this budget: " + "; ".join(lost))
    final = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in gains.items()}
    return Design(law=law, model=model, budget=budget, gains=final, guarantee=guarantee, dt=dt,
                  duration=duration, reference=reference, bound=bound, info=info)


def _coupling_radius(bound: DeltaBound, margin: float) -> float:
    """Spectral radius of (1 + m) max_samples |E_ik| / κ_i (k != i): the fixed point needs < 1."""
    ratio = bound.e_abs / bound.kappa[:, :, None]
    ratio[:, np.arange(ratio.shape[1]), np.arange(ratio.shape[1])] = 0.0
    return float(np.abs(np.linalg.eigvals((1 + margin) * ratio.max(axis=0))).max())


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
    the target, plus one period; inf if it still does at the end of ``duration``.
    """
    nv = len(e0)
    corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
    e = np.ascontiguousarray(corners[:, :1] * e0[None, :])
    ed = np.ascontiguousarray(corners[:, 1:] * ed0[None, :])
    out = np.zeros((layout.N_ROWS, 4, nv))
    zeros = np.zeros((1, nv))
    codes = np.zeros(4, dtype=np.int64)
    alive = np.ones(4, dtype=np.bool_)
    hits = np.zeros(4, dtype=np.int64)
    last = np.zeros(nv)
    steps = round(duration / dt)
    for k in range(steps):
        controller.control_batch(e, zeros, ed, zeros, zeros, out, codes, alive, hits)
        s = out[layout.S]
        outside = (np.abs(s) > s_target).any(axis=0)
        last = np.where(outside, (k + 1) * dt, last)
        acc = out[layout.A_CMD] + delta_sd * np.sign(s)
        e = e + dt * ed + 0.5 * dt * dt * acc
        ed = ed + dt * acc
    return np.where(last >= steps * dt, np.inf, last)
