"""Robust design (issue 13): the bound on Δu, the gains, the guarantee and its check."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import subprocess
import sys
import warnings

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import nftsmc_pin as nf
from nftsmc_pin.exceptions import DesignError, InvalidInputError, NftsmcError
from nftsmc_pin.model.dynamics import mass_matrix, nonlinear_effects
from nftsmc_pin.model.perturb import add_payload, scale_inertias
from nftsmc_pin.paper import eq3_dynamics, eq25_reference
from nftsmc_pin.robust import BudgetError, Uncertainty, compute_bound, design, laws
from nftsmc_pin.robust.cases import case


@pytest.fixture(scope="module")
def arm():
    return nf.load_model(nf.paper_urdf())


@pytest.fixture(scope="module")
def arm_budget():
    return Uncertainty(mass_scale=(0.8, 1.2), payload=(0.0, 1.0), payload_frame="ee_link",
                       viscous=(0.0, 0.5), coulomb=(0.0, 0.3), disturbance=1.0)


@pytest.fixture(scope="module")
def arm_smc(arm, arm_budget):
    return design(arm, "smc", arm_budget, dt=1e-3, reference=eq25_reference(), duration=2.0)


# -- the bound --------------------------------------------------------------------------------
def _delta_u(nominal, plant, q, v, a_cmd, tau_ext, viscous, coulomb):
    """Δu = q̈ − a_cmd with τ = M̂ a_cmd + n̂, written independently of nftsmc_pin.robust."""
    tau = mass_matrix(nominal, nominal.createData(), q) @ a_cmd + nonlinear_effects(
        nominal, nominal.createData(), q, v)
    tau_f = -viscous * v - coulomb * np.tanh(v / 1e-3)
    rhs = tau + tau_ext + tau_f - nonlinear_effects(plant, plant.createData(), q, v)
    return np.linalg.solve(mass_matrix(plant, plant.createData(), q), rhs) - a_cmd


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 2**32 - 1))
def test_no_sampled_plant_and_state_exceeds_the_design_bound(arm_smc, arm, arm_budget, seed):
    """Property: Δu of a random plant, state, a_cmd, τ_ext and friction stays under Δ̄(A)."""
    rng = np.random.default_rng(seed)
    g, nv = arm_smc.guarantee, arm.nv
    plant = add_payload(scale_inertias(arm, rng.uniform(0.8, 1.2)), rng.uniform(0.0, 1.0),
                        "ee_link")
    q = rng.uniform(g.q_low, g.q_high)
    v = rng.uniform(-g.v_bound, g.v_bound)
    a_bound = np.asarray(arm_smc.info["a_cmd_bound"])
    a_cmd = rng.uniform(-a_bound, a_bound)
    tau_ext = rng.uniform(-1.0, 1.0, nv)
    delta = _delta_u(arm, plant, q, v, a_cmd, tau_ext, rng.uniform(0, 0.5, nv),
                     rng.uniform(0, 0.3, nv))
    assert (np.abs(delta) <= g.delta_u).all(), (np.abs(delta), g.delta_u)


def test_the_per_state_bound_is_attained_by_the_worst_inputs(arm, arm_budget):
    """At one sampled state and plant, c_i + Σ|E_ik| A_k is reached by signed a_cmd and τ_ext."""
    q_lo, q_hi, v_bound = np.array([0.2, -1.0]), np.array([1.2, 0.5]), np.array([1.0, 2.0])
    bound, parameters = compute_bound(arm, arm_budget, q_lo, q_hi, v_bound, n_states=64,
                                      n_interior=0)
    q, v = bound.states
    a_bound = np.array([3.0, 5.0])
    totals = bound.c + bound.e_abs @ a_bound
    plant = arm_budget.plant(arm, parameters[0])
    nominal_n = nonlinear_effects(arm, arm.createData(), q[0], v[0])
    mass = mass_matrix(plant, plant.createData(), q[0])
    inverse = np.linalg.inv(mass)
    w = inverse @ (nominal_n - nonlinear_effects(plant, plant.createData(), q[0], v[0]))
    e = inverse @ mass_matrix(arm, arm.createData(), q[0]) - np.eye(2)
    for i in range(2):
        sign = np.sign(w[i]) or 1.0
        a_cmd = sign * np.sign(e[i]) * a_bound
        tau = sign * np.sign(inverse[i]) * (1.0 + 0.5 * np.abs(v[0]) + 0.3)  # τ_ext + τ_f, worst
        value = abs(w[i] + e[i] @ a_cmd + inverse[i] @ tau)
        assert value == pytest.approx(totals[0, i], rel=1e-9)


def test_the_bound_on_a_disturbance_alone_is_the_closed_form_inverse(arm):
    """No model error: Δ̄_i = max over states of Σ_k |M⁻¹_ik| d, M from the paper's eq. 3."""
    budget = Uncertainty(disturbance=[2.0, 0.5])
    bound, _ = compute_bound(arm, budget, np.array([0.0, -1.0]), np.array([1.0, 1.0]),
                             np.array([1.0, 1.0]), n_states=200, n_interior=0)
    q, v = bound.states
    expected = np.max([np.abs(np.linalg.inv(eq3_dynamics(qs, vs)[0])) @ [2.0, 0.5]
                       for qs, vs in zip(q, v, strict=True)], axis=0)
    np.testing.assert_allclose(bound.value(np.array([100.0, 100.0])), expected, rtol=1e-9)
    np.testing.assert_allclose(bound.kappa, 1.0, atol=1e-12)


