"""Controllers: construction, validation, input checks, diagnostics, saturation, closed loop."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.paper import NFTSMC_GAINS, SMC_GAINS, TSMC_GAINS

PAPER = {nf.NFTSMC: NFTSMC_GAINS, nf.SMC: SMC_GAINS, nf.TSMC: TSMC_GAINS,
         nf.ComputedTorque: {"kp": 100.0, "kd": 20.0}}
CONTROLLERS = sorted(PAPER, key=lambda cls: cls.__name__)


def state(model, rng):
    return (pin.randomConfiguration(model), rng.standard_normal(model.nv),
            pin.randomConfiguration(model), rng.standard_normal(model.nv),
            rng.standard_normal(model.nv))


# (controller, keyword overrides, message pattern): every constraint of every parameter.
INVALID_GAINS = [
    (nf.NFTSMC, {"k1": 0.0}, r"NFTSMC: k1 must satisfy k1 > 0; got 0"),
    (nf.NFTSMC, {"k1": [5.0, -1.0]}, r"NFTSMC: k1\[1\] must satisfy k1 > 0; got -1"),
    (nf.NFTSMC, {"k2": -0.8}, r"k2 must satisfy k2 > 0; got -0.8"),
    (nf.NFTSMC, {"beta": 1.0}, r"beta must satisfy 1 < beta < 2; got 1"),
    (nf.NFTSMC, {"beta": 2.0, "gamma": 3.0}, r"beta must satisfy 1 < beta < 2; got 2"),
    (nf.NFTSMC, {"gamma": 1.1}, r"gamma must satisfy gamma > beta; got 1.1"),
    (nf.NFTSMC, {"rho": -0.1}, r"rho must satisfy rho >= 0; got -0.1"),
    (nf.NFTSMC, {"delta": -1}, r"delta must satisfy delta >= 0; got -1"),
    (nf.NFTSMC, {"K": -0.2}, r"K must satisfy K >= 0; got -0.2"),
    (nf.NFTSMC, {"j": 3}, r"j must be a positive even integer .*got 3"),
    (nf.NFTSMC, {"j": 0}, r"j must be a positive even integer"),
    (nf.NFTSMC, {"j": 2.0}, r"j must be a positive even integer .*got 2\.0"),
    (nf.NFTSMC, {"k1": [1.0, 2.0, 3.0]},
     r"k1 must be a scalar or an array of length nv = 2; got shape \(3,\)"),
    (nf.NFTSMC, {"k1": np.nan}, r"k1 must be finite"),
    (nf.NFTSMC, {"k1": "big"}, r"k1 must be a number or an array of length nv = 2; got 'big'"),
    (nf.SMC, {"lam": 0.0}, r"SMC: lam must satisfy lam > 0; got 0"),
    (nf.SMC, {"K": -10.0}, r"SMC: K must satisfy K >= 0"),
    (nf.SMC, {"phi": 0.0}, r"SMC: phi must satisfy phi > 0; got 0"),
    (nf.SMC, {"phi": [[0.1, 0.1]]},
     r"phi must be a scalar or an array of length nv = 2; got shape \(1, 2\)"),
    (nf.TSMC, {"alpha": 0.0}, r"TSMC: alpha must satisfy alpha > 0"),
    (nf.TSMC, {"beta": 1.0}, r"TSMC: beta must satisfy 0 < beta < 1; got 1"),
    (nf.TSMC, {"beta": 0.0}, r"TSMC: beta must satisfy 0 < beta < 1; got 0"),
    (nf.TSMC, {"K": -1.0}, r"TSMC: K must satisfy K >= 0"),
    (nf.TSMC, {"phi": -0.004}, r"TSMC: phi must satisfy phi > 0"),
    (nf.TSMC, {"eps": 0.0}, r"TSMC: eps must satisfy eps > 0"),
    (nf.ComputedTorque, {"kp": -1.0}, r"ComputedTorque: kp must satisfy kp >= 0"),
    (nf.ComputedTorque, {"kd": [1.0, -2.0]}, r"ComputedTorque: kd\[1\] must satisfy kd >= 0"),
    (nf.SMC, {"torque_limit": "effort"}, r"torque_limit must be None, 'urdf' or positive"),
    (nf.SMC, {"torque_limit": [10.0, 0.0]}, r"torque_limit\[1\] must satisfy torque_limit > 0"),
]


@pytest.mark.parametrize(("cls", "overrides", "message"), INVALID_GAINS,
                         ids=[f"{c.__name__}-{'-'.join(o)}" for c, o, _ in INVALID_GAINS])
def test_invalid_gain_is_refused_with_its_name_constraint_and_value(two_link_model, cls,
                                                                     overrides, message):
    with pytest.raises(nf.InvalidGainError, match=message):
        cls(two_link_model, **{**PAPER[cls], **overrides})


def test_model_must_be_a_pinocchio_model():
    with pytest.raises(nf.InvalidInputError, match=r"model must be a pinocchio\.Model"):
        nf.NFTSMC("urdf/two_link.urdf")


# (argument index, bad value, exception, message) for compute(q, v, q_ref, v_ref, a_ref).
INVALID_INPUTS = [
    (0, np.zeros(3), nf.InvalidInputError, r"q must have shape \(2,\); got shape \(3,\)"),
    (1, np.zeros(1), nf.InvalidInputError, r"v must have shape \(2,\); got shape \(1,\)"),
    (2, np.zeros((2, 1)), nf.InvalidInputError,
     r"q_ref must have shape \(2,\); got shape \(2, 1\)"),
    (3, [0.0], nf.InvalidInputError, r"v_ref must have shape \(2,\)"),
    (4, np.zeros(5), nf.InvalidInputError, r"a_ref must have shape \(2,\); got shape \(5,\)"),
    (0, np.array([np.nan, 0.0]), nf.NonFiniteInputError, r"q is not finite at index \[0\]"),
    (1, np.array([0.0, np.inf]), nf.NonFiniteInputError, r"v is not finite at index \[1\]"),
    (2, [0.0, -np.inf], nf.NonFiniteInputError, r"q_ref is not finite"),
    (3, np.array([np.nan, np.nan]), nf.NonFiniteInputError,
     r"v_ref is not finite at index \[0, 1\]"),
    (4, np.array([0.0, np.nan]), nf.NonFiniteInputError, r"a_ref is not finite"),
    (0, "ab", nf.InvalidInputError, r"q must be a numeric vector of size 2"),
    (1, None, nf.InvalidInputError, r"v must"),
]


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize(("index", "bad", "error", "message"), INVALID_INPUTS)
def test_compute_names_the_bad_argument(two_link_model, rng, cls, index, bad, error, message):
    controller = cls(two_link_model, **PAPER[cls])
    args = list(state(two_link_model, rng))
    args[index] = bad
    with pytest.raises(error, match=message):
        controller.compute(*args)


def test_compute_checks_sizes_on_manifold_models(rng):
    model = nf.load_model(nf.example_robot_urdf("double_pendulum"))
    controller = nf.NFTSMC(model)
    q, v, q_ref, v_ref, a_ref = state(model, rng)
    with pytest.raises(nf.InvalidInputError, match=r"q must have shape \(4,\); got shape \(2,\)"):
        controller.compute(v, v, q_ref, v_ref, a_ref)
    with pytest.raises(nf.NonFiniteInputError, match="q_ref is not finite"):
        controller.compute(q, v, np.full(4, np.nan), v_ref, a_ref)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_lists_integers_and_read_only_arrays_give_the_same_torque(two_link_model, cls):
    controller = cls(two_link_model, **PAPER[cls])
    args = [np.array([1.0, 2.0]), np.array([0.0, -1.0]), np.array([3.0, 1.0]),
            np.array([1.0, 0.0]), np.array([0.0, 2.0])]
    expected = controller.compute(*args)
    np.testing.assert_array_equal(controller.compute(*[a.tolist() for a in args]), expected)
    np.testing.assert_array_equal(controller.compute(*[a.astype(int) for a in args]), expected)
    for a in args:
        a.setflags(write=False)
    np.testing.assert_array_equal(controller.compute(*args), expected)
    strided = [np.repeat(a, 2)[::2] for a in args]
    np.testing.assert_array_equal(controller.compute(*strided), expected)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_returned_torques_are_independent_arrays(two_link_model, rng, cls):
    controller = cls(two_link_model, **PAPER[cls])
    first = controller.compute(*state(two_link_model, rng))
    kept = first.copy()
    controller.compute(*state(two_link_model, rng))
    np.testing.assert_array_equal(first, kept)


def test_scalar_gains_equal_their_broadcast_arrays(two_link_model, rng):
    args = state(two_link_model, rng)
    scalar = nf.NFTSMC(two_link_model, **NFTSMC_GAINS).compute(*args)
    arrays = {k: ([v, v] if k != "j" else v) for k, v in NFTSMC_GAINS.items()}
    np.testing.assert_array_equal(nf.NFTSMC(two_link_model, **arrays).compute(*args), scalar)


def test_nftsmc_terms_add_up_to_the_torque(two_link_model, rng):
    controller = nf.NFTSMC(two_link_model, **NFTSMC_GAINS)
    for _ in range(20):
        tau = controller.compute(*state(two_link_model, rng))
        terms = controller.terms()
        np.testing.assert_allclose(terms.tau_eq + terms.tau_sw + terms.tau_c, tau, rtol=1e-12,
                                   atol=1e-12)


def test_nftsmc_boundary_layer_is_the_saturated_sign_of_s(two_link_model, rng):
    """phi > 0: the switching term is -(rho + delta) sat(s/phi): linear inside, the sign out."""
    exact = {**NFTSMC_GAINS, "j": None}
    plain = nf.NFTSMC(two_link_model, **exact)
    layered = nf.NFTSMC(two_link_model, **exact, phi=[0.05, 0.2])
    assert plain.gains_source == layered.gains_source == "given"
    assert "phi" not in plain.gains and np.array_equal(layered.gains["phi"], [0.05, 0.2])
    inside = outside = 0
    sigma, phi = NFTSMC_GAINS["rho"] + NFTSMC_GAINS["delta"], np.array([0.05, 0.2])
    for _ in range(40):
        q_ref = pin.randomConfiguration(two_link_model)
        q, v = q_ref + 0.05 * rng.standard_normal(2), 0.3 * rng.standard_normal(2)
        args = (q, v, q_ref, np.zeros(2), rng.standard_normal(2))
        plain.compute(*args)
        layered.compute(*args)
        s = plain.sliding_variable
        np.testing.assert_array_equal(layered.sliding_variable, s)
        change = -sigma * np.clip(s / phi, -1, 1) + sigma * np.sign(s)
        np.testing.assert_allclose(layered.commanded_acceleration - plain.commanded_acceleration,
                                   change, rtol=1e-12, atol=1e-12)
        mass = pin.crba(two_link_model, two_link_model.createData(), q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        np.testing.assert_allclose(layered.terms().tau_sw,
                                   mass @ (-sigma * np.clip(s / phi, -1, 1)), atol=1e-10)
        inside += int((np.abs(s) < phi).sum())
        outside += int((np.abs(s) > phi).sum())
    assert inside and outside  # both sides of the layer were met
    with pytest.raises(nf.InvalidGainError, match="phi"):
        nf.NFTSMC(two_link_model, **exact, phi=-0.1)


def test_nftsmc_terms_on_a_manifold_model(rng):
    model = nf.load_model(nf.example_robot_urdf("double_pendulum"))
    controller = nf.NFTSMC(model)
    tau = controller.compute(*state(model, rng))
    terms = controller.terms()
    np.testing.assert_allclose(terms.tau_eq + terms.tau_sw + terms.tau_c, tau, atol=1e-12)


def test_diagnostics_report_the_last_call(two_link_model):
    controller = nf.SMC(two_link_model, lam=2.0)
    q, q_ref = np.array([0.3, 0.1]), np.array([0.1, 0.4])
    v, v_ref = np.array([1.0, 0.0]), np.array([0.5, 0.5])
    controller.compute(q, v, q_ref, v_ref, np.zeros(2))
    np.testing.assert_allclose(controller.error, q - q_ref)
    np.testing.assert_allclose(controller.error_rate, v - v_ref)
    np.testing.assert_allclose(controller.sliding_variable, (v - v_ref) + 2.0 * (q - q_ref))
    s = (v - v_ref) + 2.0 * (q - q_ref)  # a_cmd = a_ref - lam ė - K sat(s/phi)
    np.testing.assert_allclose(controller.commanded_acceleration,
                               -2.0 * (v - v_ref) - 10.0 * np.clip(s / 0.006, -1, 1))
    assert controller.calls == 1
    controller.reset()
    assert controller.calls == 0
    np.testing.assert_array_equal(controller.sliding_variable, 0.0)


def test_tsmc_guard_counts_joint_steps(two_link_model):
    controller = nf.TSMC(two_link_model, **TSMC_GAINS)
    q_ref = np.array([0.2, -0.3])
    controller.compute(q_ref, np.ones(2), q_ref, np.zeros(2), np.zeros(2))  # e = 0: both joints
    controller.compute(q_ref + np.array([1e-9, 0.1]), np.ones(2), q_ref, np.zeros(2), np.zeros(2))
    assert (controller.guard_hits, controller.calls) == (3, 2)
    np.testing.assert_array_equal(controller.guard_active, [True, False])
    tau = controller.compute(q_ref, np.ones(2), q_ref, np.zeros(2), np.zeros(2))
    assert np.isfinite(tau).all()


def test_overflow_is_an_error_not_a_nan(two_link_model):
    controller = nf.NFTSMC(two_link_model)
    with pytest.raises(nf.NumericalError, match="overflowed float64"):
        controller.compute(np.array([1e300, 0.0]), np.zeros(2), np.zeros(2), np.zeros(2),
                           np.zeros(2))


def test_torque_limit_from_the_urdf(two_link_model):
    controller = nf.TSMC(two_link_model, **TSMC_GAINS, torque_limit="urdf")
    np.testing.assert_array_equal(controller.torque_limit, two_link_model.effortLimit)
    tau = controller.compute(np.array([2.0, 2.0]), np.array([50.0, -50.0]), np.zeros(2),
                             np.zeros(2), np.zeros(2))
    np.testing.assert_array_equal(np.abs(tau), two_link_model.effortLimit)


def test_torque_limit_urdf_zero_effort_means_unlimited():
    model = nf.load_model(nf.example_robot_urdf("double_pendulum"))  # effort 0: no <limit>
    assert nf.SMC(model, torque_limit="urdf").torque_limit is None


def test_torque_limit_given_per_joint(two_link_model, rng):
    free = nf.ComputedTorque(two_link_model)
    limited = nf.ComputedTorque(two_link_model, torque_limit=[5.0, 1.0])
    args = state(two_link_model, rng)
    np.testing.assert_array_equal(limited.compute(*args), np.clip(free.compute(*args),
                                                                  [-5.0, -1.0], [5.0, 1.0]))


def sinusoid_reference(model, base, t):
    """q_ref = base ⊕ A sin(ωt) with its exact derivatives, per joint in the tangent space."""
    amplitude = 0.3 * np.ones(model.nv)
    omega = 1.0 + 0.2 * np.arange(model.nv)
    return (pin.integrate(model, base, amplitude * np.sin(omega * t)),
            amplitude * omega * np.cos(omega * t), -amplitude * omega**2 * np.sin(omega * t))


def closed_loop_errors(model, controller, duration, dt, offset=0.2):
    """Zero-order hold at dt, RK4 plant on the nominal model; |e| at every step."""
    data = model.createData()
    base = pin.neutral(model)
    q = pin.integrate(model, sinusoid_reference(model, base, 0.0)[0], offset * np.ones(model.nv))
    v = np.zeros(model.nv)
    errors = []
    for k in range(round(duration / dt)):
        q_ref, v_ref, a_ref = sinusoid_reference(model, base, k * dt)
        tau = controller.compute(q, v, q_ref, v_ref, a_ref)
        errors.append(np.abs(pin.difference(model, q_ref, q)))

        def f(q_, v_, tau=tau):
            return pin.aba(model, data, q_, v_, tau)

        k1 = f(q, v)
        k2 = f(pin.integrate(model, q, 0.5 * dt * v), v + 0.5 * dt * k1)
        v2 = v + 0.5 * dt * k1
        k3 = f(pin.integrate(model, q, 0.5 * dt * v2), v + 0.5 * dt * k2)
        v3 = v + 0.5 * dt * k2
        v4 = v + dt * k3
        k4 = f(pin.integrate(model, q, dt * v3), v4)
        q = pin.integrate(model, q, dt / 6 * (v + 2 * v2 + 2 * v3 + v4))
        v = v + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(errors)


# The paper's NFTSMC gains (K = 0.2, rho + delta = 0.8) make a slowly attracting loop whose
# residual after 8 s depends on the plant and the control period (measured at 1 kHz: 0.003 rad
# on the paper's arm, 0.06 rad on the double pendulum; 0.01 and 0.007 at 5 kHz). A stronger
# K and rho shows the law's contract on every robot; the paper arm is also run with its gains.
CLOSED_LOOP = {**PAPER, nf.NFTSMC: {**NFTSMC_GAINS, "K": 5.0, "rho": 2.0}}


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("robot", ["two_link", "ur5", "double_pendulum"])
def test_closed_loop_drives_the_error_down(cls, robot):
    from tests.conftest import ROBOTS

    model = nf.load_model(ROBOTS[robot]())
    # this plant is the rigid-body model alone (no URDF damping): so is the law's
    controller = cls(model, **CLOSED_LOOP[cls], joint_dynamics=False)
    errors = closed_loop_errors(model, controller, duration=8.0, dt=1e-3)
    initial, final = errors[0].max(), errors[-500:].max()  # the last 0.5 s
    assert np.isfinite(errors).all()
    assert final < 0.1 * initial, (initial, final)


def test_closed_loop_with_the_paper_gains_on_the_paper_arm(two_link_model):
    controller = nf.NFTSMC(two_link_model, **NFTSMC_GAINS)
    errors = closed_loop_errors(two_link_model, controller, duration=8.0, dt=1e-3)
    assert errors[-500:].max() < 0.1 * errors[0].max()


def test_boundary_layer_sampling_ratio_and_warning(two_link_model):
    from nftsmc_pin.exceptions import DiscretizationWarning
    from nftsmc_pin.sim.loop import simulate

    tsmc, smc = nf.TSMC(two_link_model, **TSMC_GAINS), nf.SMC(two_link_model, **SMC_GAINS)
    assert tsmc.sampling_ratio(1e-4) == pytest.approx(180 / 0.004 * 1e-4)  # 4.5
    assert smc.sampling_ratio(1e-3) == pytest.approx(10 / 0.006 * 1e-3)  # 1.67: stable
    q0 = np.array([0.3, 0.2])
    with pytest.warns(DiscretizationWarning, match=r"TSMC: dt K/phi = 4.5 >= 2"):
        simulate(two_link_model, tsmc, None, q0, np.zeros(2), 0.01, 1e-4)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DiscretizationWarning)
        simulate(two_link_model, smc, None, q0, np.zeros(2), 0.01, 1e-3)
        simulate(two_link_model, tsmc, None, q0, np.zeros(2), 0.01, 4e-5)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_the_joint_dynamics_are_fed_at_the_velocity_the_surface_asks_for(two_link_model, cls):
    """τ(joint_dynamics) − τ(without) = b v_r + F_c tanh(v_r / v_s), v_r = v_ref + ė*(e)."""
    damped = two_link_model.copy()
    damped.damping[:], damped.friction[:] = [0.7, 0.2], [0.3, 0.1]
    gains = PAPER[cls]  # NFTSMC's with the paper's sign_2; the exact sign below
    q, v, q_ref = np.array([0.3, -0.05]), np.array([-0.2, 0.4]), np.array([0.1, 0.02])
    v_ref, a_ref = np.array([0.1, -0.3]), np.zeros(2)
    on = cls(damped, **gains)
    tau = on.compute(q, v, q_ref, v_ref, a_ref)
    off = cls(damped, **gains, joint_dynamics=False).compute(q, v, q_ref, v_ref, a_ref)
    e = q - q_ref
    rate = on.surface_rate(e)
    f, g = on.sliding_surface(on.gains, e, rate)
    if cls is nf.ComputedTorque:  # its PD loop's first-order part
        assert np.allclose(rate, -(100.0 / 20.0) * e)
    else:  # on the surface: s(e, ė*) = 0
        assert np.allclose(f + g, 0.0, atol=1e-12)
    v_r = v_ref + rate
    assert np.allclose(tau - off, [0.7, 0.2] * v_r + [0.3, 0.1] * np.tanh(v_r / 1e-3),
                       atol=1e-12)
    if cls is nf.NFTSMC:  # the exact sign's closed form: −sign(f) (|f| / k2)^(1/beta)
        exact = cls(damped, **dict(gains, j=None))
        f = exact.sliding_surface(exact.gains, e, 0.0 * e)[0]
        closed = -np.sign(f) * (np.abs(f) / gains["k2"]) ** (1.0 / gains["beta"])
        assert np.allclose(exact.surface_rate(e), closed, rtol=1e-15)
        assert not np.allclose(closed, rate)  # sign_2's g is another curve
