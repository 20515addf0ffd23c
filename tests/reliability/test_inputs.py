"""Reliability catalogue, inputs of the API (issue 10): every edge answers clearly.

Each case asserts the error class and a message naming the culprit, or that a value which
must be accepted (NumPy scalars, a nearly unit (cos, sin) pair) gives the same run as its
plain counterpart. Cases run with RuntimeWarnings turned into errors where the issue asks
that none leaks out.
"""

from __future__ import annotations

import gc
import json
import math
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import nftsmc_pin as nf
from nftsmc_pin import checks
from nftsmc_pin.checks import ROBOT_FILE_LIMIT, TEXT_FILE_LIMIT
from nftsmc_pin.cli.design import read_design
from nftsmc_pin.controllers import signs as _kernels
from nftsmc_pin.controllers.signs import J_MAX
from nftsmc_pin.exceptions import (
    InsufficientMemoryError,
    SimulationDivergedError,
    URDFNotFoundError,
)
from nftsmc_pin.model.cache import file_sha256
from nftsmc_pin.paper import NFTSMC_GAINS, Q0, SMC_GAINS, TSMC_GAINS
from nftsmc_pin.robust.budget import Uncertainty
from nftsmc_pin.sim import memory as _memory
from nftsmc_pin.sim import setup as simulate_module
from nftsmc_pin.sim.batched import simulate_batch
from nftsmc_pin.sim.disturbance import (
    ConstantTorque,
    ExternalTorque,
    Friction,
    MeasurementNoise,
    RandomTorque,
    SinusoidTorque,
    StepTorque,
    SumTorque,
)
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.sim.metrics import metrics
from nftsmc_pin.sim.reference import QuinticReference, Reference, SinusoidReference
from nftsmc_pin.sim.result import Result, read_csv
from nftsmc_pin.study.samples import Study
from nftsmc_pin.study.scenario import Scenario

SETTINGS = settings(max_examples=100, deadline=None)
EQ25 = {"offset": [math.pi / 4, -math.pi / 3], "amplitude": [math.pi / 6, math.pi / 3],
        "frequency": 0.1, "phase": [0.0, math.pi / 2]}
CONTROLLERS = {"NFTSMC": (nf.NFTSMC, NFTSMC_GAINS), "SMC": (nf.SMC, SMC_GAINS),
               "TSMC": (nf.TSMC, TSMC_GAINS),
               "ComputedTorque": (nf.ComputedTorque, {"kp": 100.0, "kd": 20.0})}


@pytest.fixture(scope="module")
def arm():
    return nf.load_model(nf.paper_urdf())


@pytest.fixture(scope="module")
def double_pendulum():
    return nf.load_model(nf.example_robot_urdf("double_pendulum"))


@pytest.fixture
def strict():
    """RuntimeWarnings (and every other warning) become errors inside the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def angles_to_q(theta) -> np.ndarray:
    return np.ravel(np.column_stack([np.cos(theta), np.sin(theta)]))


# == the order j of sign_j ===================================================================
BAD_ORDERS = [2**63, 2**64, 2**63 + 2, J_MAX + 2, 2.5, 2.0, np.float64(4.0), True,
              np.bool_(True), "2", 3, np.int64(5), 0, -2]


@pytest.mark.parametrize("j", BAD_ORDERS, ids=repr)
def test_bad_order_is_refused_everywhere(arm, j, strict):
    for call in (lambda: nf.sign_j(0.5, j), lambda: nf.sig(0.5, 1.5, j),
                 lambda: nf.NFTSMC(arm, **dict(NFTSMC_GAINS, j=j))):
        with pytest.raises(nf.InvalidGainError, match=r"j must be a positive even integer "
                           r"\(2 <= j <= 2\*\*53.*got "):
            call()


@pytest.mark.parametrize("j", [np.int64(4), np.int32(4), np.uint8(4), np.int16(2)], ids=repr)
def test_numpy_integer_orders_are_accepted(arm, j):
    assert nf.sign_j(0.5, j) == nf.sign_j(0.5, 4 if int(j) == 4 else 2)
    controller = nf.NFTSMC(arm, **dict(NFTSMC_GAINS, j=j))
    assert controller.j == int(j) and type(controller.j) is int


def test_the_largest_order_does_not_flip_the_sign(arm, strict):
    """j = 2**53 is the exact sign, to rounding, in NumPy and in the compiled law."""
    z = np.array([-1e10, -3.0, -1.0, -0.5, -1e-10, 0.0, 1e-10, 0.5, 1.0, 3.0, 1e10])
    np.testing.assert_array_equal(nf.sign_j(z, J_MAX), np.sign(z))
    with np.errstate(divide="ignore"):  # atanh(±1): the compiled law ignores the flag too
        assert [_kernels.smooth_sign(float(x), J_MAX) for x in z] == np.sign(z).tolist()
    state = ([0.7, -0.4], [0.9, -1.3], [0.1, 0.2], [0.0, 0.0], [0.0, 0.0])
    large = nf.NFTSMC(arm, **dict(NFTSMC_GAINS, j=J_MAX)).compute(*state)
    exact = nf.NFTSMC(arm, **dict(NFTSMC_GAINS, j=None)).compute(*state)
    np.testing.assert_allclose(large, exact, rtol=1e-12)


@SETTINGS
@given(j=st.integers(1, J_MAX // 2).map(lambda n: 2 * n),
       z=st.floats(-1e6, 1e6, allow_nan=False))
def test_compiled_sign_matches_eq7_for_any_order(j, z):
    """The one compiled sign_j (kernels, diagnostics, design, nf.sign_j) against eq. 7 written
    out here: tanh(j artanh w), w = z or 1/z, in Python's math."""
    with np.errstate(divide="ignore"):
        compiled = _kernels.smooth_sign(z, j)
    assert compiled == nf.sign_j(z, j)  # the same function from Python
    assert abs(compiled) <= 1.0
    assert compiled == 0.0 or math.copysign(1.0, compiled) == math.copysign(1.0, z)
    w = 1.0 / z if abs(z) > 1.0 else z
    expected = math.copysign(1.0, w) if abs(w) == 1.0 else math.tanh(j * math.atanh(w))
    assert abs(compiled - expected) <= 1e-12