# -- the gains and the guarantee ----------------------------------------------------------------
def test_smc_gains_follow_the_formulas(arm_smc):
    g, gains = arm_smc.guarantee, arm_smc.gains
    np.testing.assert_allclose(gains["K"], 1.2 * g.delta_u_sd)  # margin 0.2
    np.testing.assert_allclose(1e-3 * gains["K"] / gains["phi"], 0.5)  # the sampling ratio
    np.testing.assert_allclose(g.s_ultimate, 1.1 * gains["phi"] * g.delta_u_sd / gains["K"])
    np.testing.assert_allclose(g.e_ultimate, 1.1 * g.s_ultimate / gains["lam"])
    assert g.reaching.all() and g.held, g.lost


@pytest.mark.parametrize("law", ["smc", "tsmc", "nftsmc"])
def test_surfaces_invert(law):
    gains = laws.surface_gains(law, 5.0, np.array([0.05, 0.1]), None)
    x = np.array([0.03, 0.4])
    for part in ("e", "ed"):
        value = laws.surface_parts(law, gains, x, part)
        np.testing.assert_allclose(laws.inverse(law, gains, value, part, 2), x, rtol=1e-9)


@pytest.mark.parametrize("law", ["smc", "tsmc", "nftsmc"])
def test_the_settle_time_of_all_joints_at_once_is_each_joints_own(law):
    """Every joint's ∫ dx / g⁻¹(f(x) − S), by a per-joint brentq, as the batched bisection."""
    from scipy.optimize import brentq

    gains = laws.surface_gains(law, 5.0, np.array([0.05, 0.1, 0.2]), None)
    s_bound, e_from, e_to = np.array([1e-3, 2e-3, 1e-2]), np.array([0.3, 0.2, 0.4]), \
        np.array([1e-2, 0.5, 5e-2])
    times = laws.settle_time(law, gains, s_bound, e_from, e_to, 3)
    assert times[1] == 0.0  # e_from <= e_to
    for i in (0, 2):
        one = {k: (v[i] if isinstance(v, np.ndarray) else v) for k, v in gains.items()}
        x = np.geomspace(e_to[i], e_from[i], 400)
        margin = laws.surface_parts(law, one, x, "e") - s_bound[i]

        def g(y, m, one=one):
            return float(laws.surface_parts(law, one, np.array([y]), "ed")[0]) - m

        rate = [brentq(g, 0.0, 1e6, args=(m,), xtol=1e-15, rtol=1e-14) for m in margin]
        assert times[i] == pytest.approx(np.trapezoid(1.0 / np.array(rate), x), rel=1e-9)
    assert laws.settle_time(law, gains, np.array([10.0, 1.0, 1.0]), e_from, e_to, 3)[0] == math.inf


