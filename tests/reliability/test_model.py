"""Robot files mean what they say: every broken or non-physical URDF is refused by name,
lock_joints takes names, loading is thread-safe, and the plant honours <dynamics>."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli.info import model_summary
from nftsmc_pin.exceptions import (
    InvalidInputError,
    ModelWarning,
    NftsmcError,
    URDFModelError,
    URDFNotFoundError,
    URDFParseError,
)
from nftsmc_pin.model.loader import load_unlocked
from nftsmc_pin.model.perturb import add_payload, scale_inertias
from nftsmc_pin.sim.disturbance import Friction
from nftsmc_pin.sim.forces import JOINT_FRICTION_SMOOTHING, plant_friction_rows
from nftsmc_pin.sim.loop import simulate

UNIT = 'ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"'
LIMIT = '<limit lower="-1" upper="1" effort="10" velocity="1"/>'


def robot(*body: str) -> str:
    return '<?xml version="1.0"?>\n<robot name="r">' + "".join(body) + "</robot>"


def link(name, mass="1", inertia=UNIT, origin="", extra="") -> str:
    return (f'<link name="{name}"><inertial>{origin}<mass value="{mass}"/>'
            f'<inertia {inertia}/></inertial>{extra}</link>')


def joint(name="j1", kind="revolute", parent="a", child="b", axis="0 0 1", limit=LIMIT,
          extra="") -> str:
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="{child}"/><axis xyz="{axis}"/>{limit}{extra}</joint>')


def two(child_link: str, **joint_kwargs) -> str:
    """A base link 'a' and one joint j1 to ``child_link`` (named 'b')."""
    return robot(link("a"), child_link, joint(**joint_kwargs))


def write(tmp_path, text, name="r.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------------------------
# urdfdom's own complaints: it prints "Error: ..." and loads the model without the element
# ----------------------------------------------------------------------------------

URDFDOM_COMPLAINTS = [
    ("mass nan", two(link("b", mass="nan")), r"mass \[nan\] is not a float.*Link \[b\]"),
    ("mass inf", two(link("b", mass="inf")), r"mass \[inf\] is not a float"),
    ("mass abc", two(link("b", mass="abc")), r"mass \[abc\] is not a float"),
    ("mass overflows", two(link("b", mass="1e400")), r"mass \[1e400\] is not a float"),
    ("inertia unparsable", two(link("b", inertia=UNIT.replace('ixx="1"', 'ixx="x"'))),
     r"inertia element ixx is not a valid double.*Link \[b\]"),
    ("inertia nan", two(link("b", inertia=UNIT.replace('izz="1"', 'izz="nan"'))),
     r"inertia element izz is not a valid double"),
    ("mass without value", two('<link name="b"><inertial><mass/><inertia ' + UNIT
                               + '/></inertial></link>'), r"mass element must have value"),
    ("inertial without inertia", two('<link name="b"><inertial><mass value="1"/></inertial>'
                                     '</link>'), r"Inertial element must have inertia element"),
    ("inertial origin unparsable", two(link("b", origin='<origin xyz="x 0 0"/>')),
     r"Unable to parse component \[x\].*inertial element for Link \[b\]"),
    ("visual box unparsable", two(link("b", extra='<visual><geometry><box size="a b c"/>'
                                                  '</geometry></visual>')),
     r"visual element for Link \[b\]"),
]


@pytest.mark.parametrize(("text", "pattern"), [c[1:] for c in URDFDOM_COMPLAINTS],
                         ids=[c[0] for c in URDFDOM_COMPLAINTS])
def test_urdfdom_complaints_are_errors(tmp_path, capfd, text, pattern):
    path = write(tmp_path, text)
    with pytest.raises(URDFModelError, match=pattern) as caught:
        nf.load_model(path)
    assert "urdfdom rejected part of the robot description" in str(caught.value)
    assert str(path) in str(caught.value)
    assert "Error:" not in capfd.readouterr().err  # the reason is in the error, not on fd 2


# ----------------------------------------------------------------------------------
# What urdfdom accepts but no robot can be
# ----------------------------------------------------------------------------------

NON_PHYSICAL = [
    ("negative mass", two(link("b", mass="-1")), r"link 'b': its mass is negative \(-1 kg\)"),
    ("negative principal moment", two(link("b", inertia=UNIT.replace('ixx="1"', 'ixx="-1"'))),
     r"link 'b': its inertia tensor is not positive semi-definite \(principal moments -1, 1, 1"),
    ("indefinite off-diagonal", two(link("b", inertia=UNIT.replace('ixy="0"', 'ixy="2"'))),
     r"link 'b': .*not positive semi-definite \(principal moments -1, 1, 3"),
    ("triangle inequality", two(link("b", inertia=UNIT.replace('izz="1"', 'izz="3"'))),
     r"link 'b': its principal moments of inertia \(1, 1, 3 kg m\^2\) break the triangle "
     r"inequality: 3 > 1 \+ 1"),
    ("base link non-physical", robot(link("a", mass="-2"), link("b"), joint()),
     r"link 'a': its mass is negative \(-2 kg\)"),
    ("zero joint axis", two(link("b"), axis="0 0 0"), r"joint 'j1' has a zero axis"),
    ("vanishing joint axis", two(link("b"), axis="1e-300 0 0"),
     r"joint 'j1' has a zero axis \(<axis xyz=\"1e-300 0 0\">, norm < 1e-12\)"),
    ("joint from a link to itself", robot(link("a"), link("b"), joint(parent="b", child="b")),
     r"joint 'j1' connects link 'b' to itself"),
    ("zero prismatic axis", two(link("b"), kind="prismatic", axis="0 0 0"),
     r"joint 'j1' has a zero axis .* prismatic joint"),
    ("inverted position range", two(link("b"), limit='<limit lower="1" upper="-1" effort="10" '
                                                     'velocity="1"/>'),
     r"joint 'j1' has an inverted position range: lower = 1 > upper = -1"),
    ("negative effort limit", two(link("b"), limit='<limit lower="-1" upper="1" effort="-10" '
                                                   'velocity="1"/>'),
     r"joint 'j1': its effort must be >= 0 \[N m or N\]; got -10"),
    ("negative velocity limit", two(link("b"), limit='<limit lower="-1" upper="1" effort="10" '
                                                     'velocity="-1"/>'),
     r"joint 'j1': its velocity must be >= 0 .*; got -1"),
    ("negative damping", two(link("b"), extra='<dynamics damping="-0.5"/>'),
     r"joint 'j1': its damping must be >= 0 .*; got -0.5"),
    ("negative friction", two(link("b"), extra='<dynamics friction="-0.1"/>'),
     r"joint 'j1': its friction must be >= 0 .*; got -0.1"),
    ("joint moving no mass", robot(link("a"), '<link name="b"/>', joint()),
     r"joint 'j1' has no inertia behind it: .*M\[0,0\] = 0 at the neutral configuration"),
    ("point mass on the joint axis", two(link("b", inertia=UNIT.replace('"1"', '"0"'))),
     r"joint 'j1' has no inertia behind it"),
    ("massless link between two joints", robot(
        link("a"), '<link name="b"/>', link("c", mass="0", inertia=UNIT.replace('"1"', '"0"')),
        joint(), joint(name="j2", parent="b", child="c")),
     r"joint 'j(1|2)' has no inertia behind it"),
    ("singular mass matrix, coupled", robot(
        link("a"), '<link name="b"/>', link("c"), joint(), joint(name="j2", parent="b",
                                                                 child="c")),
     r"the mass matrix is singular at the neutral configuration .* joint 'j(1|2)'"),
    ("masses 1e300 kg and 1 kg", robot(
        link("a"), link("b", mass="1e300", origin='<origin xyz="1 0 0"/>'),
        link("c", origin='<origin xyz="1 0 0"/>'), joint(),
        joint(name="j2", parent="b", child="c")),
     r"link 'b' \(1e\+300 kg\) is 1e\+300 times heavier than link 'c' \(1 kg\), beyond what "
     r"double precision can hold in one mass matrix: joint 'j2'"),
    ("kinematic loop", robot(link("a"), link("b"), link("c"), joint(),
                             joint(name="j2", parent="b", child="c"),
                             joint(name="j3", parent="c", child="b")),
     r"link 'b' is the child of joints 'j1' and 'j3': a kinematic loop"),
    ("mimic joint", robot(link("a"), link("b"), link("c"), joint(),
                          joint(name="j2", parent="b", child="c",
                                extra='<mimic joint="j1" multiplier="2" offset="0.1"/>')),
     r"joint 'j2' mimics joint 'j1' \(q = 2 q_j1 \+ 0.1\).*not treat it as an independent "
     r"actuated joint. Lock it: load_model\(path, lock_joints=\['j2'\]\)"),
]


@pytest.mark.parametrize(("text", "pattern"), [c[1:] for c in NON_PHYSICAL],
                         ids=[c[0] for c in NON_PHYSICAL])
def test_non_physical_descriptions_are_refused(tmp_path, text, pattern):
    path = write(tmp_path, text)
    with pytest.raises(URDFModelError, match=pattern) as caught:
        nf.load_model(path)
    assert isinstance(caught.value, NftsmcError) and str(path) in str(caught.value)


def test_the_known_robots_still_load():
    for name, lock in (("ur5", ()), ("double_pendulum", ()),
                       ("panda", ("panda_finger_joint1", "panda_finger_joint2"))):
        assert nf.load_model(nf.example_robot_urdf(name), lock_joints=lock).nv >= 2
    assert nf.load_model(nf.paper_urdf()).nv == 2  # point masses: zero rotational inertia


def test_thin_rod_and_rounding_pass_the_triangle_inequality(tmp_path):
    """A thin rod (0, I, I) is a rigid body; so is a tensor printed with 6 digits."""
    rod = 'ixx="0" ixy="0" ixz="0" iyy="0.0833333" iyz="0" izz="0.0833334"'
    nf.load_model(write(tmp_path, two(link("b", inertia=rod), axis="0 1 0")))
    tiny_negative = UNIT.replace('ixx="1"', 'ixx="-1e-13"').replace('iyy="1"', 'iyy="1e-6"')
    tiny_negative = tiny_negative.replace('izz="1"', 'izz="1e-6"')
    nf.load_model(write(tmp_path, two(link("b", inertia=tiny_negative)), "t.urdf"))


def test_nonphysical_inertia_can_be_allowed_with_a_warning(tmp_path):
    path = write(tmp_path, two(link("b", inertia=UNIT.replace('izz="1"', 'izz="3"'))))
    with pytest.raises(URDFModelError, match="allow_nonphysical_inertia=True"):
        nf.load_model(path)
    with pytest.warns(ModelWarning, match=r"link 'b': .*triangle inequality.*loaded anyway"):
        model = nf.load_model(path, allow_nonphysical_inertia=True)
    assert model.inertias[1].inertia[2, 2] == 3.0
    negative = write(tmp_path, two(link("b", mass="-1")), "n.urdf")
    with pytest.raises(URDFModelError, match="mass is negative"):  # never allowed
        nf.load_model(negative, allow_nonphysical_inertia=True)


def test_a_good_value_explains_a_pinocchio_failure(tmp_path):
    """Pinocchio's own message for a negative effort does not name the joint; ours does."""
    path = write(tmp_path, two(link("b"), limit='<limit lower="-1" upper="1" effort="-3" '
                                               'velocity="1"/>'))
    with pytest.raises(URDFModelError, match=r"joint 'j1': its effort must be >= 0"):
        nf.load_model(path)