def test_sign_j_and_sig_refuse_what_is_not_real(strict):
    with pytest.raises(nf.NonFiniteInputError, match=r"sign_j: z is NaN at index \[1\]"):
        nf.sign_j([0.1, math.nan], 2)
    for bad in (1 + 2j, [1.0, 1j], "0.5", None, [True, False]):
        with pytest.raises(nf.InvalidInputError, match=r"sign_j: z must be real numbers"):
            nf.sign_j(bad, 2)
    assert nf.sign_j(math.inf, 2) == 0.0 and nf.sign_j(-math.inf, None) == -1.0
    for alpha in (-0.5, math.nan, math.inf, None, True, 1j):
        with pytest.raises(nf.InvalidGainError, match=r"sig: alpha must be a finite real "
                           r"number >= 0"):
            nf.sig(0.0, alpha)
    with pytest.raises(nf.NumericalError, match=r"\|x\|\^alpha overflows float64 for "
                       r"alpha = 2 at \|x\| = 1e\+200"):
        nf.sig([1.0, -1e200], 2.0)
    with pytest.raises(nf.NonFiniteInputError, match=r"sig: x is not finite at index \[0\]"):
        nf.sig([math.inf], 1.5)


# == continuous joints: (cos, sin) pairs ======================================================
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_unnormalised_configuration_is_refused_naming_the_joint(double_pendulum, name):
    cls, gains = CONTROLLERS[name]
    controller = cls(double_pendulum, **gains)
    q_ref = angles_to_q([0.3, -0.2])
    zeros = np.zeros(2)
    for scale, bad in ((2.0, "q"), (0.0, "q"), (1.5, "q_ref")):
        q = angles_to_q([0.1, 0.4])
        args = [q, zeros, q_ref.copy(), zeros, zeros]
        target = args[0] if bad == "q" else args[2]
        target[2:] *= scale  # the second joint
        with pytest.raises(nf.InvalidInputError,
                           match=rf"{name}: {bad} is not a valid configuration: joint "
                           rf"'joint2' \(continuous, \(cos, sin\)\) has coordinates "
                           rf"{bad}\[2:4\] = .* of norm {scale:g}, which must be 1"):
            controller.compute(*args)


@SETTINGS
@given(scale=st.floats(1 - 1e-6 * 0.999, 1 + 1e-6 * 0.999),
       theta=st.lists(st.floats(-math.pi, math.pi), min_size=4, max_size=4),
       name=st.sampled_from(sorted(CONTROLLERS)))
def test_torque_never_scales_with_the_norm(double_pendulum, scale, theta, name):
    """Within the tolerance the pair is normalised: the torque is the unit pair's.

    Errors within 1e-3 of 0 are left out: there the laws' fractional powers (|e|^0.5)
    amplify the rounding of any normalisation, which is not what this test is about.
    """
    error = (np.array(theta[:2]) - theta[2:] + math.pi) % (2 * math.pi) - math.pi
    assume(np.abs(error).min() > 1e-3)
    cls, gains = CONTROLLERS[name]
    q, q_ref = angles_to_q(theta[:2]), angles_to_q(theta[2:])
    v, zeros = np.array([0.3, -0.1]), np.zeros(2)
    exact = cls(double_pendulum, **gains).compute(q, v, q_ref, zeros, zeros)
    scaled = cls(double_pendulum, **gains).compute(q * scale, v, q_ref / scale, zeros, zeros)
    np.testing.assert_allclose(scaled, exact, rtol=1e-10, atol=1e-12)


def test_without_normalising_the_torque_would_scale(double_pendulum):
    """What the check prevents: RNEA on a scaled pair scales the torque."""
    model, data = double_pendulum, double_pendulum.createData()
    q, v, a = angles_to_q([0.7, -0.4]), np.array([0.3, 0.2]), np.array([1.0, -2.0])
    raw = pin.rnea(model, data, q * (1 + 9e-7), v, a)
    exact = pin.rnea(model, data, q, v, a).copy()
    assert np.abs(raw - exact).max() > 1e-7 * np.abs(exact).max()
    controller = nf.ComputedTorque(model, kp=0.0, kd=0.0, joint_dynamics=False)  # RNEA alone
    ours = controller.compute(q * (1 + 9e-7), v, angles_to_q([0.0, 0.0]), v, a)
    np.testing.assert_allclose(ours, exact, rtol=1e-13)


@SETTINGS
@given(scale=st.one_of(st.floats(0.0, 1 - 2e-6), st.floats(1 + 2e-6, 1e6)))
def test_beyond_the_tolerance_is_refused(double_pendulum, scale):
    controller = nf.ComputedTorque(double_pendulum)
    q = angles_to_q([0.2, 0.1]) * scale
    with pytest.raises(nf.InvalidInputError, match=r"joint 'joint1'.*of norm"):
        controller.compute(q, [0, 0], angles_to_q([0, 0]), [0, 0], [0, 0])


def test_simulate_normalises_or_refuses_q0(double_pendulum):
    controller = nf.ComputedTorque(double_pendulum, kp=30.0, kd=8.0)
    unit = angles_to_q([0.4, -0.3])
    with pytest.raises(nf.InvalidInputError, match=r"simulate: q0 is not a valid configuration: "
                       r"joint 'joint1'.* of norm 2"):
        simulate(double_pendulum, controller, None, 2 * unit, [0.0, 0.0], 0.01, 1e-3)
    near = unit * (1 + 5e-7)
    result = simulate(double_pendulum, controller, None, near, [0.0, 0.0], 0.01, 1e-3)
    reference = simulate(double_pendulum, controller, None, unit, [0.0, 0.0], 0.01, 1e-3)
    np.testing.assert_allclose(result.q, reference.q, atol=1e-15)
    np.testing.assert_allclose(result.settings["q0"], unit, atol=1e-15)


def test_reference_base_must_be_a_configuration(double_pendulum):
    reference = SinusoidReference(amplitude=0.1, frequency=1.0, base=[1.0, 1.0, 1.0, 0.0])
    with pytest.raises(nf.InvalidInputError, match=r"SinusoidReference: base is not a valid "
                       r"configuration: joint 'joint1'.*norm 1.41421356"):
        reference.sample(double_pendulum, [0.0, 0.1])


# == gains, states, dt and substeps ============================================================
@pytest.mark.parametrize("bad", [None, True, False, 1 + 0j, "5", [True, False], [1.0, None]],
                         ids=repr)
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_gain_that_is_not_a_real_number_is_refused(arm, name, bad):
    cls, gains = CONTROLLERS[name]
    key = next(k for k in gains if k != "j")
    with pytest.raises(nf.InvalidGainError, match=rf"{name}: {key} must be a number or an array "
                       rf"of length nv = 2; got .*not real numbers\)|got None"):
        cls(arm, **dict(gains, **{key: bad}))


