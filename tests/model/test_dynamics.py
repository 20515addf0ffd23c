"""Pinocchio's dynamics against independent references: eq. 3, finite differences, energy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.paper import TABLE_I, eq3_dynamics

N_STATES = 300


def random_states(model, rng, n):
    for _ in range(n):
        q = pin.randomConfiguration(model, -np.pi * np.ones(model.nq), np.pi * np.ones(model.nq))
        yield q, rng.uniform(-3, 3, model.nv), rng.uniform(-5, 5, model.nv)


def test_pinocchio_matches_eq3_on_the_paper_arm(two_link_model, rng):
    data = two_link_model.createData()
    worst = {"M": 0.0, "C": 0.0, "G": 0.0}
    for q, v, _ in random_states(two_link_model, rng, N_STATES):
        m_ref, c_ref, g_ref = eq3_dynamics(q, v)
        m = nf.mass_matrix(two_link_model, data, q)
        c = nf.coriolis_matrix(two_link_model, data, q, v)
        g = nf.gravity(two_link_model, data, q)
        for key, got, ref in (("M", m, m_ref), ("C", c, c_ref), ("G", g, g_ref)):
            worst[key] = max(worst[key], np.abs(got - ref).max())
        np.testing.assert_allclose(nf.nonlinear_effects(two_link_model, data, q, v),
                                   c_ref @ v + g_ref, rtol=0, atol=1e-12)
    assert max(worst.values()) < 1e-12, worst


def test_eq3_uses_table_one():
    m, _, g = eq3_dynamics([0.0, 0.0], [0.0, 0.0])
    assert m[1, 1] == pytest.approx(TABLE_I.m2 * TABLE_I.l2**2)
    assert g[0] == pytest.approx((6 + 4) * 9.81 * 0.5 + 4 * 9.81 * 0.4)
    _, _, g_up = eq3_dynamics([np.pi / 2, 0.0], [0.0, 0.0])  # arm straight up: no torque
    np.testing.assert_allclose(g_up, 0.0, atol=1e-12)


def test_mass_matrix_is_symmetric_positive_definite(robot_model, rng):
    data = robot_model.createData()
    for q, _, _ in random_states(robot_model, rng, 50):
        m = nf.mass_matrix(robot_model, data, q)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0


def test_mdot_minus_two_c_is_skew_symmetric(robot_model, rng):
    """Ṁ by central finite differences of M along v, on the manifold."""
    data = robot_model.createData()
    h = 1e-6
    for q, v, _ in random_states(robot_model, rng, 20):
        m_plus = nf.mass_matrix(robot_model, data, pin.integrate(robot_model, q, h * v))
        m_minus = nf.mass_matrix(robot_model, data, pin.integrate(robot_model, q, -h * v))
        m_dot = (m_plus - m_minus) / (2 * h)
        n = m_dot - 2 * nf.coriolis_matrix(robot_model, data, q, v)
        scale = max(1.0, np.abs(m_dot).max())
        np.testing.assert_allclose(n + n.T, 0.0, atol=1e-7 * scale)


def test_rnea_is_m_a_plus_c_v_plus_g(robot_model, rng):
    data = robot_model.createData()
    for q, v, a in random_states(robot_model, rng, 50):
        expected = (nf.mass_matrix(robot_model, data, q) @ a
                    + nf.coriolis_matrix(robot_model, data, q, v) @ v
                    + nf.gravity(robot_model, data, q))
        tau = pin.rnea(robot_model, data, q, v, a)
        np.testing.assert_allclose(tau, expected, rtol=1e-10, atol=1e-10)


def test_aba_inverts_rnea(robot_model, rng):
    data = robot_model.createData()
    for q, v, a in random_states(robot_model, rng, 50):
        tau = pin.rnea(robot_model, data, q, v, a)
        np.testing.assert_allclose(pin.aba(robot_model, data, q, v, tau), a, rtol=1e-9, atol=1e-9)


def total_energy(model, data, q, v):
    return (pin.computeKineticEnergy(model, data, q, v)
            + pin.computePotentialEnergy(model, data, q))


def test_free_motion_conserves_energy(robot_model, rng):
    """Zero torque, classic RK4 on the manifold: total energy drifts by < 1e-6 (relative)."""
    model, data = robot_model, robot_model.createData()
    q, v = pin.neutral(model), rng.uniform(-1, 1, model.nv)
    zero = np.zeros(model.nv)

    def accel(q, v):
        return pin.aba(model, data, q, v, zero)

    dt, steps = 5e-4, 4000  # 2 s
    e0 = total_energy(model, data, q, v)
    kinetic_peak = 0.0
    worst = 0.0
    for _ in range(steps):
        k1q, k1v = v, accel(q, v)
        k2q = v + 0.5 * dt * k1v
        k2v = accel(pin.integrate(model, q, 0.5 * dt * k1q), k2q)
        k3q = v + 0.5 * dt * k2v
        k3v = accel(pin.integrate(model, q, 0.5 * dt * k2q), k3q)
        k4q = v + dt * k3v
        k4v = accel(pin.integrate(model, q, dt * k3q), k4q)
        q = pin.integrate(model, q, dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q))
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        kinetic_peak = max(kinetic_peak, pin.computeKineticEnergy(model, data, q, v))
        worst = max(worst, abs(total_energy(model, data, q, v) - e0))
    assert worst / max(abs(e0), kinetic_peak) < 1e-6


@pytest.mark.parametrize(("helper", "args", "message"), [
    (nf.mass_matrix, ([0.0],), r"q must have shape \(2,\); got shape \(1,\)"),
    (nf.coriolis_matrix, ([0.0, 0.0], [0.0, np.inf]), r"v is not finite at index \[1\]"),
    (nf.gravity, ("ab",), r"q must be a numeric vector of size 2"),
    (nf.nonlinear_effects, ([0, 0], [[0, 0]]), r"v must have shape \(2,\); got shape \(1, 2\)"),
])
def test_dynamics_helpers_check_their_arguments(two_link_model, helper, args, message):
    with pytest.raises(nf.InvalidInputError, match=message):
        helper(two_link_model, two_link_model.createData(), *args)