def test_mimic_joint_loads_once_locked(tmp_path):
    text = robot(link("a"), link("b"), link("c"), joint(),
                 joint(name="j2", parent="b", child="c", extra='<mimic joint="j1"/>'))
    path = write(tmp_path, text)
    model = nf.load_model(path, lock_joints="j2")
    assert list(model.names) == ["universe", "j1"]
    panda = nf.example_robot_urdf("panda")
    with pytest.raises(URDFModelError, match="'panda_finger_joint2' mimics"):
        nf.load_model(panda)
    assert nf.load_model(panda, lock_joints=["panda_finger_joint2"]).nv == 8


def test_pinocchio_cannot_simulate_mimic_joints(tmp_path):
    """Why mimic joints are refused rather than supported: pin.aba refuses them."""
    text = robot(link("a"), link("b"), link("c"), joint(),
                 joint(name="j2", parent="b", child="c", extra='<mimic joint="j1"/>'))
    model = pin.buildModelFromXML(text, True)
    assert model.nv == 1
    with pytest.raises(RuntimeError, match="Mimic"):
        pin.aba(model, model.createData(), pin.neutral(model), np.zeros(1), np.zeros(1))


# ----------------------------------------------------------------------------------
# lock_joints: names, a single string, mappings; nothing else
# ----------------------------------------------------------------------------------

