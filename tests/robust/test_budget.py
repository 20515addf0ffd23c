"""A budget made from an identification: its intervals as ranges, the rest as given."""

from __future__ import annotations

import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import BudgetError, InvalidInputError
from tests.identification import _runs
from tests.identification._runs import MASS, VISCOUS, ur5


@pytest.fixture(scope="module")
def found():
    return _runs.found()


def test_the_budget_of_an_identification_holds_the_truth(found):
    budget = nf.Uncertainty.from_identification(found, confidence=0.99, disturbance=2.0)
    budget.check(ur5())
    assert budget.payload[0] <= MASS <= budget.payload[1] and budget.payload_frame == "tool0"
    assert all(lo <= b <= hi for b, (lo, hi) in zip(VISCOUS, budget.viscous, strict=True))
    assert float(budget.disturbance) == 2.0
    assert budget.mass_scale == (1.0, 1.0)  # not identified: the nominal masses


def test_fields_given_override_the_identification(found):
    budget = nf.Uncertainty.from_identification(found, payload=(0.0, 3.0))
    assert budget.payload == (0.0, 3.0)
    with pytest.raises(BudgetError, match="unknown budget key"):
        nf.Uncertainty.from_identification(found, payload_mass=1.0)
    with pytest.raises(InvalidInputError, match="no 'parameters'"):
        nf.Uncertainty.from_identification({"budget": {}})


def test_the_joint_box_is_per_dof_with_continuous_joints_unbounded():
    """Kinova: nq = 9, nv = 6; its URDF's ranges (kinova.urdf) on the revolute joints 2, 3, 5."""
    import numpy as np

    kinova = nf.load_model(nf.example_robot_urdf("kinova"))
    lo, hi = nf.Uncertainty().q_box(kinova)
    assert lo.shape == hi.shape == (6,)
    assert np.isneginf(lo[[0, 3, 5]]).all() and np.isposinf(hi[[0, 3, 5]]).all()
    assert np.allclose(lo[[1, 2, 4]], [0.820304748437, 0.331612557879, 0.523598775598])
    assert np.allclose(hi[[1, 2, 4]], [5.46288055874, 5.95157274930, 5.75958653158])
    # a revolute joint without a range (lower = upper = 0 in the file): [-π, π], not [0, 0]
    pendulum = nf.load_model(nf.example_robot_urdf("double_pendulum_revolute"))
    assert np.allclose(nf.Uncertainty().q_box(pendulum), [[-np.pi] * 2, [np.pi] * 2])
    with pytest.raises(BudgetError, match="nv = 6 numbers"):
        nf.Uncertainty(q_range=([0.0] * 9, [1.0] * 9)).q_box(kinova)
