"""yourdfpy parses the same URDFs independently: masses, inertias and link frames agree."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from nftsmc_pin.model.loader import load_unlocked

yourdfpy = pytest.importorskip("yourdfpy")

from tests.conftest import ROBOTS  # noqa: E402


def load_both(name):
    path = ROBOTS[name]()
    parsed = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True,
                                build_collision_scene_graph=False, load_collision_meshes=False)
    return load_unlocked(path)[0], parsed  # every joint, the Panda's mimic finger too


def link_inertia(link) -> pin.Inertia:
    """A yourdfpy link's inertia as a pin.Inertia in the link frame (zero if massless)."""
    if link.inertial is None or link.inertial.mass is None:
        return pin.Inertia.Zero()
    origin = np.eye(4) if link.inertial.origin is None else link.inertial.origin
    rotation, com = origin[:3, :3], origin[:3, 3]
    # URDF gives the inertia about the COM in the inertial frame; express it in the link frame.
    inertia_link_axes = rotation @ link.inertial.inertia @ rotation.T
    return pin.Inertia(link.inertial.mass, com, inertia_link_axes)


def rigid_group(parsed, link_name):
    """The link and every link attached to it through fixed joints, recursively."""
    group = [link_name]
    for joint in parsed.robot.joints:
        if joint.parent == link_name and joint.type == "fixed":
            group += rigid_group(parsed, joint.child)
    return group


def body_inertia(parsed, link_name) -> pin.Inertia:
    """The inertia Pinocchio should give the body that starts at ``link_name``."""
    total = pin.Inertia.Zero()
    for member in rigid_group(parsed, link_name):
        placement = pin.SE3(parsed.get_transform(frame_to=member, frame_from=link_name))
        total += placement.act(link_inertia(parsed.link_map[member]))
    return total


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_masses_and_inertias_agree(name):
    model, parsed = load_both(name)
    child_of = {joint.name: joint.child for joint in parsed.robot.joints}
    for joint_id in range(1, model.njoints):
        expected = body_inertia(parsed, child_of[model.names[joint_id]])
        got = model.inertias[joint_id]
        assert got.mass == pytest.approx(expected.mass, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(got.lever, expected.lever, atol=1e-10)
        np.testing.assert_allclose(got.inertia, expected.inertia, atol=1e-10)
    total_urdf = sum(link.inertial.mass for link in parsed.robot.links
                     if link.inertial is not None and link.inertial.mass is not None)
    total_pin = sum(model.inertias[i].mass for i in range(model.njoints))
    assert total_pin == pytest.approx(total_urdf, rel=1e-12)


def yourdfpy_configuration(model, parsed, q):
    """yourdfpy's joint values (one angle per continuous joint) for Pinocchio's q."""
    values = {}
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        qj = q[joint.idx_q : joint.idx_q + joint.nq]
        values[model.names[joint_id]] = np.arctan2(qj[1], qj[0]) if joint.nq == 2 else qj[0]
    return values


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_forward_kinematics_agree(name, rng):
    model, parsed = load_both(name)
    data = model.createData()
    links = [f for f in model.frames if f.type == pin.FrameType.BODY]
    for _ in range(20):
        q = pin.randomConfiguration(model)  # within the URDF limits (yourdfpy clips to them)
        for joint in parsed.robot.joints:  # Pinocchio leaves a mimic joint free: follow yourdfpy
            if joint.mimic is not None:
                follower = model.joints[model.getJointId(joint.name)].idx_q
                leader = model.joints[model.getJointId(joint.mimic.joint)].idx_q
                q[follower] = joint.mimic.multiplier * q[leader] + joint.mimic.offset
        pin.framesForwardKinematics(model, data, q)
        cfg = yourdfpy_configuration(model, parsed, q)
        parsed.update_cfg({k: v for k, v in cfg.items() if k in parsed.actuated_joint_names})
        for frame in links:
            expected = parsed.get_transform(frame_to=frame.name, frame_from=parsed.base_link)
            placement = data.oMf[model.getFrameId(frame.name, pin.FrameType.BODY)]
            np.testing.assert_allclose(placement.translation, expected[:3, 3], atol=1e-10)
            np.testing.assert_allclose(placement.rotation, expected[:3, :3], atol=1e-10)
