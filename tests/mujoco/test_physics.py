"""MJCF physics the controller's Pinocchio model has not: off by default, kept on request.

Each element is written into a small MJCF arm. The reference is our own plant (RK4 on
Pinocchio's ABA) under the same closed loop: by default the MuJoCo plant must agree with it
to rounding; with ``keep`` the element must act (the runs differ by the order the probe
measured, 0.05 to 0.8 rad in 1 s) and one ``ModelWarning`` line say so. The build-time
check (``physics.check_rigid``) is tested by letting every element through, as an element
MuJoCo adds after this code was written would be.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from nftsmc_pin.controllers import ComputedTorque  # noqa: E402
from nftsmc_pin.exceptions import (  # noqa: E402
    InvalidInputError,
    ModelWarning,
    UnsupportedModelError,
)
from nftsmc_pin.mujoco import physics  # noqa: E402
from nftsmc_pin.mujoco import plant as mujoco_plant  # noqa: E402
from nftsmc_pin.mujoco.plant import MujocoPlant  # noqa: E402
from nftsmc_pin.sim.disturbance import SinusoidTorque  # noqa: E402
from nftsmc_pin.sim.forces import plant_friction_rows  # noqa: E402
from nftsmc_pin.sim.implicit_friction import friction_rate  # noqa: E402
from nftsmc_pin.sim.loop import simulate  # noqa: E402
from nftsmc_pin.sim.reference import SinusoidReference  # noqa: E402
from nftsmc_pin.sim.stability import AUTO_TARGET  # noqa: E402

#: A two-link arm swinging in gravity (hinges about y), with sites for a spatial tendon.
ARM = """<mujoco model="arm">
  <compiler angle="radian" autolimits="true"/>
  <option {option}>{flag}</option>
  <worldbody>
    <body name="l1" pos="0 0 0.1" {body}>
      <joint name="j1" type="hinge" axis="0 1 0" {joint1}/>
      <inertial pos="0.2 0 0" mass="1.0" diaginertia="0.01 0.01 0.01"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" {geom}/>
      <site name="s1" pos="0.2 0 0"/>
      <body name="l2" pos="0.4 0 0" {body}>
        <joint name="j2" type="hinge" axis="0 1 0" {joint2}/>
        <inertial pos="0.2 0 0" mass="0.5" diaginertia="0.005 0.005 0.005"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" {geom}/>
        <site name="s2" pos="0.2 0 0"/>
      </body>
    </body>
  </worldbody>
  {extra}
</mujoco>
"""

#: Element -> (the MJCF it takes, its keep name, the smallest gap it makes when kept [rad]).
ELEMENTS = {
    "stiffness": ({"joint1": 'stiffness="5"', "joint2": 'stiffness="5"'}, "stiffness", 0.1),
    "springref": ({"joint1": 'stiffness="5" springref="0.5"'}, "stiffness", 0.1),
    "springdamper": ({"joint1": 'springdamper="0.5 1"'}, "stiffness", 0.02),
    "frictionloss": ({"joint1": 'frictionloss="0.5"', "joint2": 'frictionloss="0.5"'},
                     "frictionloss", 5e-4),
    "gravcomp": ({"body": 'gravcomp="1"'}, "gravcomp", 0.1),
    "fluid": ({"option": 'density="1000" viscosity="0.5" wind="3 0 0"'}, "fluid", 0.1),
    "fluid ellipsoid": ({"option": 'density="1000" wind="3 0 0"',
                         "geom": 'fluidshape="ellipsoid"'}, "fluid", 0.1),
    "equality": ({"extra": '<equality><joint joint1="j2" joint2="j1" polycoef="0 -1 0 0 0"/>'
                           '</equality>'}, "equality", 0.1),
    "fixed tendon": ({"extra": '<tendon><fixed name="t" stiffness="5" damping="0.5">'
                               '<joint joint="j1" coef="1"/><joint joint="j2" coef="1"/>'
                               '</fixed></tendon>'}, "tendons", 0.1),
    "spatial tendon": ({"extra": '<tendon><spatial name="t" stiffness="50" springlength="0.1">'
                                 '<site site="s1"/><site site="s2"/></spatial></tendon>'},
                       "tendons", 0.1),
}


def arm(tmp_path, name="arm.xml", **parts) -> str:
    values = {"option": "", "flag": "", "body": "", "joint1": "", "joint2": "", "geom": "",
              "extra": ""}
    values.update(parts)
    if "gravity=" not in values["option"]:
        values["option"] += ' gravity="0 0 -9.81"'
    path = tmp_path / name
    path.write_text(ARM.format(**values))
    return path


def gap(plant, **options) -> float:
    """Largest |q_mujoco − q_ours| [rad] of a 1 s computed-torque run on both plants.

    Both take RK4 steps: where our plant would take its friction implicitly (a Coulomb
    friction RK4 cannot resolve at 2 steps per period, sim.implicit_friction), as many
    steps as RK4 needs to resolve it, on both.
    """
    law = ComputedTorque(plant.model, kp=100.0, kd=20.0)
    reference = SinusoidReference(amplitude=0.3, frequency=0.5)
    q0 = np.array([0.3, -0.2])
    rows = plant_friction_rows(plant.model, None)
    substeps = max(2, math.ceil(1e-3 * friction_rate(plant.model, rows) / AUTO_TARGET))
    runs = [simulate(p, law, reference, q0, np.zeros(2), 1.0, 1e-3, substeps=substeps,
                     **options) for p in (plant, plant.model)]
    assert {run.settings["plant_step"] for run in runs} <= {None, "rk4"}
    return float(np.abs(runs[0].q - runs[1].q).max())


def quiet_plant(path, **options) -> MujocoPlant:
    """The plant, asserting that building it warns nothing."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return MujocoPlant(path, **options)