TWO_JOINTS = robot(link("a"), link("b"), link("c"), joint(),
                   joint(name="j2", parent="b", child="c"),
                   '<link name="d"/><joint name="tool" type="fixed"><parent link="c"/>'
                   '<child link="d"/></joint>')

BAD_LOCKS = [
    ("an integer", 5, r"lock_joints must be a joint name, a sequence of joint names or a "
                      r"mapping \{name: position\}; got 5 \(int\)"),
    ("True", True, r"got True \(bool\)"),
    ("bytes", b"j1", r"got b'j1' \(bytes\)"),
    ("a list of integers", [1], r"got the element 1 \(int\), not a joint name"),
    ("None in the list", ["j1", None], r"got the element None \(NoneType\)"),
    ("a mapping with integer keys", {1: 0.0}, r"got the element 1 \(int\)"),
    ("the universe", "universe", r"cannot lock joint 'universe': it is the world itself"),
    ("a fixed joint", ["tool"], r"cannot lock joint 'tool': it is a fixed joint already"),
    ("an unknown joint", ["elbow"], r"cannot lock joint 'elbow': no such joint \(joints: j1, "
                                    r"j2\)"),
    ("a value outside the limits", {"j1": 5.0},
     r"lock_joints\['j1'\] = \[5.0\] is outside the joint's position range \[\[-1.0\], "
     r"\[1.0\]\]"),
    ("a text value", {"j1": "abc"}, r"lock_joints\['j1'\] must be a position .*got 'abc'"),
    ("a NaN value", {"j1": float("nan")}, r"lock_joints\['j1'\] is not finite"),
    ("two values for one joint", {"j1": [0.0, 0.1]}, r"lock_joints\['j1'\] must have shape "
                                                     r"\(1,\)"),
]