def test_torque_limit_true_is_refused(arm):
    with pytest.raises(nf.InvalidGainError, match=r"torque_limit must be a number .*True"):
        nf.SMC(arm, torque_limit=True)


@pytest.mark.parametrize(("bad", "kind"), [
    (np.array([0.1 + 0j, 0.2]), "complex"), ([0.1, 0.2j], "complex"),
    (np.array([True, False]), "booleans"), (["0.1", "0.2"], "text"), ([0.1, None], "None|not")])
@pytest.mark.parametrize("index", range(5))
def test_state_that_is_not_real_is_refused(arm, double_pendulum, bad, kind, index, strict):
    for model in (arm, double_pendulum):
        controller = nf.NFTSMC(model, **NFTSMC_GAINS)
        state = [pin.neutral(model), np.zeros(2), pin.neutral(model), np.zeros(2), np.zeros(2)]
        name = ("q", "v", "q_ref", "v_ref", "a_ref")[index]
        if model.nq == 4 and index in (0, 2):
            continue  # size 4 there: the size message, checked below
        state[index] = bad
        with pytest.raises(nf.InvalidInputError, match=rf"^{name} must be a numeric vector of "
                           rf"size 2; got .*({kind})"):
            controller.compute(*state)


def test_numpy_scalar_grid_arguments_are_accepted(arm):
    controller = nf.NFTSMC(arm, **NFTSMC_GAINS)
    reference = SinusoidReference(**EQ25)
    plain = simulate(arm, controller, reference, Q0, [0.0, 0.0], 0.02, 1e-3, substeps=2)
    for dt, duration, substeps in ((np.float32(1e-3), np.float32(0.02), np.int64(2)),
                                   (np.float64(1e-3), np.float64(0.02), np.int32(2)),
                                   (1e-3, 0.02, np.uint8(2))):
        run = simulate(arm, controller, reference, Q0, [0.0, 0.0], duration, dt,
                       substeps=substeps)
        np.testing.assert_array_equal(run.q, plain.q)
        assert run.settings["dt"] == 1e-3 and run.settings["substeps"] == 2


@pytest.mark.parametrize(("options", "message"), [
    ({"dt": np.complex128(1e-3)}, r"dt must be a finite number > 0 \[s\]; got .*complex"),
    ({"dt": None}, r"dt must be a finite number > 0 \[s\]; got None"),
    ({"dt": True}, r"dt must be a finite number > 0 \[s\]; got True"),
    ({"substeps": np.float64(2.0)}, r"substeps must be an integer >= 1; got 2.0 \(float64\)"),
    ({"substeps": np.bool_(True)}, r"substeps must be an integer >= 1; got True"),
    ({"velocity_bound": math.nan}, r"velocity_bound must be > 0 \[rad/s\].*got nan"),
    ({"velocity_bound": -1.0}, r"velocity_bound must be > 0 \[rad/s\].*got -1.0"),
    ({"velocity_bound": 0}, r"velocity_bound must be > 0"),
    ({"velocity_bound": None}, r"velocity_bound must be a real number"),
    ({"velocity_bound": "1e4"}, r"velocity_bound must be a real number"),
    ({"record_every": 0}, r"record_every must be an integer >= 1; got 0"),
    ({"record_every": 2.0}, r"record_every must be an integer >= 1; got 2.0"),
    ({"record_every": True}, r"record_every must be an integer >= 1; got True"),
    ({"progress": 5}, r"progress must be None or a callable"),
    ({"reference": "sine"}, r"reference must be None or a Reference.*got str"),
    ({"disturbance": 3.0}, r"disturbance must be None or an ExternalTorque.*got float"),
    ({"friction": {"viscous": 1.0}}, r"friction must be None or a Friction; got dict"),
    ({"noise": 0.1}, r"noise must be None or a MeasurementNoise; got float"),
    ({"controller": object()}, r"controller must be None or have a method compute"),
    ({"plant": "two_link.urdf"},
     r"plant must be a pinocchio.Model or an engine plant such as MujocoPlant; got str"),
    ({"friction": Friction(viscous=True)}, r"viscous must be a number .*True"),
    ({"friction": Friction(coulomb=math.nan)}, r"coulomb must be finite"),
    ({"actuator_limit": True}, r"actuator_limit must be a number .*True"),
    ({"actuator_limit": math.nan}, r"actuator_limit must satisfy actuator_limit > 0; got nan"),
])
def test_simulate_arguments_are_checked(arm, options, message):
    arguments = {"plant": arm, "controller": None, "reference": None, "q0": Q0,
                 "v0": [0.0, 0.0], "duration": 0.01, "dt": 1e-3}
    keywords = {k: options[k] for k in options if k not in arguments}
    arguments.update({k: v for k, v in options.items() if k in arguments})
    with pytest.raises(nf.InvalidInputError, match=message):
        simulate(*arguments.values(), **keywords)


def test_infinite_velocity_bound_means_none(arm):
    run = simulate(arm, None, None, Q0, [0.0, 0.0], 0.01, 1e-3, velocity_bound=math.inf)
    assert run.t.size == 10