@pytest.mark.parametrize("element", sorted(ELEMENTS))
def test_an_element_the_model_lacks_is_off_by_default_and_acts_when_kept(tmp_path, element):
    parts, name, smallest = ELEMENTS[element]
    path = arm(tmp_path, **parts)
    plant = quiet_plant(path)
    assert name in plant.file_physics
    assert plant.settings()["turned_off"] == [name] and plant.settings()["keep"] == []
    assert gap(plant) <= 1e-9
    with pytest.warns(ModelWarning) as caught:
        kept = MujocoPlant(path, keep=(name,))
    assert len(caught) == 1 and f"keep=['{name}']" in str(caught[0].message)
    assert "controller's model does not include" in str(caught[0].message)
    assert "\n" not in str(caught[0].message)
    assert kept.settings()["keep"] == [name] and kept.settings()["turned_off"] == []
    assert gap(kept) > smallest


def test_a_kept_spring_is_the_files_spring(tmp_path):
    """The kept spring is MuJoCo's −k (q − springref), an independent closed form."""
    path = arm(tmp_path, joint1='stiffness="5" springref="0.5"')
    with pytest.warns(ModelWarning):
        plant = MujocoPlant(path, keep="stiffness")  # one name as a string
    data = mujoco.MjData(plant.mj_model)
    plant.to_mujoco(data, np.array([0.2, 0.0]), np.zeros(2))
    mujoco.mj_forward(plant.mj_model, data)
    np.testing.assert_allclose(data.qfrc_spring, [-5 * (0.2 - 0.5), 0.0], atol=1e-12)
    off = quiet_plant(path)
    assert not off.mj_model.jnt_stiffness.any()


def test_kept_frictionloss_is_mujocos_constraint_instead_of_the_smooth_torque(tmp_path):
    path = arm(tmp_path, joint1='frictionloss="0.5"')
    plant = quiet_plant(path)  # the Pinocchio model reads it as its friction
    assert plant.model.friction[0] == 0.5 and plant.joint_dynamics(None)[2][0] == 0.5
    with pytest.warns(ModelWarning, match="frictionloss constraint"):
        kept = MujocoPlant(path, keep=["frictionloss"], damping=False)
    assert kept.joint_dynamics(None)[2][0] == 0.0  # no smooth torque beside the constraint
    assert kept.mj_model.dof_frictionloss[0] == 0.5
    assert quiet_plant(path, damping=False).mj_model.dof_frictionloss[0] == 0.0


def test_keeping_an_element_the_file_has_not_says_nothing(tmp_path):
    plant = quiet_plant(arm(tmp_path), keep=("stiffness", "tendons"))
    assert plant.settings()["keep"] == ["stiffness", "tendons"]
    assert "keep=['stiffness', 'tendons']" in repr(plant)
    assert gap(plant) <= 1e-9


