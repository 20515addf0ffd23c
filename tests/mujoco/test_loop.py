"""The MuJoCo loop's automatic step: enough MuJoCo steps per period for the Coulomb friction.

The reference is the same plant at many more steps per period than the automatic choice
(where the run no longer changes), and a run at one step per period, which must differ.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("mujoco")

import nftsmc_pin as nf
from nftsmc_pin.exceptions import ModelWarning
from nftsmc_pin.mujoco.loop import FRICTION_SUBSTEPS
from nftsmc_pin.mujoco.plant import MujocoPlant
from nftsmc_pin.sim.disturbance import Friction


@pytest.fixture(scope="module")
def ur5():
    plant = MujocoPlant(nf.example_robot_urdf("ur5"))
    reference = nf.default_reference(plant.model)
    q_ref, v_ref, _ = reference.sample(plant.model, np.array([0.0]))
    return plant, nf.ComputedTorque(plant.model), reference, q_ref[0] + 0.05, v_ref[0]


def test_the_automatic_step_resolves_the_coulomb_friction(ur5):
    plant, law, reference, q0, v0 = ur5
    friction = Friction(coulomb=0.3, smoothing=1e-3)  # stiff on the UR5's wrist at h = 1 ms
    runs = {}
    for substeps in (None, 1, 64):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            runs[substeps] = nf.simulate(plant, law, reference, q0, v0, 0.3, 1e-3,
                                         substeps=substeps, friction=friction)
    automatic = runs[None].settings
    assert automatic["substeps_reason"] == "automatic"
    assert automatic["hold_period"] == law.hold_period == 1e-3  # computed torque's hold
    assert 1 < automatic["substeps"] < 64
    assert automatic["mujoco"]["step"] == pytest.approx(1e-3 / automatic["substeps"])
    assert np.abs(runs[None].q - runs[64].q).max() < 1e-7
    assert np.abs(runs[1].q - runs[64].q).max() > 1e-4  # one step per period is wrong


def test_a_friction_too_stiff_to_resolve_is_said_in_one_line(ur5):
    plant, law, reference, q0, v0 = ur5
    with pytest.warns(ModelWarning) as caught:
        run = nf.simulate(plant, law, reference, q0, v0, 0.01, 1e-3,
                          friction=Friction(coulomb=0.3, smoothing=1e-5))
    message = str(caught[0].message)
    assert caught[0].filename == __file__  # said at the user's line
    assert f"more than the {FRICTION_SUBSTEPS}" in message and "\n" not in message
    needed = int(message.split("substeps=")[1].split()[0])
    assert needed > FRICTION_SUBSTEPS and f"--substeps {needed}" in message
    assert run.settings["substeps"] == 1
