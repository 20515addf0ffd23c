"""Scenario files name their robot as the command line does: a file, or a robot's name; every
run of a study follows the nominal robot's reference."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.exceptions import ReferenceWarning, URDFNotFoundError
from nftsmc_pin.study.scenario import Scenario


def test_a_robot_name_in_a_scenario_file_is_that_robot(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text('urdf = "ur10"\nduration = 0.01\n')
    scenario = Scenario.from_toml(path)
    assert scenario.urdf == str(nf.example_robot_urdf("ur10"))
    assert scenario.nominal_model().nv == 6
    alias = Scenario.from_dict({"urdf": "asr_twodof"})
    assert alias.urdf == str(nf.example_robot_urdf("twodofs"))


def test_a_file_beside_the_scenario_wins_over_a_name(tmp_path):
    (tmp_path / "ur10").write_text(nf.paper_urdf().read_text())
    path = tmp_path / "arm.toml"
    path.write_text('urdf = "ur10"\n')
    assert Scenario.from_toml(path).urdf == str(tmp_path / "ur10")


def test_an_unknown_name_in_a_scenario_file_lists_close_ones(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text('urdf = "ur11"\n')
    with pytest.raises(URDFNotFoundError, match=r"ur11, .*close names: ur10; every name: "
                                                r"nftsmc-pin info --robots"):
        Scenario.from_toml(path)


def test_torque_limit_urdf_is_a_scenario_gain(tmp_path):
    path = tmp_path / "scenario.toml"
    path.write_text(f'urdf = "{nf.paper_urdf()}"\n[gains]\ntorque_limit = "urdf"\n')
    scenario = Scenario.from_toml(path)
    controller = scenario.make_controller(scenario.nominal_model())
    assert controller.torque_limit.tolist() == [200.0, 100.0]  # the URDF's effort limits
    path.write_text(f'urdf = "{nf.paper_urdf()}"\n[gains]\ntorque_limit = "max"\n')
    scenario = Scenario.from_toml(path)
    with pytest.raises(nf.InvalidGainError, match=r"torque_limit must be None, 'urdf' or "
                       r"positive numbers; got 'max'"):
        scenario.make_controller(scenario.nominal_model())


def test_every_run_of_a_study_follows_the_nominal_robots_reference():
    """The default reference moves for effort (talos_left_arm's does), fitted on the nominal
    robot: a heavier plant of the study's sample follows the same one (the batched engine
    runs a chunk on one reference)."""
    scenario = Scenario(urdf=str(nf.example_robot_urdf("talos_left_arm")),
                        lock_joints=["gripper_left_joint"],
                        controller="computed_torque")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReferenceWarning)
        light = scenario.prepare().reference
        heavy = replace(scenario, plant={"mass_scale": 1.05}).prepare().reference
    assert np.any(light.offset != 0.0)  # moved for effort
    np.testing.assert_array_equal(light.offset, heavy.offset)
    np.testing.assert_array_equal(light.amplitude, heavy.amplitude)


def test_hold_period_dt_or_none_is_a_scenario_gain(tmp_path):
    # TOML has no null: "none" (any case) is computed torque's plain law, "dt" the default
    path = tmp_path / "scenario.toml"
    for text, expected in (('"none"', None), ('"None"', None), ('"dt"', 1e-3), ("2e-3", 2e-3)):
        path.write_text(f'urdf = "{nf.paper_urdf()}"\ncontroller = "computed_torque"\n'
                        f"[gains]\nhold_period = {text}\n")
        scenario = Scenario.from_toml(path)
        law = scenario.make_controller(scenario.nominal_model())
        law.use_period(scenario.dt)  # (what a run does)
        assert law.hold_period == expected, text
    path.write_text(f'urdf = "{nf.paper_urdf()}"\ncontroller = "computed_torque"\n'
                    '[gains]\nhold_period = "off"\n')
    scenario = Scenario.from_toml(path)
    with pytest.raises(nf.InvalidInputError, match=r"hold_period must be 'dt' \(the run's "
                       r"control period\), None or 'none' \(the plain law\) .*got 'off'"):
        scenario.make_controller(scenario.nominal_model())
