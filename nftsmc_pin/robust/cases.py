"""The three robots the design is documented and tested on, each with a budget and a reference.

* ``paper``: the paper's 2-link arm (Table I), its reference (eq. 25), masses ±20 %, a
  0-1 kg payload at the tip and 1 N m of external torque per joint;
* ``ur5``: a UR5 carrying 0-2 kg at ``tool0``, masses ±10 %, 0.5 N m on the three large
  joints and 0.05 N m on the wrist, 0.2 rad sinusoids around the arm's home pose;
* ``panda``: a Panda with its fingers locked, 0-0.5 kg at ``panda_hand_tcp``, masses ±10 %,
  0.5 N m on joints 1-4 and 0.02 N m on 5-7, 0.2 rad sinusoids around its ready pose.

The robots other than the paper's need example-robot-data (the ``test`` extra).
"""

from __future__ import annotations

import math

import numpy as np

from ..exceptions import InvalidInputError
from ..sim.reference import SinusoidReference
from .budget import Uncertainty

CASES = ("paper", "ur5", "panda")

UR5_HOME = [0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0]
PANDA_READY = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]


def _sinusoids(center) -> SinusoidReference:
    nv = len(center)
    return SinusoidReference(offset=np.asarray(center), amplitude=0.2, frequency=0.25,
                             phase=np.linspace(0.0, math.pi, nv, endpoint=False))


def case(name: str):
    """(model, budget, reference) of one of :data:`CASES`."""
    from .. import example_robot_urdf, load_model, paper_urdf
    from ..paper import eq25_reference

    if name == "paper":
        budget = Uncertainty(mass_scale=(0.8, 1.2), payload=(0.0, 1.0), payload_frame="ee_link",
                             disturbance=1.0)
        return load_model(paper_urdf()), budget, eq25_reference()
    if name == "ur5":
        budget = Uncertainty(mass_scale=(0.9, 1.1), payload=(0.0, 2.0), payload_frame="tool0",
                             disturbance=[0.5, 0.5, 0.5, 0.05, 0.05, 0.05])
        return load_model(example_robot_urdf("ur5")), budget, _sinusoids(UR5_HOME)
    if name == "panda":
        model = load_model(example_robot_urdf("panda"),
                           lock_joints=("panda_finger_joint1", "panda_finger_joint2"))
        budget = Uncertainty(mass_scale=(0.9, 1.1), payload=(0.0, 0.5),
                             payload_frame="panda_hand_tcp",
                             disturbance=[0.5, 0.5, 0.5, 0.5, 0.02, 0.02, 0.02])
        return model, budget, _sinusoids(PANDA_READY)
    raise InvalidInputError(f"case: name must be one of {CASES}; got {name!r}")
