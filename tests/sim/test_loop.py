"""The closed-loop simulator: RK4 accuracy, zero-order hold, Result, divergence, disturbances.

The references are independent of the library: scipy's ``solve_ivp`` on ODEs written out
here (a 1-DOF pendulum, the paper's 2-link arm in closed form), closed-form gravity
torques, and energy conservation computed with Pinocchio's energy functions.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

import nftsmc_pin as nf
from nftsmc_pin.exceptions import SimulationDivergedError
from nftsmc_pin.model import perturb
from nftsmc_pin.paper import NFTSMC_GAINS, Q0, SMC_GAINS, TSMC_GAINS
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
from nftsmc_pin.sim.reference import SinusoidReference
from nftsmc_pin.sim.result import Result

# Table I of the paper, written out again: point masses at the tips of the links.
G, M1, M2, L1, L2 = 9.81, 6.0, 4.0, 0.5, 0.4
# joint2 locked at 0: a pendulum with 6 kg at 0.5 m and 4 kg at 0.9 m, θ from the horizontal.
PEND_INERTIA = M1 * L1**2 + M2 * (L1 + L2) ** 2
PEND_MOMENT = G * (M1 * L1 + M2 * (L1 + L2))

EQ25 = {"offset": [math.pi / 4, -math.pi / 3], "amplitude": [math.pi / 6, math.pi / 3],
        "frequency": 0.1, "phase": [0.0, math.pi / 2]}


# -- models ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pendulum():
    return nf.load_model(nf.paper_urdf(), lock_joints=["joint2"])


@pytest.fixture(scope="module")
def arm():
    return nf.load_model(nf.paper_urdf())


@pytest.fixture(scope="module")
def double_pendulum():
    return nf.load_model(nf.example_robot_urdf("double_pendulum"))


# -- independent references ----------------------------------------------------------------
def pendulum_solution(theta0, omega0, duration, extra=None, inertia=PEND_INERTIA,
                      moment=PEND_MOMENT, t_span_start=0.0):
    """Dense solve_ivp solution of I θ̈ = −moment cos θ + extra(t, θ̇)."""

    def rhs(t, y):
        torque = 0.0 if extra is None else extra(t, y[1])
        return [y[1], (-moment * math.cos(y[0]) + torque) / inertia]

    sol = solve_ivp(rhs, (t_span_start, duration), [theta0, omega0], method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    return sol


def arm_acceleration(q, v, tau):
    """The 2-link arm's forward dynamics from its closed-form M, C, G (angles from horizontal)."""
    q1, q2 = q
    v1, v2 = v
    c2, h = math.cos(q2), M2 * L1 * L2 * math.sin(q2)
    m11 = (M1 + M2) * L1**2 + M2 * L2**2 + 2 * M2 * L1 * L2 * c2
    m12 = M2 * L2**2 + M2 * L1 * L2 * c2
    m22 = M2 * L2**2
    coriolis = np.array([-h * v2 * v1 - h * (v1 + v2) * v2, h * v1 * v1])
    g12 = M2 * G * L2 * math.cos(q1 + q2)
    gravity = np.array([(M1 + M2) * G * L1 * math.cos(q1) + g12, g12])
    return np.linalg.solve([[m11, m12], [m12, m22]], np.asarray(tau) - coriolis - gravity)


def arm_solution(q0, v0, duration, torque):
    """Dense solve_ivp solution of the arm driven by torque(t, q, v)."""

    def rhs(t, y):
        q, v = y[:2], y[2:]
        return np.concatenate([v, arm_acceleration(q, v, torque(t, q, v))])

    sol = solve_ivp(rhs, (0.0, duration), np.concatenate([q0, v0]), method="DOP853",
                    rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    return sol


def arm_gravity(q, m1=M1, m2=M2):
    q1, q2 = q
    g12 = m2 * G * L2 * math.cos(q1 + q2)
    return np.array([(m1 + m2) * G * L1 * math.cos(q1) + g12, g12])


def trajectory_error(result, sol):
    """Largest deviation of the recorded rows and the final state from a dense solution."""
    y = sol.sol(result.t)
    nq = result.q.shape[1]
    rows = max(np.abs(result.q - y[:nq].T).max(), np.abs(result.v - y[nq:].T).max())
    final = sol.y[:, -1]
    end = max(np.abs(result.q_final - final[:nq]).max(), np.abs(result.v_final - final[nq:]).max())
    return max(rows, end)


def final_error(result, sol):
    final = sol.y[:, -1]
    nq = result.q_final.size
    return math.hypot(np.linalg.norm(result.q_final - final[:nq]),
                      np.linalg.norm(result.v_final - final[nq:]))


class Recorder:
    """A controller that returns law(q, v) (zero by default) and remembers what it saw."""

    name = "recorder"

    def __init__(self, nv, law=None):
        self.nv, self.law = nv, law
        self.seen_q, self.seen_v, self.seen_ref = [], [], []

    def compute(self, q, v, q_ref, v_ref, a_ref):
        self.seen_q.append(np.array(q, dtype=float))
        self.seen_v.append(np.array(v, dtype=float))
        self.seen_ref.append((np.array(q_ref), np.array(v_ref), np.array(a_ref)))
        if self.law is None:
            return np.zeros(self.nv)
        return np.asarray(self.law(q, v), dtype=np.float64)


class Constant:
    """A controller that always asks for the same torque."""

    def __init__(self, tau):
        self.tau = np.asarray(tau, dtype=np.float64)

    def compute(self, q, v, q_ref, v_ref, a_ref):
        return self.tau.copy()


# == 1. free motion against solve_ivp ========================================================
def test_locked_arm_is_the_pendulum_of_the_closed_form(pendulum):
    assert (pendulum.nq, pendulum.nv) == (1, 1)
    data = pendulum.createData()
    for theta in (-1.0, 0.0, 0.4, 2.0):
        gravity = pin.computeGeneralizedGravity(pendulum, data, np.array([theta]))
        assert gravity[0] == pytest.approx(PEND_MOMENT * math.cos(theta), rel=1e-12)
        mass = pin.crba(pendulum, data, np.array([theta]))
        assert mass[0, 0] == pytest.approx(PEND_INERTIA, rel=1e-12)


@pytest.mark.parametrize(("theta0", "omega0"), [(0.3, 0.0), (-1.2, 2.5)])
def test_free_pendulum_matches_solve_ivp(pendulum, theta0, omega0):
    result = simulate(pendulum, None, None, [theta0], [omega0], 2.0, 1e-3)
    sol = pendulum_solution(theta0, omega0, 2.0)
    assert result.q[0, 0] == theta0 and result.v[0, 0] == omega0
    assert trajectory_error(result, sol) < 1e-9
    # and it really moved: a wrong integrator could not pass by standing still
    assert np.ptp(result.q[:, 0]) > 0.5
    np.testing.assert_array_equal(result.tau, 0.0)


# == 2. fourth order =========================================================================
def test_rk4_error_falls_sixteenfold_per_halving(pendulum):
    sol = pendulum_solution(0.3, 0.0, 2.0)
    errors = [final_error(simulate(pendulum, None, None, [0.3], [0.0], 2.0, dt), sol)
              for dt in (1e-2, 5e-3, 2.5e-3)]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 13) & (ratios < 19)), (errors, ratios)
    # the same through substeps at a fixed control period
    sub_errors = [final_error(simulate(pendulum, None, None, [0.3], [0.0], 2.0, 1e-2,
                                       substeps=k), sol) for k in (1, 2, 4)]
    sub_ratios = np.array(sub_errors[:-1]) / np.array(sub_errors[1:])
    assert np.all((sub_ratios > 13) & (sub_ratios < 19)), (sub_errors, sub_ratios)
    np.testing.assert_allclose(sub_errors, errors, rtol=1e-6)