def test_a_bound_on_the_same_region_again_is_the_same_and_the_ascent_leaves_it(arm, arm_budget):
    """compute_bound remembers M and n at its states: the same bound, never the ascent's samples."""
    from nftsmc_pin.robust import bound

    box = (np.array([0.2, -1.0]), np.array([1.2, 0.5]), np.array([1.0, 2.0]))
    first, _ = compute_bound(arm, arm_budget, *box, n_states=64, n_interior=2)
    bound.local_ascent(arm, arm_budget, first, np.array([3.0, 5.0]), *box, iterations=5)
    again, _ = compute_bound(arm, arm_budget, *box, n_states=64, n_interior=2)
    other, _ = compute_bound(arm, arm_budget.scaled(0.5), *box, n_states=64, n_interior=2)
    assert len(first.c) > len(again.c) == 64 * again.n_plants
    bound._SAMPLED.clear()  # computed anew
    expected, _ = compute_bound(arm, arm_budget, *box, n_states=64, n_interior=2)
    for name in ("c", "e_abs", "kappa"):
        np.testing.assert_array_equal(getattr(again, name), getattr(expected, name))
    assert not np.array_equal(other.c, again.c[:len(other.c)])


def test_verify_passes_on_the_paper_arm_and_measures_the_margin(arm_smc):
    report = arm_smc.verify(6, seed=1, engine="serial")
    assert report.passed, report.failures
    assert report.runs == 6 and report.diverged == 0 and report.region_exits == 0
    assert (report.worst_s <= report.s_ultimate).all()
    assert (report.conservatism >= 1).all()  # the bound held in closed loop
    assert report.rows[0]["kind"] == "vertex"


def test_a_switching_gain_below_the_bound_is_caught_by_verify(arm_smc):
    weak = dataclasses.replace(arm_smc, gains={**arm_smc.gains, "K": 0.05 * arm_smc.gains["K"]})
    report = weak.verify(4, seed=0, engine="serial")
    assert not report.passed
    assert any("|s| after reaching" in f for f in report.failures), report.failures


def test_the_paper_gains_fail_the_designed_bounds(arm):
    """NFTSMC with Section IV-B's ρ + δ = 0.8 on a 0-1 kg payload budget."""
    budget = Uncertainty(mass_scale=(0.9, 1.1), payload=(0.0, 1.0), payload_frame="ee_link")
    base = design(arm, "nftsmc", budget, dt=1e-3, reference=eq25_reference(), duration=2.0)
    assert (base.guarantee.delta_u_sd > 0.8).all()
    paper = dataclasses.replace(base, gains=dict(nf.paper.NFTSMC_GAINS))
    assert not paper.verify(3, engine="serial").passed


def test_smooth_sign_nftsmc_says_its_reaching_analysis_is_lost(arm, arm_budget):
    d = design(arm, "nftsmc", arm_budget, dt=1e-3, reference=eq25_reference(), duration=2.0,
               j=2)
    assert d.gains["j"] == 2
    assert any(x.startswith("reaching analysis") for x in d.guarantee.lost)


def test_torque_beyond_the_limits_is_reported_or_refused(arm):
    heavy = Uncertainty(mass_scale=(0.8, 1.2), payload=(0.0, 1.0), disturbance=20.0)
    d = design(arm, "smc", heavy, dt=1e-3, reference=eq25_reference(), duration=2.0)
    assert any(x.startswith("torque") for x in d.guarantee.lost)
    assert not d.guarantee.held
    with pytest.raises(DesignError, match="torque"):
        design(arm, "smc", heavy, dt=1e-3, reference=eq25_reference(), duration=2.0,
               strict=True)


def test_an_uncoverable_budget_is_refused():
    model = nf.load_model(nf.example_robot_urdf("ur5"))
    budget = Uncertainty(payload=(0.0, 20.0), payload_frame="tool0")
    with pytest.raises(DesignError, match=r"\(M⁻¹M̂\)_ii <= 0"):
        design(model, "tsmc", budget, dt=1e-3, duration=1.0, n_states=200)


def test_a_budget_whose_coupling_grows_faster_than_the_gains_is_refused():
    model = nf.load_model(nf.example_robot_urdf("panda"),
                          lock_joints=("panda_finger_joint1", "panda_finger_joint2"))
    budget = Uncertainty(mass_scale=(0.9, 1.1), payload=(0.0, 1.0),
                         payload_frame="panda_hand_tcp", disturbance=1.0)
    with pytest.raises(DesignError, match="spectral radius"):
        design(model, "tsmc", budget, dt=1e-3, duration=1.0, n_states=300)


