"""Shared fixtures: the paper's arm and three example-robot-data robots."""

from __future__ import annotations

import numpy as np
import pytest

import nftsmc_pin as nf

#: name -> how to find its URDF. The double pendulum has continuous joints (nq = 4, nv = 2).
ROBOTS = {
    "two_link": nf.paper_urdf,
    "ur5": lambda: nf.example_robot_urdf("ur5"),
    "panda": lambda: nf.example_robot_urdf("panda"),
    "double_pendulum": lambda: nf.example_robot_urdf("double_pendulum"),
}


@pytest.fixture(scope="session")
def two_link_model():
    return nf.load_model(nf.paper_urdf())


@pytest.fixture(scope="session", params=sorted(ROBOTS))
def robot_model(request):
    """Each robot in turn (the Panda with its fingers locked)."""
    lock = ("panda_finger_joint1", "panda_finger_joint2") if request.param == "panda" else ()
    return nf.load_model(ROBOTS[request.param](), lock_joints=lock)


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


def pytest_addoption(parser):
    parser.addoption("--full-size", action="store_true",
                     help="run the tests marked 'slow' at full size (by default, and in CI, "
                          "they run at a reduced size)")


@pytest.fixture(scope="session")
def full_size(request) -> bool:
    """True with --full-size: slow studies run as documented instead of reduced."""
    return request.config.getoption("--full-size")