def test_substeps_equal_a_finer_step_in_free_motion(pendulum):
    coarse = simulate(pendulum, None, None, [0.3], [0.5], 1.0, 1e-2, substeps=4)
    fine = simulate(pendulum, None, None, [0.3], [0.5], 1.0, 2.5e-3)
    np.testing.assert_allclose(coarse.q_final, fine.q_final, rtol=0, atol=1e-13)
    np.testing.assert_allclose(coarse.v_final, fine.v_final, rtol=0, atol=1e-13)
    np.testing.assert_allclose(coarse.q, fine.q[::4], rtol=0, atol=1e-13)
    np.testing.assert_allclose(coarse.v, fine.v[::4], rtol=0, atol=1e-13)
    assert coarse.q.shape == (100, 1) and fine.q.shape == (400, 1)


# == 3. energy ===============================================================================
@pytest.mark.parametrize("name", ["ur5", "double_pendulum"])
def test_zero_torque_conserves_energy(name):
    model = nf.load_model(nf.example_robot_urdf(name))
    data = model.createData()
    rng = np.random.default_rng(3)
    q0 = pin.integrate(model, pin.neutral(model), rng.uniform(-1.0, 1.0, model.nv))
    v0 = rng.uniform(-1.0, 1.0, model.nv)
    # the rigid bodies alone: the double pendulum's URDF damping would dissipate energy
    result = simulate(model, None, None, q0, v0, 2.0, 5e-4, joint_dynamics=False)
    states = [*zip(result.q, result.v, strict=True), (result.q_final, result.v_final)]
    kinetic = np.array([pin.computeKineticEnergy(model, data, q, v) for q, v in states])
    potential = np.array([pin.computePotentialEnergy(model, data, q) for q, _ in states])
    energy = kinetic + potential
    scale = max(abs(energy[0]), kinetic.max())
    assert np.abs(energy - energy[0]).max() < 1e-6 * scale
    # energy really moved between its kinetic and potential forms
    assert np.ptp(kinetic) > 0.1 * scale
    if model.nq != model.nv:  # continuous joints: (cos θ, sin θ) stays on the unit circle
        pairs = np.vstack([result.q, result.q_final]).reshape(-1, 2)
        np.testing.assert_allclose(np.hypot(pairs[:, 0], pairs[:, 1]), 1.0, atol=1e-12)
        # and it went round far enough that a plain q += h v would have left the circle
        assert np.abs(result.v).max() > 1.0


# == 4. zero-order hold ======================================================================
PD_TARGET, PD_KP, PD_KD = 0.5, 60.0, 4.0


def pd_law(q, v):
    return np.array([-PD_KP * (q[0] - PD_TARGET) - PD_KD * v[0]])


def test_torque_is_held_over_each_control_period(pendulum):
    dt, substeps, duration = 1e-2, 10, 0.5
    recorder = Recorder(1, pd_law)
    result = simulate(pendulum, recorder, None, [0.0], [0.0], duration, dt, substeps=substeps)
    n = 50
    assert result.tau.shape == (n, 1) and result.t.shape == (n,)
    # the controller ran once per control period, at the recorded state
    assert len(recorder.seen_q) == n
    np.testing.assert_array_equal(np.array(recorder.seen_q), result.q)
    np.testing.assert_array_equal(np.array(recorder.seen_v), result.v)
    np.testing.assert_array_equal(result.tau, np.array([pd_law(q, v) for q, v in
                                                        zip(result.q, result.v, strict=True)]))
    # independent ZOH: solve_ivp on each period with the torque of its first instant
    y = np.array([0.0, 0.0])
    states = []
    for k in range(n):
        states.append(y.copy())
        tau = pd_law(y[:1], y[1:])[0]
        sol = pendulum_solution(y[0], y[1], (k + 1) * dt, extra=lambda t, w, tau=tau: tau,
                                t_span_start=k * dt)
        y = sol.y[:, -1]
    states = np.array(states)
    assert np.abs(result.q[:, 0] - states[:, 0]).max() < 1e-9
    assert np.abs(result.v[:, 0] - states[:, 1]).max() < 1e-9
    assert abs(result.q_final[0] - y[0]) < 1e-9 and abs(result.v_final[0] - y[1]) < 1e-9


def test_the_hold_matters(pendulum):
    held = simulate(pendulum, Recorder(1, pd_law), None, [0.0], [0.0], 0.5, 1e-2, substeps=10)
    fast = simulate(pendulum, Recorder(1, pd_law), None, [0.0], [0.0], 0.5, 1e-3)
    # same integrator step (1e-3): only the control period differs
    gap = np.abs(held.q - fast.q[::10]).max()
    assert gap > 1e-3
    assert abs(held.q_final[0] - fast.q_final[0]) > 1e-4


