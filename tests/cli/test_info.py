"""``nftsmc-pin info``: robots by name, and ``--robots``, the list of them."""

from __future__ import annotations

import json

import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import main
from nftsmc_pin.model import robots


def _listing(capsys) -> list[str]:
    assert main(["info", "--robots"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return captured.out.splitlines()


def test_robots_lists_the_arms_first_then_the_others_one_line_each(capsys):
    lines = _listing(capsys)
    arms_at = next(i for i, line in enumerate(lines) if line.startswith("fixed-base arms"))
    others_at = next(i for i, line in enumerate(lines) if line.startswith("not arms"))
    arms = [line.split() for line in lines[arms_at + 1:others_at]]
    others = [line.split(maxsplit=1) for line in lines[others_at + 1:]]
    assert len(arms) + len(others) == len(robots.catalog())
    assert f"{len(arms)}" in lines[arms_at] and f"{len(others)}" in lines[others_at]
    by_name = {row[0]: row for row in arms}
    assert by_name["ur5"][1:4] == ["6", "joints", "ur_description/urdf/ur5_robot.urdf"]
    assert by_name["xarm7"][1] == "7" and by_name["z1"][1] == "7"
    assert by_name["twodofs"][-2:] == ["(also", "asr_twodof)"]
    for name, row in by_name.items():  # each arm's file, inside the package's folder
        assert (robots.example_robot_data_dir() / row[3]) == robots.robot_urdf(name)
    reasons = dict(others)
    assert reasons["solo12"] == "floating base (legged robot)"
    assert reasons["talos_reduced"].startswith("floating base (humanoid)")
    assert reasons["panda"].startswith("refused: joint 'panda_finger_joint2' mimics")
    assert reasons["panda"].endswith("lock it (--lock panda_finger_joint2)")
    assert reasons["ur3_empty"].startswith("refused: not a valid URDF model")
    assert "solo12" not in by_name and "panda" not in by_name
    assert [row[0] for row in arms] == robots.robot_names(kind="arm")


def test_robots_json_is_a_list_of_every_robot(capsys):
    assert main(["info", "--robots", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert [entry["name"] for entry in table] == robots.robot_names()
    entry = {e["name"]: e for e in table}
    assert entry["ur5"] == {"name": "ur5", "kind": "arm", "base": "fixed", "what": "", "nv": 6,
                            "path": str(nf.example_robot_urdf("ur5")), "aliases": [],
                            "refusal": None}
    assert entry["go1"]["kind"] == "floating" and entry["go1"]["base"] == "floating"
    assert entry["panda"]["kind"] == "refused" and "Lock it" in entry["panda"]["refusal"]
    assert entry["solo"]["aliases"] == ["solo8"]


@pytest.mark.parametrize(("args", "words"), [
    (["info"], "info needs a URDF"),
    (["info", "ur5", "--robots"], "give it no URDF"),
    (["info", "ur5", "--json"], "--json goes with --robots"),
    (["info", "ur11"], "URDF file not found: ur11, nor is it the name of a robot of "
                       "example-robot-data (close names: ur10; every name: nftsmc-pin info "
                       "--robots)"),
])
def test_info_refuses_what_it_cannot_do_in_one_line(capsys, args, words):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err
    assert "nftsmc-pin info --robots" in err or args[-1] != "ur11"


def test_info_takes_every_name_and_alias(capsys):
    assert main(["info", "ur10"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"ur10: {robots.robot_urdf('ur10')}"
    assert main(["info", "asr_twodof"]) == 0
    assert "nq = 2, nv = 2" in capsys.readouterr().out


def test_info_of_a_floating_robot_says_its_base_is_pinned(capsys):
    assert main(["info", "go2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1] == ("note: go2 is a legged robot whose base is not fixed; this model pins "
                      "its root link to the world")
    assert main(["info", "ur5"]) == 0
    assert "note:" not in capsys.readouterr().out