@pytest.mark.parametrize(("locks", "pattern"), [c[1:] for c in BAD_LOCKS],
                         ids=[c[0] for c in BAD_LOCKS])
def test_bad_lock_joints_are_refused(tmp_path, locks, pattern):
    with pytest.raises(InvalidInputError, match=pattern):
        nf.load_model(write(tmp_path, TWO_JOINTS), lock_joints=locks)


def test_a_single_string_locks_one_joint(tmp_path):
    path = write(tmp_path, TWO_JOINTS)
    for locks in ("j2", ["j2"], ("j2",), {"j2"}, {"j2": 0.0}):
        assert list(nf.load_model(path, lock_joints=locks).names) == ["universe", "j1"]
    # "j1j2" is one (unknown) name, never the characters j, 1, j, 2
    with pytest.raises(InvalidInputError, match="'j1j2'"):
        nf.load_model(path, lock_joints="j1j2")


def test_continuous_joint_locked_at_an_angle():
    path = nf.example_robot_urdf("double_pendulum")
    by_angle = nf.load_model(path, lock_joints={"joint2": math.pi / 2})
    by_pair = nf.load_model(path, lock_joints={"joint2": [0.0, 1.0]})
    q = pin.neutral(by_angle)
    for model in (by_angle, by_pair):
        pin.framesForwardKinematics(model, data := model.createData(), q)
        model.tip = data.oMf[model.nframes - 1].translation.copy()
    np.testing.assert_allclose(by_angle.tip, by_pair.tip, atol=1e-15)
    with pytest.raises(InvalidInputError, match=r"unit \(cos, sin\) pair .*norm 2"):
        nf.load_model(path, lock_joints={"joint2": [0.0, 2.0]})


# ----------------------------------------------------------------------------------
# Thread safety of the fd-2 capture
# ----------------------------------------------------------------------------------

