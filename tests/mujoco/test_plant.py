"""The MuJoCo plant: the same closed loop as our RK4 plant when the physics is the same.

The references are independent of this library's MuJoCo code: our own plant (RK4 on
Pinocchio's ABA), MuJoCo's ``mj_fullM`` and ``qfrc_bias`` called directly, and the physics
only MuJoCo has (contacts, joint-limit stops) checked against what they must do.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

import nftsmc_pin as nf  # noqa: E402
from nftsmc_pin.controllers import NFTSMC, ComputedTorque  # noqa: E402
from nftsmc_pin.exceptions import (  # noqa: E402
    InvalidInputError,
    MissingExtraError,
    SimulationDivergedError,
    UnsupportedModelError,
    URDFNotFoundError,
    URDFParseError,
)
from nftsmc_pin.model.robots import example_robot_urdf  # noqa: E402
from nftsmc_pin.mujoco import plant as mujoco_plant  # noqa: E402
from nftsmc_pin.mujoco.plant import MujocoPlant  # noqa: E402
from nftsmc_pin.paper import NFTSMC_GAINS  # noqa: E402
from nftsmc_pin.sim.disturbance import (  # noqa: E402
    ConstantTorque,
    Friction,
    MeasurementNoise,
    SinusoidTorque,
    StepTorque,
)
from nftsmc_pin.sim.loop import simulate  # noqa: E402
from nftsmc_pin.sim.reference import SinusoidReference  # noqa: E402
from nftsmc_pin.sim.result import Result  # noqa: E402
from nftsmc_pin.study.scenario import Scenario  # noqa: E402

#: A small MJCF arm: three hinges and a slide, full and rotated inertias, a tilted body and
#: a joint axis off the coordinate axes; no armature, no damping.
MJCF_ARM = """<mujoco model="mjcf_arm">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1" pos="0 0 0.1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <inertial pos="0.05 0.01 0.1" mass="2.0" fullinertia="0.02 0.03 0.015 0.001 -0.002 0.0005"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.04"/>
      <body name="link2" pos="0 0.05 0.2" euler="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 1 0" range="-2 2"/>
        <inertial pos="0.15 0 0" quat="0.9 0.1 0.2 0.1" mass="1.5" diaginertia="0.004 0.02 0.021"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        <body name="link3" pos="0.3 0 0">
          <joint name="j3" type="hinge" axis="0 0.6 0.8"/>
          <inertial pos="0.1 0 0.02" mass="0.8" diaginertia="0.001 0.005 0.0055"/>
          <geom type="capsule" fromto="0 0 0 0.2 0 0" size="0.025"/>
          <body name="slider" pos="0.2 0 0">
            <joint name="j4" type="slide" axis="1 0 0" range="-0.1 0.1"/>
            <inertial pos="0.02 0 0" mass="0.3" diaginertia="0.0002 0.0003 0.0003"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

ROBOTS = {"two_link": nf.paper_urdf, "ur5": lambda: example_robot_urdf("ur5"),
          "double_pendulum": lambda: example_robot_urdf("double_pendulum")}


@pytest.fixture(scope="module")
def plants():
    return {name: MujocoPlant(path()) for name, path in ROBOTS.items()}


