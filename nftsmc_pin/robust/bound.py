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

On continuous joints the states are drawn in the joints' angles θ and mapped to their
(cos θ, sin θ) pairs (:class:`~nftsmc_pin.model.configuration.AngleChart`): M and n depend
on θ alone, so the samples are those a revolute joint at the same angles would give.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..model.cache import Memo, model_digest
from ..model.configuration import AngleChart
from ..model.dynamics import urdf_joint_dynamics
from .budget import Uncertainty


def _masses_and_effects(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray):
    """M(q_s) (S, nv, nv) and n(q_s, v_s) (S, nv) for a batch of states (q: (S, nq))."""
    nv = model.nv
    masses, effects = np.empty((len(q), nv, nv)), np.empty((len(q), nv))
    crba, effect = pin.crba, pin.nonLinearEffects
    for s in range(len(q)):
        qs = q[s]
        masses[s] = crba(model, data, qs)
        effects[s] = effect(model, data, qs, v[s])
    return _symmetric(masses), effects


def _symmetric(masses: np.ndarray) -> np.ndarray:
    """M with its lower triangle copied from its upper one (CRBA fills the upper), (S, nv, nv)."""
    upper = _UPPER.get(masses.shape[-1])
    if upper is None:
        upper = _UPPER.setdefault(masses.shape[-1],
                                  np.triu(np.ones(masses.shape[-2:], dtype=bool), 1)[None])
    return np.where(upper, masses, np.swapaxes(masses, 1, 2))


#: The strict upper triangles' masks, by nv.
_UPPER: dict[int, np.ndarray] = {}

#: M and n of recent (model content, plant, states): a fit designs several times on the same
#: region and budget (only the margin differs), or on the same region with a smaller share.
_SAMPLED = Memo(32)


def _remembered_states(model, digest, plant_key, make_plant, q, v):
    """:func:`_masses_and_effects` of a plant at the states, remembered (read-only arrays).

    ``plant_key`` names the plant of ``model`` (None: the model itself), ``make_plant``
    builds it; the key holds the model's content and the states' bytes.
    """
    def build():
        plant = make_plant()
        found = _masses_and_effects(plant, plant.createData(), q, v)
        for array in found:
            array.setflags(write=False)
        return found

    return _SAMPLED.get((digest, plant_key, q.shape, q.tobytes(), v.tobytes()), build)


@dataclass
class DeltaBound:
    """Samples of the two parts of the Δu bound, and the bound they give.

    Attributes:
        c: (N, nv) the a_cmd-free part c_i of each sample [rad/s^2].
        e_abs: (N, nv, nv) |E_ik| = |M⁻¹M̂ − I|_ik of each sample [-].
        kappa: (N, nv) κ_i = (M⁻¹M̂)_ii = 1 + E_ii, signed: the plant's gain on joint i's
            own commanded acceleration [-].
        n_plants, n_states: how many plants and states were sampled.
        ascent_gain: per joint, the bound after the local ascent over the sampled bound
            (1.0: the ascent found nothing worse than the samples), at the A it was run with.
        states: the sampled (x, v), each (S, nv), x the joint coordinates of
            :class:`~nftsmc_pin.model.configuration.AngleChart` (q on vector-space joints, the
            angle on continuous ones); sample n is plant n // S, state n % S.
        parameters: the plants' parameter rows (mass scale(s), payload), vertices first.
    """

    c: np.ndarray
    e_abs: np.ndarray
    kappa: np.ndarray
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
        q_lo: the joint-position box's lower corner, per dof (size nv) [rad]: in the
            coordinates of :class:`~nftsmc_pin.model.configuration.AngleChart`, which map
            the sampled points to configurations (cos θ, sin θ on continuous joints).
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
    digest = model_digest(model)
    configurations = AngleChart(model).configurations(q)  # q itself on vector-space models
    nominal_mass, nominal_n = _remembered_states(model, digest, None, lambda: model,
                                                 configurations, v)
    d = budget.per_joint("disturbance", nv)
    b, f = budget.friction_high(nv)
    outside = d + b * np.abs(v) + f  # (S, nv): the bound on |τ_ext + τ_f|
    c = np.empty((len(parameters), n_states, nv))
    e = np.empty((len(parameters), n_states, nv, nv))
    for p, row in enumerate(parameters):
        plant_key = (row.tobytes(), isinstance(budget.mass_scale, list), budget.payload_frame,
                     repr(budget.payload_offset))
        masses, effects = _remembered_states(model, digest, plant_key,
                                             lambda row=row: budget.plant(model, row),
                                             configurations, v)
        c[p], e[p] = _lumped(masses, effects, nominal_mass, nominal_n, outside)
    e = e.reshape(-1, nv, nv)
    bound = DeltaBound(c=c.reshape(-1, nv), e_abs=np.abs(e), kappa=1 + np.einsum("nii->ni", e),
                       n_plants=len(parameters), n_states=n_states, states=(q, v),
                       parameters=parameters)
    return bound, parameters


