"""load_model: any URDF, locking joints, gravity, and a clear error for every bad input."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import (
    InvalidInputError,
    ModelError,
    ModelWarning,
    NftsmcError,
    UnsupportedModelError,
    URDFModelError,
    URDFNotFoundError,
    URDFParseError,
)
from nftsmc_pin.model.loader import load_unlocked

LINK = '<link name="{name}"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" ' \
       'iyy="1" iyz="0" izz="1"/></inertial></link>'
LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="1"/>'


def robot(*body: str) -> str:
    return '<?xml version="1.0"?>\n<robot name="r">' + "".join(body) + "</robot>"


def joint(name="j1", kind="revolute", parent="a", child="b", limit=LIMIT) -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<axis xyz="0 0 1"/>{limit}</joint>')


VALID = robot(LINK.format(name="a"), LINK.format(name="b"), joint())

# One row per bad input: (case, file content or None for "no file", call kwargs,
# expected exception, pattern the message must contain).
BAD_INPUTS = [
    ("missing file", None, {}, URDFNotFoundError, r"URDF file not found: .*missing\.urdf"),
    ("malformed XML", '<robot name="r"><link name="a"></robot>', {}, URDFParseError,
     r"bad\.urdf: malformed XML at line 1, column \d+: mismatched tag"),
    ("empty file", "", {}, URDFParseError, r"bad\.urdf: malformed XML .*no element found"),
    ("not a URDF", "<sdf version='1.6'/>", {}, URDFParseError,
     r"root element is <sdf>; a URDF has <robot>"),
    ("external entity", textwrap.dedent("""\
        <?xml version="1.0"?>
        <!DOCTYPE robot [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
        <robot name="&secret;"><link name="a"/></robot>"""), {}, URDFParseError,
     r"document type declarations .* not allowed"),
    ("entity expansion", textwrap.dedent("""\
        <?xml version="1.0"?>
        <!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]>
        <robot name="&lol2;"><link name="a"/></robot>"""), {}, URDFParseError,
     r"not allowed"),
    ("revolute joint without limit", robot(LINK.format(name="a"), LINK.format(name="b"),
                                           joint(limit="")), {}, URDFModelError,
     r"Joint \[j1\] is of type REVOLUTE but it does not specify limits"),
    ("joint to a missing link", robot(LINK.format(name="a"), joint(child="ghost")), {},
     URDFModelError, r"child link \[ghost\] of joint \[j1\] not found"),
    ("unknown joint type", robot(LINK.format(name="a"), LINK.format(name="b"),
                                 joint(kind="hinge")), {}, URDFModelError,
     r"not a valid URDF model: .*hinge"),
    ("floating joint in the file", robot(LINK.format(name="a"), LINK.format(name="b"),
                                         joint(kind="floating", limit="")), {},
     UnsupportedModelError, r"joint 'j1' is a FreeFlyer joint .* fixed-base"),
    ("planar joint in the file", robot(LINK.format(name="a"), LINK.format(name="b"),
                                       joint(kind="planar", limit="")), {},
     UnsupportedModelError, r"Planar joint"),
    ("floating base requested", VALID, {"floating_base": True}, UnsupportedModelError,
     r"floating-base models are not supported: .*fixed-base"),
    ("no actuated joint", robot(LINK.format(name="a"), LINK.format(name="b"),
                                joint(kind="fixed", limit="")), {}, UnsupportedModelError,
     r"no actuated joint \(nv = 0\)"),
    ("every joint locked", VALID, {"lock_joints": ["j1"]}, UnsupportedModelError,
     r"no actuated joint"),
    ("lock an unknown joint", VALID, {"lock_joints": ["elbow"]}, InvalidInputError,
     r"cannot lock joint 'elbow': no such joint \(joints: j1\)"),
    ("gravity of the wrong size", VALID, {"gravity": [0, -9.81]}, InvalidInputError,
     r"gravity must have shape \(3,\); got shape \(2,\)"),
    ("gravity not finite", VALID, {"gravity": [0, 0, np.nan]}, InvalidInputError,
     r"gravity is not finite"),
]


@pytest.mark.parametrize(("content", "kwargs", "error", "pattern"),
                         [row[1:] for row in BAD_INPUTS], ids=[row[0] for row in BAD_INPUTS])
def test_bad_input_raises_a_documented_error(tmp_path, content, kwargs, error, pattern):
    path = tmp_path / ("missing.urdf" if content is None else "bad.urdf")
    if content is not None:
        path.write_text(content)
    with pytest.raises(error, match=pattern) as caught:
        nf.load_model(path, **kwargs)
    assert isinstance(caught.value, NftsmcError)


def test_directory_is_not_a_urdf(tmp_path):
    with pytest.raises(URDFNotFoundError, match="not a file"):
        nf.load_model(tmp_path)


def test_errors_are_also_builtin_exceptions(tmp_path):
    with pytest.raises(FileNotFoundError):
        nf.load_model(tmp_path / "none.urdf")
    (tmp_path / "x.urdf").write_text("<robot")
    with pytest.raises(ValueError):
        nf.load_model(tmp_path / "x.urdf")
    assert issubclass(URDFModelError, ModelError)


def test_urdfdom_reason_does_not_leak_to_stderr(tmp_path, capfd):
    path = tmp_path / "bad.urdf"
    path.write_text(robot(LINK.format(name="a"), LINK.format(name="b"), joint(limit="")))
    with pytest.raises(URDFModelError):
        nf.load_model(path)
    captured = capfd.readouterr()
    assert "REVOLUTE" not in captured.err  # it is in the exception instead


def test_external_entity_file_is_never_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET")
    path = tmp_path / "xxe.urdf"
    path.write_text(f'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY s SYSTEM "{secret.as_uri()}">]>'
                    '<robot name="&s;"><link name="a"/></robot>')
    with pytest.raises(URDFParseError) as caught:
        nf.load_model(path)
    assert "TOP-SECRET" not in str(caught.value)


def test_paper_arm_loads_with_its_two_revolute_joints():
    model = nf.load_model(nf.paper_urdf())
    assert (model.nq, model.nv) == (2, 2)
    assert list(model.names) == ["universe", "joint1", "joint2"]
    np.testing.assert_array_equal(model.gravity.linear, [0, 0, -9.81])
    assert [model.inertias[i].mass for i in (1, 2)] == [6.0, 4.0]
    assert model.existFrame("ee_link")
    assert (model.effortLimit > 0).all() and (model.velocityLimit > 0).all()


def test_gravity_override():
    model = nf.load_model(nf.paper_urdf(), gravity=[0.0, 0.0, -1.62])
    data = model.createData()
    g = pin.computeGeneralizedGravity(model, data, np.zeros(2))
    np.testing.assert_allclose(g, [(6 + 4) * 1.62 * 0.5 + 4 * 1.62 * 0.4, 4 * 1.62 * 0.4])


def test_lock_panda_fingers_by_name_and_by_value():
    path = nf.example_robot_urdf("panda")
    full, _ = load_unlocked(path)  # the fingers unlocked (load_model refuses the mimic one)
    fingers = ("panda_finger_joint1", "panda_finger_joint2")
    locked = nf.load_model(path, lock_joints=fingers)
    assert (full.nv, locked.nv) == (9, 7)
    assert not any(name in locked.names for name in fingers)
    # The fingers' mass stays on the arm: the total mass is unchanged.
    assert pin.computeTotalMass(locked) == pytest.approx(pin.computeTotalMass(full))
    opened = nf.load_model(path, lock_joints={"panda_finger_joint1": 0.04,
                                               "panda_finger_joint2": 0.04})
    q = pin.neutral(locked)
    finger = []
    for model in (locked, opened):
        data = model.createData()
        pin.framesForwardKinematics(model, data, q)
        finger.append(data.oMf[model.getFrameId("panda_leftfinger")].translation)
    assert np.linalg.norm(finger[1] - finger[0]) == pytest.approx(0.04)


def test_continuous_joints_have_two_coordinates():
    model = nf.load_model(nf.example_robot_urdf("double_pendulum"))
    assert (model.nq, model.nv) == (4, 2)


def test_installed_wheel_finds_the_paper_urdf(tmp_path):
    """A built, non-editable wheel carries two_link.urdf and paper_urdf() finds it there."""
    checkout = Path(nf.__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w",
                    str(tmp_path / "dist"), str(checkout)], check=True)
    wheel = next((tmp_path / "dist").glob("nftsmc_pin-*.whl"))
    with zipfile.ZipFile(wheel) as archive:
        assert "nftsmc_pin/data/two_link.urdf" in archive.namelist()
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target",
                    str(target), str(wheel)], check=True)
    found = subprocess.run(
        [sys.executable, "-c", "import nftsmc_pin; print(nftsmc_pin.paper_urdf())"],
        env={**os.environ, "PYTHONPATH": str(target)}, cwd=tmp_path,
        capture_output=True, text=True, check=True).stdout.strip()
    assert Path(found) == target / "nftsmc_pin" / "data" / "two_link.urdf"
    assert Path(found).read_text() == (checkout / "urdf" / "two_link.urdf").read_text()


def test_a_joint_whose_friction_takes_its_whole_effort_limit_is_named():
    """talos_left_arm's gripper: 1 N m of Coulomb friction against 1 N m of effort."""
    path = nf.example_robot_urdf("talos_left_arm")
    with pytest.warns(ModelWarning, match=r"joint 'gripper_left_joint': its Coulomb friction "
                      r"\(1\) is not below its effort limit \(1\).*--lock gripper_left_joint"):
        nf.load_model(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)
        nf.load_model(path, lock_joints=["gripper_left_joint"])  # locked: nothing to say
        nf.load_model(nf.example_robot_urdf("ur5"))