@pytest.fixture
def mjcf_arm(tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(MJCF_ARM)
    return path


def _our_plant(plant: MujocoPlant):
    """Our plant with the URDF's damping as explicit viscous friction (and none in the model,
    so that it is applied once whatever the simulator's default for model.damping)."""
    model = plant.model.copy()
    damping = np.array(model.damping)
    model.damping[:] = 0.0
    model.friction[:] = 0.0
    return model, damping


def _start(model, reference):
    q_ref0, v_ref0, _ = reference.at(model, 0.0)
    return pin.integrate(model, q_ref0, np.full(model.nv, 0.1)), v_ref0


@pytest.mark.parametrize("controller", ["nftsmc", "computed_torque"])
@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_agrees_with_our_plant_over_5_s_at_1_khz(plants, robot, controller):
    plant = plants[robot]
    model, damping = _our_plant(plant)
    law = (NFTSMC(plant.model, **NFTSMC_GAINS) if controller == "nftsmc"
           else ComputedTorque(plant.model, kp=100.0, kd=20.0))
    reference = SinusoidReference(amplitude=0.3, frequency=0.2)
    q0, v0 = _start(model, reference)
    disturbance = SinusoidTorque(2.0, 1.0)
    ours = simulate(model, law, reference, q0, v0, 5.0, 1e-3, substeps=2,
                    disturbance=disturbance, friction=Friction(viscous=damping))
    theirs = simulate(plant, law, reference, q0, v0, 5.0, 1e-3, substeps=2,
                      disturbance=disturbance)
    assert theirs.settings["plant_engine"] == "mujoco"
    assert theirs.settings["contacts"] is False and theirs.settings["joint_limits"] is False
    assert np.abs(ours.e - theirs.e).max() <= 1e-6
    assert np.abs(ours.tau - theirs.tau).max() <= 1e-4 * max(1.0, np.abs(ours.tau).max())
    np.testing.assert_allclose(theirs.q_final, ours.q_final, atol=1e-6)


def test_friction_steps_noise_and_limits_act_as_in_our_plant(plants):
    plant = plants["ur5"]
    model, _ = _our_plant(plant)
    law = NFTSMC(plant.model, **NFTSMC_GAINS)
    reference = SinusoidReference(amplitude=0.3, frequency=0.5)
    q0, v0 = _start(model, reference)
    options = {"disturbance": StepTorque(1.0, 0.2505), "noise": MeasurementNoise(1e-4, 1e-3, 3),
               "actuator_limit": 60.0,
               # a Coulomb smoothing of 1e-3 rad/s is stiff for RK4 at h = 0.5 ms on the
               # UR5's light wrist: both plants are then unstable near v = 0 and differ
               # by rounding amplified to ~1e-5 rad (docs/mujoco.md); 0.05 rad/s is not
               "friction": Friction(viscous=0.2, coulomb=0.5, smoothing=0.05)}
    ours = simulate(model, law, reference, q0, v0, 1.0, 1e-3, substeps=2, **options)
    theirs = simulate(plant, law, reference, q0, v0, 1.0, 1e-3, substeps=2, **options)
    assert np.abs(ours.e - theirs.e).max() <= 1e-6
    assert np.abs(theirs.tau).max() == pytest.approx(60.0)  # the limit did act


def test_point_masses_exact_by_default_and_a_floor_costs_in_proportion():
    """The paper's arm has zero rotational inertia, which MuJoCo's compiler refuses."""
    law = NFTSMC(nf.load_model(nf.paper_urdf()), **NFTSMC_GAINS)
    reference = SinusoidReference(amplitude=0.3, frequency=0.2)
    q0, v0 = _start(law.model, reference)
    ours = simulate(law.model, law, reference, q0, v0, 5.0, 1e-3, substeps=2)
    gaps = {}
    for floor in (None, 1e-6, 1e-4):
        plant = MujocoPlant(nf.paper_urdf(), point_mass_inertia=floor)
        run = simulate(plant, law, reference, q0, v0, 5.0, 1e-3, substeps=2)
        gaps[floor] = np.abs(run.e - ours.e).max()
    assert gaps[None] <= 1e-9
    assert 1e-9 < gaps[1e-6] < gaps[1e-4]
    assert 30 < gaps[1e-4] / gaps[1e-6] < 300  # about linear in the floor


def test_mjcf_arm_matches_mujoco_mass_matrix_and_bias_and_runs_nftsmc(mjcf_arm):
    plant = MujocoPlant(mjcf_arm)
    assert plant.format == "mjcf" and list(plant.model.names)[1:] == ["j1", "j2", "j3", "j4"]
    m = mujoco.MjModel.from_xml_path(str(mjcf_arm))  # MuJoCo alone, without our mapping
    d = mujoco.MjData(m)
    data = plant.model.createData()
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, v = rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)
        d.qpos[:], d.qvel[:] = q, v  # MJCF joint order is Pinocchio's
        mujoco.mj_forward(m, d)
        mass = np.zeros((4, 4))
        mujoco.mj_fullM(m, d, mass)
        pin_mass = pin.crba(plant.model, data, q)
        pin_mass = np.triu(pin_mass) + np.triu(pin_mass, 1).T
        np.testing.assert_allclose(pin_mass, mass, rtol=0, atol=1e-10)
        np.testing.assert_allclose(pin.rnea(plant.model, data, q, v, np.zeros(4)),
                                   d.qfrc_bias, rtol=0, atol=1e-10)
    law = NFTSMC(plant.model, k1=5.0, k2=0.8, gamma=1.5, beta=1.2, rho=0.7, delta=0.1, K=5.0)
    reference = SinusoidReference(amplitude=[0.3, 0.3, 0.3, 0.05], frequency=0.5)
    q0, v0 = _start(plant.model, reference)
    q0[3] = 0.0
    run = simulate(plant, law, reference, q0, v0, 2.0, 1e-3, substeps=2)
    ours = simulate(plant.model, law, reference, q0, v0, 2.0, 1e-3, substeps=2)
    assert np.abs(run.e[-1]).max() < 0.005 < 0.1 <= np.abs(run.e[0]).max()  # it converges
    assert np.abs(run.e - ours.e).max() <= 1e-6


