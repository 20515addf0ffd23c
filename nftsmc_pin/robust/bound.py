r"""A bound on the lumped uncertainty Δu over a budget and an operating region.

With the nominal model (M̂, n̂ = Ĉ v + Ĝ), the law's torque τ = M̂ a_cmd + n̂ and a plant
(M, n) with friction τ_f and external torque τ_ext, the plant's acceleration is

.. math::

    \ddot q = M^{-1}(\hat M a_{cmd} + \hat n - n + \tau_{ext} + \tau_f)
            = a_{cmd} + \Delta u,\qquad
    \Delta u = \underbrace{(M^{-1}\hat M - I)}_{E(q)}\, a_{cmd}
             + \underbrace{M^{-1}(\hat n - n)}_{w(q, v)} + M^{-1}(\tau_{ext} + \tau_f).

For one state and one plant, and any a_cmd with |a_cmd,k| <= A_k, |τ_ext,k| <= d_k,
|τ_f,k| <= b̄_k |v_k| + F̄_k, the triangle inequality is attained term by term in its
last two parts, so

.. math::

    |\Delta u_i| \le c_i(q, v) + \sum_k |E_{ik}(q)|\, A_k,\qquad
    c_i = |w_i| + \sum_k |M^{-1}_{ik}|\,(d_k + \bar b_k |v_k| + \bar F_k).

The bound Δ̄_i(A) is the largest right-hand side over the plants (the vertices of the
parameter box plus plants drawn inside it) and the states (drawn in the region, half the
speeds at the corners of the speed box, then improved by a local ascent from the worst
samples). It is a *sampled* supremum, not a proof: :attr:`DeltaBound.ascent_gain` says how
much the ascent added on top of the samples, a measure of how far sampling alone falls
short; the design's margin is meant to cover the rest, and ``Design.verify`` measures the
actual Δu in closed loop against it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..model.dynamics import mass_matrix, urdf_joint_dynamics
from .budget import Uncertainty


def _masses_and_effects(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray):
    """M(q_s) (S, nv, nv) and n(q_s, v_s) (S, nv) for a batch of states."""
    nv = model.nv
    masses, effects = np.empty((len(q), nv, nv)), np.empty((len(q), nv))
    for s, (qs, vs) in enumerate(zip(q, v, strict=True)):
        masses[s] = pin.crba(model, data, qs)
        effects[s] = pin.nonLinearEffects(model, data, qs, vs)
    upper = np.triu(np.ones((nv, nv), dtype=bool), 1)
    masses = np.where(upper[None], masses, np.swapaxes(masses, 1, 2))
    return masses, effects


@dataclass
class DeltaBound:
    """Samples of the two parts of the Δu bound, and the bound they give.

    Attributes:
        c: (N, nv) the a_cmd-free part c_i of each sample [rad/s^2].
        e_abs: (N, nv, nv) |E_ik| = |M⁻¹M̂ − I|_ik of each sample [-].
        kappa: (N, nv) κ_i = (M⁻¹M̂)_ii = 1 + E_ii, signed: the plant's gain on joint i's
            own commanded acceleration [-].
        tau_m: (S, nv, nv) |M̂_ik| at each sampled state [kg m^2].
        tau_n: (S, nv) |n̂_i| at each sampled state [N m].
        n_plants, n_states: how many plants and states were sampled.
        ascent_gain: per joint, the bound after the local ascent over the sampled bound
            (1.0: the ascent found nothing worse than the samples), at the A it was run with.
        states: the sampled (q, v), each (S, nv); sample n is plant n // S, state n % S.
        parameters: the plants' parameter rows (mass scale(s), payload), vertices first.
    """

    c: np.ndarray
    e_abs: np.ndarray
    kappa: np.ndarray
    tau_m: np.ndarray
    tau_n: np.ndarray
    n_plants: int
    n_states: int
    ascent_gain: np.ndarray | None = None
    states: tuple | None = None
    parameters: np.ndarray | None = None

    def value(self, a_bound: np.ndarray) -> np.ndarray:
        """Δ̄_i(A) = max over samples of c_i + Σ_k |E_ik| A_k [rad/s^2]."""
        return (self.c + self.e_abs @ np.asarray(a_bound, dtype=float)).max(axis=0)

    def effective(self, b_bound: np.ndarray, switching: np.ndarray,
                  extra: np.ndarray | float = 0.0) -> np.ndarray:
        r"""The perturbation joint i's switching must dominate, per unit of its own gain.

        Splitting a_cmd = b + u, |b_k| <= B_k and u_k = −σ_k w_k the switching term
        (|w_k| <= 1, sign of s_k), joint i sees u_i + Δu_i = κ_i u_i + p_i with
        κ_i = 1 + E_ii and |p_i| <= P_i = c_i + Σ_k |E_ik| B_k + Σ_{k≠i} |E_ik| σ_k (+ extra_i).
        Returns max over samples of P_i / κ_i: the switching gain must exceed it.
        """
        b_bound = np.asarray(b_bound, dtype=float)
        switching = np.asarray(switching, dtype=float)
        if getattr(self, "_diag", None) is None or len(self._diag) != len(self.c):
            self._diag = np.einsum("nii->ni", self.e_abs).copy()
        off = self.e_abs @ switching - self._diag * switching
        return ((self.c + self.e_abs @ b_bound + off + extra) / self.kappa).max(axis=0)

    @property
    def kappa_range(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) of κ_i = 1 + E_ii over the samples, per joint."""
        return self.kappa.min(axis=0), self.kappa.max(axis=0)

    def worst_sample(self, a_bound: np.ndarray) -> np.ndarray:
        """Index of the sample attaining Δ̄_i(A), per joint."""
        return (self.c + self.e_abs @ np.asarray(a_bound, dtype=float)).argmax(axis=0)

    @property
    def e_sup(self) -> np.ndarray:
        """Ē_ik = the largest |E_ik| over the samples; the design needs ρ((1+m) Ē) < 1."""
        return self.e_abs.max(axis=0)

    def torque(self, a_bound: np.ndarray) -> np.ndarray:
        """Peak |τ_i| = max over states of Σ_k |M̂_ik| A_k + |n̂_i| the law may ask [N m]."""
        return (self.tau_n + self.tau_m @ np.asarray(a_bound, dtype=float)).max(axis=0)


