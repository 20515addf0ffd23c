"""Computed torque's mid-period form (``hold_period``): the law, its runs, its checks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.sim.batched import simulate_batch

KP, KD, H = 100.0, 20.0, 1e-3


@pytest.fixture(scope="module")
def so100():
    """The command line's default SO-100 run (0.1 s of it): plant, reference, q0, v0."""
    scenario = nf.Scenario.from_dict({"urdf": str(nf.example_robot_urdf("so100")),
                                      "controller": "computed_torque", "duration": 0.1,
                                      "dt": H})
    return scenario.prepare()


def _state(model, rng):
    return (pin.randomConfiguration(model), rng.standard_normal(model.nv),
            pin.randomConfiguration(model), rng.standard_normal(model.nv),
            rng.standard_normal(model.nv))


def _mid_period_torque(model, q, v, q_ref, v_ref, a_ref, h):
    """The law written out: RNEA at the state and reference predicted h/2 ahead (Taylor)."""
    data = model.createData()
    e, ed = pin.difference(model, q_ref, q), v - v_ref
    a = a_ref - KP * e - KD * ed
    q_mid = pin.integrate(model, q, v * h / 2 + a * h * h / 8)
    q_ref_mid = pin.integrate(model, q_ref, v_ref * h / 2 + a_ref * h * h / 8)
    e_mid = pin.difference(model, q_ref_mid, q_mid)
    ed_mid = (v + a * h / 2) - (v_ref + a_ref * h / 2)
    a_mid = a_ref - KP * e_mid - KD * ed_mid  # the mid-period a_cmd
    return pin.rnea(model, data, q_mid, v + a * h / 2, a_mid), a_mid


@pytest.mark.parametrize("robot", ["so100", "double_pendulum"])  # vector space, manifold
def test_the_law_is_the_mid_period_torque(rng, robot):
    model = nf.load_model(nf.example_robot_urdf(robot))
    args = _state(model, rng)
    law = nf.ComputedTorque(model, kp=KP, kd=KD, hold_period=H, joint_dynamics=False)
    assert law.hold_period == H
    tau, a_mid = _mid_period_torque(model, *args, H)
    np.testing.assert_allclose(law.compute(*args), tau, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(law.commanded_acceleration, a_mid, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(law.error, pin.difference(model, args[2], args[0]))


def test_off_is_the_plain_law_bit_for_bit(rng, so100):
    model = so100.controller.model
    q, v, q_ref, v_ref, a_ref = _state(model, rng)
    plain = pin.rnea(model, model.createData(), q, v, a_ref - KP * (q - q_ref) - KD * (v - v_ref))
    for law in (nf.ComputedTorque(model, kp=KP, kd=KD, hold_period=None),
                nf.ComputedTorque(model, kp=KP, kd=KD)):  # "dt" outside any run: plain
        assert law.hold_period is None
        np.testing.assert_array_equal(law.compute(q, v, q_ref, v_ref, a_ref), plain)
    off = nf.ComputedTorque(model, hold_period=None)
    off.use_period(H)  # a run does not turn on what was turned off
    assert off.hold_period is None
    fixed = nf.ComputedTorque(model, hold_period=2e-3)
    fixed.use_period(H)  # nor change a period given
    assert fixed.hold_period == 2e-3


def test_the_default_run_tracks_the_continuous_loop(so100):
    """On the exact model the loop should follow ë + kd ė + kp e = 0: e0 (1 + 10 t) e^(−10 t).

    Plain, the held torque leaves the gripper 2.5e-4 rad off that curve within 0.1 s;
    compensated, 2.5e-6 (every joint within 1e-5).
    """
    run, model = so100, so100.controller.model
    deviation = {}
    for choice in ("dt", None):
        law = nf.ComputedTorque(model, hold_period=choice)
        result = nf.simulate(run.plant, law, run.reference, run.q0, run.v0, 0.1, H)
        e0 = result.e[0]
        assert np.allclose(result.v[0], result.v_ref[0]) and np.allclose(e0, 0.1)
        ideal = e0 * ((1 + 10 * result.t) * np.exp(-10 * result.t))[:, None]
        deviation[choice] = np.abs(result.e - ideal).max(axis=0)
        assert result.settings["hold_period"] == (H if choice else None)
    assert deviation["dt"].max() < 1e-5
    assert deviation[None][-1] > 1e-4  # the gripper: what the compensation removes


def test_serial_and_batched_runs_give_the_same_torques(so100):
    run, model = so100, so100.controller.model
    q0 = np.array([run.q0, run.q0 + 0.02])
    batch = simulate_batch(run.plant, nf.ComputedTorque(model), run.reference, q0,
                           [run.v0, run.v0], 0.03, H, threads=1)
    for b in range(2):
        serial = nf.simulate(run.plant, nf.ComputedTorque(model), run.reference, q0[b],
                             run.v0, 0.03, H)
        np.testing.assert_array_equal(batch[b].tau, serial.tau)
        assert batch[b].settings["hold_period"] == serial.settings["hold_period"] == H


def test_dt_keeps_the_last_runs_period_after_it(rng, so100):
    model = so100.controller.model
    args = _state(model, rng)
    law, fresh = nf.ComputedTorque(model), nf.ComputedTorque(model)
    nf.simulate(so100.plant, law, so100.reference, so100.q0, so100.v0, 4 * H, H)
    assert law.hold_period == H and fresh.hold_period is None
    np.testing.assert_array_equal(law.compute(*args),
                                  nf.ComputedTorque(model, hold_period=H).compute(*args))
    assert not np.array_equal(law.compute(*args), fresh.compute(*args))
    nf.simulate(so100.plant, law, so100.reference, so100.q0, so100.v0, 8 * H, 2 * H)
    assert law.hold_period == 2 * H


def test_an_overflow_names_the_mid_period_state_and_the_sampled_one(two_link_model):
    law = nf.ComputedTorque(two_link_model, hold_period=1e-3)
    q, v, zero = np.array([0.5, 0.25]), np.array([1e160, 0.0]), np.zeros(2)
    with pytest.raises(nf.NumericalError) as caught:  # (C v ~ v^2 overflows)
        law.compute(q, v, zero, zero, zero)
    message = str(caught.value)
    assert "overflowed float64 (RNEA) at the mid-period state q_m = [" in message
    assert "(of the sampled q = [0.5, 0.25], v = [1e+160, 0.0], hold period 0.001 s)" in message
    with pytest.raises(nf.NumericalError, match=r"at q = \[0.5, 0.25\], v = \[1e\+160, 0.0\], "):
        nf.ComputedTorque(two_link_model, hold_period=None).compute(q, v, zero, zero, zero)


@pytest.mark.parametrize("bad", [0.0, -1e-3, float("nan"), float("inf"), "1ms", True, [1e-3]])
def test_bad_hold_periods_are_refused(so100, bad):
    with pytest.raises(nf.InvalidInputError, match=r"ComputedTorque: hold_period must be 'dt'"):
        nf.ComputedTorque(so100.controller.model, hold_period=bad)
