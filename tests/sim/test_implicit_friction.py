"""The plant's implicit-friction step, where RK4 cannot resolve the Coulomb friction.

References, each independent of the step's code:

* the closed form of one light joint whose friction acts faster than the step: under a
  constant torque τ it moves at the velocity where b v + F_c tanh(v / v_s) = τ, and q moves
  with v (a link whose mass sits on its vertical axis has M = I_zz and no gravity torque);
* a torque below F_c from rest: the joint (nearly) does not move;
* RK4 with a step fine enough to resolve the Coulomb slope (h F_c / (v_s J) ≤ 2), on a
  joint where that is affordable: the implicit step at the coarse step agrees with it;
* the minimiser's optimality condition M (v⁺ − v*) + h (b v⁺ + F_c tanh(v⁺ / v_s)) = 0.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

import nftsmc_pin as nf
from nftsmc_pin.sim.batched import simulate_batch
from nftsmc_pin.sim.disturbance import ConstantTorque, SinusoidTorque
from nftsmc_pin.sim.implicit_friction import (
    IMPLICIT,
    RK4,
    ImplicitFrictionStep,
    friction_rate,
    implicit_friction_step,
)
from nftsmc_pin.sim.loop import simulate
from tests.sim._chains import write_urdf as write_chain

B, FC, J, VS = 2.0, 1.0, 1.4e-4, 1e-3  # the xArm's last joint: N m s/rad, N m, kg m^2, rad/s
DT = 1e-3



def write_urdf(path, joints) -> str:
    """The chain of :mod:`tests.sim._chains` with joints = [(name, b, F_c, I, x)], 0.1 kg links."""
    return write_chain(path, [(name, b, 0.1, inertia, x, f) for name, b, f, inertia, x in joints],
                       limit=30.0)


@pytest.fixture(scope="module")
def wrist(tmp_path_factory):
    path = write_urdf(tmp_path_factory.mktemp("wrist") / "wrist.urdf",
                      [("wrist", B, FC, J, 0.0)])
    return nf.load_model(path)


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    """A heavier shoulder with friction, then the light rubbing wrist."""
    path = write_urdf(tmp_path_factory.mktemp("arm") / "arm.urdf",
                      [("shoulder", 0.5, 0.3, 0.05, 0.0), ("wrist", B, FC, J, 0.3)])
    return nf.load_model(path)


def pushed(model, torque, duration=0.2, **options):
    """From rest, a constant external torque on every joint, no controller."""
    with pytest.warns(nf.DiscretizationWarning):  # the damping subdivides the period
        return simulate(model, None, None, np.zeros(model.nq), np.zeros(model.nv), duration,
                        DT, disturbance=ConstantTorque(torque), **options)


def quasi_static(torque: float) -> float:
    """The v where b v + F_c tanh(v / v_s) = τ (the wrist's only balance: J is negligible)."""
    return brentq(lambda v: B * v + FC * np.tanh(v / VS) - torque, -10.0, 10.0, xtol=1e-15)


def test_the_friction_rate_near_zero_velocity_decides_the_step(wrist):
    rows = np.array([[B], [FC], [VS]])
    assert friction_rate(wrist, rows) == pytest.approx((B + FC / VS) / J, rel=1e-9)
    assert isinstance(implicit_friction_step(wrist, rows, DT / 8), ImplicitFrictionStep)
    # no Coulomb friction, or one smooth enough for RK4 at this step: RK4 stays
    assert implicit_friction_step(wrist, np.array([[B], [0.0], [VS]]), DT / 8) is None
    smooth = np.array([[0.0], [FC], [FC * DT / (2.0 * J)]])  # h F_c / (v_s J) = 2 at h = dt
    assert implicit_friction_step(wrist, smooth, DT) is None
    # each alone within RK4's reach, together not (h (b + F_c / v_s) / J = 3.4 near v = 0):
    # RK4 had held such a joint at a spurious 0.2 rad/s
    both = np.array([[0.21], [0.1], [0.376]])
    assert DT * 0.21 / J < 2 and DT * 0.1 / (0.376 * J) < 2
    assert isinstance(implicit_friction_step(wrist, both, DT), ImplicitFrictionStep)


def test_damping_and_coulomb_together_let_a_free_joint_stop(tmp_path):
    """The case where each alone is within RK4's reach: the joint stops, it is not held moving."""
    model = nf.load_model(write_urdf(tmp_path / "w.urdf", [("wrist", 0.21, 0.0, J, 0.0)]))
    friction = nf.Friction(coulomb=0.1, smoothing=0.376)
    result = simulate(model, None, None, np.zeros(1), np.ones(1), 0.2, DT, friction=friction)
    assert result.settings["plant_step"] == IMPLICIT
    assert abs(result.v_final[0]) < 1e-9
    # the same with RK4 fine enough for it (h (b + F_c / v_s) / J = 0.17): both stop
    fine = simulate(model, None, None, np.zeros(1), np.ones(1), 0.2, DT, friction=friction,
                    substeps=20)
    assert fine.settings["plant_step"] == RK4 and abs(fine.v_final[0]) < 1e-9
    # where it stops: the implicit step is first order, here at h = dt = 1.5 J / b
    assert abs(fine.q_final[0] - result.q_final[0]) < 0.2 * abs(fine.q_final[0])


def test_a_light_rubbing_joint_moves_at_the_quasi_static_velocity(wrist):
    result = pushed(wrist, 1.5)
    assert result.settings["plant_step"] == IMPLICIT
    expected = quasi_static(1.5)  # 0.25 rad/s
    late = result.t >= 0.05
    assert np.abs(result.v[late, 0] - expected).max() < 1e-6
    # q moves with v: the position's slope is the velocity
    slope = np.diff(result.q[late, 0]) / DT
    assert np.abs(slope - expected).max() < 1e-6


def test_a_torque_below_the_coulomb_friction_barely_moves_it(wrist):
    result = pushed(wrist, 0.5)
    assert np.abs(result.v[:, 0]).max() < VS  # inside the smoothing, as the law has it
    assert abs(result.v[-1, 0] - quasi_static(0.5)) < 1e-9


def test_the_implicit_step_agrees_with_rk4_fine_enough_to_resolve_it(tmp_path):
    """A heavier joint (J = 0.02) where RK4 resolving F_c / v_s costs 60 steps per period."""
    heavy = nf.load_model(write_urdf(tmp_path / "heavy.urdf", [("elbow", 0.2, 1.0, 0.02, 0.0)]))
    # a torque that reverses: the joint sticks, breaks away and reverses through v = 0
    torque = SinusoidTorque(amplitude=2.0, frequency=2.0)
    fine = simulate(heavy, None, None, np.zeros(1), np.zeros(1), 1.0, DT, disturbance=torque,
                    substeps=120)
    coarse = simulate(heavy, None, None, np.zeros(1), np.zeros(1), 1.0, DT, disturbance=torque,
                      substeps=8)
    assert fine.settings["plant_step"] == RK4 and coarse.settings["plant_step"] == IMPLICIT
    assert np.abs(coarse.v - fine.v).max() < 0.02 * np.abs(fine.v).max()
    assert np.abs(coarse.q - fine.q).max() < 0.01 * np.abs(fine.q).max()


def test_the_step_solves_its_optimality_condition(arm):
    rows = np.array([arm.damping, arm.friction, np.full(arm.nv, VS)])
    step = ImplicitFrictionStep(arm, rows, DT / 8)
    q, v, tau = np.array([0.3, -0.2]), np.array([0.4, -0.001]), np.array([2.0, -0.7])
    before = v.copy()
    q_next, why = step(q.copy(), v, tau)
    assert why == ""
    data = arm.createData()
    target = before + step.h * pin.aba(arm, data, q, before, tau, pin.Convention.WORLD)
    mass = pin.crba(arm, data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    residual = mass @ (v - target) + step.h * (rows[0] * v + rows[1] * np.tanh(v / VS))
    assert np.abs(residual).max() < 1e-12
    assert np.allclose(q_next, q + step.h * v, atol=1e-15)
    assert step.iterations <= 20


def test_the_batched_engine_takes_the_same_step(arm):
    reference = nf.SinusoidReference(amplitude=0.2, frequency=0.5)
    controller = nf.SMC(arm, lam=5.0, K=20.0, phi=0.05)
    q0, v0 = np.array([0.1, -0.1]), np.zeros(2)
    with pytest.warns(nf.DiscretizationWarning):
        serial = simulate(arm, controller, reference, q0, v0, 0.3, DT)
    with pytest.warns(nf.DiscretizationWarning):
        batched = simulate_batch(arm, nf.SMC(arm, lam=5.0, K=20.0, phi=0.05), reference,
                                 [q0, q0], [v0, v0], 0.3, DT,
                                 frictions=[None, nf.Friction(coulomb=0.0, viscous=0.0)])
    assert serial.settings["plant_step"] == IMPLICIT
    for run in batched:
        assert run.settings["plant_step"] == IMPLICIT
        assert np.array_equal(run.q, serial.q) and np.array_equal(run.tau, serial.tau)


def test_a_batch_mixing_both_steps_gives_each_run_its_serial_result(tmp_path):
    """One plant, two frictions: one run stays on RK4, the other steps implicitly."""
    model = nf.load_model(write_urdf(tmp_path / "plain.urdf",
                                     [("shoulder", 0.0, 0.0, 0.05, 0.0),
                                      ("wrist", 0.0, 0.0, 0.01, 0.3)]))
    controller = nf.SMC(model, lam=5.0, K=20.0, phi=0.05)
    q0, v0 = np.array([0.1, -0.1]), np.zeros(2)
    frictions = [None, nf.Friction(coulomb=[0.0, 1.0], smoothing=1e-3)]
    serial = [simulate(model, nf.SMC(model, lam=5.0, K=20.0, phi=0.05), None, q0, v0, 0.3,
                       DT, friction=f) for f in frictions]
    batched = simulate_batch(model, controller, None, [q0, q0], [v0, v0], 0.3, DT,
                             frictions=frictions)
    assert [r.settings["plant_step"] for r in serial] == [RK4, IMPLICIT]
    for one, other in zip(serial, batched, strict=True):
        assert other.settings["plant_step"] == one.settings["plant_step"]
        assert np.array_equal(one.q, other.q) and np.array_equal(one.v, other.v)