def tube_torque(model: pin.Model, chart: AngleChart, reference: tuple, e_region, ed_region,
                a_law, *, n_states: int = 2000, seed: int = 0) -> np.ndarray:
    r"""Peak \|τ_i\| the law may ask while the error stays in its region [N m], sampled.

    The surface argument confines the error, not the joint positions: the states are those
    of the tube around the reference, q = q_ref(t) ⊕ e, v = v_ref(t) + ė with
    \|e_k\| <= E_k and \|ė_k\| <= Ė_k (``e_region``, ``ed_region``), and the law's torque
    τ = M̂ (a_ref + u) + n̂ + τ_feed, \|u_k\| <= U_k (``a_law``: a_cmd − a_ref), is bounded
    at each by

    .. math::

        |\tau_i| \le |(\hat M a_{ref}(t) + \hat n)_i| + \sum_k |\hat M_{ik}|\, U_k
                     + b_i |v_i| + F_{c,i}

    (the URDF's joint dynamics the laws feed forward, :func:`fed_friction`). Its largest value
    over ``n_states`` states: an instant t of the reference drawn uniformly, then e and ė
    uniform in the region for half the states and at its corners for the other half. Tighter
    than the box of positions the Δ bound samples (every joint at the far end of its range
    at once), which no state of the run reaches.

    Args:
        model: the nominal model.
        chart: the model's joint coordinates (angles of continuous joints).
        reference: (q_ref in the chart's coordinates, v_ref, a_ref), each (T, nv), the
            reference along the run.
        e_region: the region's bound on \|e\| per joint [rad].
        ed_region: the region's bound on \|ė\| per joint [rad/s].
        a_law: the bound U on \|a_cmd − a_ref\| per joint [rad/s²].
        n_states: the states drawn.
        seed: the draw's seed.
    """
    q_ref, v_ref, a_ref = (np.asarray(x, dtype=float) for x in reference)
    rng = np.random.default_rng(seed)
    nv, half = model.nv, n_states // 2
    at = rng.integers(0, len(q_ref), n_states)
    e, ed = (2 * rng.random((n_states, nv)) - 1 for _ in range(2))
    e[:half], ed[:half] = np.where(e[:half] < 0, -1.0, 1.0), np.where(ed[:half] < 0, -1.0, 1.0)
    q = chart.configurations(q_ref[at] + e * e_region)
    v = v_ref[at] + ed * ed_region
    masses, effects = _masses_and_effects(model, model.createData(), q, v)
    own = np.abs(np.einsum("sik,sk->si", masses, a_ref[at]) + effects)
    tau = own + np.abs(masses) @ np.asarray(a_law, dtype=float) + fed_friction(model, v)
    return tau.max(axis=0)


def fed_friction(model: pin.Model, v: np.ndarray) -> np.ndarray | float:
    """The bound b |v| + F_c on the URDF's friction the laws feed forward [N m] (0: none).

    The laws add b v_r + F_c tanh(v_r / v_s) (``joint_dynamics=True``), v_r the surface's
    velocity; at a state of speed v, b |v| + F_c bounds it.
    """
    friction = urdf_joint_dynamics(model)
    return 0.0 if friction is None else friction[0] * np.abs(v) + friction[1]