def test_joint_limits_stop_a_joint_only_when_switched_on(mjcf_arm):
    push = ConstantTorque([0.0, 0.0, 0.0, 5.0])  # drives the slider (range +-0.1 m)
    runs = {}
    for limits in (False, True):
        plant = MujocoPlant(mjcf_arm, joint_limits=limits)
        runs[limits] = simulate(plant, None, None, np.zeros(4), np.zeros(4), 0.5, 1e-3,
                                disturbance=push)
    assert runs[False].q[-1, 3] > 0.5
    assert 0.09 < runs[True].q[-1, 3] < 0.105 and runs[True].settings["joint_limits"] is True


def test_contacts_hold_a_falling_ur5_on_a_table():
    height = 0.3  # [m] top of the table, in front of the base (the UR5 reaches along +x)

    def table(spec):
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.35, 0.4, 0.02],
                                pos=[0.65, 0.0, height - 0.02])

    runs = {}
    q0 = np.array([0.0, -1.2, 0.6, 0.0, 0.0, 0.0])
    for contacts in (False, True):
        plant = MujocoPlant(example_robot_urdf("ur5"), contacts=contacts, edit=table,
                            integrator="implicitfast")
        runs[contacts] = simulate(plant, None, None, q0, np.zeros(6), 1.0, 1e-3, substeps=2)
        data = plant.model.createData()
        lowest = []
        for q in runs[contacts].q:
            pin.forwardKinematics(plant.model, data, q)
            lowest.append(min(data.oMi[j].translation[2] for j in (4, 5)))  # the wrist
        runs[contacts].lowest = min(lowest)
    assert runs[True].settings["contacts"] is True
    assert runs[False].lowest < 0.0  # without contacts the arm falls through the table
    assert runs[True].lowest > height  # with them the wrist rests on it


def test_continuous_and_locked_joints_map_both_ways(plants):
    pendulum = plants["double_pendulum"]
    assert pendulum.model.nq == 4 and pendulum.continuous.all()
    data = mujoco.MjData(pendulum.mj_model)
    q = pin.integrate(pendulum.model, pin.neutral(pendulum.model), np.array([2.5, -3.0]))
    pendulum.to_mujoco(data, q, np.array([0.3, -0.4]))
    np.testing.assert_allclose(data.qpos, [2.5, -3.0])
    back, v = pendulum.from_mujoco(data)
    np.testing.assert_allclose(back, q, atol=1e-15)
    np.testing.assert_allclose(v, [0.3, -0.4])
    # locked joints are held in both models: a UR5 with its elbow at 1 rad, its wrist at 0.5
    locks = {"elbow_joint": 1.0, "wrist_3_joint": 0.5}
    plant = MujocoPlant(example_robot_urdf("ur5"), lock_joints=locks)
    model = nf.load_model(example_robot_urdf("ur5"), lock_joints=locks)
    assert plant.nv == 4 and plant.mj_model.nv == 4
    law = ComputedTorque(model, kp=100.0, kd=20.0)
    reference = SinusoidReference(amplitude=0.3, frequency=0.2)
    q0, v0 = _start(model, reference)
    ours = simulate(model, law, reference, q0, v0, 1.0, 1e-3, substeps=2)
    theirs = simulate(plant, law, reference, q0, v0, 1.0, 1e-3, substeps=2)
    assert np.abs(ours.e - theirs.e).max() <= 1e-9