class _Evaluator:
    """c and |E| at one state for one plant (the nominal's terms computed alongside)."""

    def __init__(self, model: pin.Model, budget: Uncertainty):
        self.model, self.data = model, model.createData()
        self.d = budget.per_joint("disturbance", model.nv)
        self.b, self.f = budget.friction_high(model.nv)

    def nominal(self, q, v):
        mass = mass_matrix(self.model, self.data, q)
        return mass, pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def parts(self, plant, data, q, v, nominal_mass, nominal_n):
        inverse = np.linalg.inv(mass_matrix(plant, data, q))
        w = inverse @ (nominal_n - pin.nonLinearEffects(plant, data, q, v))
        c = np.abs(w) + np.abs(inverse) @ (self.d + self.b * np.abs(v) + self.f)
        e = inverse @ nominal_mass - np.eye(len(q))
        return c, e


def sample_states(q_lo, q_hi, v_bound, n: int, rng: np.random.Generator):
    """``n`` states: q uniform in the box; v uniform for half, at speed-box corners for half."""
    nv = len(v_bound)
    q = q_lo + (q_hi - q_lo) * rng.random((n, len(q_lo)))
    v = v_bound * (2 * rng.random((n, nv)) - 1)
    corners = rng.random(n) < 0.5
    v[corners] = v_bound * rng.choice((-1.0, 1.0), size=(int(corners.sum()), nv))
    return q, v


