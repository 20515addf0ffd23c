"""Property-based tests (hypothesis) of the controllers' robustness and of sign_j (eq. 7).

- Every controller, with the paper's gains on the paper's 2-link arm, returns finite
  torques of size nv at any finite state with entries up to 1e6 (exact zeros of e and ė
  included); beyond (up to 1e300) it returns finite torques or raises NumericalError,
  never NaN or infinity.
- sign_j stays in [-1, 1], is odd, satisfies sign_j(z) = sign_j(1/z), agrees with eq. 7
  written literally wherever that does not overflow, converges monotonically to sign(z)
  as j grows, and refuses every j that is not a positive even integer.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nftsmc_pin as nf

PAPER_GAINS = {
    "NFTSMC": (nf.NFTSMC, {"k1": 5.0, "k2": 0.8, "gamma": 1.5, "beta": 1.2, "rho": 0.7,
                           "delta": 0.1, "K": 0.2, "j": 2}),
    "SMC": (nf.SMC, {"lam": 1.0, "K": 10.0, "phi": 0.006}),
    "TSMC": (nf.TSMC, {"alpha": 1.45, "beta": 0.7, "K": 180.0, "phi": 0.004, "eps": 1e-6}),
    "ComputedTorque": (nf.ComputedTorque, {"kp": 100.0, "kd": 20.0}),
}

SETTINGS = settings(max_examples=200, deadline=None)

SPECIAL = [0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300]


def coordinates(bound):
    """Finite floats in [-bound, bound], with exact zeros, ±1 and tiny values emphasised."""
    return st.one_of(
        st.sampled_from(SPECIAL),
        st.floats(-bound, bound, allow_nan=False, allow_infinity=False),
    )


@st.composite
def states(draw, bound, nv=2):
    """(q, v, q_ref, v_ref, a_ref) of the 2-link arm; some joints get e = 0 or ė = 0 exactly."""
    vec = st.lists(coordinates(bound), min_size=nv, max_size=nv).map(np.array)
    q, v, q_ref, v_ref, a_ref = (draw(vec) for _ in range(5))
    same_q = np.array(draw(st.lists(st.booleans(), min_size=nv, max_size=nv)))
    same_v = np.array(draw(st.lists(st.booleans(), min_size=nv, max_size=nv)))
    q_ref = np.where(same_q, q, q_ref)  # e_i = 0 exactly where same_q
    v_ref = np.where(same_v, v, v_ref)  # ė_i = 0 exactly where same_v
    return q, v, q_ref, v_ref, a_ref


@pytest.fixture(scope="module")
def controllers(two_link_model):
    return {name: cls(two_link_model, **gains) for name, (cls, gains) in PAPER_GAINS.items()}


def describe(state):
    return "q={!r} v={!r} q_ref={!r} v_ref={!r} a_ref={!r}".format(*state)


# --------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PAPER_GAINS))
@SETTINGS
@given(state=states(1e6))
def test_finite_torque_at_any_moderate_state(controllers, name, state):
    ctrl = controllers[name]
    tau = ctrl.compute(*state)  # a NumericalError here is a failure: tau fits in float64
    assert tau.shape == (2,)
    assert np.all(np.isfinite(tau)), f"{name}: tau={tau!r} at {describe(state)}"
    assert np.all(np.isfinite(ctrl.sliding_variable)), describe(state)


@pytest.mark.parametrize("name", sorted(PAPER_GAINS))
@SETTINGS
@given(state=states(1e300))
def test_huge_state_gives_finite_torque_or_numerical_error(controllers, name, state):
    ctrl = controllers[name]
    try:
        tau = ctrl.compute(*state)
    except nf.NumericalError:
        return
    assert tau.shape == (2,)
    assert np.all(np.isfinite(tau)), f"{name}: tau={tau!r} at {describe(state)}"


# --------------------------------------------------------------------------------------
# sign_j
# --------------------------------------------------------------------------------------

even_j = st.integers(1, 20).map(lambda k: 2 * k)  # 2, 4, ..., 40
finite_z = st.one_of(
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 5e-324, -5e-324, 1e-300, 1e300,
                     np.finfo(float).max, -np.finfo(float).max]),
    st.floats(allow_nan=False, allow_infinity=False),
)
z_arrays = st.lists(finite_z, min_size=1, max_size=8).map(np.array)


def literal_eq7(z, j):
    """Eq. 7 as printed, in float64; NaN where a power overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        plus, minus = (1.0 + z) ** j, (1.0 - z) ** j
        value = (plus - minus) / (plus + minus)
    return np.where(np.isfinite(plus) & np.isfinite(minus), value, np.nan)