THREADS_SCRIPT = textwrap.dedent("""
    import os, sys, threading
    from pathlib import Path
    import nftsmc_pin as nf
    folder = Path(sys.argv[1])
    good, bad, nan = folder / "good.urdf", folder / "bad.urdf", folder / "nan.urdf"
    errors, failures = [], []

    def work(i):
        for k in range(10):
            try:
                nf.load_model(good)
            except Exception as exc:
                failures.append(f"good: {exc!r}")
            for path, reason in ((bad, "does not specify limits"), (nan, "is not a float")):
                try:
                    nf.load_model(path)
                    failures.append(f"{path.name} loaded")
                except nf.NftsmcError as exc:
                    errors.append(reason in str(exc))

    threads = [threading.Thread(target=work, args=(i,)) for i in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    os.write(2, b"fd2-still-works\\n")
    print(len(errors), all(errors), failures)
""")


def test_concurrent_loads_keep_stderr_and_every_reason(tmp_path):
    write(tmp_path, two(link("b")), "good.urdf")
    write(tmp_path, two(link("b"), limit=""), "bad.urdf")
    write(tmp_path, two(link("b", mass="nan")), "nan.urdf")
    done = subprocess.run([sys.executable, "-c", THREADS_SCRIPT, str(tmp_path)],
                          capture_output=True, text=True, timeout=300, check=True)
    assert done.stdout.split() == ["320", "True", "[]"]
    assert "fd2-still-works" in done.stderr
    assert "Error:" not in done.stderr  # no urdfdom message escaped to the real stderr


# ----------------------------------------------------------------------------------
# The plant honours the URDF's joint dynamics
# ----------------------------------------------------------------------------------

DAMPED = robot(link("a"), link("b", origin='<origin xyz="0.3 0 0"/>'),
               link("c", mass="0.5", origin='<origin xyz="0.2 0 0"/>'),
               joint(axis="0 1 0", limit='<limit lower="-3" upper="3" effort="50" velocity="9"/>',
                     extra='<dynamics damping="0.4" friction="0.3"/>'),
               joint(name="j2", parent="b", child="c", axis="0 1 0",
                     limit='<limit lower="-3" upper="3" effort="50" velocity="9"/>',
                     extra='<origin xyz="0.3 0 0"/><dynamics damping="0.1" friction="0.05"/>'))


@pytest.fixture(scope="module")
def damped(tmp_path_factory):
    return nf.load_model(write(tmp_path_factory.mktemp("damped"), DAMPED))


def runs_equal(a, b):
    for name in ("q", "v", "tau", "s"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.q_final, b.q_final)


def test_joint_dynamics_default_equals_an_explicit_friction(damped):
    np.testing.assert_array_equal(damped.damping, [0.4, 0.1])
    np.testing.assert_array_equal(damped.friction, [0.3, 0.05])
    controller = nf.SMC(damped, lam=5.0, K=2.0, phi=0.05)
    args = (damped, controller, None, np.array([0.3, -0.2]), np.array([1.0, -2.0]), 0.5, 1e-3)
    default = simulate(*args)
    explicit = simulate(*args, joint_dynamics=False,
                        friction=Friction(viscous=[0.4, 0.1], coulomb=[0.3, 0.05]))
    runs_equal(default, explicit)
    ignored = simulate(*args, joint_dynamics=False)
    assert np.abs(ignored.q - default.q).max() > 1e-3
    assert default.settings["joint_dynamics"] is True
    assert ignored.settings["joint_dynamics"] is False
    # with a user's friction too: coefficients add, the user's smoothing applies to both
    mine = Friction(viscous=0.2, coulomb=[0.0, 0.1], smoothing=0.01)
    both = simulate(*args, friction=mine)
    summed = simulate(*args, joint_dynamics=False,
                      friction=Friction(viscous=[0.2 + 0.4, 0.2 + 0.1],
                                        coulomb=[0.0 + 0.3, 0.1 + 0.05], smoothing=0.01))
    runs_equal(both, summed)