def compute_bound(model: pin.Model, budget: Uncertainty, q_lo, q_hi, v_bound, *,
                  n_states: int = 2000, n_interior: int = 8, seed: int = 0,
                  max_samples: int = 120_000) -> tuple[DeltaBound, list]:
    """Sample the parts of the Δu bound over the budget's plants and the region.

    Args:
        model: the nominal model.
        budget: the uncertainty budget.
        q_lo: the joint-position box's lower corner [rad].
        q_hi: its upper corner [rad].
        v_bound: |v_i| <= v_bound_i [rad/s].
        n_states: states drawn (fewer when plants are many: at most ``max_samples`` pairs).
        n_interior: plants drawn inside the parameter box besides its vertices.
        seed: the samples' seed.
        max_samples: the cap on (plant, state) pairs.

    Returns:
        The :class:`DeltaBound` and the plants' parameter rows (vertices first).
    """
    rng = np.random.default_rng(seed)
    parameters = np.vstack([budget.vertices(model, rng),
                            budget.sample_parameters(model, n_interior, rng)])
    parameters = np.unique(parameters, axis=0)
    n_states = max(64, min(n_states, max_samples // len(parameters)))
    q, v = sample_states(q_lo, q_hi, np.asarray(v_bound, dtype=float), n_states, rng)
    nv = model.nv
    nominal_mass, nominal_n = _masses_and_effects(model, model.createData(), q, v)
    tau_m, tau_n = np.abs(nominal_mass), peak_rest(model, nominal_n, v)
    d = budget.per_joint("disturbance", nv)
    b, f = budget.friction_high(nv)
    outside = d + b * np.abs(v) + f  # (S, nv): the bound on |τ_ext + τ_f|
    c = np.empty((len(parameters), n_states, nv))
    e = np.empty((len(parameters), n_states, nv, nv))
    for p, row in enumerate(parameters):
        plant = budget.plant(model, row)
        masses, effects = _masses_and_effects(plant, plant.createData(), q, v)
        inverse = np.linalg.inv(masses)
        w = np.einsum("sij,sj->si", inverse, nominal_n - effects)
        c[p] = np.abs(w) + np.einsum("sij,sj->si", np.abs(inverse), outside)
        e[p] = inverse @ nominal_mass - np.eye(nv)
    e = e.reshape(-1, nv, nv)
    bound = DeltaBound(c=c.reshape(-1, nv), e_abs=np.abs(e), kappa=1 + np.einsum("nii->ni", e),
                       tau_m=tau_m,
                       tau_n=tau_n, n_plants=len(parameters), n_states=n_states,
                       states=(q, v), parameters=parameters)
    return bound, parameters


def peak_rest(model: pin.Model, n_hat: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The bound on |τ_i − (M̂ a_cmd)_i|: |n̂_i| plus the URDF's friction the laws feed forward.

    The laws add b v_ref + F_c tanh(v_ref / v_s) (``joint_dynamics=True``); with v_ref in
    the region's speed box, b |v| + F_c bounds it at a state of speed v [N m].
    """
    rest = np.abs(n_hat)
    friction = urdf_joint_dynamics(model)
    if friction is not None:
        rest = rest + friction[0] * np.abs(v) + friction[1]
    return rest


def local_ascent(model: pin.Model, budget: Uncertainty, bound: DeltaBound, a_bound, q_lo, q_hi,
                 v_bound, *, starts: int = 4, iterations: int = 40, seed: int = 1) -> DeltaBound:
    """Climb from the worst samples of each joint to see how much sampling missed.

    A (1+1) random search over (q, v) in the region, plant fixed, step 10 % of the box
    halving on failure; every state it visits joins the samples, so :meth:`DeltaBound.value`
    afterwards includes what it found. Sets ``bound.ascent_gain``.
    """
    rng = np.random.default_rng(seed)
    a_bound = np.asarray(a_bound, dtype=float)
    before = bound.value(a_bound)
    q_all, v_all = bound.states
    parameters = bound.parameters
    n_states = bound.n_states
    evaluator = _Evaluator(model, budget)
    nv = model.nv
    span_q, v_bound = q_hi - q_lo, np.asarray(v_bound, dtype=float)
    totals = bound.c + bound.e_abs @ a_bound
    new_c, new_e, new_m, new_n = [], [], [], []
    plants = {}
    for joint in range(nv):
        for index in np.argsort(totals[:, joint])[::-1][:starts]:
            p, s = divmod(int(index), n_states)
            if p not in plants:
                plant = budget.plant(model, parameters[p])
                plants[p] = (plant, plant.createData())
            plant, data = plants[p]
            q, v = q_all[s].copy(), v_all[s].copy()
            best = totals[index, joint]
            step = 0.1
            for _ in range(iterations):
                q_try = np.clip(q + step * span_q * rng.standard_normal(len(q)), q_lo, q_hi)
                v_try = np.clip(v + step * 2 * v_bound * rng.standard_normal(nv), -v_bound,
                                v_bound)
                mass, n_hat = evaluator.nominal(q_try, v_try)
                c, e = evaluator.parts(plant, data, q_try, v_try, mass, n_hat)
                value = c[joint] + np.abs(e[joint]) @ a_bound
                new_c.append(c)
                new_e.append(e)
                new_m.append(np.abs(mass))
                new_n.append(peak_rest(model, n_hat, v_try))
                if value > best:
                    best, q, v = value, q_try, v_try
                else:
                    step *= 0.8
    if new_c:
        bound.c = np.vstack([bound.c, np.array(new_c)])
        new_e = np.array(new_e)
        bound.e_abs = np.concatenate([bound.e_abs, np.abs(new_e)])
        bound.kappa = np.vstack([bound.kappa, 1 + np.einsum("nii->ni", new_e)])
        bound.tau_m = np.concatenate([bound.tau_m, np.array(new_m)])
        bound.tau_n = np.vstack([bound.tau_n, np.array(new_n)])
    bound.ascent_gain = bound.value(a_bound) / np.maximum(before, 1e-300)
    return bound