@SETTINGS
@given(z=z_arrays, j=even_j)
def test_sign_j_is_bounded(z, j):
    value = nf.sign_j(z, j)
    assert value.shape == z.shape
    assert np.all((value >= -1.0) & (value <= 1.0)), (z, j, value)


@SETTINGS
@given(z=z_arrays, j=even_j)
def test_sign_j_is_odd(z, j):
    np.testing.assert_array_equal(nf.sign_j(-z, j), -nf.sign_j(z, j))


@SETTINGS
@given(z=z_arrays, j=even_j)
def test_sign_j_of_reciprocal(z, j):
    with np.errstate(divide="ignore", over="ignore"):
        reciprocal = 1.0 / z
    keep = (z != 0.0) & np.isfinite(reciprocal)
    np.testing.assert_allclose(nf.sign_j(reciprocal[keep], j), nf.sign_j(z[keep], j),
                               rtol=0.0, atol=1e-12, err_msg=f"z={z[keep]!r} j={j}")


@SETTINGS
@given(z=z_arrays, j=even_j)
def test_sign_j_agrees_with_literal_eq7(z, j):
    expected = literal_eq7(z, j)
    keep = np.isfinite(expected)
    np.testing.assert_allclose(nf.sign_j(z[keep], j), expected[keep], rtol=0.0, atol=1e-12,
                               err_msg=f"z={z[keep]!r} j={j}")


def test_sign_j_at_special_points():
    for j in range(2, 42, 2):
        np.testing.assert_array_equal(nf.sign_j(np.array([0.0, 1.0, -1.0]), j), [0.0, 1.0, -1.0])
    np.testing.assert_array_equal(nf.sign_j(np.array([-2.0, 0.0, 3.0]), None), [-1.0, 0.0, 1.0])


@SETTINGS
@given(magnitudes=st.lists(st.floats(0.05, 20.0), min_size=1, max_size=8),
       signs=st.lists(st.sampled_from([-1.0, 1.0]), min_size=8, max_size=8))
def test_sign_j_converges_monotonically_to_sign(magnitudes, signs):
    z = np.array(magnitudes) * np.array(signs[:len(magnitudes)])
    previous = np.full(z.shape, np.inf)
    for j in range(2, 1002, 2):
        gap = np.abs(nf.sign_j(z, j) - np.sign(z))
        assert np.all(gap <= previous), f"z={z!r}: gap grows at j={j}: {previous} -> {gap}"
        previous = gap
    assert np.all(previous < 1e-6), (z, previous)


@SETTINGS
@given(x=z_arrays, j=even_j, alpha=st.floats(0.1, 3.0))
def test_sig_is_power_times_sign_j(x, j, alpha):
    x = np.clip(x, -1e100, 1e100)  # keep |x|^alpha finite
    expected = np.abs(x) ** alpha * nf.sign_j(x, j)
    np.testing.assert_allclose(nf.sig(x, alpha, j), expected, rtol=1e-12, atol=0.0)


INVALID_J = [1, 3, 5, 41, 0, -2, -4, 2.0, 4.0, True, False]


@pytest.mark.parametrize("j", INVALID_J, ids=repr)
def test_invalid_order_is_refused(j, two_link_model):
    with pytest.raises(nf.InvalidGainError):
        nf.sign_j(0.5, j)
    with pytest.raises(nf.InvalidGainError):
        nf.sig(0.5, 1.5, j)
    gains = dict(PAPER_GAINS["NFTSMC"][1], j=j)
    with pytest.raises(nf.InvalidGainError):
        nf.NFTSMC(two_link_model, **gains)


def test_valid_orders_are_accepted():
    for j in (2, 4, 40, 1000, None):
        value = nf.sign_j(0.5, j)
        assert math.isfinite(float(value))