def local_ascent(model: pin.Model, budget: Uncertainty, bound: DeltaBound, a_bound, q_lo, q_hi,
                 v_bound, *, starts: int = 4, iterations: int = 40, seed: int = 1) -> DeltaBound:
    """Climb from the worst samples of each joint to see how much sampling missed.

    A (1+1) random search over (q, v) in the region, plant fixed, step 10 % of the box
    shrinking by 0.8 on failure; every state it visits joins the samples, so
    :meth:`DeltaBound.value` afterwards includes what it found. Sets ``bound.ascent_gain``.
    The ``nv * starts`` searches are independent: they advance together, one trial state
    each per iteration (:func:`_trials`), with the random draws of one search after another.
    """
    rng = np.random.default_rng(seed)
    a_bound = np.asarray(a_bound, dtype=float)
    before = bound.value(a_bound)
    q_all, v_all = bound.states
    nv, n_states = model.nv, bound.n_states
    span_q, v_bound = q_hi - q_lo, np.asarray(v_bound, dtype=float)
    totals = bound.c + bound.e_abs @ a_bound
    chains = [(joint, *divmod(int(index), n_states)) for joint in range(nv)
              for index in np.argsort(totals[:, joint])[::-1][:starts]]
    if not chains or iterations <= 0:
        bound.ascent_gain = bound.value(a_bound) / np.maximum(before, 1e-300)
        return bound
    joints = np.array([c[0] for c in chains])
    plants = {p: budget.plant(model, bound.parameters[p]) for p in sorted({c[1] for c in chains})}
    plants = {p: (plant, plant.createData()) for p, plant in plants.items()}
    noise = rng.standard_normal((len(chains), iterations, 2, nv))  # search after search
    q = np.array([q_all[c[2]] for c in chains])
    v = np.array([v_all[c[2]] for c in chains])
    best = totals[[c[1] * n_states + c[2] for c in chains], joints]
    step = np.full(len(chains), 0.1)
    rows = np.arange(len(chains))
    searched = [plants[ch[1]] for ch in chains]
    fixed = (model.createData(), budget.per_joint("disturbance", nv), *budget.friction_high(nv))
    chart = AngleChart(model)
    found = []
    for it in range(iterations):
        q_try = np.clip(q + (step[:, None] * span_q) * noise[:, it, 0], q_lo, q_hi)
        v_try = np.clip(v + (step[:, None] * 2 * v_bound) * noise[:, it, 1], -v_bound,
                        v_bound)
        c, e = _trials(model, fixed, searched, chart.configurations(q_try), v_try)
        value = c[rows, joints] + np.einsum("nk,k->n", np.abs(e[rows, joints]), a_bound)
        found.append((c, e))
        better = value > best
        best = np.where(better, value, best)
        q, v = np.where(better[:, None], q_try, q), np.where(better[:, None], v_try, v)
        step = np.where(better, step, 0.8 * step)
    # search after search, as they were drawn: (iteration, chain) -> (chain, iteration)
    c, e = (np.swapaxes(np.array([f[i] for f in found]), 0, 1).reshape(
        (-1, *found[0][i].shape[1:])) for i in range(2))
    bound.c = np.vstack([bound.c, c])
    bound.e_abs = np.concatenate([bound.e_abs, np.abs(e)])
    bound.kappa = np.vstack([bound.kappa, 1 + np.einsum("nii->ni", e)])
    bound.ascent_gain = bound.value(a_bound) / np.maximum(before, 1e-300)
    return bound


def _trials(model, fixed, plants, q, v):
    """The lumped terms c and E (:func:`_lumped`) at one trial state per search.

    ``fixed``: the nominal model's data, the budget's disturbance, viscous and Coulomb
    friction bounds per joint; ``plants``: each search's (plant, data); ``q``, ``v``: (n, nq)
    and (n, nv) its trial states.
    """
    data, d, b, f = fixed
    n, nv = v.shape
    nominal_mass, masses = np.empty((n, nv, nv)), np.empty((n, nv, nv))
    nominal_n, effects = np.empty((n, nv)), np.empty((n, nv))
    crba, effect = pin.crba, pin.nonLinearEffects
    for k, (plant, plant_data) in enumerate(plants):
        qk, vk = q[k], v[k]
        nominal_mass[k] = crba(model, data, qk)
        nominal_n[k] = effect(model, data, qk, vk)
        masses[k] = crba(plant, plant_data, qk)
        effects[k] = effect(plant, plant_data, qk, vk)
    nominal_mass, masses = _symmetric(nominal_mass), _symmetric(masses)
    c, e = _lumped(masses, effects, nominal_mass, nominal_n, d + b * np.abs(v) + f)
    return c, e


def _lumped(masses, effects, nominal_mass, nominal_n, outside):
    """The lumped terms at each state: c = |M⁻¹(n̂ − n)| + |M⁻¹| outside, E = M⁻¹ M̂ − I.

    ``masses``, ``effects``: the plant's M and n, (S, nv, nv) and (S, nv); ``nominal_*``:
    the model's; ``outside``: the bound on |τ_ext + τ_f| per state, (S, nv) [N m].
    """
    inverse = np.linalg.inv(masses)
    w = np.einsum("sij,sj->si", inverse, nominal_n - effects)
    c = np.abs(w) + np.einsum("sij,sj->si", np.abs(inverse), outside)
    return c, inverse @ nominal_mass - np.eye(nominal_mass.shape[-1])
