"""References, q0 and v0 inside the URDF's limits; the default reference fitted inside them.

The limits are read from the URDF text itself (an independent parse), not from Pinocchio.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import DiscretizationWarning, InvalidInputError
from nftsmc_pin.model.robots import example_robot_data_dir
from nftsmc_pin.sim.batched import simulate_batch
from nftsmc_pin.sim.loop import simulate
from nftsmc_pin.sim.reference import SinusoidReference, default_reference

URDF = """<robot name="limited">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="elbow" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="{lower}" upper="{upper}" effort="50" velocity="2"/></joint>
  <joint name="free" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0" effort="50" velocity="0"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def limited_path(tmp_path_factory):
    """elbow in [-0.5, 1.0] rad and 2 rad/s; 'free' with lower = upper = 0 (no limits)."""
    path = tmp_path_factory.mktemp("limited") / "limited.urdf"
    path.write_text(URDF.format(lower=-0.5, upper=1.0))
    return str(path)


@pytest.fixture(scope="module")
def limited(limited_path):
    return nf.load_model(limited_path)


def run(model, reference, q0=(0.0, 0.0), **options):
    return simulate(model, None, reference, q0, [0.0, 0.0], 0.5, 1e-3, **options)


def test_a_reference_outside_the_range_is_refused_naming_joint_instant_and_value(limited):
    # 0.8 sin(2 pi 0.3 t), at most 1.51 rad/s: below -0.5 first at
    # t = (pi + asin(0.5 / 0.8)) / (2 pi 0.3) ~ 2.025 s
    reference = SinusoidReference(amplitude=[0.8, 3.0], frequency=0.3)
    t_first = (math.pi + math.asin(0.5 / 0.8)) / (2 * math.pi * 0.3)
    k = math.ceil(t_first / 1e-3)
    with pytest.raises(InvalidInputError) as caught:
        simulate(limited, None, reference, [0.0, 0.0], [0.0, 0.0], 3.0, 1e-3)
    message = str(caught.value)
    assert "the reference q_ref leaves the position range of joint 'elbow'" in message
    assert f"at t = {k * 1e-3:.6g} s" in message
    value = 0.8 * math.sin(2 * math.pi * 0.3 * k * 1e-3)
    assert f"{value:.6g} rad < its lower limit -0.5 rad" in message
    assert "allow_outside_limits=True (--allow-outside-limits)" in message
    assert "\n" not in message
    allowed = simulate(limited, None, reference, [0.0, 0.0], [0.0, 0.0], 3.0, 1e-3,
                       allow_outside_limits=True)
    assert allowed.q_ref[:, 0].min() < -0.5 and allowed.settings["allow_outside_limits"]


def test_a_reference_too_fast_is_refused(limited):
    fast = SinusoidReference(amplitude=[0.4, 0.0], frequency=1.0)  # 0.4 * 2 pi = 2.51 rad/s
    with pytest.raises(InvalidInputError, match=r"v_ref exceeds the velocity limit of joint "
                                                r"'elbow' at t = 0 s: \|2.51327\| rad/s > 2 rad/s"):
        run(limited, fast)
    assert run(limited, fast, allow_outside_limits=True).t.size == 500


def test_q0_and_v0_outside_are_refused_too(limited):
    with pytest.raises(InvalidInputError, match=r"initial configuration q0 leaves the position "
                                                r"range of joint 'elbow': 1.2 rad > its upper"):
        run(limited, None, q0=[1.2, 0.0])
    with pytest.raises(InvalidInputError,
                       match="initial velocity v0 exceeds the velocity limit of joint 'elbow'"):
        simulate(limited, None, None, [0.0, 0.0], [3.0, 0.0], 0.01, 1e-3)
    assert run(limited, None, q0=[1.2, 0.0], allow_outside_limits=True).q[0, 0] == 1.2


def test_joints_without_limits_are_not_checked(limited):
    # 'free' has lower = upper = 0 and velocity 0 in the URDF: any motion is allowed
    assert run(limited, SinusoidReference(amplitude=[0.0, 5.0], frequency=2.0)).t.size == 500
    pendulum = nf.load_model(nf.example_robot_urdf("double_pendulum"))  # continuous joints
    spin = SinusoidReference(amplitude=4.0, frequency=0.5)
    result = simulate(pendulum, None, spin, pin_neutral(pendulum), [0.0, 0.0], 0.1, 1e-3)
    assert result.t.size == 100


def pin_neutral(model):
    import pinocchio as pin

    return pin.neutral(model)


def test_allow_outside_limits_must_be_a_bool(limited):
    with pytest.raises(InvalidInputError, match="allow_outside_limits must be True or False"):
        run(limited, None, allow_outside_limits="yes")


def test_the_batched_engine_refuses_the_same(limited):
    controller = nf.SMC(limited)
    outside = SinusoidReference(amplitude=[0.8, 0.0], frequency=0.3)  # -0.5 at 2.025 s
    q0 = np.zeros((3, 2))
    with pytest.raises(InvalidInputError,
                       match=r"position range of joint 'elbow' at t = 2\.025 s"):
        simulate_batch(limited, controller, outside, q0, np.zeros((3, 2)), 3.0, 1e-3)
    bad_start = np.array([[0.0, 0.0], [0.0, 0.0], [-0.7, 0.0]])
    with pytest.raises(InvalidInputError, match="q0 leaves the position range of joint 'elbow'"):
        simulate_batch(limited, controller, None, bad_start, np.zeros((3, 2)), 0.1, 1e-3)
    runs = simulate_batch(limited, controller, outside, q0, np.zeros((3, 2)), 3.0, 1e-3,
                          allow_outside_limits=True)
    assert all(isinstance(result, nf.Result) for result in runs)