# == 5. Result ===============================================================================
def test_result_shapes_grid_and_error_on_the_arm(arm):
    controller = nf.NFTSMC(arm, **NFTSMC_GAINS)
    reference = SinusoidReference(**EQ25)
    dt, duration = 1e-3, 0.05
    result = simulate(arm, controller, reference, Q0, [0.0, 0.0], duration, dt)
    n = 50
    for name in ("q", "v", "tau", "q_ref", "v_ref", "e", "s"):
        assert getattr(result, name).shape == (n, 2), name
    assert result.t.shape == (n,)
    assert result.q_final.shape == (2,) and result.v_final.shape == (2,)
    np.testing.assert_allclose(result.t, np.arange(n) * dt, rtol=0, atol=1e-15)
    assert result.dt == dt
    # the reference written out: eq. 25
    angle = 2 * math.pi * 0.1 * result.t[:, None] + np.array(EQ25["phase"])
    amplitude = np.array(EQ25["amplitude"])
    np.testing.assert_allclose(result.q_ref, EQ25["offset"] + amplitude * np.sin(angle),
                               atol=1e-15)
    np.testing.assert_allclose(result.v_ref, amplitude * 2 * math.pi * 0.1 * np.cos(angle),
                               atol=1e-15)
    np.testing.assert_array_equal(result.e, result.q - result.q_ref)
    np.testing.assert_array_equal(result.q[0], Q0)
    for array in (result.q, result.v, result.tau, result.e, result.s):
        assert np.isfinite(array).all()


def test_result_error_on_continuous_joints(double_pendulum):
    model = double_pendulum
    controller = nf.ComputedTorque(model, kp=30.0, kd=8.0)
    reference = SinusoidReference(offset=[3.0, -2.5], amplitude=[0.5, 0.8], frequency=0.5)
    theta0 = np.array([-2.9, 2.8])  # across ±π from the reference: wrapping matters
    q0 = np.array([math.cos(theta0[0]), math.sin(theta0[0]),
                   math.cos(theta0[1]), math.sin(theta0[1])])
    # the rigid arm (no URDF damping, which this controller does not know of)
    result = simulate(model, controller, reference, q0, [0.0, 0.0], 0.2, 1e-3,
                      joint_dynamics=False)
    assert result.q.shape == (200, 4) and result.q_ref.shape == (200, 4)
    assert result.v.shape == result.e.shape == result.s.shape == result.tau.shape == (200, 2)
    wave = np.sin(2 * math.pi * 0.5 * result.t)
    delta = np.column_stack([3.0 + 0.5 * wave, -2.5 + 0.8 * wave])
    expected_ref = np.column_stack([np.cos(delta[:, 0]), np.sin(delta[:, 0]),
                                    np.cos(delta[:, 1]), np.sin(delta[:, 1])])
    np.testing.assert_allclose(result.q_ref, expected_ref, atol=1e-14)
    theta = np.arctan2(result.q[:, 1::2], result.q[:, 0::2])
    wrapped = (theta - delta + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(result.e, wrapped, atol=1e-12)
    expected = [pin.difference(model, r, x) for r, x in zip(result.q_ref, result.q, strict=True)]
    np.testing.assert_allclose(result.e, expected, atol=1e-15)
    assert abs(result.e[0, 0]) < 1.0  # -2.9 - 3.0 wrapped, not -5.9
    assert abs(result.e[-1]).max() < abs(result.e[0]).max()


@pytest.mark.parametrize("cls", [nf.NFTSMC, nf.SMC, nf.TSMC, nf.ComputedTorque],
                         ids=lambda c: c.__name__)
def test_recorded_s_and_tau_come_from_the_controller(arm, cls):
    reference = SinusoidReference(**EQ25)
    gains = {nf.NFTSMC: NFTSMC_GAINS, nf.SMC: SMC_GAINS, nf.TSMC: TSMC_GAINS,
             nf.ComputedTorque: {"kp": 100.0, "kd": 20.0}}[cls]
    controller = cls(arm, **gains)
    one = simulate(arm, controller, reference, Q0, [0.1, -0.2], 1e-3, 1e-3)
    assert one.s.shape == (1, 2)
    np.testing.assert_array_equal(one.s[0], controller.sliding_variable)
    assert np.abs(one.s[0]).max() > 0
    # over a longer run, a fresh controller at each recorded state gives the recorded s, τ
    result = simulate(arm, cls(arm, **gains), reference, Q0, [0.1, -0.2], 0.02, 1e-3)
    fresh = cls(arm, **gains)
    fresh.use_period(result.settings["dt"])  # computed torque compensates the run's hold
    for k in range(len(result.t)):
        tau = fresh.compute(result.q[k], result.v[k], result.q_ref[k], result.v_ref[k],
                            reference.at(arm, result.t[k])[2])
        np.testing.assert_allclose(result.tau[k], tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(result.s[k], fresh.sliding_variable, rtol=1e-12, atol=1e-15)


def test_reference_none_holds_q0(arm):
    result = simulate(arm, nf.SMC(arm, **SMC_GAINS), None, [0.2, 0.3], [0.5, 0.0], 0.01, 1e-3)
    np.testing.assert_array_equal(result.q_ref, np.tile([0.2, 0.3], (10, 1)))
    np.testing.assert_array_equal(result.v_ref, 0.0)


@pytest.fixture(scope="module")
def tsmc_run(arm):
    reference = SinusoidReference(**EQ25)
    q_ref, v_ref, _ = reference.at(arm, 0.0)
    controller = nf.TSMC(arm, **TSMC_GAINS)
    # starting on the reference: e = 0, TSMC's singularity guard acts
    result = simulate(arm, controller, reference, q_ref, v_ref, 0.03, 1e-3, substeps=2,
                      friction=Friction(viscous=0.1), noise=MeasurementNoise(q_std=1e-8, seed=1))
    return result, controller


def test_settings_say_what_produced_the_run(tsmc_run):
    result, controller = tsmc_run
    settings = result.settings
    assert settings["controller"] == "TSMC"
    assert settings["dt"] == 1e-3 and settings["substeps"] == 2
    assert settings["duration"] == 0.03 and settings["steps"] == 30
    assert settings["nq"] == settings["nv"] == 2 and settings["plant"] == "two_link"
    for key, value in TSMC_GAINS.items():
        assert settings["gains"][key] == [value, value]
    assert settings["gains"]["eps"] == [1e-6, 1e-6]
    assert settings["calls"] == controller.calls == 30
    assert settings["guard_hits"] == controller.guard_hits
    assert settings["guard_hits"] >= 1
    assert "viscous=0.1" in settings["friction"] and "seed=1" in settings["noise"]
    assert json.loads(json.dumps(settings)) == settings


def test_save_and_load_round_trip(tsmc_run, tmp_path):
    result, _ = tsmc_run
    path = result.save(tmp_path / "run.npz")
    assert path == tmp_path / "run.npz" and path.is_file()
    bare = result.save(tmp_path / "bare")
    assert bare == tmp_path / "bare.npz" and bare.is_file()
    for stored in (path, bare):
        loaded = Result.load(stored)
        for name in ("t", "q", "v", "tau", "q_ref", "v_ref", "e", "s", "q_final", "v_final"):
            np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))
            assert getattr(loaded, name).shape == getattr(result, name).shape
        assert loaded.settings == result.settings
        assert loaded.dt == result.dt