def test_design_json_structure(arm_smc):
    report = arm_smc.verify(2, engine="serial")
    data = json.loads(json.dumps(arm_smc.to_dict(report), allow_nan=False))
    assert {"controller", "gains", "budget", "bound", "verify"} <= set(data)
    assert {"delta_u", "s_ultimate", "reaching_time", "e_ultimate"} <= set(data["bound"])
    assert data["controller"] == "smc" and data["verify"]["runs"] == 2
    assert Uncertainty.from_dict(data["budget"]).payload == (0.0, 1.0)
    controller = arm_smc.controller()
    assert isinstance(controller, nf.SMC)
    np.testing.assert_allclose(controller.gains["K"], data["gains"]["K"])


# -- the three robots ----------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "ur5", "panda"])
def test_the_guarantee_holds_on_the_three_robots(name, full_size):
    """SMC designed on each robot's case: the guarantee holds and verify(200) confirms it."""
    model, budget, reference = case(name)
    d = design(model, "smc", budget, dt=1e-3, reference=reference,
               duration=4.0 if full_size else 2.0)
    assert d.guarantee.held, d.guarantee.lost
    report = d.verify(200 if full_size else 8, seed=0)
    assert report.passed, report.failures


# -- bad input ------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, message", [
    ({"mass_scale": (1.2, 0.8)}, "inverted range"),
    ({"mass_scale": (0.0, 1.0)}, "mass_scale must be > 0"),
    ({"mass_scale": (-1.0, 1.0)}, "mass_scale must be > 0"),
    ({"payload": (-1.0, 2.0)}, "payload must be >= 0"),
    ({"payload": (2.0, 1.0)}, "inverted range"),
    ({"payload": (0.0, math.inf)}, "finite"),
    ({"viscous": (0.0, -1.0)}, "inverted range"),
    ({"coulomb": (-0.1, 0.0)}, "coulomb must be >= 0"),
    ({"disturbance": -1.0}, "disturbance must be finite and >= 0"),
    ({"disturbance": "x"}, "disturbance"),
    ({"mass_scale": (1, 2, 3)}, "mass_scale must be a number or a \\(low, high\\) pair"),
    ({"payload_offset": (0.0, 0.0)}, "payload_offset"),
    ({"noise_q": -1.0}, "noise_q"),
])
def test_bad_budgets_are_refused_clearly(kwargs, message):
    with pytest.raises(BudgetError, match=message):
        Uncertainty(**kwargs)


def test_budget_errors_against_the_model(arm):
    with pytest.raises(BudgetError, match="payload_frame 'tool0' is not a frame"):
        Uncertainty(payload=(0, 1), payload_frame="tool0").check(arm)
    with pytest.raises(BudgetError, match=r"has 3 ranges; the model has 2 moving bodies"):
        Uncertainty(mass_scale=[(0.9, 1.1)] * 3).check(arm)
    with pytest.raises(BudgetError, match="nv = 2"):
        Uncertainty(disturbance=[1.0, 2.0, 3.0]).check(arm)
    with pytest.raises(BudgetError, match="q_range"):
        Uncertainty(q_range=([1.0, 1.0], [0.0, 0.0])).check(arm)
    with pytest.raises(BudgetError, match="unknown budget key"):
        Uncertainty.from_dict({"mass": 1})
    assert issubclass(BudgetError, NftsmcError)


@pytest.mark.parametrize("kwargs, message", [
    ({"law": "pid"}, "law must be one of"),
    ({"dt": 0.0}, "dt must be a finite number > 0"),
    ({"dt": math.nan}, "dt must be"),
    ({"sampling_ratio": 1.5}, "sampling_ratio must be <= 1"),
    ({"margin": -0.1}, "margin must be"),
    ({"j": 2, "law": "smc"}, "j applies to nftsmc only"),
    ({"duration": 1.0005}, "whole number"),
    ({"boundary_layer": True}, "boundary_layer applies to nftsmc with the exact sign"),
    ({"boundary_layer": True, "law": "nftsmc", "j": 2}, "boundary_layer applies to nftsmc"),
])
def test_bad_design_arguments(arm, arm_budget, kwargs, message):
    args = {"law": "smc", "dt": 1e-3, **kwargs}
    law = args.pop("law")
    with pytest.raises(InvalidInputError, match=message):
        design(arm, law, arm_budget, duration=args.pop("duration", 2.0), **args)


