"""Joint coordinates of continuous joints: the angle chart against Pinocchio's integrate."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import InvalidInputError
from nftsmc_pin.model.configuration import AngleChart


@pytest.fixture(scope="module")
def kinova():
    return nf.load_model(nf.example_robot_urdf("kinova"))  # continuous joints 1, 4 and 6


def test_configurations_are_pin_integrate_from_the_neutral_configuration(kinova):
    chart = AngleChart(kinova)
    x = np.random.default_rng(3).uniform(-7.0, 7.0, (20, kinova.nv))
    expected = np.array([pin.integrate(kinova, pin.neutral(kinova), row) for row in x])
    assert np.allclose(chart.configurations(x), expected, rtol=0, atol=1e-15)
    assert chart.continuous.tolist() == [True, False, False, True, False, True]


def test_angles_along_a_trajectory_are_unwrapped_across_pi(kinova):
    chart = AngleChart(kinova)
    x = np.linspace(-5.0, 5.0, 2001)[:, None] * np.ones(kinova.nv)  # crosses ±π twice
    back = chart.angles(chart.configurations(x))
    turns = (back - x) / (2 * np.pi)  # a whole number of turns, the same all along
    assert np.allclose(turns, np.round(turns[0]), atol=1e-12)
    assert np.round(turns[0]).tolist() == [1.0, 0.0, 0.0, 1.0, 0.0, 1.0]  # -5 read as 2π - 5
    # the tangent error of Pinocchio is the chart's difference, joint by joint
    q = chart.configurations(x)
    assert np.allclose(pin.difference(kinova, q[0], q[-1]),
                       np.angle(np.exp(1j * (back[-1] - back[0]))) * chart.continuous
                       + (back[-1] - back[0]) * ~chart.continuous, atol=1e-12)


def test_a_vector_space_model_is_its_own_chart(two_link_model):
    chart = AngleChart(two_link_model)
    x = np.zeros((3, two_link_model.nv))
    assert chart.identity and chart.configurations(x) is x and chart.angles(x) is x


def test_other_manifold_joints_are_refused_by_name():
    model = pin.Model()
    ball = model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    model.appendBodyToJoint(ball, pin.Inertia.FromBox(1.0, 0.1, 0.2, 0.3), pin.SE3.Identity())
    with pytest.raises(InvalidInputError, match=r"design: joint 'ball' .*Spherical"):
        AngleChart(model, "design")