def test_save_and_load_keeps_infinite_limits(double_pendulum, tmp_path):
    result = simulate(double_pendulum, None, None, pin.neutral(double_pendulum), [0.1, 0.0],
                      0.01, 1e-3, actuator_limit="urdf")
    assert result.settings["actuator_limit"] is None  # effort 0 on every joint: no limit
    loaded = Result.load(result.save(tmp_path / "dp.npz"))
    assert loaded.settings == result.settings


def test_a_run_names_its_joints_after_the_urdf(tsmc_run, double_pendulum):
    result, _ = tsmc_run
    assert result.has_joint_names and result.dof_names == ["joint1", "joint2"]
    assert result.configuration_names == ["joint1", "joint2"]
    run = simulate(double_pendulum, None, None, pin.neutral(double_pendulum), [0.0, 0.0],
                   0.005, 1e-3)
    assert run.dof_names == ["joint1", "joint2"]
    assert run.configuration_names == ["joint1.0", "joint1.1", "joint2.0", "joint2.1"]


def test_csv_export(tsmc_run, tmp_path):
    result, _ = tsmc_run
    path = result.to_csv(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    expected = ["t"] + [f"{name}.{joint}" for name in ("q", "v", "tau", "q_ref", "v_ref", "e",
                                                      "s") for joint in ("joint1", "joint2")]
    assert header == expected
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert table.shape == (30, 15)
    blocks = [result.t[:, None], result.q, result.v, result.tau, result.q_ref, result.v_ref,
              result.e, result.s]
    np.testing.assert_array_equal(table, np.hstack(blocks))


def test_progress_is_reported(pendulum):
    calls = []
    simulate(pendulum, None, None, [0.0], [0.0], 0.5, 1e-3,
             progress=lambda k, n: calls.append((k, n)))
    assert calls[0] == (0, 500) and calls[-1] == (500, 500)
    assert all(n == 500 for _, n in calls)
    ks = [k for k, _ in calls]
    assert ks == sorted(ks) and 50 <= len(calls) <= 202


# == 6. divergence ===========================================================================
def check_divergence(error, model, dt):
    """The shared contract of SimulationDivergedError."""
    assert isinstance(error, nf.NumericalError)
    message = str(error)
    shown = re.search(r"t = ([0-9.eE+-]+) s", message)
    assert shown is not None, message
    assert float(shown.group(1)) == pytest.approx(error.time, rel=1e-5)
    if error.joint is not None:
        assert error.joint in list(model.names)[1:]
        assert repr(error.joint) in message
    assert f"q = {error.q.tolist()}" in message and f"v = {error.v.tolist()}" in message
    partial = error.result
    assert isinstance(partial, Result)
    n = round(error.time / dt)
    assert len(partial.t) == n
    for name in ("t", "q", "v", "tau", "q_ref", "v_ref", "e", "s"):
        array = getattr(partial, name)
        assert array.shape[0] == n, name
        assert np.isfinite(array).all(), name
    if n:
        assert partial.t[-1] < error.time
    return partial


def test_huge_external_torque_diverges(pendulum):
    with pytest.raises(SimulationDivergedError) as caught:
        simulate(pendulum, None, None, [0.3], [0.0], 1.0, 1e-3,
                 disturbance=StepTorque(value=1e9, t_step=0.1005))
    error = caught.value
    assert error.joint == "joint1"
    assert abs(error.v[0]) > 1e4
    assert error.time == pytest.approx(0.101)
    partial = check_divergence(error, pendulum, 1e-3)
    # up to the failure, the partial run is the free motion
    sol = pendulum_solution(0.3, 0.0, 0.1)
    np.testing.assert_allclose(partial.q[:100, 0], sol.sol(partial.t[:100])[0], atol=1e-9)


def test_overflow_to_infinity_is_caught_without_a_velocity_bound(pendulum):
    # a finite torque whose RK4 stage sum (6 a) overflows float64
    with pytest.raises(SimulationDivergedError) as caught:
        simulate(pendulum, None, None, [0.3], [0.0], 1.0, 1e-3,
                 disturbance=StepTorque(value=1.7e308, t_step=0.0205), velocity_bound=math.inf)
    assert 0.021 - 1e-12 <= caught.value.time <= 0.03
    check_divergence(caught.value, pendulum, 1e-3)
    assert not np.isfinite(np.concatenate([caught.value.q, caught.value.v])).all()


def test_velocity_bound_stops_at_the_first_instant_beyond_it(pendulum):
    bound, dt = 1.0, 1e-3
    with pytest.raises(SimulationDivergedError, match="velocity bound") as caught:
        simulate(pendulum, None, None, [0.3], [0.0], 1.0, dt, velocity_bound=bound)
    error = caught.value
    partial = check_divergence(error, pendulum, dt)
    sol = pendulum_solution(0.3, 0.0, 1.0)
    grid = np.arange(1001) * dt
    first = grid[np.argmax(np.abs(sol.sol(grid)[1]) > bound)]
    assert error.time == pytest.approx(first, abs=1e-12)
    assert error.v[0] == pytest.approx(sol.sol(first)[1], abs=1e-9)
    assert np.abs(partial.v).max() <= bound


def test_tiny_plant_under_a_nominal_controller_diverges(arm):
    plant = perturb.scale_inertias(arm, 1e-3)
    controller = nf.ComputedTorque(arm, kp=100.0, kd=20.0)
    with pytest.raises(SimulationDivergedError) as caught:
        simulate(plant, controller, SinusoidReference(**EQ25), [1.0, 1.0], [0.0, 0.0], 1.0, 1e-3)
    assert caught.value.joint in ("joint1", "joint2")
    check_divergence(caught.value, plant, 1e-3)


def test_diverged_continuous_joint_is_named(double_pendulum):
    model = double_pendulum
    with pytest.raises(SimulationDivergedError) as caught:
        simulate(model, None, None, pin.neutral(model), [0.0, 0.0], 1.0, 1e-3,
                 disturbance=ConstantTorque([0.0, 1e9]))
    error = caught.value
    check_divergence(error, model, 1e-3)
    # the named joint is the first whose velocity is beyond the bound
    first = int(np.argmax(np.abs(error.v) > 1e4))
    assert np.abs(error.v[first]) > 1e4
    assert error.joint == model.names[first + 1]


class FailsAt:
    """Zero torque until call number ``n``, then a NumericalError."""

    def __init__(self, n):
        self.n, self.calls = n, 0

    def compute(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        if self.calls > self.n:
            raise nf.NumericalError("law overflowed")
        return np.zeros(1)


def test_controller_failure_is_a_divergence(pendulum):
    with pytest.raises(SimulationDivergedError, match="law overflowed") as caught:
        simulate(pendulum, FailsAt(3), None, [0.3], [0.0], 1.0, 1e-3)
    error = caught.value
    assert isinstance(error.__cause__, nf.NumericalError)
    assert error.time == pytest.approx(3e-3)
    check_divergence(error, pendulum, 1e-3)


class NanAfter:
    """Zero torque for ``n`` calls, then NaN: a broken user controller."""

    def __init__(self, n):
        self.n, self.calls = n, 0

    def compute(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        return np.zeros(1) if self.calls <= self.n else np.full(1, np.nan)


def test_nan_torque_is_not_silent(pendulum):
    with pytest.raises(SimulationDivergedError) as caught:
        simulate(pendulum, NanAfter(20), None, [0.3], [0.0], 1.0, 1e-3)
    assert caught.value.time <= 0.021 + 1e-12


def test_nan_torque_partial_result_is_finite(pendulum):
    with pytest.raises(SimulationDivergedError) as caught:
        simulate(pendulum, NanAfter(20), None, [0.3], [0.0], 1.0, 1e-3)
    check_divergence(caught.value, pendulum, 1e-3)
    assert caught.value.time == pytest.approx(0.020)


# == 7. disturbances and plant perturbations =================================================
def test_constant_torque_adds_to_the_plant_input(pendulum):
    result = simulate(pendulum, None, None, [0.3], [0.0], 2.0, 1e-3,
                      disturbance=ConstantTorque(25.0))
    sol = pendulum_solution(0.3, 0.0, 2.0, extra=lambda t, w: 25.0)
    assert trajectory_error(result, sol) < 1e-9
    np.testing.assert_array_equal(result.tau, 0.0)  # tau is the controller's part only
    free = simulate(pendulum, None, None, [0.3], [0.0], 2.0, 1e-3)
    assert abs(free.q_final[0] - result.q_final[0]) > 0.1


def test_sinusoid_torque_is_sampled_at_the_stage_times(arm):
    amplitude, frequency, phase = np.array([30.0, -8.0]), np.array([1.5, 4.0]), np.array([0.3, 1.0])
    disturbance = SinusoidTorque(amplitude=amplitude, frequency=frequency, phase=phase)
    q0, v0 = np.array([0.2, 0.5]), np.array([0.0, 1.0])

    def torque(t, q, v):
        return amplitude * np.sin(2 * math.pi * frequency * t + phase)

    sol = arm_solution(q0, v0, 1.0, torque)
    # integrator step 5e-4 throughout (RK4's own error ~5e-10 here), split differently
    for dt, substeps in ((5e-4, 1), (1e-3, 2), (2e-3, 4), (3e-3, 6)):
        duration = 0.999 if dt == 3e-3 else 1.0
        result = simulate(arm, None, None, q0, v0, duration, dt, substeps=substeps,
                          disturbance=disturbance)
        y = sol.sol(result.t)
        assert np.abs(result.q - y[:2].T).max() < 1e-9, (dt, substeps)
        assert np.abs(result.v - y[2:].T).max() < 1e-9, (dt, substeps)
    values = disturbance.torque(np.array([0.0, 0.1, 0.25]), 2)
    np.testing.assert_allclose(values, [amplitude * np.sin(2 * math.pi * frequency * t + phase)
                                        for t in (0.0, 0.1, 0.25)], atol=1e-14)


def test_sum_torque(pendulum):
    parts = [ConstantTorque(10.0), SinusoidTorque(amplitude=15.0, frequency=2.0, phase=0.5)]
    total = SumTorque(parts)
    t = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(total.torque(t, 1),
                               parts[0].torque(t, 1) + parts[1].torque(t, 1), atol=1e-15)
    assert SumTorque().torque(t, 2).shape == (11, 2)
    result = simulate(pendulum, None, None, [0.0], [0.0], 1.0, 1e-3, disturbance=total)
    sol = pendulum_solution(0.0, 0.0, 1.0, extra=lambda t, w: (
        10.0 + 15.0 * math.sin(2 * math.pi * 2.0 * t + 0.5)))
    assert trajectory_error(result, sol) < 1e-9


def test_step_torque_values():
    step = StepTorque(value=[2.0, -3.0], t_step=0.5)
    values = step.torque(np.array([0.0, 0.4999, 0.5, 0.7]), 2)
    np.testing.assert_array_equal(values, [[0, 0], [0, 0], [2.0, -3.0], [2.0, -3.0]])


def test_step_torque_starts_when_it_says(pendulum):
    t_step, value, dt = 0.30025, 5.0, 1e-3  # inside an integrator step
    result = simulate(pendulum, None, None, [0.3], [0.0], 1.0, dt,
                      disturbance=StepTorque(value=value, t_step=t_step))
    free = simulate(pendulum, None, None, [0.3], [0.0], 1.0, dt)
    before = result.t <= 0.3 + 1e-12
    np.testing.assert_array_equal(result.q[before], free.q[before])
    np.testing.assert_array_equal(result.v[before], free.v[before])
    # piecewise reference: free until t_step, then with the torque
    first = pendulum_solution(0.3, 0.0, t_step)
    second = pendulum_solution(*first.y[:, -1], 1.0, extra=lambda t, w: value,
                               t_span_start=t_step)
    # a jump inside an RK4 step costs O(h · value / I) once
    tolerance = 0.25 * dt * value / PEND_INERTIA
    assert abs(result.v_final[0] - second.y[1, -1]) < tolerance
    assert abs(result.q_final[0] - second.y[0, -1]) < tolerance
    assert abs(free.v_final[0] - second.y[1, -1]) > 100 * tolerance


def test_step_torque_on_the_grid_does_not_act_before_it_starts(pendulum):
    t_step, value, dt = 0.5, 1.0, 1e-3
    result = simulate(pendulum, None, None, [0.3], [0.0], 1.0, dt,
                      disturbance=StepTorque(value=value, t_step=t_step))
    first = pendulum_solution(0.3, 0.0, t_step)
    k = 500
    assert result.t[k] == t_step
    assert abs(result.v[k, 0] - first.y[1, -1]) < 1e-9
    second = pendulum_solution(*first.y[:, -1], 1.0, extra=lambda t, w: value,
                               t_span_start=t_step)
    assert abs(result.v_final[0] - second.y[1, -1]) < 1e-8


def test_random_torque_is_reproducible_and_held():
    disturbance = RandomTorque(std=[2.0, 0.5], hold=0.01, seed=11)
    t_long = np.arange(20000) * 1e-4  # 2 s, 200 holds
    values = disturbance.torque(t_long, 2)
    assert values.shape == (20000, 2)
    # held: one value per interval [k hold, (k+1) hold)
    index = np.floor(t_long / 0.01).astype(int)
    for k in (0, 7, 199):
        chunk = values[index == k]
        assert len(chunk) >= 99
        np.testing.assert_array_equal(chunk, np.broadcast_to(chunk[0], chunk.shape))
    # same seed: the same torque at the same instants on other grids (shorter, coarser,
    # shuffled), though those draw a different number of samples
    for subset in (slice(0, 150), slice(None, None, 7), slice(None, None, -3)):
        np.testing.assert_array_equal(disturbance.torque(t_long[subset], 2), values[subset])
    other_grid = np.arange(0.0, 2.0, 3.7e-3) + 1e-4
    other_index = np.floor(other_grid / 0.01).astype(int)
    interval_value = {k: values[index == k][0] for k in np.unique(index)}
    expected = np.array([interval_value[k] for k in other_index])
    np.testing.assert_array_equal(disturbance.torque(other_grid, 2), expected)
    # different seeds differ
    other = RandomTorque(std=[2.0, 0.5], hold=0.01, seed=12).torque(t_long, 2)
    assert np.abs(other - values).max() > 0.1
    assert not np.any(np.all(other[::100] == values[::100], axis=1))
    # std per joint, over the 200 independent holds
    per_hold = np.array(list(interval_value.values()))
    np.testing.assert_allclose(per_hold.std(axis=0), [2.0, 0.5], rtol=0.25)


def test_random_torque_runs_are_reproducible(pendulum):
    def run(seed):
        return simulate(pendulum, None, None, [0.3], [0.0], 0.5, 1e-3,
                        disturbance=RandomTorque(std=20.0, hold=0.01, seed=seed))

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.v_final, b.v_final)
    assert np.abs(a.v - c.v).max() > 1e-3


class TableTorque(ExternalTorque):
    """τ_ext(t) = f(t) of a Python function, a user-defined disturbance."""

    def __init__(self, function):
        self.function = function

    def torque(self, t, nv):
        return np.array([self.function(x) for x in t]).reshape(len(t), nv)


def test_user_defined_disturbance(pendulum):
    result = simulate(pendulum, None, None, [0.0], [0.0], 1.0, 1e-3,
                      disturbance=TableTorque(lambda t: 40.0 * t))
    sol = pendulum_solution(0.0, 0.0, 1.0, extra=lambda t, w: 40.0 * t)
    assert trajectory_error(result, sol) < 1e-9


def test_friction_on_the_pendulum(pendulum):
    b, fc, vs = 0.3, 0.8, 0.05
    result = simulate(pendulum, None, None, [0.3], [2.0], 2.0, 1e-3, substeps=2,
                      friction=Friction(viscous=b, coulomb=fc, smoothing=vs))
    sol = pendulum_solution(0.3, 2.0, 2.0, extra=lambda t, w: -b * w - fc * math.tanh(w / vs))
    assert trajectory_error(result, sol) < 1e-9
    free = simulate(pendulum, None, None, [0.3], [2.0], 2.0, 1e-3)
    assert abs(free.q_final[0] - result.q_final[0]) > 1e-2


def test_friction_per_joint_on_the_arm(arm):
    b, fc, vs = np.array([0.5, 0.1]), np.array([0.4, 1.2]), 0.1
    q0, v0 = np.array([0.2, -0.4]), np.array([1.0, -2.0])
    # the arm whirls (|v| up to ~16 rad/s): h = 1.25e-4 keeps RK4's own error below 1e-10
    result = simulate(arm, None, None, q0, v0, 1.0, 1e-3, substeps=8,
                      friction=Friction(viscous=b, coulomb=fc, smoothing=vs))
    sol = arm_solution(q0, v0, 1.0, lambda t, q, v: -b * v - fc * np.tanh(v / vs))
    assert trajectory_error(result, sol) < 1e-9


def test_measurement_noise_only_reaches_the_controller(arm):
    q_std, v_std = np.array([0.01, 0.03]), np.array([0.2, 0.05])
    noise = MeasurementNoise(q_std=q_std, v_std=v_std, seed=7)
    q0, v0 = np.array([0.4, 0.2]), np.array([0.0, 0.5])
    recorder = Recorder(2)
    result = simulate(arm, recorder, None, q0, v0, 2.0, 1e-3, noise=noise)
    clean = simulate(arm, None, None, q0, v0, 2.0, 1e-3)
    # the plant starts at q0 and, with zero torque, moves exactly as without noise
    np.testing.assert_array_equal(result.q[0], q0)
    np.testing.assert_array_equal(result.v[0], v0)
    np.testing.assert_array_equal(result.q, clean.q)
    np.testing.assert_array_equal(result.v_final, clean.v_final)
    np.testing.assert_array_equal(result.e, result.q - result.q_ref)  # the true error
    # what the controller saw: the true state plus noise of the stated spread
    n_q = np.array(recorder.seen_q) - result.q
    n_v = np.array(recorder.seen_v) - result.v
    n = len(n_q)
    assert n == 2000
    np.testing.assert_allclose(n_q.std(axis=0), q_std, rtol=0.08)
    np.testing.assert_allclose(n_v.std(axis=0), v_std, rtol=0.08)
    assert np.all(np.abs(n_q.mean(axis=0)) < 4 * q_std / math.sqrt(n))
    assert np.all(np.abs(n_v.mean(axis=0)) < 4 * v_std / math.sqrt(n))
    assert abs(np.corrcoef(n_q[:, 0], n_v[:, 0])[0, 1]) < 0.1
    assert abs(np.corrcoef(n_q[:, 0], n_q[:, 1])[0, 1]) < 0.1
    assert abs(np.corrcoef(n_q[:-1, 0], n_q[1:, 0])[0, 1]) < 0.1  # fresh each period
    # the same seed, the same noise; another seed, other noise
    again = Recorder(2)
    simulate(arm, again, None, q0, v0, 2.0, 1e-3, noise=MeasurementNoise(q_std, v_std, seed=7))
    np.testing.assert_array_equal(np.array(again.seen_q), np.array(recorder.seen_q))
    np.testing.assert_array_equal(np.array(again.seen_v), np.array(recorder.seen_v))
    other = Recorder(2)
    simulate(arm, other, None, q0, v0, 2.0, 1e-3, noise=MeasurementNoise(q_std, v_std, seed=8))
    assert np.abs(np.array(other.seen_q) - np.array(recorder.seen_q)).max() > 1e-2


def test_measurement_noise_moves_a_feedback_loop(arm):
    reference = SinusoidReference(**EQ25)

    def run(noise):
        return simulate(arm, nf.ComputedTorque(arm, kp=100.0, kd=20.0), reference, Q0,
                        [0.0, 0.0], 0.2, 1e-3, noise=noise)

    clean = run(None)
    noisy = run(MeasurementNoise(q_std=1e-3, v_std=1e-2, seed=3))
    np.testing.assert_array_equal(noisy.q[0], Q0)
    assert np.abs(noisy.tau - clean.tau).max() > 0.1
    np.testing.assert_array_equal(noisy.e, noisy.q - noisy.q_ref)
    np.testing.assert_array_equal(run(MeasurementNoise(1e-3, 1e-2, seed=3)).tau, noisy.tau)


def test_measurement_noise_on_continuous_joints(double_pendulum):
    model = double_pendulum
    recorder = Recorder(2)
    q0 = pin.integrate(model, pin.neutral(model), np.array([0.5, -1.0]))
    result = simulate(model, recorder, None, q0, [0.0, 0.0], 1.0, 1e-3,
                      noise=MeasurementNoise(q_std=[0.02, 0.05], seed=2))
    seen = np.array(recorder.seen_q)
    pairs = seen.reshape(-1, 2)
    np.testing.assert_allclose(np.hypot(pairs[:, 0], pairs[:, 1]), 1.0, atol=1e-12)
    tangent = np.array([pin.difference(model, q, s) for q, s in zip(result.q, seen, strict=True)])
    np.testing.assert_allclose(tangent.std(axis=0), [0.02, 0.05], rtol=0.1)
    np.testing.assert_array_equal(np.array(recorder.seen_v), result.v)  # v_std = 0


def test_actuator_limit_from_the_urdf(arm):
    result = simulate(arm, Constant([500.0, -500.0]), None, [0.2, 0.1], [0.0, 0.0], 0.1, 1e-3,
                      actuator_limit="urdf")
    np.testing.assert_array_equal(result.tau, np.tile([200.0, -100.0], (100, 1)))
    # the plant got the clipped torque
    clipped = simulate(arm, Constant([200.0, -100.0]), None, [0.2, 0.1], [0.0, 0.0], 0.1, 1e-3)
    np.testing.assert_array_equal(result.q, clipped.q)
    np.testing.assert_array_equal(result.v_final, clipped.v_final)
    assert result.settings["actuator_limit"] == [200.0, 100.0]


@pytest.mark.parametrize(("limit", "expected"), [
    ([5.0, 7.0], [5.0, -3.0]),
    (4.0, [4.0, -3.0]),
    (np.array([50.0, 1.0]), [20.0, -1.0]),
])
def test_actuator_limit_arrays(arm, limit, expected):
    result = simulate(arm, Constant([20.0, -3.0]), None, [0.2, 0.1], [0.0, 0.0], 0.01, 1e-3,
                      actuator_limit=limit)
    np.testing.assert_array_equal(result.tau, np.tile(expected, (10, 1)))


def test_actuator_limit_urdf_zero_effort_is_unlimited(double_pendulum):
    result = simulate(double_pendulum, Constant([1e3, -1e3]), None, pin.neutral(double_pendulum),
                      [0.0, 0.0], 0.005, 1e-3, actuator_limit="urdf", velocity_bound=1e9,
                      joint_dynamics=False)  # at 1e5 rad/s the URDF's damping is stiff
    np.testing.assert_array_equal(result.tau, np.tile([1e3, -1e3], (5, 1)))


def test_add_payload_matches_the_closed_form(arm, rng):
    data = arm.createData()
    nominal_mass = pin.computeTotalMass(arm)
    nominal_inertias = [arm.inertias[i].copy() for i in range(arm.njoints)]
    mass = 1.5
    loaded = perturb.add_payload(arm, mass)
    assert pin.computeTotalMass(loaded) == pytest.approx(M1 + M2 + mass, rel=1e-14)
    loaded_data = loaded.createData()
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, 2)
        extra = pin.computeGeneralizedGravity(loaded, loaded_data, q) \
            - pin.computeGeneralizedGravity(arm, data, q)
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        np.testing.assert_allclose(extra, [mass * G * (L1 * c1 + L2 * c12), mass * G * L2 * c12],
                                   atol=1e-12)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(loaded, loaded_data, q),
                                   arm_gravity(q, m2=M2 + mass), atol=1e-12)
    # the nominal model is unchanged
    assert pin.computeTotalMass(arm) == nominal_mass
    for i in range(arm.njoints):
        assert arm.inertias[i] == nominal_inertias[i]
    # offset in the end frame: a longer lever arm
    offset = perturb.add_payload(arm, mass, offset=(0.1, 0.0, 0.0))
    q = np.array([0.3, 0.4])
    extra = pin.computeGeneralizedGravity(offset, offset.createData(), q) \
        - pin.computeGeneralizedGravity(arm, data, q)
    np.testing.assert_allclose(extra[1], mass * G * (L2 + 0.1) * math.cos(0.7), atol=1e-12)
    unchanged = perturb.add_payload(arm, 0.0)
    np.testing.assert_allclose(pin.computeGeneralizedGravity(unchanged, unchanged.createData(), q),
                               pin.computeGeneralizedGravity(arm, data, q), atol=1e-14)