# == the log fits in memory; recording every k-th instant =======================================
def test_a_log_that_does_not_fit_is_refused_before_the_run(arm, monkeypatch):
    monkeypatch.setattr(_memory, "available_memory", lambda: 4 * 10**9)
    with pytest.raises(InsufficientMemoryError) as info:
        simulate(arm, nf.NFTSMC(arm, **NFTSMC_GAINS), None, Q0, [0.0, 0.0], 1e6, 1e-3)
    message = str(info.value)
    assert "recording 1000000000 instants" in message and "4 GB are available" in message
    assert "needs about 184 GB" in message
    assert info.value.needed == 184 * 10**9 + 8 * 8192 * 7 and info.value.available == 4e9
    assert isinstance(info.value, MemoryError) and isinstance(info.value, nf.InvalidInputError)
    k = int(message.split("record_every=")[1].split()[0])
    needed = _memory.log_bytes(-(-10**9 // k), 2, 2, 8192, 1, False, False)
    assert needed <= 0.9 * 4e9 / 2 + 8 * 8192 * 7  # the suggested k fits in half
    # and that k passes the check (the run itself would take hours: not run here)
    _memory.check_log_memory(-(-10**9 // k), 10**9, k, 2, 2, 8192, 1, False, False,
                             available=4 * 10**9)


def test_the_real_machine_refuses_a_billion_instants(arm):
    """No monkeypatch: today's MemAvailable is far below 184 GB (checked in milliseconds)."""
    available = _memory.available_memory()
    if available is None or available > 150e9:
        pytest.skip(f"cannot tell or too much memory here ({available})")
    with pytest.raises(InsufficientMemoryError, match=r"needs about 184 GB"):
        simulate(arm, None, None, Q0, [0.0, 0.0], 1e6, 1e-3)


@pytest.mark.parametrize("every", [1, 3, 7, 50])
def test_record_every_keeps_every_kth_instant_of_the_same_run(arm, monkeypatch, every):
    """Thinned and chunked (chunks of 13 periods) runs equal the full run, bit for bit."""
    def run(record_every, chunk):
        monkeypatch.setattr(simulate_module, "CHUNK", chunk)
        return simulate(arm, nf.NFTSMC(arm, **NFTSMC_GAINS), SinusoidReference(**EQ25), Q0,
                        [0.1, -0.2], 0.2, 1e-3, substeps=2,
                        disturbance=SumTorque([StepTorque(1.0, 0.0375),
                                               RandomTorque(std=2.0, hold=0.007, seed=4)]),
                        noise=MeasurementNoise(q_std=1e-4, v_std=1e-3, seed=9),
                        record_every=record_every)
    full, thin = run(1, 8192), run(every, 13)
    for name in ("t", "q", "v", "tau", "q_ref", "v_ref", "e", "s"):
        np.testing.assert_array_equal(getattr(thin, name), getattr(full, name)[::every], name)
    np.testing.assert_array_equal(thin.q_final, full.q_final)
    assert thin.settings["record_every"] == every and thin.record_every == every
    assert thin.sample_period == pytest.approx(every * 1e-3, rel=1e-15)
    assert thin.settings["calls"] == 200


def test_metrics_of_a_thinned_run_use_its_grid(arm):
    reference = SinusoidReference(**EQ25)
    full = simulate(arm, nf.SMC(arm, **SMC_GAINS), reference, Q0, [0.0, 0.0], 1.0, 1e-3)
    thin = simulate(arm, nf.SMC(arm, **SMC_GAINS), reference, Q0, [0.0, 0.0], 1.0, 1e-3,
                    record_every=10)
    by_hand = Result(t=full.t[::10], q=full.q[::10], v=full.v[::10], tau=full.tau[::10],
                     q_ref=full.q_ref[::10], v_ref=full.v_ref[::10], e=full.e[::10],
                     s=full.s[::10], q_final=full.q_final, v_final=full.v_final,
                     settings={"dt": 1e-2})
    m_thin, m_hand, m_full = metrics(thin), metrics(by_hand), metrics(full)
    for name in ("iae", "ise", "itae", "effort", "peak_torque", "torque_variation",
                 "high_frequency_share", "convergence_time"):
        np.testing.assert_allclose(getattr(m_thin, name), getattr(m_hand, name), rtol=1e-12)
    assert m_thin.duration == pytest.approx(1.0)
    # an estimate of the full run's integrals: the error decays smoothly here
    np.testing.assert_allclose(m_thin.iae, m_full.iae, rtol=0.05)
    bad = Result(**{**by_hand.__dict__, "settings": {"dt": 1e-3, "record_every": 2.5}})
    with pytest.raises(nf.InvalidInputError, match=r"record_every'\] must be an integer >= 1"):
        metrics(bad)


@pytest.mark.parametrize("every", [7, 999, 1000])
def test_metrics_of_a_thinned_run_cover_exactly_the_run(arm, every):
    """A record_every that does not divide the run: the last sample stands for what is left.

    The reference is the full run (record_every = 1). Each recorded sample stands for at
    most r - 1 unrecorded ones, each within the integrand's total variation on the block of
    it, so every integral is within (r - 1) dt TV(f) of the full run's (the module docstring
    of metrics); the duration is the run's to rounding.
    """
    reference, dt = SinusoidReference(**EQ25), 1e-3
    full = simulate(arm, nf.SMC(arm, **SMC_GAINS), reference, Q0, [0.0, 0.0], 1.0, dt)
    thin = simulate(arm, nf.SMC(arm, **SMC_GAINS), reference, Q0, [0.0, 0.0], 1.0, dt,
                    record_every=every)
    m_full, m_thin = metrics(full), metrics(thin)
    assert m_thin.duration == pytest.approx(1.0, rel=1e-12) == m_full.duration
    for name, integrand in (("iae", np.abs(full.e)), ("ise", full.e**2),
                            ("itae", full.t[:, None] * np.abs(full.e)), ("effort", full.tau**2)):
        variation = np.abs(np.diff(integrand, axis=0)).sum(axis=0)
        bound = (every - 1) * dt * variation * (1 + 1e-9) + 1e-15
        assert np.all(np.abs(getattr(m_thin, name) - getattr(m_full, name)) <= bound), name
    # the rms torque is the weighted mean's: sqrt(effort / T)
    np.testing.assert_allclose(m_thin.rms_torque, np.sqrt(m_thin.effort / 1.0), rtol=1e-12)


def test_a_record_every_beyond_the_run_is_refused(arm):
    with pytest.raises(nf.InvalidInputError, match=r"record_every must be at most the run's "
                       r"1000 control periods \(duration / dt\); got 1000000, which would "
                       r"record t = 0 alone"):
        simulate(arm, None, None, Q0, [0.0, 0.0], 1.0, 1e-3, record_every=10**6)
    with pytest.raises(nf.InvalidInputError, match=r"at most the run's 10 control periods"):
        simulate_batch(arm, nf.SMC(arm, **SMC_GAINS), None, [Q0], [[0.0, 0.0]], 0.01, 1e-3,
                          record_every=11)


def test_a_diverged_thinned_run_keeps_its_grid(arm):
    with pytest.raises(SimulationDivergedError) as info:
        simulate(arm, None, None, Q0, [0.0, 0.0], 1.0, 1e-3, record_every=4,
                 disturbance=StepTorque(value=1e9, t_step=0.1005))
    partial = info.value.result
    assert partial.t.size == partial.q.shape[0] == partial.e.shape[0]
    np.testing.assert_allclose(np.diff(partial.t), 4e-3)
    assert partial.t[-1] <= info.value.time


# == disturbances and references ================================================================
@pytest.mark.parametrize(("make", "error", "message"), [
    (lambda: StepTorque(1.0, t_step=math.nan), nf.InvalidInputError,
     r"StepTorque: t_step must be a real number with finite \[s\]; got nan"),
    (lambda: StepTorque(1.0, t_step=math.inf), nf.InvalidInputError, r"t_step .*got inf"),
    (lambda: StepTorque(1.0, t_step="1"), nf.InvalidInputError, r"t_step must be a real number"),
    (lambda: StepTorque(None), nf.InvalidInputError, r"StepTorque: value must be a number"),
    (lambda: StepTorque([1.0, math.nan]), nf.NonFiniteInputError,
     r"StepTorque: value must be finite"),
    (lambda: ConstantTorque(True), nf.InvalidInputError, r"ConstantTorque: value .*True"),
    (lambda: ConstantTorque(1j), nf.InvalidInputError, r"ConstantTorque: value .*complex"),
    (lambda: SinusoidTorque(1.0, frequency=math.nan), nf.NonFiniteInputError,
     r"SinusoidTorque: frequency must be finite"),
    (lambda: SinusoidTorque(1.0, phase=[[0.0]]), nf.InvalidInputError,
     r"SinusoidTorque: phase must be a scalar or a vector"),
    (lambda: RandomTorque(1.0, hold=0.0), nf.InvalidInputError,
     r"RandomTorque: hold must be a real number with hold > 0 \[s\]; got 0.0"),
    (lambda: RandomTorque(1.0, hold=-0.01), nf.InvalidInputError, r"hold > 0 .*got -0.01"),
    (lambda: RandomTorque(1.0, hold=math.nan), nf.InvalidInputError, r"hold > 0 .*got nan"),
    (lambda: RandomTorque(1.0, hold=math.inf), nf.InvalidInputError, r"hold > 0 .*got inf"),
    (lambda: RandomTorque(1.0, hold=None), nf.InvalidInputError, r"hold must be a real number"),
    (lambda: RandomTorque(-1.0), nf.InvalidInputError, r"RandomTorque: std must be >= 0"),
    (lambda: RandomTorque(1.0, seed=-1), nf.InvalidInputError,
     r"RandomTorque: seed must be an integer >= 0; got -1"),
    (lambda: RandomTorque(1.0, seed=2.7), nf.InvalidInputError,
     r"RandomTorque: seed must be an integer >= 0; got 2.7"),
    (lambda: RandomTorque(1.0, seed=True), nf.InvalidInputError, r"seed must be an integer"),
    (lambda: RandomTorque(1.0, seed=None), nf.InvalidInputError,
     r"seed must be an integer >= 0 \(None would give an unreproducible run\)"),
    (lambda: MeasurementNoise(0.1, seed=-3), nf.InvalidInputError,
     r"MeasurementNoise: seed must be an integer >= 0; got -3"),
    (lambda: MeasurementNoise(q_std=True), nf.InvalidInputError,
     r"MeasurementNoise: q_std must be a number .*True"),
    (lambda: MeasurementNoise(v_std=-1.0), nf.InvalidInputError, r"v_std must be finite and >= 0"),
    (lambda: SumTorque([1.0]), nf.InvalidInputError,
     r"SumTorque: parts\[0\] must be an ExternalTorque .*got float"),
    (lambda: SumTorque(StepTorque(1.0)), nf.InvalidInputError,
     r"SumTorque: parts must be a list of external torques"),
    (lambda: SinusoidReference(amplitude=math.nan), nf.NonFiniteInputError,
     r"SinusoidReference: amplitude must be finite"),
    (lambda: SinusoidReference(frequency=None), nf.InvalidInputError,
     r"SinusoidReference: frequency must be a number"),
    (lambda: SinusoidReference(base="neutral"), nf.InvalidInputError,
     r"SinusoidReference: base must be a number"),
    (lambda: QuinticReference(goal=1.0, duration=0.0), nf.InvalidInputError,
     r"QuinticReference: duration must be > 0 \[s\]"),
    (lambda: QuinticReference(goal=1.0, duration=math.nan), nf.InvalidInputError,
     r"duration must be > 0 \[s\].*got nan"),
    (lambda: QuinticReference(goal=1.0, duration=1e-200), nf.InvalidInputError,
     r"duration must be > 0 \[s\] and >= 1e-150, so that 1/duration\^2 is finite"),
    (lambda: QuinticReference(goal=1.0, t_start=math.nan), nf.InvalidInputError,
     r"QuinticReference: t_start must be finite \[s\]; got nan"),
    (lambda: QuinticReference(goal=[1.0, True]), nf.InvalidInputError,
     r"QuinticReference: goal must be a number"),
], ids=lambda x: "" if callable(x) else None)
def test_disturbance_and_reference_parameters_are_checked(make, error, message):
    with pytest.raises(error, match=message):
        make()


def test_a_parameter_broken_after_construction_is_caught_at_use(arm):
    step = StepTorque(1.0, t_step=0.5)
    step.t_step = math.nan
    with pytest.raises(nf.InvalidInputError, match=r"StepTorque: t_step .*got nan"):
        simulate(arm, None, None, Q0, [0.0, 0.0], 0.01, 1e-3, disturbance=step)


def test_a_hold_far_below_the_step_is_refused_not_drawn(strict):
    torque = RandomTorque(1.0, hold=1e-12, seed=0)
    with pytest.raises(nf.InvalidInputError, match=r"RandomTorque: hold = 1e-12 s needs "
                       r"\d+ draws"):
        torque.torque(np.linspace(0.0, 1.0, 11), 2)


def test_random_torque_in_stretches_equals_one_piece():
    t = np.arange(20000) * 1e-4
    whole = RandomTorque(std=[1.0, 3.0], hold=0.003, seed=5).torque(t, 2)
    pieces = RandomTorque(std=[1.0, 3.0], hold=0.003, seed=5)
    joined = np.vstack([pieces.torque(t[i:i + 777], 2) for i in range(0, t.size, 777)])
    np.testing.assert_array_equal(joined, whole)
    np.testing.assert_array_equal(pieces.torque(t[:50], 2), whole[:50])  # back to the start


def test_reference_that_overflows_is_refused_naming_it(arm, strict):
    with pytest.raises(nf.InvalidInputError, match=r"SinusoidReference: a_ref is not finite at "
                       r"t = 0 s, joint 0 \(nan\): its parameters overflow float64"):
        SinusoidReference(amplitude=1.0, frequency=1e160).sample(arm, [0.0, 0.1])
    with pytest.raises(nf.NonFiniteInputError, match=r"SinusoidReference: t must be finite"):
        SinusoidReference(amplitude=1.0).sample(arm, [0.0, math.nan])


# == overflow diagnoses ==========================================================================
def test_tiny_gains_that_overflow_the_law_are_refused_at_construction(arm, strict):
    with pytest.raises(nf.InvalidGainError, match=r"NFTSMC: k2 must satisfy 1/\(k2 beta\) "
                       r"finite in float64"):
        nf.NFTSMC(arm, **dict(NFTSMC_GAINS, k2=1e-320))
    with pytest.raises(nf.InvalidGainError, match=r"TSMC: eps must satisfy alpha beta "
                       r"eps\^\(beta-1\) finite"):
        nf.TSMC(arm, **dict(TSMC_GAINS, eps=1e-320, beta=0.01))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_gain_at_1e_320_answers_clearly(arm, name, strict):
    """A subnormal gain is refused with its name, or gives a finite torque: no warning."""
    cls, gains = CONTROLLERS[name]
    for key in gains:
        if key == "j":
            continue
        try:
            controller = cls(arm, **dict(gains, **{key: 1e-320}))
        except nf.InvalidGainError as exc:
            assert f"{key}" in str(exc)
            continue
        tau = controller.compute([0.3, -0.2], [0.5, 0.1], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0])
        assert np.isfinite(tau).all(), (key, tau)


def test_overflow_from_large_gains_names_the_gain_not_the_units(arm, strict):
    controller = nf.ComputedTorque(arm, kp=1e308, kd=1.0)
    with pytest.raises(nf.NumericalError) as info:
        controller.compute([10.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    message = str(info.value)
    assert "joint 'joint1' (dof 0): the term kp e is not finite" in message
    assert "the gains (kp = 1e+308) are too large" in message and "units" not in message


def test_overflow_from_a_huge_state_asks_about_units(arm, strict):
    controller = nf.ComputedTorque(arm, kp=1e10, kd=1.0)
    with pytest.raises(nf.NumericalError, match=r"joint 'joint2' \(dof 1\): the term kp e is "
                       r"not finite; the state is far out of range \(e = -1e\+300\): "
                       r"are the state and the references in the model's units\?"):
        controller.compute([0.0, 0.0], [0.0, 0.0], [0.0, 1e300], [0.0, 0.0], [0.0, 0.0])


def test_rnea_overflow_names_the_commanded_acceleration(arm, strict):
    controller = nf.ComputedTorque(arm, kp=1e308, kd=0.0)
    with pytest.raises(nf.NumericalError, match=r"the torque M a_cmd \+ C v \+ G overflowed "
                       r"float64 \(RNEA\).*a_cmd = \[-1e\+308"):
        controller.compute([1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


GAIN_KEYS = [(name, key) for name, (_, gains) in sorted(CONTROLLERS.items()) for key in gains
             if key != "j"]


@SETTINGS
@given(which=st.sampled_from(GAIN_KEYS),
       scale=st.sampled_from([1e-320, 1e-300, 1e-150, 1e150, 1e300, 1.7e308]),
       state=st.lists(st.sampled_from([0.0, 1e-300, 0.3, -2.0, 1e5, -1e150, 1e300]),
                      min_size=8, max_size=8))
def test_extreme_gains_and_states_never_leak_a_warning(arm, which, scale, state):
    """Any finite gain and state: a finite torque or a library error, never a warning."""
    name, key = which
    cls, gains = CONTROLLERS[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            controller = cls(arm, **dict(gains, **{key: gains[key] * scale}))
            tau = controller.compute(state[0:2], state[2:4], state[4:6], state[6:8],
                                     [0.0, 0.0])
        except nf.InvalidGainError as exc:
            assert str(exc).startswith(f"{name}: ")
        except nf.NumericalError as exc:
            message = str(exc)
            assert message.startswith(f"{name}: ") and "overflowed float64" in message
            if "moderate state" in message:
                assert "are too large" in message
        else:
            assert np.isfinite(tau).all()


def test_metrics_of_huge_torques_leak_no_warning(strict):
    tau = np.full((10, 2), 1e200)
    run = Result(t=np.arange(10) * 1e-3, q=np.zeros((10, 2)), v=np.zeros((10, 2)), tau=tau,
                 q_ref=np.zeros((10, 2)), v_ref=np.zeros((10, 2)), e=np.zeros((10, 2)),
                 s=np.zeros((10, 2)), q_final=np.zeros(2), v_final=np.zeros(2),
                 settings={"dt": 1e-3})
    assert np.isinf(metrics(run).effort).all()


# == beyond the list ======================================================================
class _ShortReference(SinusoidReference):
    def sample(self, model, t):
        q_ref, v_ref, a_ref = super().sample(model, t)
        return q_ref[:-1], v_ref, a_ref


class _NaNTorque(ConstantTorque):
    def torque(self, t, nv):
        values = super().torque(t, nv)
        values[np.asarray(t) >= 0.005] = math.nan
        return values


class _WideTorque(ConstantTorque):
    def torque(self, t, nv):
        return np.zeros((len(t), nv + 1))


class _NoTorque(ExternalTorque):
    """Forgets to define torque."""


@pytest.mark.parametrize(("options", "error", "message"), [
    ({"reference": Reference()}, nf.InvalidInputError,
     r"reference Reference must implement displacement\(t, nv\)"),
    ({"disturbance": _NoTorque()}, nf.InvalidInputError,
     r"disturbance _NoTorque must implement torque\(t, nv\)"),
    ({"reference": _ShortReference()}, nf.InvalidInputError,
     r"reference _ShortReference: q_ref must have shape \(10, 2\) of real numbers; got shape "
     r"\(9, 2\)"),
    ({"disturbance": _NaNTorque(1.0)}, nf.InvalidInputError,
     r"disturbance _NaNTorque\(value=1.0\) is not finite at t = 0.005 s"),
    ({"disturbance": _WideTorque(1.0)}, nf.InvalidInputError,
     r"disturbance _WideTorque.torque\(t, nv\) must return 10 rows of nv = 2 real numbers; "
     r"got shape \(10, 3\)"),
])
def test_user_references_and_disturbances_are_checked(arm, options, error, message, strict):
    options = dict(options)
    reference = options.pop("reference", None)
    with pytest.raises(error, match=message):
        simulate(arm, nf.SMC(arm, **SMC_GAINS), reference, Q0, [0.0, 0.0], 0.01, 1e-3,
                 **options)


def test_zero_dimensional_arrays_are_numbers(arm):
    run = simulate(arm, None, None, Q0, [0.0, 0.0], np.array(0.01), np.array(1e-3),
                   substeps=np.array(2))
    assert run.t.size == 10 and run.settings["substeps"] == 2


def test_sampling_ratio_checks_dt(arm):
    for dt in (None, -1e-3, math.nan, "1e-3", 1j):
        with pytest.raises(nf.InvalidInputError, match=r"SMC: dt must be a"):
            nf.SMC(arm, **SMC_GAINS).sampling_ratio(dt)


def test_metrics_refuse_a_complex_result(strict):
    run = Result(t=np.arange(3) * 1e-3, q=np.zeros((3, 1)), v=np.zeros((3, 1)),
                 tau=np.zeros((3, 1)), q_ref=np.zeros((3, 1)), v_ref=np.zeros((3, 1)),
                 e=np.full((3, 1), 1e-3 + 1j), s=np.zeros((3, 1)), q_final=np.zeros(1),
                 v_final=np.zeros(1), settings={"dt": 1e-3})
    with pytest.raises(nf.InvalidInputError, match=r"result.e must hold real numbers; got .*"
                       r"complex"):
        metrics(run)


def test_bool_inside_a_list_is_not_read_as_one(arm):
    with pytest.raises(nf.InvalidGainError, match=r"k1 must be a number .*\[5.0, True\]"):
        nf.NFTSMC(arm, **dict(NFTSMC_GAINS, k1=[5.0, True]))
    with pytest.raises(nf.InvalidInputError, match=r"^v must be a numeric vector of size 2"):
        nf.SMC(arm).compute([0.0, 0.0], [0.0, True], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


@pytest.mark.parametrize("every", [1, 3])
def test_a_run_overflowing_float64_leaks_no_warning(arm, every, strict):
    with pytest.raises(SimulationDivergedError, match=r"simulation diverged at t = .* state not "
                       r"finite or beyond the velocity bound \(inf rad/s\)") as info:
        simulate(arm, nf.SMC(arm, **SMC_GAINS), None, Q0, [0.0, 0.0], 0.05, 1e-3,
                 disturbance=StepTorque(value=1.7e308, t_step=0.0205), velocity_bound=math.inf,
                 record_every=every)
    assert np.isfinite(info.value.result.q).all()


def test_the_inputs_page_code_runs(tmp_path, monkeypatch):
    """docs/inputs.md's examples run as shown, in one session."""
    import re
    from pathlib import Path

    page = Path(__file__).resolve().parents[2] / "docs" / "inputs.md"
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
    assert len(blocks) == 2
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "inputs.md", "exec"), namespace)
    assert namespace["tau"].shape == (2,) and namespace["run"].record_every == 10


# -- text inputs are files, read whole and bounded -------------------------------------------

def _design_json(path, prefix: bytes = b"") -> str:
    path.write_bytes(prefix + json.dumps({"controller": "smc", "gains": {"K": 1.0}}).encode())
    return str(path)


def _resume_runs(path):
    """Open ``path`` as a resumed study's results file (what ``--resume`` reads)."""
    from nftsmc_pin.study.store import ResultsFile

    ResultsFile(path, {"study": {}}, resume=True)


#: Every reader of a file the library takes: (name, call on a path, the error class).
READERS = {
    "scenario": (lambda p: Scenario.from_toml(p), nf.InvalidInputError),
    "study": (lambda p: Study.from_toml(p), nf.InvalidInputError),
    "design (--gains-from)": (lambda p: read_design(p), nf.InvalidInputError),
    "Result.load": (lambda p: Result.load(p), nf.InvalidInputError),
    "read_csv": (lambda p: read_csv(p), nf.InvalidInputError),
    "URDF": (lambda p: nf.load_model(p), URDFNotFoundError),
    "runs.jsonl (resume)": (_resume_runs, nf.InvalidInputError),
}


@pytest.mark.parametrize("reader", sorted(READERS))
def test_a_fifo_is_refused_at_once(fifo, reader):
    call, error = READERS[reader]
    with pytest.raises(error, match=r"is a FIFO \(named pipe\), not a regular file: refused"):
        fifo.call(lambda: call(fifo.path))  # a regression blocks in open(): fails in 20 s
    assert file_sha256(fifo.path) is None  # the robot cache's digest does not read it either


_DEVICE_CHILD = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))  # a regression: MemoryError
from tests.reliability.test_inputs import READERS
for device in ("/dev/zero", "/dev/urandom"):
    for name, (call, error) in sorted(READERS.items()):
        try:
            call(device)
        except error as exc:
            print(device, "|", name, "|", exc)
        except BaseException as exc:
            print(device, "|", name, "|", type(exc).__name__, exc)
"""


def test_a_device_is_refused_unread():
    """/dev/zero and /dev/urandom never end: each reader refuses them before reading.

    In a child process with 4 GiB of address space and a time limit, so that a regression
    fails this test instead of filling the machine's memory.
    """
    checkout = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", _DEVICE_CHILD], capture_output=True,
                          text=True, timeout=120, cwd=checkout,
                          env={**os.environ, "PYTHONPATH": str(checkout)})
    answers = {tuple(line.split(" | ", 2)[:2]): line.split(" | ", 2)[2]
               for line in done.stdout.splitlines()}
    assert set(answers) == {(d, r) for d in ("/dev/zero", "/dev/urandom") for r in READERS}, \
        done.stdout + done.stderr
    for (device, reader), message in answers.items():
        assert f"{device} is a character device, not a regular file" in message, (reader,
                                                                                  message)


@pytest.mark.parametrize("reader", ["scenario", "study", "design (--gains-from)", "URDF"])
def test_an_oversize_file_is_refused_unread(tmp_path, reader):
    call, error = READERS[reader]
    limit = ROBOT_FILE_LIMIT if reader == "URDF" else TEXT_FILE_LIMIT
    path = tmp_path / "huge"
    with path.open("wb") as stream:  # sparse: nothing written but its size
        stream.truncate(limit + 1)
    with pytest.raises(error, match=r"is \d.* more than the \d+ MiB a .* may have here"):
        call(path)


def test_a_resumed_results_file_over_its_cap_says_the_cap(tmp_path, monkeypatch):
    from nftsmc_pin.study import store

    path = tmp_path / "runs.jsonl"
    path.write_text('{"study": {}}\n' + '{"sample": 0}\n' * 100)
    monkeypatch.setattr(store, "RUNS_FILE_LIMIT", 1024)
    with pytest.raises(nf.InvalidInputError, match=r"runs.jsonl is 1.\d+ KiB, more than the "
                       r"1 KiB a study's results file \(runs.jsonl\) may have here"):
        _resume_runs(path)
    assert store.RUNS_FILE_LIMIT == 1024 and checks.RUNS_FILE_LIMIT == 2 * 2**30


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    bom = b"\xef\xbb\xbf"
    scenario = tmp_path / "scenario.toml"
    scenario.write_bytes(bom + f'urdf = "{nf.paper_urdf()}"\nduration = 0.5\n'.encode())
    assert Scenario.from_toml(scenario).duration == 0.5
    study = tmp_path / "study.toml"
    study.write_bytes(scenario.read_bytes() + b"[sample]\nplant.payload = [0.0, 1.0]\n")
    assert Study.from_toml(study).ranges == {"plant.payload": (0.0, 1.0)}
    assert read_design(_design_json(tmp_path / "design.json", bom))["controller"] == "smc"
    urdf = tmp_path / "arm.urdf"
    urdf.write_bytes(bom + nf.paper_urdf().read_bytes())
    assert nf.load_model(urdf).nv == 2


@pytest.mark.parametrize(("toml", "key"), [
    ("duration = {big}", "'duration'"), ("dt = {big}", "'dt'"), ("substeps = {big}", "'substeps'"),
    ("[plant]\npayload = {big}", r"\[plant\] payload"),
    ("[gains]\nK = {big}", r"\[gains\] K"), ("[friction]\nviscous = [1, {big}]", "viscous"),
    ("[sample]\nplant.payload = [0, {big}]", r"\[sample\] plant.payload"),
])
def test_a_huge_toml_integer_is_an_error_naming_the_key(tmp_path, toml, key):
    path = tmp_path / "scenario.toml"
    path.write_text(f'urdf = "{nf.paper_urdf()}"\n' + toml.format(big="9" * 401) + "\n")
    with pytest.raises(nf.InvalidInputError, match=key) as caught:
        Study.from_toml(path) if "[sample]" in toml else Scenario.from_toml(path)
    message = str(caught.value)
    assert "1e+401" in message or "1.00e+401" in message, message
    assert not re.search(r"\d{25}", message), message  # never the 401 digits


def test_a_huge_integer_gain_is_shown_in_three_digits(arm):
    with pytest.raises(nf.InvalidGainError, match=r"K must be a number .*got 1.00e\+401 \(an "
                       r"integer of 401 digits\), beyond the range of a double") as caught:
        nf.SMC(arm, **dict(SMC_GAINS, K=int("9" * 401)))
    assert not re.search(r"\d{25}", str(caught.value))


@pytest.mark.parametrize(("call", "pattern"), [
    (lambda: nf.load_model(nf.paper_urdf(), allow_nonphysical_inertia="no"),
     "allow_nonphysical_inertia must be True or False; got 'no'"),
    (lambda: nf.load_model(nf.paper_urdf(), floating_base="no"),
     "floating_base must be True or False; got 'no'"),
    (lambda: Uncertainty(noise_q=True), r"noise_q must be a number >= 0; got True"),
    (lambda: Uncertainty(noise_v=np.True_), r"noise_v must be a number >= 0"),
    (lambda: Uncertainty(disturbance=True), r"disturbance must be a number >= 0 .*True"),
    (lambda: Uncertainty(payload=(0.0, True)), r"payload must be a number or a \(low, high\)"),
    (lambda: Uncertainty(mass_scale=True), r"mass_scale must be a number or a \(low, high\)"),
    (lambda: Uncertainty(payload_offset=(True, 0, 0)), "payload_offset must be 3 finite"),
    (lambda: checks.positive_number("o", "x", True), r"x must be a finite number > 0; got True"),
    (lambda: checks.real_number("o", "x", True, "x > 0"), "x must be a real number"),
    (lambda: checks.integer("o", "x", True, 0), "x must be an integer >= 0; got True"),
])
def test_a_bool_is_no_number_and_a_flag_is_a_bool(call, pattern):
    with pytest.raises(nf.InvalidInputError, match=pattern):
        call()


def test_flags_of_design_and_save_are_bools(arm, tmp_path):
    with pytest.raises(nf.InvalidInputError, match="design: strict must be True or False"):
        nf.design(arm, "smc", Uncertainty(), dt=1e-3, strict="no")
    result = simulate(arm, nf.SMC(arm, **SMC_GAINS), None, Q0, [0.0, 0.0], 0.01, 1e-3)
    with pytest.raises(nf.InvalidInputError, match=r"Result.save: compress must be True or Fal"):
        result.save(tmp_path / "run.npz", compress="no")


def _truncated(path):
    good = Path(__file__).resolve().parents[1] / "data" / "result_0.1.0.npz"
    path.write_bytes(good.read_bytes()[:2000])


def _npy(path, array):
    with path.open("wb") as stream:  # np.save(path) would add ".npy" to the name
        np.save(stream, array, allow_pickle=True)


def _object_member(path):
    arrays = dict(np.load(Path(__file__).resolve().parents[1] / "data" / "result_0.1.0.npz"))
    arrays["e"] = np.array([{"a": 1}], dtype=object)
    np.savez(path, **arrays)


@pytest.mark.parametrize(("make", "pattern"), [
    (_truncated, "a truncated or damaged .npz archive"),
    (lambda p: p.write_bytes(b""), r"a truncated or damaged .npz archive \(No data left"),
    (lambda p: _npy(p, np.array([{"a": 1}], dtype=object)),
     r"it holds one array \(.npy\) of Python objects"),
    (lambda p: _npy(p, np.zeros(3)), "it holds one array, not an .npz archive"),
    (_object_member, "its e holds Python objects, which are never unpickled"),
    (lambda p: p.write_bytes(nf.paper_urdf().read_bytes()),
     r"it holds no .npz archive \(it starts with b'<\?xml"),
])
def test_result_load_of_a_wrong_file_is_one_error(tmp_path, make, pattern):
    path = tmp_path / "run.npz"
    make(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(nf.InvalidInputError, match=pattern) as error:
            Result.load(path)
        gc.collect()  # an unclosed file would warn now
    assert str(path) in str(error.value) and "allow_pickle" not in str(error.value)
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


def test_a_file_whose_size_says_nothing_is_read_in_bounded_memory():
    """/proc files report size 0: read by chunks, not by asking read() for the whole cap."""
    import tracemalloc

    from nftsmc_pin.checks import ROBOT_FILE_LIMIT, read_bytes

    tracemalloc.start()
    try:
        data = read_bytes("/proc/self/maps", "robot", limit=ROBOT_FILE_LIMIT)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert data and peak < 20 * 2**20  # not the 256 MiB cap


def test_a_latin1_run_table_is_one_error(tmp_path):
    from nftsmc_pin.sim.result import read_csv

    path = tmp_path / "run.csv"
    path.write_bytes("t,q.épaule\n0,1\n".encode("latin-1"))
    with pytest.raises(nf.InvalidInputError, match=r"is not a text \(UTF-8\) file.*UTF-8"):
        read_csv(path)