def test_payload_and_mass_scale_are_written_into_mujoco():
    scenario = Scenario(urdf=str(example_robot_urdf("ur5")), duration=1.0,
                           plant={"payload": 2.0, "mass_scale": 1.3})
    ours = scenario.run()
    theirs = Scenario(**{**scenario.__dict__, "plant_engine": "mujoco"}).run()
    assert theirs.settings["plant_engine"] == "mujoco"
    assert np.abs(ours.e - theirs.e).max() <= 1e-6
    unperturbed = Scenario(urdf=scenario.urdf, duration=1.0, plant_engine="mujoco").run()
    assert np.abs(unperturbed.e - theirs.e).max() > 1e-4  # the perturbation did act


def test_studies_run_mujoco_runs_and_resume(tmp_path):
    from nftsmc_pin.study import monte_carlo
    from nftsmc_pin.study.montecarlo import Study

    def study(engine_name):
        scenario = Scenario(urdf=str(nf.paper_urdf()), duration=0.5,
                               plant_engine=engine_name)
        return Study(scenario, {"plant.mass_scale": (0.8, 1.2),
                                "disturbance.constant": (0.0, 1.0)})

    ours = monte_carlo(study("pinocchio"), controllers=["nftsmc", "smc"], n=3)
    serial = monte_carlo(study("mujoco"), controllers=["nftsmc", "smc"], n=3,
                         out=tmp_path / "mc")
    runs = tmp_path / "mc" / "runs.jsonl"  # an interrupted study: its last two runs lost
    lines = runs.read_text().splitlines(keepends=True)
    runs.write_text("".join(lines[:-2]))
    resumed = monte_carlo(study("mujoco"), controllers=["nftsmc", "smc"], n=3,
                          engine="processes", workers=2, out=tmp_path / "mc", resume=True)
    batched = monte_carlo(study("mujoco"), controllers=["nftsmc", "smc"], n=3,
                          engine="batched")
    assert [r["status"] for r in resumed.rows] == ["ok"] * 6
    for table in (resumed, batched):
        for mine, theirs in zip(ours.rows, table.rows, strict=True):
            assert mine["iae_0"] == pytest.approx(theirs["iae_0"], rel=1e-6)
    assert serial.rows == resumed.rows


def test_paper_table_with_mujoco_matches_ours_and_the_cli_option():
    from nftsmc_pin.paper import paper_urdf, two_link_model
    from nftsmc_pin.reproduction import run_paper, summarise

    # TSMC chatters at 1 kHz, which amplifies rounding (docs/mujoco.md): NFTSMC and SMC here
    options = {"dt": 1e-3, "duration": 2.0, "arm": "mid", "controllers": ("NFTSMC", "SMC")}
    ours = summarise(run_paper(**options))
    plant = MujocoPlant(paper_urdf()).with_inertias(two_link_model("mid"))
    theirs = summarise(run_paper(**options, plant=plant))
    for name, row in ours["controllers"].items():
        np.testing.assert_allclose(theirs["controllers"][name]["iae"], row["iae"], rtol=1e-6)
        np.testing.assert_allclose(theirs["controllers"][name]["effort"], row["effort"],
                                   rtol=1e-6)