def test_payload_in_free_motion(pendulum):
    mass = 2.0
    plant = perturb.add_payload(pendulum, mass)
    result = simulate(plant, None, None, [0.3], [0.0], 1.0, 1e-3)
    sol = pendulum_solution(0.3, 0.0, 1.0, inertia=PEND_INERTIA + mass * (L1 + L2) ** 2,
                            moment=PEND_MOMENT + G * mass * (L1 + L2))
    assert trajectory_error(result, sol) < 1e-9


def test_scale_inertias(arm, rng):
    scaled = perturb.scale_inertias(arm, [2.0, 0.5])
    assert scaled.inertias[1].mass == pytest.approx(2 * M1)
    assert scaled.inertias[2].mass == pytest.approx(0.5 * M2)
    assert arm.inertias[1].mass == M1 and arm.inertias[2].mass == M2  # nominal unchanged
    np.testing.assert_array_equal(scaled.inertias[1].lever, arm.inertias[1].lever)
    data = scaled.createData()
    for _ in range(3):
        q = rng.uniform(-math.pi, math.pi, 2)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(scaled, data, q),
                                   arm_gravity(q, m1=2 * M1, m2=0.5 * M2), atol=1e-12)
    uniform = perturb.scale_inertias(arm, 1.3)
    assert pin.computeTotalMass(uniform) == pytest.approx(1.3 * (M1 + M2))
    assert pin.computeTotalMass(arm) == pytest.approx(M1 + M2)


