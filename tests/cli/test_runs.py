"""nftsmc-pin paper and nftsmc-pin simulate, end to end through the command line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import main
from nftsmc_pin.paper import TABLE_II
from nftsmc_pin.sim.metrics import metrics
from nftsmc_pin.sim.result import Result, read_csv

CHECKOUT = Path(nf.__file__).resolve().parents[1]


def run_json(capsys, args):
    assert main(args) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


def test_paper_json_structure(capsys, tmp_path):
    summary, err = run_json(capsys, ["paper", "--dt", "1e-3", "--duration", "2", "--json",
                                     "--no-figures", "--out", str(tmp_path)])
    assert set(summary) == {"settings", "paper", "controllers"}
    assert summary["paper"] == TABLE_II
    assert summary["settings"]["dt"] == 1e-3 and summary["settings"]["duration"] == 2.0
    assert summary["settings"]["q0"] == pytest.approx([math.pi / 3, math.pi / 3])
    assert list(summary["controllers"]) == ["NFTSMC", "TSMC", "SMC"]
    for name, row in summary["controllers"].items():
        for key in ("iae", "effort", "ise", "itae", "peak_torque", "rms_torque",
                    "torque_variation", "high_frequency_share", "convergence_time"):
            assert len(row[key]) == 2, (name, key)
        assert all(x > 0 for x in row["iae"] + row["effort"])
        assert row["ratio_to_paper"]["iae"] == pytest.approx(
            [ours / theirs for ours, theirs in zip(row["iae"], TABLE_II[name]["iae"], strict=True)])
    assert summary["controllers"]["TSMC"]["guard_share"] is not None
    assert "NFTSMC" in err  # progress on stderr
    assert (tmp_path / "summary.json").exists() and (tmp_path / "tsmc.npz").exists()


def test_paper_table_and_figures(capsys, tmp_path):
    assert main(["paper", "--dt", "1e-3", "--duration", "1", "--quiet", "--out",
                 str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Table II" in out and "ours/paper" in out
    table_end = out.splitlines().index(next(line for line in out.splitlines()
                                            if line.startswith("SMC ") and "effort" in line))
    assert "docs/reproduction.md" in out.splitlines()[table_end + 1]  # right after Table II
    for name in ("fig1_joint_angles", "fig2_tracking_errors", "fig3_torques",
                 "fig4_sliding_variables", "fig5_phase_portraits"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    saved = Result.load(tmp_path / "nftsmc.npz")
    assert saved.t.shape == (1000,) and saved.settings["controller"] == "NFTSMC"
    # the numbers the line after Table II speaks of, at this size (1 s at 1 kHz): pinned
    assert metrics(saved).iae == pytest.approx([0.14208242, 0.94750312], rel=1e-6)
    tsmc = metrics(Result.load(tmp_path / "tsmc.npz"))
    assert tsmc.effort == pytest.approx([3.3458622e5, 1.6370944e4], rel=1e-6)


@pytest.mark.slow
def test_paper_default_run(capsys, tmp_path, full_size):
    """The README's main job at its defaults (10 kHz); reduced to 2 s unless --full-size."""
    duration = "20" if full_size else "2"
    summary, _ = run_json(capsys, ["paper", "--duration", duration, "--json", "--no-figures",
                                   "--quiet", "--out", str(tmp_path)])
    assert summary["settings"]["dt"] == 1e-4
    if full_size:  # our measured values (docs/reproduction.md), to catch regressions
        smc = summary["controllers"]["SMC"]
        assert smc["iae"] == pytest.approx([0.2616, 1.102], rel=2e-3)
        assert summary["controllers"]["TSMC"]["iae"] == pytest.approx([0.0942, 0.5693],
                                                                      rel=2e-2)


@pytest.mark.parametrize(("args", "message"), [
    (["paper", "--gain", "PID:K=1"], "--gain takes CONTROLLER:NAME=VALUE"),
    (["paper", "--gain", "NFTSMC:K"], "--gain takes LAW:NAME=VALUE"),
    (["paper", "--gain", "NFTSMC:beta=3", "--duration", "0.01"], "beta must satisfy 1 < beta < 2"),
    (["simulate"], "simulate needs --urdf or a --scenario"),
    (["simulate", "--urdf", "urdf/two_link.urdf", "--controller", "computed_torque", "--gain",
      "hold_period=off"], "hold_period must be 'dt' (the run's control period), None or 'none'"),
    (["simulate", "--urdf", "missing.urdf"], "URDF file not found"),
    (["simulate", "--scenario", "missing.toml"], "scenario file not found"),
    (["simulate", "--urdf", "urdf/two_link.urdf", "--plant", "pay=1"],
     "unknown [plant] key(s) ['pay']"),
    (["simulate", "--urdf", "urdf/two_link.urdf", "--reference", "kind=spiral"],
     "unknown reference kind 'spiral'"),
    (["simulate", "--urdf", "urdf/two_link.urdf", "--controller", "pid"],
     "unknown controller 'pid'; choose from nftsmc, smc, tsmc, computed_torque"),
])
def test_cli_errors_exit_2_with_a_message(capsys, tmp_path, args, message):
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert message in capsys.readouterr().err