@pytest.mark.parametrize("keep", ["springs", ["stiffness", 3], 5])
def test_a_bad_keep_is_refused_naming_what_may_be_kept(tmp_path, keep):
    with pytest.raises(InvalidInputError, match=r"keep.*'stiffness', 'frictionloss'"):
        MujocoPlant(arm(tmp_path), keep=keep)


def test_a_scenarios_mujoco_table_may_keep(tmp_path):
    path = arm(tmp_path, body='gravcomp="1"')
    with pytest.warns(ModelWarning, match="gravcomp"):
        plant = mujoco_plant.cached_plant(path, (), {"keep": ["gravcomp"]})
    assert plant.keep == ("gravcomp",)


#: MJCF the plant always turns off or reads into both models: nothing to keep, no warning.
ALWAYS = {
    "actuator damping": {"extra": '<actuator><motor joint="j1" damping="2"/></actuator>'},
    "actuator armature": {"extra": '<actuator><motor joint="j1" armature="0.2"/></actuator>'},
    "position servo": {"extra": '<actuator><position joint="j1" kp="50"/></actuator>'},
    "actuator with dynamics, gear and bias": {
        "extra": '<actuator><general joint="j1" dyntype="filter" dynprm="0.1" gear="3" '
                 'biastype="affine" biasprm="1 -20 -2"/></actuator>'},
    "joint damping (both read it)": {"joint1": 'damping="0.5"'},
    "joint armature (both read it)": {"joint1": 'armature="0.05"'},
    "joint ref": {"joint1": 'ref="0.4"'},
    "joint margin, limits off": {"joint1": 'margin="0.1" range="-0.5 0.5"'},
    "gravity in option": {"option": 'gravity="0 0 -3"'},
    "gravity flag disabled": {"flag": '<flag gravity="disable"/>'},
    "sleep enabled": {"flag": '<flag sleep="enable"/>'},
}


@pytest.mark.parametrize("case", sorted(ALWAYS))
def test_what_is_always_off_or_shared_agrees_with_our_plant(tmp_path, case):
    plant = quiet_plant(arm(tmp_path, **ALWAYS[case]))
    assert gap(plant) <= 1e-9
    assert plant.settings()["turned_off"] == []


def test_the_files_gravity_is_the_controllers_gravity(tmp_path):
    """Pinocchio's MJCF parser reads neither <option gravity> nor <flag gravity>: the plant
    gives its model MuJoCo's, so both plants (and the controllers) have the file's."""
    moon = quiet_plant(arm(tmp_path, option='gravity="0 0 -1.62"'))
    np.testing.assert_array_equal(moon.model.gravity.linear, [0.0, 0.0, -1.62])
    space = quiet_plant(arm(tmp_path, "space.xml", flag='<flag gravity="disable"/>'))
    np.testing.assert_array_equal(space.model.gravity.linear, 0.0)
    earth = quiet_plant(arm(tmp_path, "earth.xml"), edit=lambda spec: None)
    np.testing.assert_array_equal(earth.model.gravity.linear, [0.0, 0.0, -9.81])


def test_the_files_damper_and_spring_flags_keep_the_disturbances_acting(tmp_path):
    """With both flags disabled MuJoCo skips the passive-force callback, which applies the
    run's disturbances: the plant applies the file's flags to both models and clears them."""
    path = arm(tmp_path, flag='<flag spring="disable" damper="disable"/>',
               joint1='damping="0.5" stiffness="5"')
    plant = quiet_plant(path)
    assert plant.model.damping[0] == 0.0  # the file's damper is off: in both models
    disturbance = SinusoidTorque(2.0, 1.0)
    assert gap(plant, disturbance=disturbance) <= 1e-9
    undisturbed = gap(plant)
    assert undisturbed <= 1e-9
    bits = mujoco.mjtDisableBit
    assert not int(plant.mj_model.opt.disableflags) & int(bits.mjDSBL_DAMPER | bits.mjDSBL_SPRING)


def test_an_armature_only_mujoco_has_is_refused(tmp_path):
    def edit(spec):
        spec.joint("j1").armature = 0.05

    with pytest.raises(UnsupportedModelError, match=r"mass matrix.*armature"):
        MujocoPlant(arm(tmp_path), edit=edit)