def test_scaled_plant_is_what_the_loop_drives(arm, pendulum):
    # a uniformly heavier pendulum swings the same (θ̈ does not depend on a common factor)
    heavy = simulate(perturb.scale_inertias(pendulum, 3.0), None, None, [0.3], [0.0], 1.0, 1e-3)
    light = simulate(pendulum, None, None, [0.3], [0.0], 1.0, 1e-3)
    np.testing.assert_allclose(heavy.q, light.q, atol=1e-12)
    # a nominal controller on a heavier arm tracks worse than on its own model
    reference = SinusoidReference(**EQ25)

    def run(plant):
        return simulate(plant, nf.ComputedTorque(arm, kp=25.0, kd=10.0), reference, Q0,
                        [0.0, 0.0], 0.5, 1e-3)

    nominal, same, heavier = run(arm), run(perturb.scale_inertias(arm, 1.0)), run(
        perturb.scale_inertias(arm, 1.5))
    np.testing.assert_allclose(same.q, nominal.q, atol=1e-12)
    assert np.abs(heavier.q - nominal.q).max() > 1e-3


# == 8. closed loop with the paper's gains ===================================================
@pytest.mark.parametrize(("cls", "gains"), [(nf.NFTSMC, NFTSMC_GAINS), (nf.SMC, SMC_GAINS),
                                            (nf.TSMC, TSMC_GAINS)], ids=["NFTSMC", "SMC", "TSMC"])