def test_cli_simulate_with_the_mujoco_plant(tmp_path, capsys):
    from nftsmc_pin.cli import main

    code = main(["simulate", "--urdf", str(nf.paper_urdf()), "--plant-engine", "mujoco",
                 "--duration", "0.5", "--out", str(tmp_path), "--no-figures", "--json",
                 "--quiet"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["settings"]["plant_engine"] == "mujoco"
    assert summary["settings"]["mujoco"]["integrator"] == "RK4"


def test_a_mujoco_run_saves_loads_and_replays(plants, tmp_path):
    meshcat = pytest.importorskip("meshcat")
    assert meshcat
    from nftsmc_pin.viz import scene, viewer

    plant = plants["two_link"]
    law = NFTSMC(plant.model, **NFTSMC_GAINS)
    run = simulate(plant, law, SinusoidReference(amplitude=0.3), np.zeros(2), np.zeros(2),
                   0.3, 1e-3)
    loaded = Result.load(run.save(tmp_path / "run.npz"))
    assert loaded.settings["mujoco"]["engine"] == "mujoco"
    np.testing.assert_array_equal(loaded.q, run.q)
    scene.check_result(loaded, plant.model)
    page = viewer.export_html(loaded, tmp_path / "run.html", nf.paper_urdf())
    assert "nftsmcReady" in page.read_text(encoding="utf-8")


def test_divergence_is_reported_with_the_partial_run(plants, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to MUJOCO_LOG.TXT here
    plant = plants["two_link"]
    with pytest.raises(SimulationDivergedError) as caught:
        simulate(plant, None, None, np.zeros(2), np.zeros(2), 1.0, 1e-3,
                 disturbance=ConstantTorque(1e7), velocity_bound=100.0)
    assert 0 < caught.value.time < 1.0 and caught.value.result is not None
    assert caught.value.joint in ("joint1", "joint2")
    # no velocity bound: MuJoCo finds a huge position, warns and resets; we stop the run
    with pytest.raises(SimulationDivergedError, match="MuJoCo reported") as caught:
        simulate(plant, None, None, np.zeros(2), np.zeros(2), 1.0, 1e-3,
                 disturbance=StepTorque(1e12, 0.0505), velocity_bound=np.inf)
    assert caught.value.time == pytest.approx(0.051)
    assert len(caught.value.result.t) == 51
    # the state at t = 0.051 s as it was (huge, finite), not MuJoCo's reset one (zeros)
    assert np.isfinite(caught.value.q).all() and np.abs(caught.value.q).max() > 1e3


def test_bad_options_are_refused_with_the_value(plants, mjcf_arm, tmp_path):
    with pytest.raises(InvalidInputError, match="integrator"):
        MujocoPlant(nf.paper_urdf(), integrator="Verlet")
    with pytest.raises(InvalidInputError, match="contacts"):
        MujocoPlant(nf.paper_urdf(), contacts="yes")
    with pytest.raises(InvalidInputError, match="timestep"):
        MujocoPlant(nf.paper_urdf(), timestep=-1.0)
    fixed = MujocoPlant(nf.paper_urdf(), timestep=4e-4)
    with pytest.raises(InvalidInputError, match="whole number"):
        simulate(fixed, None, None, np.zeros(2), np.zeros(2), 0.01, 1e-3)
    run = simulate(fixed, None, None, np.zeros(2), np.zeros(2), 0.012, 1.2e-3)
    assert run.settings["mujoco"]["steps_per_period"] == 3
    with pytest.raises(UnsupportedModelError, match="lock_joints"):
        MujocoPlant(mjcf_arm, lock_joints=["j1"])
    with pytest.raises(InvalidInputError, match="no such joint"):
        MujocoPlant(nf.paper_urdf(), lock_joints=["elbow"])
    with pytest.raises(nf.URDFNotFoundError):
        MujocoPlant(tmp_path / "missing.urdf")
    with pytest.raises(InvalidInputError, match="unknown \\[mujoco\\] option"):
        mujoco_plant.cached_plant(nf.paper_urdf(), (), {"friction": 1})
    with pytest.raises(InvalidInputError, match="plant_engine"):
        Scenario(urdf=str(nf.paper_urdf()), plant_engine="bullet").run()
    with pytest.raises(InvalidInputError, match="not this plant"):
        plants["two_link"].with_inertias(plants["ur5"].model)


def test_missing_mujoco_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MissingExtraError, match=r"nftsmc-pin\[mujoco\]"):
        MujocoPlant(nf.paper_urdf())


def test_the_base_install_never_imports_mujoco():
    code = ("import sys, nftsmc_pin, nftsmc_pin.study.scenario, nftsmc_pin.cli, nftsmc_pin.study;"
            "import numpy as np; from nftsmc_pin.sim.loop import simulate;"
            "m = nftsmc_pin.load_model(nftsmc_pin.paper_urdf());"
            "simulate(m, None, None, np.zeros(2), np.zeros(2), 0.01, 1e-3);"
            "assert 'mujoco' not in sys.modules, 'mujoco imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_robot_files_are_read_as_strangers_files(tmp_path):
    doctype = tmp_path / "entity.xml"
    doctype.write_text('<?xml version="1.0"?><!DOCTYPE m [<!ENTITY x "y">]><mujoco/>')
    with pytest.raises(nf.URDFParseError, match="document type"):
        MujocoPlant(doctype)
    other = tmp_path / "other.xml"
    other.write_text("<sdf/>")
    with pytest.raises(nf.URDFParseError, match="<sdf>"):
        MujocoPlant(other)
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot><link></robot>")
    with pytest.raises(nf.URDFParseError, match="malformed"):
        MujocoPlant(broken)


def test_the_python_code_of_docs_mujoco_runs(tmp_path, monkeypatch):
    import re
    from pathlib import Path

    page = Path(__file__).resolve().parents[2] / "docs" / "mujoco.md"
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
    assert blocks
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "mujoco.md", "exec"), namespace)
    assert namespace["result"].settings["plant_engine"] == "mujoco"
    assert np.abs(namespace["result"].e[-1]).max() < 0.01


def test_cli_montecarlo_overrides_the_study_plant_engine(tmp_path, capsys):
    from nftsmc_pin.cli import main

    study = tmp_path / "study.toml"
    study.write_text(f'urdf = "{nf.paper_urdf()}"\nduration = 0.3\n'
                     "[sample.plant]\nmass_scale = [0.8, 1.2]\n")
    outputs = {}
    for engine in ("pinocchio", "mujoco"):
        code = main(["montecarlo", "--scenario", str(study), "--runs", "2", "--controllers",
                     "nftsmc", "--plant-engine", engine, "--out", str(tmp_path / engine),
                     "--no-figures", "--json", "--quiet"])
        assert code == 0
        outputs[engine] = json.loads(capsys.readouterr().out)
    header = json.loads((tmp_path / "mujoco" / "runs.jsonl").read_text().splitlines()[0])
    assert "mujoco" in json.dumps(header)  # the study records its plant engine
    ours, theirs = (outputs[e]["controllers"]["nftsmc"]["iae"]["median"]
                    for e in ("pinocchio", "mujoco"))
    assert theirs == pytest.approx(ours, rel=1e-6)


def test_the_passive_hook_leaves_other_simulations_alone(plants):
    """Threads: a run with a disturbance (hook set) beside runs without (no hook)."""
    import concurrent.futures

    plant = plants["ur5"]
    reference = SinusoidReference(amplitude=0.3, frequency=0.2)
    q0, v0 = _start(plant.model, reference)

    def run(disturbance):  # a controller each: they keep working buffers
        law = ComputedTorque(plant.model, kp=100.0, kd=20.0)
        return simulate(plant, law, reference, q0, v0, 0.5, 1e-3, disturbance=disturbance)

    alone = {name: run(d) for name, d in (("none", None), ("sine", SinusoidTorque(2.0, 1.0)))}
    with concurrent.futures.ThreadPoolExecutor(4) as pool:
        futures = [pool.submit(run, SinusoidTorque(2.0, 1.0) if i % 2 else None)
                   for i in range(4)]
        together = [f.result() for f in futures]
    for i, result in enumerate(together):
        np.testing.assert_array_equal(result.q, alone["sine" if i % 2 else "none"].q)
    assert mujoco.get_mjcb_passive() is None


def test_inertias_below_mujocos_floor_are_restored_as_written(tmp_path):
    text = nf.paper_urdf().read_text().replace(
        'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"',
        'ixx="3e-14" ixy="0" ixz="0" iyy="2e-14" iyz="0" izz="1e-14"', 1)
    urdf = tmp_path / "tiny.urdf"
    urdf.write_text(text)
    plant = MujocoPlant(urdf)
    np.testing.assert_allclose(sorted(plant.mj_model.body_inertia[plant.mj_bodies[0]]),
                               [1e-14, 2e-14, 3e-14], rtol=1e-9)
    np.testing.assert_array_equal(plant.mj_model.body_inertia[plant.mj_bodies[1]], 0.0)


@pytest.mark.slow
def test_cli_paper_default_table_with_mujoco(tmp_path, full_size):
    """``nftsmc-pin paper --plant-engine mujoco`` at its defaults (20 s at 10 kHz with
    --full-size; 1 s by default) against ``nftsmc-pin paper``."""
    from nftsmc_pin.cli import main

    duration = [] if full_size else ["--duration", "1"]
    tables = {}
    for engine in ("pinocchio", "mujoco"):
        out = tmp_path / engine
        assert main(["paper", "--plant-engine", engine, "--out", str(out), "--no-figures",
                     "--quiet", *duration]) == 0
        tables[engine] = json.loads((out / "summary.json").read_text())["controllers"]
    for name, row in tables["pinocchio"].items():
        tolerance = 1e-6 if name == "TSMC" else 1e-12  # TSMC chatters: rounding amplified
        for key in ("iae", "effort"):
            np.testing.assert_allclose(tables["mujoco"][name][key], row[key], rtol=tolerance)


def test_both_plants_apply_the_urdf_joint_dynamics_by_default(plants):
    """The damped double pendulum: our plant's default (the URDF's <dynamics>) and MuJoCo's
    default (damping=True) are the same physics, so the runs agree as the explicit ones do."""
    plant = plants["double_pendulum"]
    assert np.abs(plant.model.damping).max() > 0  # 0.05 N m s/rad in example-robot-data
    law = NFTSMC(plant.model, **NFTSMC_GAINS)
    reference = SinusoidReference(amplitude=0.3, frequency=0.2)
    q0, v0 = _start(plant.model, reference)
    ours = simulate(plant.model, law, reference, q0, v0, 2.0, 1e-3, substeps=2)
    theirs = simulate(plant, law, reference, q0, v0, 2.0, 1e-3, substeps=2)
    rigid = simulate(plant.model, law, reference, q0, v0, 2.0, 1e-3, substeps=2,
                     joint_dynamics=False)
    assert np.abs(ours.e - theirs.e).max() <= 1e-6
    assert np.abs(rigid.e - theirs.e).max() > 1e-4  # the damping matters on this robot


def test_simulate_arguments_a_mujoco_plant_cannot_honour_are_refused(plants):
    plant = plants["two_link"]
    law = NFTSMC(plant.model, **NFTSMC_GAINS)
    q0 = np.array([0.1, 0.2])
    with pytest.raises(InvalidInputError, match=r"joint_dynamics=False disagrees.*damping=True"):
        simulate(plant, law, None, q0, np.zeros(2), 0.01, 1e-3, joint_dynamics=False)
    with pytest.raises(InvalidInputError, match="velocity_bound"):
        simulate(plant, law, None, q0, np.zeros(2), 0.01, 1e-3, velocity_bound=float("nan"))
    # the checks shared with our plant apply to it too: NumPy scalars are accepted
    result = simulate(plant, law, None, q0, np.zeros(2), np.float32(0.01), np.float64(1e-3),
                      substeps=np.int64(1), joint_dynamics=True)
    assert result.settings["steps"] == 10


def test_a_thinned_mujoco_run_is_every_kth_instant_of_the_full_one(plants):
    """The MuJoCo loop records from the run core: record_every as on our plant."""
    plant = plants["two_link"]
    reference = SinusoidReference(amplitude=0.3, frequency=0.5)
    q0 = np.array([0.1, 0.2])

    def run(every):
        return simulate(plant, NFTSMC(plant.model, **NFTSMC_GAINS), reference, q0, np.zeros(2),
                        0.2, 1e-3, record_every=every,
                        noise=nf.MeasurementNoise(q_std=1e-4, seed=3))

    full, thin = run(1), run(7)
    for name in ("t", "q", "v", "tau", "q_ref", "v_ref", "e", "s"):
        np.testing.assert_array_equal(getattr(thin, name), getattr(full, name)[::7], name)
    np.testing.assert_array_equal(thin.q_final, full.q_final)
    assert thin.settings["record_every"] == 7


def test_a_panda_with_its_mimic_fingers_locked_and_one_joint_named_as_a_string():
    """Locking is how mimic joints are dealt with (load_model refuses them unlocked): the
    MuJoCo plant accepts the Panda with its fingers locked, as load_model does, and a single
    name locks that one joint, not its characters."""
    fingers = ("panda_finger_joint1", "panda_finger_joint2")
    panda = MujocoPlant(example_robot_urdf("panda"), lock_joints=fingers)
    assert panda.model.nv == 7 == nf.load_model(example_robot_urdf("panda"),
                                                lock_joints=fingers).nv
    arm = MujocoPlant(nf.paper_urdf(), lock_joints="joint2")
    assert list(arm.model.names)[1:] == ["joint1"]
    law = NFTSMC(arm.model, **NFTSMC_GAINS)
    result = simulate(arm, law, None, [0.2], [0.0], 0.05, 1e-3)
    assert np.isfinite(result.q).all()


def test_a_mujoco_plant_gets_the_controller_and_reference_checks_of_ours(plants):
    from nftsmc_pin.sim.reference import Reference

    class Flat(Reference):  # a user reference that returns the wrong shape
        def sample(self, model, t):
            return np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t))

    plant = plants["two_link"]
    law = NFTSMC(plant.model, **NFTSMC_GAINS)
    q0 = np.array([0.1, 0.2])
    with pytest.raises(InvalidInputError, match=r"controller must be None or have a method"):
        simulate(plant, object(), None, q0, np.zeros(2), 0.01, 1e-3)
    with pytest.raises(InvalidInputError, match=r"reference Flat: q_ref must have shape"):
        simulate(plant, law, Flat(), q0, np.zeros(2), 0.01, 1e-3)


