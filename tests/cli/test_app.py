"""The nftsmc-pin command line."""

from __future__ import annotations

import shutil
import subprocess

import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import build_parser, main


def test_info_on_the_paper_arm(capsys):
    assert main(["info", str(nf.paper_urdf())]) == 0
    out = capsys.readouterr().out
    assert "nq = 2, nv = 2" in out
    rows = {line.split()[0]: line.split() for line in out.splitlines() if line.startswith("joint")}
    assert rows["joint1"][1:4] == ["revolute", "1", "1"]
    assert rows["joint1"][-2:] == ["200", "6"]  # effort [N m], mass [kg]
    assert rows["joint2"][-2:] == ["100", "4"]
    assert "total 10 kg" in out


def test_info_shows_missing_limits_as_unlimited(capsys):
    assert main(["info", str(nf.example_robot_urdf("double_pendulum"))]) == 0
    out = capsys.readouterr().out
    joint_rows = [line for line in out.splitlines() if line.startswith("joint1")]
    assert joint_rows[0].split()[1:8] == ["continuous", "2", "1", "unlimited", "unlimited",
                                          "unlimited", "0.26703"]


def test_info_locks_joints(capsys):
    path = str(nf.example_robot_urdf("panda"))
    assert main(["info", path, "--lock", "panda_finger_joint1", "--lock",
                 "panda_finger_joint2"]) == 0
    out = capsys.readouterr().out
    assert "nq = 7, nv = 7" in out and "finger" not in out


@pytest.mark.parametrize(("args", "message"), [
    (["info", "no/such.urdf"], "nftsmc-pin info: error: URDF file not found: no/such.urdf"),
    (["info", "README.md"], "malformed XML"),
])
def test_info_errors_exit_2_with_a_message(capsys, args, message):
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_no_command_prints_help(capsys):
    assert main([]) == 0
    assert "info" in capsys.readouterr().out


def test_installed_console_script():
    script = shutil.which("nftsmc-pin")
    assert script, "the nftsmc-pin console script is not on PATH: is the package installed?"
    result = subprocess.run([script, "info", str(nf.paper_urdf())], capture_output=True,
                            text=True, check=True)
    assert "joint2" in result.stdout
    version = subprocess.run([script, "--version"], capture_output=True, text=True, check=True)
    assert nf.__version__ in version.stdout


def test_every_command_is_a_module_with_add_and_run():
    """docs/architecture.md, "add a command": a module of nftsmc_pin.cli, listed in COMMANDS."""
    from nftsmc_pin.cli import app

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == [module.__name__.rsplit(".", 1)[1] for module in app.COMMANDS]
    for module in app.COMMANDS:
        assert callable(module.add) and callable(module.run), module.__name__
        name = module.__name__.rsplit(".", 1)[1]
        assert sub.choices[name].get_default("handler") is module.run
