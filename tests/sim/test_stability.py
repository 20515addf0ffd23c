"""The RK4 plant picks a step that is stable for the URDF's joint damping.

The reference is the closed form of one damped joint: a link whose mass sits on its axis
has M = I_zz exactly, so v̇ = −(b / I_zz) v, λ = b / I_zz, and RK4 is stable for
h λ < 2.785 (the real root of 1 + z + z²/2 + z³/6 + z⁴/24 = ±1); the free motion is
v0 exp(−λ t).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import DiscretizationWarning, SimulationDivergedError
from nftsmc_pin.model.robots import example_robot_data_dir
from nftsmc_pin.paper import NFTSMC_GAINS
from nftsmc_pin.sim import stability
from nftsmc_pin.sim.batched import simulate_batch
from nftsmc_pin.sim.implicit_friction import IMPLICIT
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.sim.reference import default_reference
from nftsmc_pin.sim.stability import RK4_REAL_LIMIT, plant_stiffness
from tests.sim._chains import write_urdf

B, J = 2.0, 1e-4  # [N m s/rad], [kg m^2]: lambda = b / J = 2e4 1/s
RATE = B / J
DT = 1e-3
AUTO = math.ceil(DT * RATE / 2.0)  # 10: h lambda <= 2
MINIMUM = math.floor(DT * RATE / RK4_REAL_LIMIT) + 1  # 8: h lambda < 2.785


@pytest.fixture(scope="module")
def light(tmp_path_factory):
    """One joint: a light, strongly damped link, J = 1e-4 kg m^2, b = 2 N m s/rad."""
    path = write_urdf(tmp_path_factory.mktemp("light") / "light.urdf",
                      [("wrist", B, 0.1, J, 0.0)])
    return nf.load_model(path)


@pytest.fixture(scope="module")
def arm_with_wrist(tmp_path_factory):
    """A heavy undamped shoulder, then the light damped wrist."""
    path = write_urdf(tmp_path_factory.mktemp("wrist") / "wrist.urdf",
                      [("shoulder", 0.0, 5.0, 0.1, 0.0), ("wrist", B, 0.1, J, 0.5)])
    return nf.load_model(path)


def free_run(model, **options):
    v0 = np.zeros(model.nv)
    v0[-1] = 1.0
    return simulate(model, None, None, np.zeros(model.nq), v0, 0.05, DT, **options)


def test_the_stiffness_is_b_over_j_of_the_light_joint(light, arm_with_wrist):
    found = plant_stiffness(light, light.damping)
    assert found.rate == pytest.approx(RATE, rel=1e-9)
    assert found.joint == "wrist" and found.damping == B
    assert found.inertia == pytest.approx(J, rel=1e-9)
    assert found.step_limit == pytest.approx(RK4_REAL_LIMIT / RATE)
    assert (found.substeps(DT), found.minimum(DT)) == (AUTO, MINIMUM)
    # RK4's real-axis factor: |R| <= 1 just below the limit, > 1 just above it
    def factor(z):
        return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    assert factor(-RK4_REAL_LIMIT * 0.999) < 1 < factor(-RK4_REAL_LIMIT * 1.001)
    assert plant_stiffness(arm_with_wrist, arm_with_wrist.damping).joint == "wrist"


def test_the_stiffness_is_cached_per_model_content(light):
    first = plant_stiffness(light, light.damping)
    assert plant_stiffness(light, light.damping) is first
    assert plant_stiffness(light, 2 * light.damping).rate == pytest.approx(2 * RATE)
    assert plant_stiffness(light, np.zeros(1)).rate == 0.0


def test_one_step_per_period_diverges_and_says_why(light):
    with pytest.warns(DiscretizationWarning) as caught, \
            pytest.raises(SimulationDivergedError) as error:
        free_run(light, substeps=1)
    warning = str(caught[0].message)
    assert "\n" not in warning
    assert f"substeps = 1 (h = 0.001 s) is below the {MINIMUM} RK4 steps" in warning
    message = str(error.value)
    assert "likely cause: stiff joint damping on joint 'wrist'" in message
    assert "b/J = 2e+04 1/s" in message and "RK4 step limit h < 0.000139 s" in message
    assert f"fixes: substeps={AUTO} (--substeps {AUTO}), or joint_dynamics=False" in message
    assert error.value.result.settings["substeps"] == 1
    assert error.value.result.settings["substeps_reason"] == "given"


def test_the_automatic_choice_is_stable_recorded_and_said_once(light):
    with pytest.warns(DiscretizationWarning) as caught:
        result = free_run(light)
    notices = [str(w.message) for w in caught if w.category is DiscretizationWarning]
    assert len(notices) == 1 and "\n" not in notices[0]
    assert f"dt/{AUTO} = 0.0001 s ({AUTO} substeps per control period)" in notices[0]
    assert "joint 'wrist'" in notices[0]
    settings = result.settings
    assert settings["substeps"] == AUTO and settings["substeps_reason"] == "automatic"
    assert settings["damping_rate"] == pytest.approx(RATE)
    exact = np.exp(-RATE * result.t)  # the closed form v0 exp(-b t / J)
    assert np.abs(result.v[:, 0] - exact).max() < 2e-3


def test_a_given_stable_count_is_honoured_silently(light):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = free_run(light, substeps=MINIMUM)
    assert result.settings["substeps"] == MINIMUM
    assert np.isfinite(result.v).all()


def test_without_the_damping_one_step_is_enough(light):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = free_run(light, joint_dynamics=False)
    assert result.settings["substeps"] == 1 and result.settings["damping_rate"] == 0.0


def test_a_frictions_viscous_term_counts_too(two_link_model):
    stiff = nf.Friction(viscous=[0.0, 5000.0])  # on J ~ 1 kg m^2: ~5e3 1/s
    with pytest.warns(DiscretizationWarning, match="joint2"):
        result = simulate(two_link_model, None, None, [0.1, 0.2], [0.0, 0.0], 0.01, DT,
                          friction=stiff)
    assert result.settings["substeps"] > 1


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
def test_the_paper_arm_ur5_and_panda_keep_one_step(name):
    from tests.conftest import ROBOTS

    lock = ("panda_finger_joint1", "panda_finger_joint2") if name == "panda" else ()
    model = nf.load_model(ROBOTS[name](), lock_joints=lock)
    reference = default_reference(model)
    q_ref, v_ref, _ = reference.at(model, 0.0)
    law = nf.NFTSMC(model)
    auto = simulate(model, law, reference, q_ref + 0.1, v_ref, 0.2, DT)
    one = simulate(model, nf.NFTSMC(model), reference, q_ref + 0.1, v_ref, 0.2, DT, substeps=1)
    assert auto.settings["substeps"] == 1
    for key in ("q", "v", "tau", "s"):
        assert np.array_equal(getattr(auto, key), getattr(one, key)), key


@pytest.mark.parametrize(("urdf", "count"), [("xarm_description/urdf/xarm7.urdf", 8),
                                             ("z1_description/urdf/z1.urdf", 2)])
def test_the_xarm_and_z1_default_runs_stay_stable(urdf, count):
    model = nf.load_model(example_robot_data_dir() / urdf)
    reference = default_reference(model)
    q_ref, v_ref, _ = reference.at(model, 0.0)
    with pytest.warns(DiscretizationWarning, match=f"{count} substeps per control period"):
        result = simulate(model, nf.NFTSMC(model, **NFTSMC_GAINS), reference, q_ref + 0.1,
                          v_ref, 0.3, DT)  # the paper's gains: the plant is under test here
    assert result.settings["substeps"] == count and np.isfinite(result.v).all()
    # their Coulomb friction on light joints is beyond RK4 at any affordable step: the
    # plant takes the joint friction implicitly (sim.implicit_friction), stable at any step,
    # so one step per period needs no warning and stays near the subdivided run
    assert result.settings["plant_step"] == IMPLICIT
    with warnings.catch_warnings():
        warnings.simplefilter("error", DiscretizationWarning)
        one = simulate(model, nf.NFTSMC(model, **NFTSMC_GAINS), reference, q_ref + 0.1, v_ref,
                       0.3, DT, substeps=1)
    assert one.settings["plant_step"] == IMPLICIT and np.isfinite(one.v).all()
    assert np.abs(one.q - result.q).max() < 2e-3


def test_the_batched_engine_chooses_the_same_and_equals_simulate(light):
    controller = nf.SMC(light)
    reference = nf.SinusoidReference(amplitude=0.2, frequency=1.0)
    q0 = np.array([[0.05], [-0.05]])
    with pytest.warns(DiscretizationWarning) as caught:
        batch = simulate_batch(light, controller, reference, q0, np.zeros((2, 1)), 0.05, DT)
    assert sum(w.category is DiscretizationWarning for w in caught) == 1  # once per batch
    with pytest.warns(DiscretizationWarning):
        serial = simulate(light, nf.SMC(light), reference, q0[1], [0.0], 0.05, DT)
    assert batch[1].settings["substeps"] == serial.settings["substeps"] == AUTO
    assert np.array_equal(batch[1].q, serial.q) and np.array_equal(batch[1].tau, serial.tau)
    with pytest.warns(DiscretizationWarning, match="below"):
        stopped = simulate_batch(light, controller, reference, q0, np.zeros((2, 1)), 0.05, DT,
                                 substeps=1)
    assert all(isinstance(run, SimulationDivergedError) for run in stopped)
    assert "fixes: substeps=10" in str(stopped[0])


def test_a_scenario_substeps_wins_over_the_automatic_choice(light, tmp_path):
    path = write_urdf(tmp_path / "light.urdf", [("wrist", B, 0.1, J, 0.0)])
    scenario = nf.Scenario(urdf=path, controller="smc", duration=0.02, initial_error=0.05)
    with pytest.warns(DiscretizationWarning):
        assert scenario.run().settings["substeps"] == AUTO
    explicit = nf.Scenario(urdf=path, controller="smc", duration=0.02, initial_error=0.05,
                           substeps=12)
    assert explicit.run().settings["substeps"] == 12


def test_the_mujoco_plant_subdivides_where_its_integrator_is_explicit(tmp_path):
    pytest.importorskip("mujoco")
    from nftsmc_pin.mujoco.plant import MujocoPlant

    path = write_urdf(tmp_path / "light.urdf", [("wrist", B, 0.1, J, 0.0)])
    runs = {}
    for integrator in ("RK4", "Euler", "implicitfast"):
        plant = MujocoPlant(path, integrator=integrator)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DiscretizationWarning)
            runs[integrator] = simulate(plant, None, None, [0.0], [1.0], 0.05, DT)
    assert runs["RK4"].settings["mujoco"]["steps_per_period"] == AUTO
    assert runs["Euler"].settings["substeps"] == runs["implicitfast"].settings["substeps"] == 1
    for result in runs.values():  # each decays as the closed form, to its integrator's order
        assert np.abs(result.v[:, 0] - np.exp(-RATE * result.t)).max() < 0.05
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        with pytest.raises(SimulationDivergedError, match="damping=False"):
            simulate(MujocoPlant(path), None, None, [0.0], [1.0], 0.05, DT, substeps=1)


def test_sampled_configurations_are_seeded_and_inside_the_limits(arm_with_wrist):
    first = stability.sample_configurations(arm_with_wrist)
    second = stability.sample_configurations(arm_with_wrist)
    assert np.array_equal(np.array(first), np.array(second))
    assert len(first) == stability.SAMPLES + 2
    assert (np.abs(np.array(first)) <= 3.0).all()  # the joints' limits


def test_a_count_beyond_the_cap_is_refused_before_the_run(light, tmp_path):
    """substeps=10**9 used to run forever; the cap is MAX_SUBSTEPS (10 000) per period."""
    from nftsmc_pin.sim.setup import check_grid

    assert stability.MAX_SUBSTEPS == 10_000
    assert check_grid(1.0, DT, 10_000)[3] == 10_000  # the cap itself is accepted
    for given in (10_001, 10**9):
        with pytest.raises(nf.InvalidInputError,
                           match=rf"substeps must be at most 10000 RK4 steps per control "
                                 rf"period .*; got {given}, a run that would not end"):
            simulate(light, None, None, [0.0], [1.0], 1.0, DT, substeps=given)
        with pytest.raises(nf.InvalidInputError, match=r"substeps must be at most 10000"):
            simulate_batch(light, nf.ComputedTorque(light, kp=1.0, kd=1.0), None, [[0.0]],
                           [[1.0]], 1.0, DT, substeps=given)


def test_an_automatic_count_beyond_the_cap_is_refused_naming_the_joint(tmp_path):
    """b / J = 2e10 1/s would need 1e7 steps per 1 ms period: refused with its cause."""
    path = write_urdf(tmp_path / "stiff.urdf", [("wrist", 2.0, 0.1, 1e-10, 0.0)])
    model = nf.load_model(path)
    with pytest.raises(nf.InvalidInputError,
                       match=r"the plant's damping needs \d+ RK4 steps per control period "
                             r"\(stiff joint damping on joint 'wrist'.*more than the 10000 a "
                             r"run may take: shorten dt, or pass joint_dynamics=False"):
        simulate(model, None, None, [0.0], [1.0], 0.01, DT)
    # without the damping it runs
    simulate(model, None, None, [0.0], [1.0], 0.01, DT, joint_dynamics=False)


def test_a_scenario_and_the_command_line_refuse_a_count_beyond_the_cap(tmp_path, capsys):
    from nftsmc_pin.cli.app import main
    from nftsmc_pin.study.scenario import Scenario

    with pytest.raises(nf.InvalidInputError,
                       match=r"scenario 'substeps' must be an integer from 1 to 10000"):
        Scenario.from_dict({"urdf": nf.paper_urdf(), "substeps": 10**9})
    code = main(["simulate", "--urdf", str(nf.paper_urdf()), "--duration", "0.01",
                 "--substeps", str(10**9), "--out", str(tmp_path / "out"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "'substeps' must be an integer from 1 to 10000" in err
    assert not (tmp_path / "out" / "result.npz").exists()