def test_paper_controllers_reduce_the_error(arm, cls, gains):
    result = simulate(arm, cls(arm, **gains), SinusoidReference(**EQ25), Q0, [0.0, 0.0], 5.0,
                      1e-3)
    start, end = np.abs(result.e[0]), np.abs(result.e[-1])
    np.testing.assert_allclose(start, [math.pi / 12, math.pi / 3], atol=1e-12)
    assert np.all(end < 0.25 * start), (start, end)
    assert np.isfinite(result.tau).all()


# == 9. bad arguments ========================================================================
BAD_ARGUMENTS = [
    ("dt zero", {"dt": 0.0}, r"dt must be a finite number > 0"),
    ("dt negative", {"dt": -1e-3}, r"dt must be a finite number > 0"),
    ("dt nan", {"dt": math.nan}, r"dt must be a finite number > 0"),
    ("dt string", {"dt": "0.001"}, r"dt must be a finite number > 0"),
    ("duration zero", {"duration": 0.0}, r"duration must be a finite number > 0"),
    ("duration infinite", {"duration": math.inf}, r"duration must be a finite number > 0"),
    ("duration off the grid", {"duration": 0.0105}, r"whole number of control periods"),
    ("duration below dt", {"duration": 4e-4}, r"whole number of control periods"),
    ("substeps zero", {"substeps": 0}, r"substeps must be an integer >= 1; got 0"),
    ("substeps fractional", {"substeps": 1.5}, r"substeps must be an integer >= 1; got 1.5"),
    ("substeps bool", {"substeps": True}, r"substeps must be an integer"),
    ("q0 size", {"q0": [0.1, 0.2, 0.3]}, r"q0 must have shape \(2,\); got shape \(3,\)"),
    ("q0 nan", {"q0": [0.1, math.nan]}, r"q0 is not finite"),
    ("v0 size", {"v0": [0.0]}, r"v0 must have shape \(2,\)"),
    ("controller model", {"controller": "pendulum"},
     r"controller's model \(nq = 1, nv = 1\) does not match the plant \(nq = 2, nv = 2\)"),
    ("actuator_limit name", {"actuator_limit": "effort"}, r"actuator_limit must be None, 'urdf'"),
    ("actuator_limit negative", {"actuator_limit": [10.0, -1.0]},
     r"actuator_limit\[1\] must satisfy actuator_limit > 0; got -1"),
    ("actuator_limit zero", {"actuator_limit": 0.0},
     r"actuator_limit must satisfy actuator_limit > 0; got 0"),
    ("actuator_limit size", {"actuator_limit": [1.0, 2.0, 3.0]}, r"actuator_limit.*nv = 2"),
    ("friction smoothing zero", {"friction": Friction(coulomb=1.0, smoothing=0.0)},
     r"friction smoothing must be > 0; got \[0.0, 0.0\]"),
    ("friction smoothing negative", {"friction": Friction(smoothing=-1e-3)},
     r"friction smoothing must be > 0"),
    ("friction size", {"friction": Friction(viscous=[1.0, 2.0, 3.0])}, r"viscous.*nv = 2"),
    ("disturbance size", {"disturbance": ConstantTorque([1.0, 2.0, 3.0])}, r"value.*nv = 2"),
    ("noise size", {"noise": MeasurementNoise(q_std=[1.0, 2.0, 3.0])}, r"q_std.*nv = 2"),
    ("reference size", {"reference": SinusoidReference(offset=[1.0, 2.0, 3.0])},
     r"offset.*nv = 2"),
]