def test_a_latin1_mjcf_is_refused_at_load(tmp_path):
    """MuJoCo reads a Latin-1 file; the plant then fails on its first name: refused at load."""
    path = tmp_path / "latin1.xml"
    path.write_bytes(MJCF_ARM.replace('model="mjcf_arm"', 'model="caf\xe9"').encode("latin-1"))
    with pytest.raises(URDFParseError, match=r"latin1.xml is not a text \(UTF-8\) file: byte "
                       r"\d+ is b'\\xe9'; save it as UTF-8"):
        MujocoPlant(path)


def test_a_robot_file_that_is_a_fifo_is_refused_at_once(fifo):
    with pytest.raises(URDFNotFoundError, match=r"is a FIFO \(named pipe\), not a regular file"):
        fifo.call(lambda: MujocoPlant(fifo.path))


def test_the_mujoco_options_of_a_scenario_file_are_applied(tmp_path):
    """contacts, joint_limits, damping and integrator from [mujoco], checked as the API does."""
    path = tmp_path / "scenario.toml"
    head = f'urdf = "{nf.paper_urdf()}"\nduration = 0.01\nplant_engine = "mujoco"\n[mujoco]\n'
    path.write_text(head + 'contacts = true\njoint_limits = true\ndamping = false\n'
                    'integrator = "implicitfast"\ntimestep = 5e-4\n')
    settings = Scenario.from_toml(path).run().settings["mujoco"]
    assert (settings["contacts"], settings["joint_limits"], settings["damping"],
            settings["integrator"], settings["timestep"]) == (True, True, False,
                                                              "implicitfast", 5e-4)
    path.write_text(head + 'integrator = "Verlet"\n')
    with pytest.raises(InvalidInputError, match=r"MujocoPlant: integrator must be one of "
                       r"\('RK4', 'Euler', 'implicit', 'implicitfast'\); got 'Verlet'"):
        Scenario.from_toml(path).run()
    path.write_text(head + 'contacts = "yes"\n')
    with pytest.raises(InvalidInputError, match=r"scenario \[mujoco\] contacts must be true or "
                       r"false; got 'yes'"):
        Scenario.from_toml(path)