def test_plant_friction_rows(damped):
    np.testing.assert_array_equal(plant_friction_rows(damped, None),
                                  [[0.4, 0.1], [0.3, 0.05], [JOINT_FRICTION_SMOOTHING] * 2])
    np.testing.assert_array_equal(plant_friction_rows(damped, None, False),
                                  [[0, 0], [0, 0], [1, 1]])
    with pytest.raises(InvalidInputError, match="joint_dynamics must be True or False; got 1"):
        plant_friction_rows(damped, None, 1)
    broken = damped.copy()
    broken.damping = np.array([-1.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"model.damping must be 2 finite values >= 0"):
        plant_friction_rows(broken, None)


def test_damping_decays_velocity_as_the_closed_form(tmp_path):
    """A free rotor, no gravity, inertia J, damping b: v(t) = v0 exp(-b t / J)."""
    rotor = robot(link("a"), link("b", inertia=UNIT.replace('izz="1"', 'izz="0.5"')),
                  joint(kind="continuous", limit="", extra='<dynamics damping="0.2"/>'))
    model = nf.load_model(write(tmp_path, rotor), gravity=[0, 0, 0])
    result = simulate(model, None, None, pin.neutral(model), [2.0], 1.0, 1e-3)
    expected = 2.0 * np.exp(-0.2 * result.t / 0.5)
    np.testing.assert_allclose(result.v[:, 0], expected, rtol=1e-11)
    undamped = simulate(model, None, None, pin.neutral(model), [2.0], 1.0, 1e-3,
                        joint_dynamics=False)
    np.testing.assert_allclose(undamped.v[:, 0], 2.0, rtol=1e-14)


def test_double_pendulum_damping_is_applied():
    """The case of the issue: 0.05 N m s/rad on each joint of the continuous pendulum."""
    model = nf.load_model(nf.example_robot_urdf("double_pendulum"))
    q0 = pin.neutral(model)
    default = simulate(model, None, None, q0, [3.0, -1.0], 0.5, 1e-3)
    explicit = simulate(model, None, None, q0, [3.0, -1.0], 0.5, 1e-3, joint_dynamics=False,
                        friction=Friction(viscous=model.damping.copy(),
                                          coulomb=model.friction.copy()))
    runs_equal(default, explicit)
    ignored = simulate(model, None, None, q0, [3.0, -1.0], 0.5, 1e-3, joint_dynamics=False)
    assert np.abs(ignored.v - default.v).max() > 1e-2


def test_batched_engine_applies_the_same_joint_dynamics(damped):
    from nftsmc_pin.sim.batched import simulate_batch

    controller = nf.SMC(damped, lam=5.0, K=2.0, phi=0.05)
    q0 = np.array([[0.3, -0.2], [-0.1, 0.4]])
    v0 = np.array([[1.0, -2.0], [0.5, 0.0]])
    frictions = [None, Friction(viscous=0.2, coulomb=0.1, smoothing=0.01)]
    for joint_dynamics in (True, False):
        batch = simulate_batch(damped, controller, None, q0, v0, 0.3, 1e-3, frictions=frictions,
                               threads=1, joint_dynamics=joint_dynamics)
        for b in range(2):
            single = simulate(damped, controller, None, q0[b], v0[b], 0.3, 1e-3,
                              friction=frictions[b], joint_dynamics=joint_dynamics)
            runs_equal(batch[b], single)


def test_perturbed_plants_keep_the_joint_dynamics(damped):
    for plant in (scale_inertias(damped, 1.2), add_payload(damped, 0.5)):
        np.testing.assert_array_equal(plant.damping, damped.damping)
        np.testing.assert_array_equal(plant.friction, damped.friction)
    locked = nf.load_model(nf.example_robot_urdf("panda"),
                           lock_joints=("panda_finger_joint1", "panda_finger_joint2"))
    np.testing.assert_array_equal(locked.damping, [0.003] * 7)


def test_info_shows_the_joint_dynamics(damped):
    text = model_summary(damped)
    assert ("joint dynamics (URDF <dynamics>), applied by the simulated plant by default "
            "(simulate(..., joint_dynamics=False) leaves them out):") in text
    assert "  j1: damping 0.4 N m s/rad (or N s/m), Coulomb friction 0.3 N m (or N)" in text
    assert "  j2: damping 0.1 N m s/rad (or N s/m), Coulomb friction 0.05 N m (or N)" in text
    plain = model_summary(nf.load_model(nf.paper_urdf()))
    assert "joint dynamics (URDF <dynamics> damping, friction): none declared" in plain


def test_no_warning_for_a_clean_file(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        nf.load_model(write(tmp_path, two(link("b"))))


def test_viewer_geometry_still_loads_the_mimic_panda():
    model, _ = load_unlocked(nf.example_robot_urdf("panda"))
    assert model.nv == 9


def test_damping_dissipates_the_energy_it_should():
    """dE/dt = -b |v|^2 on the damped double pendulum: E(T) - E(0) = -b ∫ |v|^2 dt."""
    model = nf.load_model(nf.example_robot_urdf("double_pendulum"))
    data = model.createData()
    q0 = pin.integrate(model, pin.neutral(model), np.array([0.7, -0.4]))
    result = simulate(model, None, None, q0, [1.0, -1.5], 2.0, 2.5e-4)
    energy = np.array([pin.computeKineticEnergy(model, data, q, v)
                       + pin.computePotentialEnergy(model, data, q)
                       for q, v in zip(result.q, result.v, strict=True)])
    power = -(result.v ** 2) @ model.damping  # [W]
    dissipated = np.concatenate([[0.0], np.cumsum((power[1:] + power[:-1]) / 2 * result.dt)])
    assert dissipated[-1] < -0.01  # a real loss
    np.testing.assert_allclose(energy - energy[0], dissipated, atol=1e-6)


@pytest.mark.parametrize("path", [5, None, ["a.urdf"]], ids=["int", "None", "list"])
def test_path_of_the_wrong_type(path):
    with pytest.raises(InvalidInputError, match=r"the URDF path must be a str or os.PathLike"):
        nf.load_model(path)


CLOSED_FD2_SCRIPT = textwrap.dedent("""
    import os, sys
    import nftsmc_pin as nf
    os.close(2)
    try:
        nf.load_model(sys.argv[1])
        print("loaded")
    except nf.NftsmcError as exc:
        print("is not a float" in str(exc))
    try:
        os.fstat(2)
        print("fd 2 open")
    except OSError:
        print("fd 2 closed")
""")


def test_urdfdom_reason_is_kept_even_without_fd_2(tmp_path):
    """A daemon without stderr: the reason is still captured, and fd 2 stays closed."""
    path = write(tmp_path, two(link("b", mass="nan")))
    done = subprocess.run([sys.executable, "-c", CLOSED_FD2_SCRIPT, str(path)],
                          capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.split("\n")[:2] == ["True", "fd 2 closed"]


def test_other_output_on_fd_2_during_a_load_is_passed_on(tmp_path, capfd, monkeypatch):
    """What is not urdfdom's reason (another thread's output) reaches stderr afterwards."""
    import nftsmc_pin.model.loader as model_module

    build = pin.buildModelFromXML

    def noisy(text):
        os.write(2, b"another thread's line\n")
        return build(text)

    monkeypatch.setattr(model_module.pin, "buildModelFromXML", noisy)
    with pytest.raises(URDFModelError, match=r"mass \[nan\]"):
        nf.load_model(write(tmp_path, two(link("b", mass="nan"))))
    err = capfd.readouterr().err
    assert "another thread's line" in err and "Error:" not in err and "at line" not in err


def test_a_symlink_loop_is_not_a_missing_file(tmp_path):
    loop = tmp_path / "loop.urdf"
    loop.symlink_to(loop)
    with pytest.raises(URDFNotFoundError, match=r"loop.urdf cannot be read: a loop of symbolic "
                       r"links"):
        nf.load_model(loop)


def test_urdf_text_given_as_a_path_is_named_so(tmp_path):
    text = write(tmp_path, two(link("b"))).read_text()
    with pytest.raises(URDFNotFoundError, match=r"looks like URDF text, not a path: load_model "
                       r"reads a file; write the text to a .urdf file") as caught:
        nf.load_model(text)
    assert len(str(caught.value)) < 300  # the first characters only, not the whole text


def test_a_latin1_urdf_is_refused_naming_the_byte(tmp_path):
    path = tmp_path / "latin1.urdf"
    path.write_bytes(two(link("b")).replace('name="r"', 'name="caf\xe9"').encode("latin-1"))
    with pytest.raises(URDFParseError, match=r"latin1.urdf is not a text \(UTF-8\) file: byte "
                       r"\d+ is b'\\xe9'; save it as UTF-8"):
        nf.load_model(path)