def test_the_mujoco_plant_refuses_the_same(limited_path):
    pytest.importorskip("mujoco")
    from nftsmc_pin.mujoco.plant import MujocoPlant

    plant = MujocoPlant(limited_path)
    outside = SinusoidReference(amplitude=[0.8, 0.0], frequency=0.3)  # -0.5 at 2.025 s
    with pytest.raises(InvalidInputError, match="position range of joint 'elbow' at t = "):
        simulate(plant, None, outside, [0.0, 0.0], [0.0, 0.0], 3.0, 1e-3)
    result = simulate(plant, None, outside, [0.0, 0.0], [0.0, 0.0], 0.1, 1e-3,
                      allow_outside_limits=True)
    assert result.settings["plant_engine"] == "mujoco"


def test_a_scenario_and_the_command_line_refuse_or_allow(limited_path, tmp_path):
    outside = {"kind": "sinusoid", "amplitude": [0.8, 0.0], "frequency": 0.3}
    scenario = nf.Scenario(urdf=limited_path, controller="smc", reference=outside, duration=3.0)
    with pytest.raises(InvalidInputError,
                       match=r"position range of joint 'elbow' at t = 2\.025 s"):
        scenario.run()
    allowed = nf.Scenario(urdf=limited_path, controller="smc", reference=outside, duration=3.0,
                          allow_outside_limits=True)
    assert allowed.run().settings["allow_outside_limits"] is True
    with pytest.raises(InvalidInputError, match="allow_outside_limits' must be true or false"):
        nf.Scenario(urdf=limited_path, allow_outside_limits=1)
    command = [sys.executable, "-m", "nftsmc_pin.cli", "simulate", "--urdf", limited_path,
               "--reference", "amplitude=0.8,0", "--reference", "frequency=0.3",
               "--duration", "3", "--no-figures", "--quiet", "--out", str(tmp_path / "o")]
    refused = subprocess.run(command, capture_output=True, text=True, check=False)
    assert refused.returncode == 2 and "joint 'elbow'" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    done = subprocess.run([*command, "--allow-outside-limits"], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr


# -- the default reference --------------------------------------------------------------------

EXAMPLE = example_robot_data_dir
ARMS = {
    "two_link": (lambda: nf.paper_urdf(), ()),
    "ur5": (lambda: nf.example_robot_urdf("ur5"), ()),
    "panda": (lambda: nf.example_robot_urdf("panda"),
              ("panda_finger_joint1", "panda_finger_joint2")),
    "so100": (lambda: EXAMPLE() / "so_arm_description/urdf/so100.urdf", ()),
    "xarm7": (lambda: EXAMPLE() / "xarm_description/urdf/xarm7.urdf", ()),
    "z1": (lambda: EXAMPLE() / "z1_description/urdf/z1.urdf", ()),
}


def urdf_limits(path, names):
    """(lower, upper, velocity) per joint name, read from the URDF's XML."""
    root = ET.parse(path).getroot()
    limits = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if joint.get("name") in names and limit is not None:
            limits[joint.get("name")] = tuple(float(limit.get(k, "nan"))
                                              for k in ("lower", "upper", "velocity"))
    return limits


@pytest.mark.parametrize("name", sorted(ARMS))
def test_the_default_reference_stays_inside_every_arm(name):
    find, lock = ARMS[name]
    path = find()
    model = nf.load_model(path, lock_joints=lock)
    reference = default_reference(model)
    t = np.arange(0.0, 5.0, 1e-3)
    q_ref, v_ref, _ = reference.sample(model, t)
    q0 = q_ref[0] + 0.1  # the command line's initial error
    limits = urdf_limits(path, list(model.names)[1:])
    assert limits  # every arm declares them
    for joint, (lower, upper, speed) in limits.items():
        i = model.joints[model.getJointId(joint)].idx_v
        if not math.isnan(lower) and upper > lower:
            assert lower <= q_ref[:, i].min() and q_ref[:, i].max() <= upper, joint
            assert lower <= q0[i] <= upper, joint
        if speed > 0:
            assert np.abs(v_ref[:, i]).max() <= speed, joint
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        simulate(model, None, reference, q0, v_ref[0], 0.01, 1e-3)  # not refused


def test_the_default_reference_is_q_equals_zero_where_it_has_room():
    for name in ("two_link", "ur5"):
        find, lock = ARMS[name]
        model = nf.load_model(find(), lock_joints=lock)
        reference = default_reference(model)
        assert not np.any(reference.offset) and np.all(reference.amplitude == 0.3)
    find, lock = ARMS["panda"]
    panda = nf.load_model(find(), lock_joints=lock)
    lower, upper, _ = urdf_limits(find(), ["panda_joint4"])["panda_joint4"]
    offset = default_reference(panda).offset
    assert offset[3] == pytest.approx((lower + upper) / 2)  # joint 4's middle: 0 is outside
    assert offset[0] == 0.0  # joint 1 has room about 0


def test_narrow_ranges_get_a_smaller_amplitude(tmp_path):
    path = tmp_path / "narrow.urdf"
    path.write_text(URDF.format(lower=0.2, upper=0.8))  # 0.6 rad wide, q = 0 outside
    model = nf.load_model(path)
    reference = default_reference(model, amplitude=0.3, initial_error=0.1)
    # centre 0.5; room 0.3 - 0.05 * 0.6 = 0.27; amplitude 0.27 - 0.1 = 0.17
    assert reference.offset[0] == pytest.approx(0.5)
    assert reference.amplitude[0] == pytest.approx(0.17)
    assert default_reference(model, lower=[0.4, -1], upper=[0.6, 1]).offset[0] == 0.5
    with pytest.raises(InvalidInputError, match="margin"):
        default_reference(model, margin=0.5)