def test_gain_hold_period_none_is_the_plain_computed_torque(capsys, tmp_path):
    for value, expected in (("none", None), ("dt", 1e-3)):
        summary, _ = run_json(capsys, ["simulate", "--urdf", "urdf/two_link.urdf",
                                       "--controller", "computed_torque", "--gain",
                                       f"hold_period={value}", "--duration", "0.01", "--json",
                                       "--quiet", "--no-figures", "--overwrite", "--out",
                                       str(tmp_path)])
        assert summary["settings"]["hold_period"] == expected, value


@pytest.mark.parametrize("args", [["paper", "--dt", "-1"], ["paper", "--substeps", "0"],
                                  ["paper", "--controllers", "PID"]])
def test_argument_errors_are_usage_errors(capsys, args):
    with pytest.raises(SystemExit) as caught:
        main(args)
    assert caught.value.code == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize(("robot", "extra"), [
    ("ur5", ["--controller", "nftsmc", "--gain", "K=5", "--plant", "payload=2.0",
             "--friction", "viscous=0.5", "--disturbance", "sine=2", "--noise", "q_std=1e-5"]),
    ("panda", ["--lock", "panda_finger_joint1", "--lock", "panda_finger_joint2",
               "--controller", "tsmc", "--plant", "mass_scale=1.2", "--dt", "5e-4"]),
])
def test_simulate_on_example_robots(capsys, tmp_path, robot, extra):
    urdf = str(nf.example_robot_urdf(robot))
    summary, _ = run_json(capsys, ["simulate", "--urdf", urdf, "--duration", "1", "--json",
                                   "--quiet", "--no-figures", "--out", str(tmp_path), *extra])
    iae = summary["metrics"]["iae"]
    assert len(iae) == (6 if robot == "ur5" else 7)
    assert all(math.isfinite(x) for x in iae)
    assert summary["settings"]["scenario"]["urdf"] == urdf
    table = read_csv(tmp_path / "result.csv")  # its columns named after the URDF's joints
    joint = "elbow_joint" if robot == "ur5" else "panda_joint4"
    assert joint in table["dof_names"] and len(table["dof_names"]) == len(iae)
    assert table["tau"].shape[1] == len(iae) == table["v"].shape[1]


def test_simulate_from_a_scenario_file(capsys, tmp_path):
    scenario = tmp_path / "arm.toml"
    scenario.write_text(f"""
urdf = "{nf.paper_urdf()}"
controller = "smc"
duration = 1.0
dt = 1e-3
initial_error = [0.2, -0.1]
[reference]
kind = "quintic"
start = 0.0
goal = [0.5, -0.5]
move_time = 0.8
[plant]
payload = 1.0
[disturbance]
step = 1.0
step_time = 0.5
""")
    out = tmp_path / "out"
    summary, _ = run_json(capsys, ["simulate", "--scenario", str(scenario), "--gain", "K=20",
                                   "--json", "--quiet", "--out", str(out)])
    assert summary["settings"]["controller"] == "SMC"
    assert summary["settings"]["gains"]["K"] == [20.0, 20.0]  # the option wins over the file
    assert (out / "fig1_joint_angles.png").exists()


def test_simulate_on_continuous_joints_draws_angles(capsys, tmp_path):
    urdf = str(nf.example_robot_urdf("double_pendulum"))
    assert main(["simulate", "--urdf", urdf, "--duration", "0.5", "--quiet",
                 "--out", str(tmp_path)]) == 0
    assert "IAE [rad s]" in capsys.readouterr().out
    assert (tmp_path / "fig1_joint_angles.png").exists()


def test_readme_opens_with_the_two_commands():
    readme = (CHECKOUT / "README.md").read_text()
    ci = (CHECKOUT / ".ci" / "run").read_text()
    commands = [line for line in readme.splitlines() if line.startswith("python3 -m venv")]
    assert len(commands) >= 2
    assert commands[0].endswith("nftsmc-pin paper")
    test_command = commands[1].split("&& ", 2)[-1]  # after creating and activating the venv
    assert test_command in ci


def test_paper_and_simulate_write_html_animations(capsys, tmp_path):
    pytest.importorskip("meshcat")
    assert main(["paper", "--dt", "1e-3", "--duration", "0.5", "--controllers", "NFTSMC",
                 "SMC", "--no-figures", "--quiet", "--out", str(tmp_path),
                 "--html", str(tmp_path / "arm.html")]) == 0
    for name in ("nftsmc", "smc"):
        page = (tmp_path / f"arm_{name}.html").read_text()
        assert "<html" in page.lower() and len(page) > 100_000
    capsys.readouterr()
    urdf = str(nf.example_robot_urdf("double_pendulum"))
    summary, _ = run_json(capsys, ["simulate", "--urdf", urdf, "--duration", "0.2", "--json",
                                   "--quiet", "--no-figures", "--out", str(tmp_path / "sim"),
                                   "--html", str(tmp_path / "pendulum.html")])
    assert summary["metrics"]["iae"] and (tmp_path / "pendulum.html").stat().st_size > 100_000


def test_view_serves_until_interrupted(capsys, monkeypatch):
    pytest.importorskip("meshcat")
    import nftsmc_pin.cli.view as cli_view

    monkeypatch.setattr(cli_view, "serve_until_interrupted", lambda: None)  # returns at once
    assert main(["view", str(nf.paper_urdf()), "--q", "0.5,-0.5"]) == 0
    assert "meshcat viewer at http://127.0.0.1:" in capsys.readouterr().out
    assert main(["view", str(nf.paper_urdf()), "--q", "1,2,3"]) == 2
    assert "q" in capsys.readouterr().err
