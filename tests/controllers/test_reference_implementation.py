"""Every control law against a second, independent implementation written from the paper.

The reference functions below restate the equations literally, with the paper's matrices
(M, C, G, B = M^-1, F = -B (C v + G)) and eq. 7's sign_j written as its quotient of powers.
They are deliberately plain (no shared code with the library apart from Pinocchio's
dynamics and ``pinocchio.difference``). Each law is compared with them at hundreds of
seeded random states on the paper's 2-link arm (with eq. 3's closed form and with
Pinocchio's matrices), the UR5, the Panda (fingers locked) and the continuous double
pendulum (nq = 4, nv = 2), including exact zeros of e and ė (per joint and on all joints)
and errors larger than 1, where sign_j differs from sign. The laws are built with
``joint_dynamics=False``: the paper's rigid-body law (the feed-forward of the URDF's damping
and friction is checked in tests/robust/test_defaults.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.paper import eq3_dynamics

RTOL = 1e-10
N_STATES = 300

PAPER_NFTSMC = {"k1": 5.0, "k2": 0.8, "gamma": 1.5, "beta": 1.2, "rho": 0.7, "delta": 0.1,
                "K": 0.2}
PAPER_SMC = {"lam": 1.0, "K": 10.0, "phi": 0.006}
PAPER_TSMC = {"alpha": 1.45, "beta": 0.7, "K": 180.0, "phi": 0.004, "eps": 1e-6}
PAPER_CT = {"kp": 100.0, "kd": 20.0}


# --------------------------------------------------------------------------------------
# Reference implementation
# --------------------------------------------------------------------------------------


def ref_sign_j(z, j):
    """Eq. 7 written literally: ((1+z)^j - (1-z)^j) / ((1+z)^j + (1-z)^j); np.sign if j is None."""
    z = np.asarray(z, dtype=float)
    if j is None:
        return np.sign(z)
    plus = (1.0 + z) ** j
    minus = (1.0 - z) ** j
    return (plus - minus) / (plus + minus)


def ref_tracking_error(model, q, v, q_ref, v_ref):
    """Tangent-space tracking error: e = q ⊖ q_ref = difference(q_ref, q), ė = v - v_ref."""
    return pin.difference(model, q_ref, q), v - v_ref


def per_joint(gain, nv):
    """A scalar or length-nv gain as a length-nv float array."""
    return np.broadcast_to(np.asarray(gain, dtype=float), (nv,)).copy()


def pinocchio_matrices(model):
    """M(q) (CRBA, symmetrised), C(q, v) (computeCoriolisMatrix) and G(q) from Pinocchio."""
    data = model.createData()

    def matrices(q, v):
        mass = pin.crba(model, data, q).copy()
        mass = np.triu(mass) + np.triu(mass, 1).T
        coriolis = pin.computeCoriolisMatrix(model, data, q, v).copy()
        grav = pin.computeGeneralizedGravity(model, data, q).copy()
        return mass, coriolis, grav

    return matrices


def eq3_matrices(q, v):
    """The paper's closed form (eq. 3) of the 2-link arm's M, C and G."""
    return eq3_dynamics(q, v)


@dataclass
class NFTSMCReference:
    """The terms of the NFTSMC law at one state."""

    s: np.ndarray
    tau_eq: np.ndarray
    tau_sw: np.ndarray
    tau_c: np.ndarray

    @property
    def tau(self):
        return self.tau_eq + self.tau_sw + self.tau_c


def ref_nftsmc(matrices, e, ed, q, v, a_ref, *, k1, k2, gamma, beta, rho, delta, K, j):
    """NFTSMC, per joint, with the paper's B = M^-1 and F = -B (C v + G).

    s      = e + k1 |e|^gamma sign_j(e) + k2 |ė|^beta sign_j(ė)
    tau_eq = B^-1 [a_ref - F - 1/(k2 beta) |ė|^(2-beta) (1 + k1 gamma |e|^(gamma-1)) sign_j(ė)]
    tau_sw = -B^-1 (rho + delta) sign_j(s)
    tau_c  = -B^-1 K s
    """
    mass, coriolis, grav = matrices(q, v)
    b = np.linalg.inv(mass)
    b_inv = np.linalg.inv(b)
    f = -b @ (coriolis @ v + grav)
    abs_e, abs_ed = np.abs(e), np.abs(ed)
    s = e + k1 * abs_e**gamma * ref_sign_j(e, j) + k2 * abs_ed**beta * ref_sign_j(ed, j)
    nonlinear = (abs_ed ** (2.0 - beta) * (1.0 + k1 * gamma * abs_e ** (gamma - 1.0))
                 * ref_sign_j(ed, j) / (k2 * beta))
    tau_eq = b_inv @ (a_ref - f - nonlinear)
    tau_sw = -b_inv @ ((rho + delta) * ref_sign_j(s, j))
    tau_c = -b_inv @ (K * s)
    return NFTSMCReference(s=s, tau_eq=tau_eq, tau_sw=tau_sw, tau_c=tau_c)


def sat(x):
    """Saturation: x clipped to [-1, 1]."""
    return np.clip(x, -1.0, 1.0)


def ref_smc(matrices, e, ed, q, v, a_ref, *, lam, K, phi):
    """Boundary-layer SMC: s = ė + lam e, tau = M (a_ref - lam ė - K sat(s/phi)) + C v + G."""
    mass, coriolis, grav = matrices(q, v)
    s = ed + lam * e
    tau = mass @ (a_ref - lam * ed - K * sat(s / phi)) + coriolis @ v + grav
    return s, tau


def ref_tsmc(matrices, e, ed, q, v, a_ref, *, alpha, beta, K, phi, eps):
    """Terminal SMC with the singularity guard |e| -> max(|e|, eps) in |e|^(beta-1) only.

    s   = ė + alpha |e|^beta sign(e)
    tau = M (a_ref - alpha beta max(|e|, eps)^(beta-1) ė - K sat(s/phi)) + C v + G
    """
    mass, coriolis, grav = matrices(q, v)
    s = ed + alpha * np.abs(e) ** beta * np.sign(e)
    guarded = np.maximum(np.abs(e), eps)
    tau = (mass @ (a_ref - alpha * beta * guarded ** (beta - 1.0) * ed - K * sat(s / phi))
           + coriolis @ v + grav)
    return s, tau


def ref_computed_torque(matrices, e, ed, q, v, a_ref, *, kp, kd):
    """Computed torque: tau = M (a_ref - kp e - kd ė) + C v + G."""
    mass, coriolis, grav = matrices(q, v)
    return mass @ (a_ref - kp * e - kd * ed) + coriolis @ v + grav


# --------------------------------------------------------------------------------------
# Random states
# --------------------------------------------------------------------------------------


@dataclass
class State:
    """One controller input, with the kind of state it is (for messages)."""

    kind: str
    q: np.ndarray
    v: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray

    def args(self):
        return self.q, self.v, self.q_ref, self.v_ref, self.a_ref


def random_configuration(model, rng, scale=np.pi):
    """A configuration integrated from neutral by a uniform tangent vector (cos/sin pairs
    of continuous joints stay normalised)."""
    return pin.integrate(model, pin.neutral(model), rng.uniform(-scale, scale, model.nv))


def copy_joints(model, source, target, joint_mask):
    """Copy the configuration of the joints selected by ``joint_mask`` (over nv) into target."""
    target = target.copy()
    for joint in model.joints[1:]:
        if joint_mask[joint.idx_v]:
            target[joint.idx_q:joint.idx_q + joint.nq] = source[joint.idx_q:joint.idx_q + joint.nq]
    return target


KINDS = ("generic", "e=0", "ed=0", "e=ed=0", "per-joint zeros", "|e|,|ed|>1", "tiny e")


def make_states(model, rng, n=N_STATES):
    """Seeded random states cycling through the kinds in KINDS."""
    nv = model.nv
    states = []
    for k in range(n):
        kind = KINDS[k % len(KINDS)]
        q = random_configuration(model, rng)
        q_ref = random_configuration(model, rng)
        v = rng.normal(0.0, 2.0, nv)
        v_ref = rng.normal(0.0, 2.0, nv)
        a_ref = rng.normal(0.0, 5.0, nv)
        if kind in ("e=0", "e=ed=0"):
            q_ref = q.copy()
        if kind in ("ed=0", "e=ed=0"):
            v_ref = v.copy()
        if kind == "per-joint zeros":
            e_mask = rng.random(nv) < 0.5
            ed_mask = rng.random(nv) < 0.5
            e_mask[0], ed_mask[-1] = True, True  # at least one zero of each
            q_ref = copy_joints(model, q, q_ref, e_mask)
            v_ref = np.where(ed_mask, v, v_ref)
        if kind == "|e|,|ed|>1":
            sign = rng.choice([-1.0, 1.0], (2, nv))
            e_target = sign[0] * rng.uniform(1.2, 3.0, nv)
            ed_target = sign[1] * rng.uniform(1.2, 5.0, nv)
            q_ref = pin.integrate(model, q, -e_target)
            v_ref = v - ed_target
        if kind == "tiny e":  # around the TSMC guard's eps = 1e-6, on both sides
            e_target = rng.choice([-1.0, 1.0], nv) * 10.0 ** rng.uniform(-10.0, -3.0, nv)
            q_ref = pin.integrate(model, q, -e_target)
        states.append(State(kind, q, v, q_ref, v_ref, a_ref))
    return states


# --------------------------------------------------------------------------------------
# Plants: a model and the source of its M, C, G
# --------------------------------------------------------------------------------------

PLANTS = [
    pytest.param("two_link", "eq3", id="two_link-eq3"),
    pytest.param("two_link", "pinocchio", id="two_link-pinocchio"),
    pytest.param("ur5", "pinocchio", id="ur5"),
    pytest.param("panda", "pinocchio", id="panda"),
    pytest.param("double_pendulum", "pinocchio", id="double_pendulum"),
]
each_plant = pytest.mark.parametrize(("robot_model", "source"), PLANTS, indirect=["robot_model"])


def matrices_for(model, source):
    if source == "eq3":
        assert model.nq == model.nv == 2
        return eq3_matrices
    return pinocchio_matrices(model)


def per_joint_gains(base, nv, spread):
    """Different values on each joint: base[name] * (1 + spread[name] * (i / nv))."""
    ramp = np.arange(nv) / nv
    return {name: value * (1.0 + spread.get(name, 0.3) * ramp) for name, value in base.items()}


def assert_close(got, expected, state, index, what, scale=None):
    """assert_allclose(rtol=RTOL, atol=RTOL * scale), scale = max(1, |expected|) by default.

    The comparison is done first without numpy.testing, whose message (with the whole
    state) is only built when the check fails: that keeps 10^5 comparisons fast.
    """
    got, expected = np.asarray(got), np.asarray(expected)
    if scale is None:
        scale = max(1.0, float(np.max(np.abs(expected))))
    atol = RTOL * scale
    same_shape = got.shape == expected.shape
    if same_shape and np.all(np.abs(got - expected) <= atol + RTOL * np.abs(expected)):
        return
    np.testing.assert_allclose(
        got, expected, rtol=RTOL, atol=atol,
        err_msg=f"{what} at state #{index} ({state.kind}): q={state.q!r} v={state.v!r} "
                f"q_ref={state.q_ref!r} v_ref={state.v_ref!r} a_ref={state.a_ref!r}",
    )


# --------------------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------------------


def test_eq3_matches_pinocchio_on_the_paper_arm(two_link_model, rng):
    pinocchio = pinocchio_matrices(two_link_model)
    for state in make_states(two_link_model, rng, 50):
        for got, expected in zip(pinocchio(state.q, state.v), eq3_matrices(state.q, state.v),
                                 strict=True):
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


@each_plant
def test_states_cover_the_special_cases(robot_model, source, rng):
    nv = robot_model.nv
    states = make_states(robot_model, rng)
    errors = {kind: [] for kind in KINDS}
    for state in states:
        errors[state.kind].append(ref_tracking_error(robot_model, *state.args()[:4]))
    for e, _ in errors["e=0"]:
        assert np.all(e == 0.0)
    for _, ed in errors["ed=0"]:
        assert np.all(ed == 0.0)
    for e, ed in errors["e=ed=0"]:
        assert np.all(e == 0.0) and np.all(ed == 0.0)
    for e, ed in errors["per-joint zeros"]:
        assert e[0] == 0.0 and ed[-1] == 0.0
    big = errors["|e|,|ed|>1"]
    assert len(big) >= 40
    for e, ed in big:
        assert np.all(np.abs(e) > 1.0) and np.all(np.abs(ed) > 1.0)
        # where sign_j is not sign: |sign_j(z)| < 1 for |z| > 1 (j = 2)
        assert np.all(np.abs(ref_sign_j(e, 2)) < 1.0)
    tiny = np.concatenate([np.abs(e) for e, _ in errors["tiny e"]])
    assert np.any(tiny < 1e-6) and np.any(tiny > 1e-6)
    assert sum(np.count_nonzero(np.abs(e) > 1.0) for e, _ in errors["generic"]) >= nv


NFTSMC_VARIANTS = [
    pytest.param(j, gains, id=f"j={j}-{gains}")
    for j in (2, 4, 6, None)
    for gains in ("paper", "per-joint")
]


@each_plant
@pytest.mark.parametrize(("j", "gains"), NFTSMC_VARIANTS)
def test_nftsmc_matches_reference(robot_model, source, j, gains, rng):
    model = robot_model
    matrices = matrices_for(model, source)
    if gains == "paper":
        g = dict(PAPER_NFTSMC)
    else:  # gamma > beta and 1 < beta < 2 on every joint
        g = per_joint_gains(PAPER_NFTSMC, model.nv,
                            {"gamma": 0.5, "beta": 0.4, "k1": -0.6, "k2": 1.0, "rho": 0.8,
                             "delta": 2.0, "K": 3.0})
    ctrl = nf.NFTSMC(model, **g, j=j, joint_dynamics=False)
    g = {name: per_joint(value, model.nv) for name, value in g.items()}
    for i, state in enumerate(make_states(model, rng)):
        tau = ctrl.compute(*state.args())
        e, ed = ref_tracking_error(model, *state.args()[:4])
        ref = ref_nftsmc(matrices, e, ed, state.q, state.v, state.a_ref, **g, j=j)
        scale = max(1.0, *(float(np.max(np.abs(t)))
                           for t in (ref.tau, ref.tau_eq, ref.tau_sw, ref.tau_c)))
        assert tau.shape == (model.nv,)
        assert_close(tau, ref.tau, state, i, "tau", scale)
        assert_close(ctrl.sliding_variable, ref.s, state, i, "s")
        terms = ctrl.terms()
        assert_close(terms.tau_eq, ref.tau_eq, state, i, "tau_eq", scale)
        assert_close(terms.tau_sw, ref.tau_sw, state, i, "tau_sw", scale)
        assert_close(terms.tau_c, ref.tau_c, state, i, "tau_c", scale)
        assert_close(terms.tau_eq + terms.tau_sw + terms.tau_c, tau, state, i, "sum of terms",
                     scale)


@each_plant
@pytest.mark.parametrize("gains", ["paper", "per-joint"])
def test_smc_matches_reference(robot_model, source, gains, rng):
    model = robot_model
    matrices = matrices_for(model, source)
    g = dict(PAPER_SMC) if gains == "paper" else per_joint_gains(
        PAPER_SMC, model.nv, {"lam": 2.0, "K": -0.5, "phi": 50.0})
    ctrl = nf.SMC(model, **g, joint_dynamics=False)
    g = {name: per_joint(value, model.nv) for name, value in g.items()}
    for i, state in enumerate(make_states(model, rng)):
        tau = ctrl.compute(*state.args())
        e, ed = ref_tracking_error(model, *state.args()[:4])
        s, tau_ref = ref_smc(matrices, e, ed, state.q, state.v, state.a_ref, **g)
        assert tau.shape == (model.nv,)
        assert_close(tau, tau_ref, state, i, "tau")
        assert_close(ctrl.sliding_variable, s, state, i, "s")


@each_plant
@pytest.mark.parametrize("gains", ["paper", "per-joint"])
def test_tsmc_matches_reference_and_counts_guard_hits(robot_model, source, gains, rng):
    model = robot_model
    matrices = matrices_for(model, source)
    g = dict(PAPER_TSMC) if gains == "paper" else per_joint_gains(
        PAPER_TSMC, model.nv, {"alpha": 1.0, "beta": 0.3, "K": -0.8, "phi": 100.0, "eps": 9.0})
    ctrl = nf.TSMC(model, **g, joint_dynamics=False)
    g = {name: per_joint(value, model.nv) for name, value in g.items()}
    hits = 0
    for i, state in enumerate(make_states(model, rng)):
        tau = ctrl.compute(*state.args())
        e, ed = ref_tracking_error(model, *state.args()[:4])
        s, tau_ref = ref_tsmc(matrices, e, ed, state.q, state.v, state.a_ref, **g)
        assert tau.shape == (model.nv,)
        assert_close(tau, tau_ref, state, i, "tau")
        assert_close(ctrl.sliding_variable, s, state, i, "s")
        guarded = np.abs(e) < g["eps"]
        np.testing.assert_array_equal(ctrl.guard_active, guarded, err_msg=f"state #{i}")
        hits += int(np.count_nonzero(guarded))
        assert ctrl.guard_hits == hits
        assert ctrl.calls == i + 1
    assert hits > 0


@pytest.mark.parametrize("source", ["eq3", "pinocchio"])
@pytest.mark.parametrize("tiny", [0.0, 3e-9, -4e-7])
def test_tsmc_guard_on_one_joint(two_link_model, source, tiny):
    matrices = matrices_for(two_link_model, source)
    ctrl = nf.TSMC(two_link_model, **PAPER_TSMC)
    a_ref = np.array([0.4, -1.1])
    # |e1| < eps: guarded; e2 = -0.3 is not.
    q, v = np.array([0.7, -0.2]), np.array([0.5, -0.8])
    q_ref, v_ref = np.array([0.7 - tiny, 0.1]), np.array([0.1, 0.2])
    tau = ctrl.compute(q, v, q_ref, v_ref, a_ref)
    e, ed = ref_tracking_error(two_link_model, q, v, q_ref, v_ref)
    assert abs(e[0]) < PAPER_TSMC["eps"] < abs(e[1])
    s, tau_ref = ref_tsmc(matrices, e, ed, q, v, a_ref, **PAPER_TSMC)
    np.testing.assert_allclose(tau, tau_ref, rtol=RTOL, atol=RTOL * max(1.0, *np.abs(tau_ref)))
    np.testing.assert_allclose(ctrl.sliding_variable, s, rtol=RTOL, atol=RTOL)
    np.testing.assert_array_equal(ctrl.guard_active, [True, False])
    assert (ctrl.guard_hits, ctrl.calls) == (1, 1)
    # The guard is what keeps the torque finite: without it |e|^(beta-1) is huge or inf.
    assert np.all(np.isfinite(tau))
    # A state away from the singularity: the mask clears, the count stays.
    ctrl.compute(q, v, q_ref + np.array([0.05, 0.0]), v_ref, a_ref)
    np.testing.assert_array_equal(ctrl.guard_active, [False, False])
    assert (ctrl.guard_hits, ctrl.calls) == (1, 2)


@each_plant
@pytest.mark.parametrize("gains", ["paper", "per-joint"])
def test_computed_torque_matches_reference(robot_model, source, gains, rng):
    model = robot_model
    matrices = matrices_for(model, source)
    g = dict(PAPER_CT) if gains == "paper" else per_joint_gains(
        PAPER_CT, model.nv, {"kp": 3.0, "kd": -0.7})
    ctrl = nf.ComputedTorque(model, **g, joint_dynamics=False)
    g = {name: per_joint(value, model.nv) for name, value in g.items()}
    for i, state in enumerate(make_states(model, rng)):
        tau = ctrl.compute(*state.args())
        e, ed = ref_tracking_error(model, *state.args()[:4])
        tau_ref = ref_computed_torque(matrices, e, ed, state.q, state.v, state.a_ref, **g)
        assert tau.shape == (model.nv,)
        assert_close(tau, tau_ref, state, i, "tau")