def test_spherical_joints_are_refused():
    model = pin.Model()
    ball = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(ball, pin.Inertia.FromBox(1.0, 0.1, 0.2, 0.3), pin.SE3.Identity())
    with pytest.raises(InvalidInputError, match=r"joint 'ball'.*neither a vector-space"):
        design(model, "smc", Uncertainty(), dt=1e-3)


@pytest.fixture(scope="module")
def pendulums():
    """The continuous double pendulum, and its revolute twin with a range wider than used."""
    continuous = nf.load_model(nf.example_robot_urdf("double_pendulum"))
    revolute = nf.load_model(nf.example_robot_urdf("double_pendulum_revolute"))
    revolute.lowerPositionLimit[:], revolute.upperPositionLimit[:] = -10.0, 10.0  # [rad]
    return continuous, revolute


@pytest.mark.parametrize("law", ["smc", "nftsmc"])
def test_a_continuous_joint_designs_as_the_revolute_joint_at_the_same_angles(pendulums, law):
    """Sampled in angles and mapped to (cos, sin): the revolute twin's design, reference across π.

    The first joint swings about 3 rad, across θ = π, where its (cos, sin) angle wraps.
    """
    budget = Uncertainty(mass_scale=(0.9, 1.1), viscous=(0.0, 0.01), disturbance=0.05,
                         initial_error=0.1)
    reference = nf.SinusoidReference(offset=[3.0, 0.0], amplitude=0.3, frequency=0.25)
    found = [design(model, law, budget, dt=1e-3, duration=2.0, reference=reference,
                    n_states=200, n_interior=2) for model in pendulums]
    assert found[0].gains.keys() == found[1].gains.keys()
    for name, value in found[1].gains.items():
        if value is None:  # NFTSMC's sign order j: the exact sign
            assert found[0].gains[name] is None
        else:
            assert np.allclose(found[0].gains[name], value, rtol=1e-9, atol=0), name
    for name in ("delta_u", "q_low", "q_high", "peak_torque"):
        assert np.allclose(getattr(found[0].guarantee, name), getattr(found[1].guarantee, name),
                           rtol=1e-9, atol=0), name
    assert found[0].guarantee.q_high[0] > np.pi > found[0].guarantee.q_low[0]  # not wrapped
    assert found[0].guarantee.lost == found[1].guarantee.lost == []


def test_verify_on_continuous_joints_checks_the_region_in_angles(pendulums):
    """Runs across θ = π stay in the region: in wrapped angles they would leave it by 2π.

    With the URDF's damping (0.05 N m s/rad), which the law feeds forward at the surface's
    velocity: what the feed leaves of it damps s and is not counted in Δu (counted, Δu was
    2.8 to 3.3 times the bound on this pendulum).
    """
    budget = Uncertainty(mass_scale=(0.9, 1.1), initial_error=0.05)
    reference = nf.SinusoidReference(offset=[3.0, 0.0], amplitude=0.3, frequency=0.5)
    found = design(pendulums[0], "smc", budget, dt=1e-3, duration=2.0, reference=reference,
                   n_states=200, n_interior=2)
    report = found.verify(n=2, engine="serial")
    assert report.runs == 2 and report.diverged == 0 and report.region_exits == 0
    assert np.all(report.max_delta_u <= found.guarantee.delta_u), report.failures
    assert report.passed, report.failures


def test_odd_sign_order_is_refused(arm, arm_budget):
    with pytest.raises(nf.InvalidGainError):
        design(arm, "nftsmc", arm_budget, dt=1e-3, duration=1.0, j=3)