CAUGHT = {"stiffness": "qfrc_spring", "gravcomp": "qfrc_gravcomp", "fluid": "qfrc_fluid",
          "equality": "qfrc_constraint", "frictionloss": "qfrc_constraint",
          "fixed tendon": "qfrc_spring"}


@pytest.mark.parametrize("element", sorted(CAUGHT))
def test_the_build_check_names_a_force_left_on(tmp_path, monkeypatch, element):
    """An element the plant does not know of is left on, as one added to MuJoCo later
    would be: the check refuses the robot and names MuJoCo's field."""
    monkeypatch.setattr(physics, "turn_off", lambda *args: None)
    monkeypatch.setattr(mujoco_plant, "turn_off", lambda *args: None)
    path = arm(tmp_path, **ELEMENTS[element][0])
    with pytest.raises(UnsupportedModelError,
                       match=f"MuJoCo's {CAUGHT[element]} is .* off what the Pinocchio model "
                             "predicts .*remove that element"):
        MujocoPlant(path)


def test_the_build_check_names_the_actuators_damping(tmp_path, monkeypatch):
    monkeypatch.setattr(physics, "turn_off", lambda *args: None)
    monkeypatch.setattr(mujoco_plant, "turn_off", lambda *args: None)
    with pytest.raises(UnsupportedModelError, match="qfrc_damper"):
        MujocoPlant(arm(tmp_path, **ALWAYS["actuator damping"]))


def test_the_files_switches_the_run_relies_on_are_restored(tmp_path):
    """Euler's implicit damping (the step choice counts on it) and MuJoCo's reset on
    instability (the divergence check reads it) stay on; sleeping bodies stay awake."""
    path = arm(tmp_path, flag='<flag eulerdamp="disable" autoreset="disable" sleep="enable"/>')
    plant = quiet_plant(path, integrator="Euler")
    bits = mujoco.mjtDisableBit
    assert not int(plant.mj_model.opt.disableflags) & int(bits.mjDSBL_EULERDAMP
                                                          | bits.mjDSBL_AUTORESET)
    assert not int(plant.mj_model.opt.enableflags) & int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    raw = mujoco.MjModel.from_xml_path(str(path))  # the file did set them
    assert int(raw.opt.disableflags) & int(bits.mjDSBL_EULERDAMP)
    assert int(raw.opt.enableflags) & int(mujoco.mjtEnableBit.mjENBL_SLEEP)


def test_what_the_options_ask_for_acts_even_if_the_file_disables_it(tmp_path):
    """contacts, joint_limits and keep are the caller's word: a file's <flag> disabling the
    limits, the equality constraints or all constraints does not silently overrule it."""
    flag = '<flag limit="disable" equality="disable" constraint="disable"/>'
    path = arm(tmp_path, flag=flag, joint2='range="-0.3 0.3"')
    q0 = np.array([0.0, 0.0])  # link 2 falls about j2 from horizontal
    swings = {}
    for limits in (False, True):
        plant = quiet_plant(path, joint_limits=limits)
        run = simulate(plant, None, None, q0, np.zeros(2), 0.5, 1e-3, allow_outside_limits=True)
        swings[limits] = np.abs(run.q[:, 1]).max()
    assert swings[False] > 0.6 and swings[True] < 0.36  # MuJoCo's soft limit: 0.338 rad
    coupled = arm(tmp_path, "coupled.xml", flag=flag, extra=ELEMENTS["equality"][0]["extra"])
    with pytest.warns(ModelWarning):
        assert gap(MujocoPlant(coupled, keep="equality")) > 0.1


def test_kept_gravity_compensation_acts_even_when_routed_through_the_actuators(tmp_path):
    """MuJoCo applies gravcomp of a joint with actuatorgravcomp="true" through the actuators,
    which the plant disables: kept, it is applied as a passive force instead."""
    joint = 'actuatorgravcomp="true"'
    path = arm(tmp_path, body='gravcomp="1"', joint1=joint, joint2=joint)
    assert gap(quiet_plant(path)) <= 1e-9
    with pytest.warns(ModelWarning, match="gravcomp"):
        assert gap(MujocoPlant(path, keep="gravcomp")) > 0.1