@pytest.mark.parametrize(("overrides", "message"), [row[1:] for row in BAD_ARGUMENTS],
                         ids=[row[0] for row in BAD_ARGUMENTS])
def test_bad_arguments_are_refused(arm, pendulum, overrides, message):
    arguments = {"plant": arm, "controller": None, "reference": None, "q0": [0.1, 0.2],
                 "v0": [0.0, 0.0], "duration": 0.01, "dt": 1e-3}
    arguments.update(overrides)
    if arguments["controller"] == "pendulum":
        arguments["controller"] = nf.SMC(pendulum)
    options = {key: arguments.pop(key) for key in
               ("substeps", "disturbance", "friction", "noise", "actuator_limit")
               if key in arguments}
    with pytest.raises(nf.InvalidInputError, match=message):
        simulate(*arguments.values(), **options)


@pytest.mark.parametrize("options", [{"actuator_limit": [1.0, 2.0, 3.0]},
                                     {"friction": Friction(viscous=[1.0, 2.0, 3.0])}],
                         ids=["actuator_limit", "friction"])
def test_option_size_errors_do_not_blame_the_reference(arm, options):
    with pytest.raises(nf.InvalidInputError) as caught:
        simulate(arm, None, None, [0.1, 0.2], [0.0, 0.0], 0.01, 1e-3, **options)
    assert "reference" not in str(caught.value)


@pytest.mark.parametrize("size", [1, 3])
def test_wrong_sized_controller_torque_is_refused(arm, size):
    with pytest.raises(nf.InvalidInputError, match="tau"):
        simulate(arm, Constant(np.zeros(size)), None, [0.1, 0.2], [0.0, 0.0], 0.01, 1e-3)