# -- the command line -----------------------------------------------------------------------------
def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "nftsmc_pin.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_cli_design_json_and_gains_from(tmp_path):
    urdf = str(nf.paper_urdf())
    out = tmp_path / "design.json"
    run = _cli("design", "--urdf", urdf, "--controller", "smc", "--mass-scale", "0.9,1.1",
               "--payload", "0,0.5", "--disturbance", "1", "--dt", "1e-3", "--duration", "2",
               "--verify", "2", "--workers", "1", "--json", "--out", str(out), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    data = json.loads(run.stdout)
    assert data["controller"] == "smc" and data["verify"]["passed"]
    assert json.loads(out.read_text())["gains"] == data["gains"]
    sim = _cli("simulate", "--urdf", urdf, "--gains-from", str(out), "--duration", "0.2",
               "--no-figures", "--quiet", "--json", "--out", str(tmp_path / "sim"), cwd=tmp_path)
    assert sim.returncode == 0, sim.stderr
    settings_ = json.loads(sim.stdout)["settings"]
    assert settings_["controller"] == "SMC"
    np.testing.assert_allclose(settings_["gains"]["K"], data["gains"]["K"])
    wrong = _cli("simulate", "--urdf", urdf, "--gains-from", str(out), "--controller", "tsmc",
                 "--duration", "0.2", "--quiet", cwd=tmp_path)
    assert wrong.returncode == 2 and "design for smc" in wrong.stderr
    bad = _cli("design", "--urdf", urdf, "--payload", "2,1", cwd=tmp_path)
    assert bad.returncode == 2 and "inverted range" in bad.stderr
    frame = _cli("design", "--urdf", urdf, "--payload", "0,1", "--payload-frame", "tool0",
                 cwd=tmp_path)
    assert frame.returncode == 2 and "not a frame" in frame.stderr


def test_verify_rows_measure_delta_u_against_an_independent_formula(arm, arm_smc):
    """The Δu verify logs equals M⁻¹(τ + τ_ext + τ_f − n) − M̂⁻¹(τ − n̂) at a logged instant."""
    from nftsmc_pin.robust.verify import draw_runs
    from nftsmc_pin.sim.disturbance import ConstantTorque, Friction, SinusoidTorque, SumTorque
    from nftsmc_pin.sim.loop import simulate

    spec = draw_runs(arm_smc, 1, 3)[0]
    plant = arm_smc.budget.plant(arm, spec["parameters"])
    disturbance = SumTorque([ConstantTorque(spec["constant"]),
                             SinusoidTorque(spec["amplitude"], spec["frequency"])])
    q0 = arm_smc.reference.at(arm, 0.0)[0] + spec["e0"]
    result = simulate(plant, arm_smc.controller(), arm_smc.reference, q0,
                      arm_smc.reference.at(arm, 0.0)[1], 0.05, 1e-3, disturbance=disturbance,
                      friction=Friction(spec["viscous"], spec["coulomb"]))
    k = 20
    q, v, tau = result.q[k], result.v[k], result.tau[k]
    ext = disturbance.torque(result.t[k:k + 1], 2)[0]
    tau_f = -spec["viscous"] * v - spec["coulomb"] * np.tanh(v / 1e-3)
    m, c, g = eq3_dynamics(q, v)
    plant_m = mass_matrix(plant, plant.createData(), q)
    plant_g = nonlinear_effects(plant, plant.createData(), q, v)
    a_plant = np.linalg.solve(plant_m, tau + ext + tau_f - plant_g)
    a_cmd = np.linalg.solve(m, tau - c @ v - g)
    controller = arm_smc.controller()
    controller.compute(q, v, *arm_smc.reference.at(arm, result.t[k]))
    np.testing.assert_allclose(a_cmd, controller.commanded_acceleration, atol=1e-9)
    measured = pin.aba(plant, plant.createData(), q, v, tau + ext + tau_f) - pin.aba(
        arm, arm.createData(), q, v, tau)
    np.testing.assert_allclose(measured, a_plant - a_cmd, atol=1e-9)


def test_montecarlo_gains_from_sets_the_study_controller(arm_smc, tmp_path):
    from pathlib import Path

    from nftsmc_pin.cli.design import read_design, study_with_gains

    path = tmp_path / "design.json"
    path.write_text(json.dumps(arm_smc.to_dict()))
    toml = Path(__file__).resolve().parents[2] / "examples" / "data" / "paper_montecarlo.toml"
    study = study_with_gains(toml, path)
    assert study.scenario.controller == "smc"
    np.testing.assert_allclose(study.scenario.gains["K"], arm_smc.gains["K"])
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(InvalidInputError, match="is not a design"):
        read_design(tmp_path / "bad.json")
    (tmp_path / "junk.json").write_text("{")
    with pytest.raises(InvalidInputError, match="not a JSON file"):
        read_design(tmp_path / "junk.json")


def test_an_nftsmc_rho_below_the_bound_is_caught_by_verify(arm, arm_budget):
    robust = design(arm, "nftsmc", arm_budget, dt=1e-3, reference=eq25_reference(),
                    duration=2.0)
    assert (robust.gains["rho"] >= robust.guarantee.delta_u_sd).all()
    weak = dataclasses.replace(robust, gains={**robust.gains, "rho": 0.02 * robust.gains["rho"],
                                              "delta": 0.0 * robust.gains["delta"]})
    report = weak.verify(4, seed=0, engine="serial")
    assert not report.passed
    assert any("|s| after reaching" in f for f in report.failures), report.failures


def test_a_gain_running_away_says_so_not_the_coupling():
    """NFTSMC at dt = 50 ms: the sampled-data term outgrows the gain; the coupling is ~1e-15."""
    arm = nf.load_model(nf.paper_urdf())
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the run-away leaks no overflow
        with pytest.raises(DesignError) as info:
            design(arm, "nftsmc", Uncertainty(), dt=0.05)
    message = str(info.value)
    assert re.search(r"the gain it needs runs past 1e\+09 rad/s\^2 on joint 'joint\d' \(the "
                     r"perturbation of one sampling period dt = 0.05 s grows with the gain",
                     message)
    radius = float(re.search(r"spectral radius ([-+.\de]+), is not the cause", message)[1])
    assert radius < 1e-6
    assert "needs < 1" not in message and "shorten dt" in message


def test_the_speed_bound_from_rest_is_tighter_and_still_covers_the_runs(two_link_model):
    """From rest |g(ė)| <= S + s*, not 2S: a smaller speed bound, a lower stated peak torque."""
    from nftsmc_pin.robust import Uncertainty, design

    options = {"dt": 1e-3, "n_states": 200, "n_interior": 0, "duration": 2.0}
    rest = design(two_link_model, "smc", Uncertainty(initial_error=0.1), **options)
    moving = design(two_link_model, "smc", Uncertainty(initial_error=0.1, initial_rate=1e-9),
                    **options)
    s_band = np.maximum(rest.guarantee.s_initial, rest.guarantee.s_ultimate)
    # SMC: g(ė) = ė; from rest S + min(S, s*) <= bound < 2S, with any initial rate 2S
    bound = rest.guarantee.ed_region
    assert np.all(bound >= (s_band + np.minimum(s_band, rest.guarantee.s_ultimate)) * (1 - 1e-9))
    assert np.all(bound < 2 * s_band)
    assert np.all(bound < moving.guarantee.ed_region)
    assert np.all(rest.guarantee.peak_torque <= moving.guarantee.peak_torque + 1e-9)
    # and the closed loop stays inside it: no run verify makes leaves the region
    assert rest.verify(4, seed=0).region_exits == 0


def test_the_nftsmc_boundary_layer_sits_at_the_sampled_band(two_link_model):
    """boundary_layer=True: φ = max(s*, Ḡ dt κ σ / (1 − Ḡ dt κ K)), the other gains the same."""
    options = {"dt": 1e-3, "n_states": 100, "n_interior": 0, "duration": 2.0}
    budget = Uncertainty(initial_error=0.1, disturbance=0.5)
    plain = design(two_link_model, "nftsmc", budget, **options)
    layered = design(two_link_model, "nftsmc", budget, **options, boundary_layer=True)
    assert "phi" not in plain.gains
    for name, value in plain.gains.items():  # the layer-free design's, bit for bit
        assert np.array_equal(np.asarray(layered.gains[name]), np.asarray(value)), name
    g, exact = layered.guarantee, plain.guarantee
    sigma = plain.gains["rho"] + plain.gains["delta"]
    scale = exact.s_ultimate / (sigma + exact.delta_u_sd)  # Ḡ dt κ_max
    expected = np.maximum(exact.s_ultimate, scale * sigma / (1 - scale * plain.gains["K"]))
    np.testing.assert_allclose(layered.gains["phi"], expected, rtol=1e-8)
    np.testing.assert_array_equal(g.s_ultimate, layered.gains["phi"])
    assert np.all(g.sampling <= 1.0) and g.held == exact.held
    # the nominal run: no exact-sign chatter left to hold the error off 0
    reference = layered.reference
    q_ref, v_ref, _ = reference.sample(two_link_model, np.array([0.0]))
    errors = []
    for found in (plain, layered):
        run = nf.simulate(two_link_model, found.controller(), reference, q_ref[0] + 0.05,
                          v_ref[0], 2.0, 1e-3)
        errors.append(np.abs(run.e[run.t >= 1.5]).max())
    assert errors[1] < 0.2 * errors[0], errors
