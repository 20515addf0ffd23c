"""The command line under bad input and faults: one line on stderr, a non-zero exit, no lost run.

Issue 10's catalogue for ``nftsmc-pin`` (docs/reliability.md): every case asserts the exit
code, that stderr is one line naming the culprit, and, where work was done, that it was kept.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import build_parser, main
from nftsmc_pin.exceptions import InvalidInputError, RunFailedError
from nftsmc_pin.sim.result import Result
from nftsmc_pin.study import Cost, tune
from nftsmc_pin.study.scenario import Scenario

CHECKOUT = Path(nf.__file__).resolve().parents[1]
URDF = str(nf.paper_urdf())
FAST = ["--duration", "0.05", "--quiet", "--no-figures"]


def one_line_error(capsys, args, code=2) -> str:
    """Run the CLI, check the exit code and that the error is one line on stderr; return it.

    Warnings (``nftsmc-pin: Category: ...``, one line each) may come before it.
    """
    assert main(args) == code
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if not line.startswith("nftsmc-pin: ")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Make any simulation fail loudly: the checks must come before the work."""
    def refuse(*_args, **_kwargs):
        raise AssertionError("the run started before the outputs were checked")

    monkeypatch.setattr(Scenario, "run", refuse)
    import nftsmc_pin.reproduction as reproduction

    monkeypatch.setattr(reproduction, "run_paper", refuse)


def small_study(tmp_path, extra: str = "") -> Path:
    path = tmp_path / "study.toml"
    path.write_text(f'urdf = "{URDF}"\nduration = 0.05\ndt = 1e-3\n{extra}\n'
                    "[sample.plant]\nmass_scale = [0.9, 1.1]\n")
    return path


# ----------------------------------------------------------------- gains and values

@pytest.mark.parametrize(("args", "names"), [
    (["simulate", "--urdf", URDF, "--gain", "bogus=1"], ["'bogus'", "k1", "rho", "K", "j"]),
    (["simulate", "--urdf", URDF, "--controller", "smc", "--gain", "Kp=1"], ["'Kp'", "lam", "phi"]),
    (["paper", "--gain", "SMC:bogus=1"], ["'bogus'", "lam", "phi"]),
])
def test_unknown_gain_names_the_known_ones(capsys, tmp_path, no_work, args, names):
    err = one_line_error(capsys, [*args, "--out", str(tmp_path), *FAST])
    for name in names:
        assert name in err


@pytest.mark.parametrize(("option", "pair", "key"), [
    ("--gain", "j=2.5", "j"),
    ("--disturbance", "random_seed=2.7", "random_seed"),
    ("--noise", "seed=1.5", "seed"),
])
def test_integer_values_are_not_truncated(capsys, tmp_path, no_work, option, pair, key):
    err = one_line_error(capsys, ["simulate", "--urdf", URDF, option, pair, "--out",
                                  str(tmp_path), *FAST])
    assert f"{option} {pair}: {key} must be an integer" in err


def test_integral_values_are_accepted(capsys, tmp_path):
    assert main(["simulate", "--urdf", URDF, "--gain", "j=4", "--disturbance", "random=0.1",
                 "--disturbance", "random_seed=3", "--json", "--out", str(tmp_path),
                 *FAST]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["settings"]["gains"]["j"] == 4
    assert summary["settings"]["scenario"]["disturbance"]["random_seed"] == 3


@pytest.mark.parametrize(("toml", "message"), [
    ("urdf = 5", "scenario 'urdf' must be the path of a URDF file (a string); got 5 (int)"),
    ('urdf = "URDF"\n[plant]\npayload = "heavy"',
     "scenario [plant] payload must be a number; got 'heavy' (str)"),
    ('urdf = "URDF"\n[plant]\npayload = [1.0, 2.0]', "scenario [plant] payload must be a number"),
    ('urdf = "URDF"\n[noise]\nq_std = 1e-3\nseed = -1',
     "scenario [noise] seed must be a non-negative integer (a seed); got -1 (int)"),
    ('urdf = "URDF"\n[disturbance]\nrandom = 1.0\nrandom_seed = 2.7',
     "scenario [disturbance] random_seed must be a non-negative integer"),
    ('urdf = "URDF"\nduration = "long"', "scenario 'duration' must be a positive number [s]"),
    ('urdf = "URDF"\ndt = -1e-3', "scenario 'dt' must be a positive number [s]"),
    ('urdf = "URDF"\nsubsteps = 2.5', "scenario 'substeps' must be an integer from 1 to 10000"),
    ('urdf = "URDF"\nlock_joints = 3', "scenario 'lock_joints' must be a list of joint names"),
    ('urdf = "URDF"\ncontroller = 1', "scenario 'controller' must be one of"),
    ('urdf = "URDF"\ninitial_error = "big"', "scenario 'initial_error' must be a number"),
    ('urdf = "URDF"\nactuator_limit = true', "scenario 'actuator_limit' must be 'urdf'"),
    ('urdf = "URDF"\n[gains]\nK = "strong"', "scenario [gains] K must be a number"),
    ('urdf = "URDF"\n[gains]\nj = 2.5', "scenario [gains] j must be an integer"),
    ('urdf = "URDF"\n[reference]\nkind = 3', "scenario [reference] kind must be a string"),
    ('urdf = "URDF"\nplant = 3', "scenario [plant] must be a table of keys"),
    ('urdf = "URDF"\n[disturbance]\nsine_frequency = 2.0', "sine_frequency belongs to 'sine'"),
])
def test_scenario_values_of_the_wrong_type_name_the_key(capsys, tmp_path, toml, message):
    path = tmp_path / "bad.toml"
    path.write_text(toml.replace('"URDF"', f'"{URDF}"'))
    err = one_line_error(capsys, ["simulate", "--scenario", str(path), "--out",
                                  str(tmp_path / "out"), *FAST])
    assert message in err


def test_scenario_type_checks_also_guard_the_api():
    with pytest.raises(InvalidInputError, match=r"\[plant\] payload must be a number"):
        Scenario(urdf=URDF, plant={"payload": "heavy"})
    with pytest.raises(InvalidInputError, match="'urdf' must be the path"):
        Scenario(urdf=None)
    assert Scenario(urdf=URDF, lock_joints="joint2").lock_joints == ["joint2"]


@pytest.mark.parametrize(("make", "message"), [
    (lambda d: d, "is a folder, not a TOML file"),
    (lambda d: CHECKOUT / "docs" / "images" / "paper_fig2_tracking_errors.png",
     "is not a text (UTF-8) TOML file"),
    (lambda d: d / "missing.toml", "file not found: "),
])
@pytest.mark.parametrize("command", [["simulate"], ["montecarlo"],
                                     ["tune", "--controller", "smc", "--bound", "K=1,2"]])
def test_a_scenario_that_is_not_a_toml_file(capsys, tmp_path, make, message, command):
    err = one_line_error(capsys, [*command, "--scenario", str(make(tmp_path)), "--out",
                                  str(tmp_path / "out"), "--quiet"])
    assert message in err


def test_a_negative_seed_option_is_a_usage_error(capsys, tmp_path):
    with pytest.raises(SystemExit) as caught:
        main(["montecarlo", "--scenario", str(small_study(tmp_path)), "--seed", "-1"])
    assert caught.value.code == 2
    assert "a seed is an integer >= 0; got '-1'" in capsys.readouterr().err


@pytest.mark.parametrize("args", [["simulate", "--dt", "-1"], ["paper", "--bogus"],
                                  ["montecarlo"], ["nosuchcommand"]])
def test_usage_errors_are_one_line(capsys, args):
    with pytest.raises(SystemExit) as caught:
        main(args)
    assert caught.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ": error: " in err and "--help)" in err


# ----------------------------------------------------------------- outputs

@pytest.mark.parametrize("command", ["simulate", "paper", "montecarlo", "tune"])
def test_out_that_is_a_file_is_refused_before_the_work(capsys, tmp_path, no_work, command):
    target = tmp_path / "taken"
    target.write_text("someone's file\n")
    args = {"simulate": ["simulate", "--urdf", URDF],
            "paper": ["paper"],
            "montecarlo": ["montecarlo", "--scenario", str(small_study(tmp_path))],
            "tune": ["tune", "--scenario", str(small_study(tmp_path)), "--controller", "smc",
                     "--bound", "K=1,20"]}[command]
    err = one_line_error(capsys, [*args, "--out", str(target), "--quiet"])
    assert f"--out {target}: is a file, not a folder" in err
    assert target.read_text() == "someone's file\n"


@pytest.mark.parametrize(("out", "message"), [
    ("/proc/nftsmc-pin-test/out", "cannot create the folder"),
    ("/proc/self", "cannot write in /proc/self"),
])
def test_out_that_cannot_be_created_or_written(capsys, no_work, out, message):
    err = one_line_error(capsys, ["simulate", "--urdf", URDF, "--out", out, *FAST])
    assert f"--out {out}: {message}" in err


def test_out_in_a_read_only_folder(capsys, tmp_path, no_work):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders; the /proc cases cover it")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        err = one_line_error(capsys, ["simulate", "--urdf", URDF, "--out",
                                      str(folder / "out"), *FAST])
    finally:
        folder.chmod(0o700)
    assert "cannot create the folder" in err


@pytest.mark.parametrize(("html", "message"), [
    (lambda d: d, "is a folder; give a file name"),
    (lambda d: d / "file.txt" / "run.html", "is a file, not a folder"),
])
def test_html_target_is_checked_before_the_work(capsys, tmp_path, no_work, html, message):
    (tmp_path / "file.txt").write_text("x")
    for command in (["simulate", "--urdf", URDF], ["paper"]):
        err = one_line_error(capsys, [*command, "--html", str(html(tmp_path)), "--out",
                                      str(tmp_path / "out"), *FAST])
        assert f"--html {html(tmp_path)}" in err and message in err


def test_html_without_meshcat_is_refused_before_the_run(capsys, tmp_path, no_work,
                                                         monkeypatch):
    monkeypatch.setitem(sys.modules, "meshcat", None)  # as on the base install
    for command in (["simulate", "--urdf", URDF], ["paper"]):
        err = one_line_error(capsys, [*command, "--html", str(tmp_path / "run.html"),
                                      "--out", str(tmp_path / "out"), *FAST])
        assert 'pip install "nftsmc-pin[viz]"' in err


def test_a_full_disk_is_one_line(capsys, tmp_path, monkeypatch):
    def full(self, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(Result, "save", full)
    err = one_line_error(capsys, ["simulate", "--urdf", URDF, "--out", str(tmp_path), *FAST])
    assert err == (f"nftsmc-pin simulate: error: No space left on device: "
                   f"{tmp_path / 'result.npz'}")


def test_a_full_device_for_html_is_one_line(capsys, tmp_path):
    pytest.importorskip("meshcat")
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full on this system")
    err = one_line_error(capsys, ["simulate", "--urdf", URDF, "--html", "/dev/full",
                                  "--out", str(tmp_path), *FAST])
    assert "No space left on device" in err
    assert (tmp_path / "result.npz").exists()  # the run itself was kept


# ----------------------------------------------------------------- failed work

def test_a_diverged_run_keeps_its_partial_result(capsys, tmp_path):
    err = one_line_error(capsys, ["simulate", "--urdf", URDF, "--controller",
                                  "computed_torque", "--gain", "kp=1e7", "--gain", "kd=1e4",
                                  "--duration", "1", "--quiet", "--out", str(tmp_path)], code=1)
    assert err.startswith("nftsmc-pin simulate: failed: simulation diverged at t = ")
    assert f"the run up to that instant is in {tmp_path / 'result.npz'}" in err
    partial = Result.load(tmp_path / "result.npz")
    assert 0 < len(partial.t) < 1000 and np.isfinite(partial.q).all()
    assert (tmp_path / "result.csv").read_text().count("\n") == len(partial.t) + 1


def test_a_diverged_paper_run_keeps_its_partial_result(capsys, tmp_path):
    err = one_line_error(capsys, ["paper", "--controllers", "SMC", "--gain", "SMC:K=1e9",
                                  "--gain", "SMC:phi=1e-6", "--dt", "1e-3", "--duration", "1",
                                  "--quiet", "--out", str(tmp_path)], code=1)
    assert "diverged" in err and str(tmp_path / "smc_diverged.npz") in err
    assert len(Result.load(tmp_path / "smc_diverged.npz").t) > 0


def test_a_study_whose_every_run_failed_exits_1(capsys, tmp_path):
    study = small_study(tmp_path, 'controller = "smc"\n[gains]\nK = -1.0')
    out = tmp_path / "out"
    assert main(["montecarlo", "--scenario", str(study), "--runs", "2", "--controllers",
                 "smc", "--engine", "serial", "--quiet", "--no-figures", "--out", str(out)]) == 1
    captured = capsys.readouterr()  # (serial: no engine notice, only the error's one line)
    assert captured.err.strip().splitlines() == [captured.err.strip()]
    assert "every one of the 2 runs failed" in captured.err and "K must satisfy" in captured.err
    assert (out / "table.csv").exists() and len((out / "runs.jsonl").read_text().splitlines()) == 3


def test_a_study_with_some_failed_runs_exits_0(capsys, tmp_path):
    study = small_study(tmp_path, 'controller = "smc"\n[gains]\nK = -1.0')
    assert main(["montecarlo", "--scenario", str(study), "--runs", "1", "--controllers",
                 "smc", "nftsmc", "--quiet", "--no-figures", "--out", str(tmp_path / "o")]) == 0
    assert "ok" in capsys.readouterr().out


@pytest.mark.parametrize("weight", ["-1", "nan", "inf"])
def test_tune_refuses_bad_weights(capsys, tmp_path, weight):
    with pytest.raises(SystemExit) as caught:
        main(["tune", "--scenario", str(small_study(tmp_path)), "--controller", "smc",
              "--bound", "K=1,20", "--weight-effort", weight])
    assert caught.value.code == 2
    assert f"a weight is a finite number >= 0; got '{weight}'" in capsys.readouterr().err


@pytest.mark.parametrize("weights", [{"effort": -1.0}, {"chattering": float("nan")},
                                     {"iae": float("inf")}, {"effort": "1"}, {"iae": True}])
def test_cost_refuses_bad_weights(weights):
    name = next(iter(weights))
    with pytest.raises(InvalidInputError, match=f"the weight {name} must be a finite number"):
        Cost(**weights)


def test_tune_whose_every_evaluation_fails_exits_1(capsys, tmp_path):
    err = one_line_error(capsys, ["tune", "--scenario", str(small_study(tmp_path)),
                                  "--controller", "smc", "--bound", "K=-2,-1", "--maxiter", "2",
                                  "--popsize", "2", "--scenarios", "1", "--quiet",
                                  "--out", str(tmp_path / "out")], code=1)
    assert "every one of the" in err and "runs inside the bounds failed" in err
    assert "no gains were found" in err and "K must satisfy K >= 0" in err
    assert "terminated successfully" not in err


def test_tune_reports_gains_inside_the_bounds_and_its_failures(tmp_path):
    """The paper's SMC K = 10 lies outside [2, 5]: the answer must not fall back to it."""
    result = tune("smc", small_study(tmp_path), {"K": (2.0, 5.0)}, n_scenarios=1,
                  maxiter=2, popsize=3)
    assert 2.0 <= result.gains["K"] <= 5.0
    assert result.runs == result.evaluations and result.failed_runs == 0
    with pytest.raises(RunFailedError, match="inside the bounds failed"):
        tune("smc", small_study(tmp_path), {"K": (-2.0, -1.0)}, n_scenarios=1, maxiter=1,
             popsize=2)


# ----------------------------------------------------------------- interruption

def test_ctrl_c_is_one_line_and_exit_130(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(CHECKOUT)}
    process = subprocess.Popen(
        [sys.executable, "-m", "nftsmc_pin.cli", "simulate", "--urdf", URDF, "--duration",
         "1000", "--dt", "1e-3", "--no-figures", "--out", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    first = process.stderr.readline()  # the first progress line: the run is under way
    assert "steps" in first, first
    time.sleep(0.3)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130
    lines = [line for line in err.splitlines() if "% of" not in line]
    assert lines == ["nftsmc-pin simulate: interrupted (Ctrl-C)"], err


def test_ctrl_c_in_a_study_says_how_to_resume(capsys, tmp_path, monkeypatch):
    import nftsmc_pin.cli.montecarlo as command

    def interrupted(*_args, **_kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(command, "monte_carlo", interrupted)
    out = tmp_path / "out"
    err = one_line_error(capsys, ["montecarlo", "--scenario", str(small_study(tmp_path)),
                                  "--quiet", "--out", str(out)], code=130)
    assert err == (f"nftsmc-pin montecarlo: interrupted (Ctrl-C); the finished runs are in "
                   f"{out}/runs.jsonl: continue with --resume")


# ----------------------------------------------------------------- messages

def test_warnings_print_once_per_cause_as_one_line(capsys, tmp_path):
    """SMC at phi = 0.001 and dt = 1e-3 is undersampled: the warning comes once."""
    assert main(["simulate", "--urdf", URDF, "--controller", "smc", "--gain", "phi=0.001",
                 "--out", str(tmp_path), *FAST]) == 0
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nftsmc-pin: DiscretizationWarning: SMC: ")


def test_tune_warnings_once_above_a_bar_that_finishes(capsys, tmp_path):
    """The starting gains (K = 10, phi = 0.001: dt K/phi = 10) are undersampled and no
    candidate; the candidates (K <= 1) are not: one warning, with its count."""
    study = small_study(tmp_path, 'controller = "smc"\n[gains]\nphi = 0.001')
    assert main(["tune", "--scenario", str(study), "--controller", "smc",
                 "--bound", "K=0.1,5", "--maxiter", "5", "--popsize", "3",
                 "--scenarios", "1", "--no-figures", "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.replace("\r", "\n").splitlines()
                if "DiscretizationWarning" in line]
    assert warnings[0].startswith("nftsmc-pin: DiscretizationWarning: SMC: dt K/phi = 10 ")
    assert warnings[0].endswith("[1 such warning(s) in the tuning's runs]")
    assert len(warnings) == 1
    bar = [line for line in err.replace("\r", "\n").splitlines() if "generations" in line]
    assert "100%" in bar[-1]


def test_every_option_has_help_and_its_default():
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices
    missing = []
    for name, sub in commands.items():
        for action in sub._actions:
            if action.dest == "help":
                continue
            text = sub.formatter_class(prog="x")._get_help_string(action)
            if not action.help:
                missing.append(f"{name} {action.option_strings or action.dest}: no help")
            elif (action.option_strings and not action.required and action.nargs != 0
                  and "default" not in text):
                missing.append(f"{name} {action.option_strings}: no default in {text!r}")
    assert not missing, missing


def test_info_resolves_example_robot_names(capsys):
    assert main(["info", "ur5"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == f"ur5: {nf.example_robot_urdf('ur5')}"
    assert "shoulder_pan_joint" in out
    err = one_line_error(capsys, ["info", "ur6"])
    assert err == ("nftsmc-pin info: error: URDF file not found: ur6, nor is it the name of a "
                   "robot of example-robot-data (close names: ur5, ur3; every name: nftsmc-pin "
                   "info --robots)")


def test_simulate_prints_a_table_with_units(capsys, tmp_path):
    assert main(["simulate", "--urdf", "ur5", "--out", str(tmp_path), *FAST]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "NFTSMC on ur5_robot.urdf: 0.05 s at dt = 0.001 s (50 steps)"
    assert out[1].split("  ")[0] == "joint"
    for unit in ("IAE [rad s]", "effort [N^2 m^2 s]", "peak |tau| [N m]", "from [s]"):
        assert unit in out[1]
    assert out[8].startswith("sum over joints")
    assert "None" not in "\n".join(out) and "[0." not in "\n".join(out)


def test_montecarlo_table_names_units_and_sums(capsys, tmp_path):
    assert main(["montecarlo", "--scenario", str(small_study(tmp_path)), "--runs", "2",
                 "--controllers", "smc", "--quiet", "--no-figures",
                 "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "sums over the joints" in out
    assert "[rad s]" in out and "[N^2 m^2 s]" in out


def test_simulate_takes_a_study_file_at_its_midpoints(capsys, tmp_path):
    study = CHECKOUT / "examples" / "data" / "paper_montecarlo.toml"
    assert main(["simulate", "--scenario", str(study), "--duration", "0.05", "--no-figures",
                 "--json", "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "is a study file: running its scenario with each [sample] range at its midpoint" \
        in captured.err
    scenario = json.loads(captured.out)["settings"]["scenario"]
    assert scenario["plant"]["mass_scale"] == 1.0 and scenario["disturbance"]["sine"] == 2.5


def test_paper_html_reports_where_the_files_are(capsys, tmp_path):
    pytest.importorskip("meshcat")
    elsewhere = tmp_path / "pages" / "arm.html"
    assert main(["paper", "--controllers", "SMC", "--dt", "1e-3", "--duration", "0.1",
                 "--quiet", "--no-figures", "--out", str(tmp_path / "out"),
                 "--html", str(elsewhere)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.endswith(f"; and {elsewhere}") and elsewhere.stat().st_size > 100_000


def test_a_reader_that_goes_away_is_not_an_error():
    """`nftsmc-pin info ur5 | head -1`: the closed pipe ends the command quietly, exit 0."""
    proc = subprocess.Popen([sys.executable, "-m", "nftsmc_pin.cli", "info",
                             str(nf.paper_urdf())], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # before the command prints anything: its first write breaks the pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert err == ""


# ----------------------------------------------------------------- files written whole

def _parts(folder: Path) -> list[str]:
    """The temporary files a write left behind (none may be)."""
    return [p.name for p in folder.rglob("*.part")]


def _full_disk_cases():
    """(args of a command writing into folder d, the file whose write fills the disk)."""
    study = ["--scenario", str(CHECKOUT / "tests" / "data" / "study_small.toml")]
    return [
        pytest.param(lambda d: ["simulate", "--urdf", URDF, *FAST, "--out", str(d)],
                     "result.csv", id="simulate-result.csv"),
        pytest.param(lambda d: ["simulate", "--urdf", URDF, *FAST, "--out", str(d)],
                     "summary.json", id="simulate-summary.json"),
        pytest.param(lambda d: ["simulate", "--urdf", URDF, "--duration", "0.05", "--quiet",
                                "--out", str(d)], "fig3_torques.png", id="simulate-figure"),
        pytest.param(lambda d: ["paper", "--controllers", "SMC", "--dt", "1e-3", *FAST,
                                "--out", str(d)], "smc.npz", id="paper-npz"),
        pytest.param(lambda d: ["design", "--urdf", URDF, "--controller", "smc", "--duration",
                                "0.5", "--out", str(d / "design.json")], "design.json",
                     id="design-json"),
        pytest.param(lambda d: ["tune", *study, "--controller", "smc", "--bound", "K=1,3",
                                "--maxiter", "1", "--popsize", "2", "--scenarios", "1",
                                "--quiet", "--no-figures", "--out", str(d)], "tune.json",
                     id="tune-json"),
        pytest.param(lambda d: ["montecarlo", *study, "--runs", "1", "--controllers", "smc",
                                "--engine", "serial", "--quiet", "--no-figures",
                                "--out", str(d)], "table.csv", id="montecarlo-table.csv"),
    ]


@pytest.mark.parametrize(("command", "name"), _full_disk_cases())
def test_a_full_disk_names_the_file_and_leaves_no_part_of_it(capsys, tmp_path, full_disk,
                                                             command, name):
    full_disk(name)
    out = tmp_path / "out"
    args = command(out)
    err = one_line_error(capsys, args)
    assert err == (f"nftsmc-pin {args[0]}: error: could not write {out / name}: "
                   "No space left on device")
    assert not (out / name).exists() and _parts(tmp_path) == []


def test_a_full_disk_for_the_html_page_names_it(capsys, tmp_path, full_disk):
    pytest.importorskip("meshcat")
    full_disk("arm.html")
    page = tmp_path / "arm.html"
    err = one_line_error(capsys, ["paper", "--controllers", "SMC", "--dt", "1e-3", *FAST,
                                  "--out", str(tmp_path / "out"), "--html", str(page)])
    assert err == f"nftsmc-pin paper: error: could not write {page}: No space left on device"
    assert not page.exists() and _parts(tmp_path) == []
    assert (tmp_path / "out" / "smc.npz").exists()  # the run itself was kept


# ----------------------------------------------------------------- outputs refused by name

@pytest.mark.parametrize("command", [
    ["simulate", "--urdf", URDF, *FAST], ["paper", *FAST],
    ["montecarlo", "--scenario", "study.toml", "--quiet"],
    ["tune", "--scenario", "study.toml", "--controller", "smc", "--bound", "K=1,3", "--quiet"]])
def test_an_empty_out_is_refused(capsys, tmp_path, monkeypatch, no_work, command):
    monkeypatch.chdir(tmp_path)
    small_study(tmp_path)
    err = one_line_error(capsys, [*command, "--out", ""])
    assert "--out '': an empty path (it would write into the current folder)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]  # nothing written


@pytest.mark.parametrize("args", [["design", "--urdf", URDF, "--out", ""],
                                  ["simulate", "--urdf", URDF, *FAST, "--html", ""]])
def test_an_empty_file_name_is_refused(capsys, tmp_path, monkeypatch, no_work, args):
    monkeypatch.chdir(tmp_path)
    option = args[-2]
    err = one_line_error(capsys, [*args, *([] if option == "--out" else ["--out", "o"])])
    assert f"{option} '': an empty path (it would write into the current folder); give a " \
           "file name" in err
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


def test_a_dangling_link_as_out_names_its_target(capsys, tmp_path, no_work):
    link = tmp_path / "results"
    link.symlink_to(tmp_path / "gone")
    for out in (link, link / "run"):
        err = one_line_error(capsys, ["simulate", "--urdf", URDF, *FAST, "--out", str(out)])
        assert err == (f"nftsmc-pin simulate: error: --out {out}: {link} is a dangling "
                       f"symbolic link (to {tmp_path / 'gone'}, which does not exist); create "
                       "its target, or give another path")
    err = one_line_error(capsys, ["design", "--urdf", URDF, "--out", str(link / "d.json")])
    assert "is a dangling symbolic link" in err


@pytest.mark.parametrize("resume", [[], ["--resume"]])
def test_runs_jsonl_that_is_a_folder_is_named_so(capsys, tmp_path, resume):
    (tmp_path / "out" / "runs.jsonl").mkdir(parents=True)
    err = one_line_error(capsys, ["montecarlo", "--scenario", str(small_study(tmp_path)),
                                  "--runs", "1", "--quiet", "--out", str(tmp_path / "out"),
                                  *resume])
    assert "runs.jsonl is a folder, not a study's results file" in err
    assert "resume=True" not in err and "exists" not in err


# ----------------------------------------------------------------- results never replaced

@pytest.mark.parametrize(("command", "marker"), [
    (["simulate", "--urdf", URDF, *FAST], "summary.json"),
    (["paper", "--dt", "1e-3", *FAST], "summary.json"),
    (["paper", "--dt", "1e-3", "--html", "arm.html", *FAST], "summary.json"),
    (["tune", "--scenario", "study.toml", "--controller", "smc", "--bound", "K=1,3",
      "--quiet"], "tune.json"),
])
def test_a_folder_holding_a_finished_result_is_refused(capsys, tmp_path, monkeypatch, no_work,
                                                       command, marker):
    monkeypatch.chdir(tmp_path)
    small_study(tmp_path)
    out = tmp_path / "results"
    out.mkdir()
    (out / marker).write_text("{}\n")
    err = one_line_error(capsys, [*command, "--out", str(out)])
    assert err == (f"nftsmc-pin {command[0]}: error: --out {out} holds a finished result "
                   f"({marker}); give another folder with --out OTHER, or replace it with "
                   "--overwrite")
    assert sorted(p.name for p in out.iterdir()) == [marker]
    assert (out / marker).read_text() == "{}\n"


def test_a_second_run_is_refused_and_overwrite_replaces_it(capsys, tmp_path):
    out = str(tmp_path / "out")
    assert main(["simulate", "--urdf", URDF, *FAST, "--out", out]) == 0
    first = {p.name: p.read_bytes() for p in Path(out).iterdir()}
    err = one_line_error(capsys, ["simulate", "--urdf", URDF, "--duration", "0.1", "--quiet",
                                  "--no-figures", "--out", out])
    assert f"--out {out} holds a finished result" in err
    assert {p.name: p.read_bytes() for p in Path(out).iterdir()} == first  # untouched
    assert main(["simulate", "--urdf", URDF, "--duration", "0.1", "--quiet", "--no-figures",
                 "--out", out, "--overwrite"]) == 0
    assert len(Result.load(Path(out) / "result.npz").t) == 100  # the second run's


def test_an_existing_file_is_refused_for_design_and_html(capsys, tmp_path, no_work):
    taken = tmp_path / "taken.json"
    taken.write_text("{}")
    for args, option in ((["design", "--urdf", URDF, "--out", str(taken)], "--out"),
                         (["simulate", "--urdf", URDF, *FAST, "--out", str(tmp_path / "o"),
                           "--html", str(taken)], "--html")):
        err = one_line_error(capsys, args)
        assert err.endswith(f"{option} {taken}: {taken} exists (a finished result); give another "
                            f"file with {option} OTHER, or replace it with --overwrite")
    assert taken.read_text() == "{}"


def test_a_second_study_names_the_three_ways_out(capsys, tmp_path):
    study = str(small_study(tmp_path))
    args = ["montecarlo", "--scenario", study, "--controllers", "smc", "--engine", "serial",
            "--quiet", "--no-figures", "--out", str(tmp_path / "out")]
    assert main([*args, "--runs", "2"]) == 0
    err = one_line_error(capsys, [*args, "--runs", "1"])
    assert err.endswith("holds a finished result (summary.json, runs.jsonl); give another "
                        "folder with --out OTHER, or replace it with --overwrite, or continue "
                        "its study with --resume")
    assert "resume=True" not in err
    assert main([*args, "--runs", "1", "--overwrite"]) == 0  # the study starts anew
    assert len((tmp_path / "out" / "runs.jsonl").read_text().splitlines()) == 1 + 1
    with pytest.raises(SystemExit) as caught:  # one or the other
        main([*args, "--resume", "--overwrite"])
    assert caught.value.code == 2
    assert "--overwrite: not allowed with argument --resume" in capsys.readouterr().err


# ----------------------------------------------------------------- the plant named

@pytest.mark.parametrize(("engine", "line", "integrator"), [
    ("pinocchio", "plant: our RK4 on Pinocchio, 1 step(s) per period", "RK4"),
    ("mujoco", "plant: MuJoCo, its RK4 integrator, 1 step(s) per period", "MuJoCo RK4")])
def test_paper_names_the_plant_it_ran(capsys, tmp_path, engine, line, integrator):
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    assert main(["paper", "--plant-engine", engine, "--controllers", "SMC", "--dt", "1e-3",
                 "--duration", "0.02", "--no-figures", "--out", str(tmp_path)]) == 0
    first = capsys.readouterr().err.splitlines()[0]
    assert first.endswith(f"({line})"), first
    settings = json.loads((tmp_path / "summary.json").read_text())["settings"]
    assert settings["plant_engine"] == engine and settings["integrator"] == integrator
    assert ("mujoco" in settings) == (engine == "mujoco")


# ----------------------------------------------------------------- Ctrl-C in the viewer

def test_ctrl_c_stops_the_viewer_with_exit_130(tmp_path):
    pytest.importorskip("meshcat")
    env = {**os.environ, "PYTHONPATH": str(CHECKOUT)}
    process = subprocess.Popen([sys.executable, "-m", "nftsmc_pin.cli", "view", URDF],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=env)
    try:
        first = process.stdout.readline()  # the viewer is up
        assert "meshcat viewer at" in first, process.stderr.read()
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert err.strip().splitlines()[-1] == "nftsmc-pin view: interrupted (Ctrl-C)"


class _Viewer:
    """A stand-in for the live viewer: ``wait`` is what waiting for a browser does."""

    url = "http://127.0.0.1:7000/static/"

    def __init__(self, wait):
        self.wait_for_browser = wait

    def __enter__(self):
        return self

    def __exit__(self, *_exc):
        return False


@pytest.mark.parametrize("stop", ["waiting for a browser", "serving after the replay"])
@pytest.mark.parametrize("command", [["paper", "--controllers", "SMC", "--dt", "1e-3"],
                                     ["simulate", "--urdf", URDF]])
def test_ctrl_c_in_a_live_replay_exits_130_with_the_results_kept(capsys, tmp_path, monkeypatch,
                                                                 command, stop):
    pytest.importorskip("meshcat")
    import types

    import nftsmc_pin.cli.view as cli_view
    import nftsmc_pin.viz.viewer as viewer

    def interrupted(*_args):
        raise KeyboardInterrupt

    wait = interrupted if stop == "waiting for a browser" else (lambda: None)
    monkeypatch.setattr(viewer, "show", lambda *a, **k: _Viewer(wait))
    monkeypatch.setattr(viewer, "replay", lambda *a, **k: None)
    monkeypatch.setattr(cli_view, "time", types.SimpleNamespace(sleep=interrupted))
    assert main([*command, *FAST, "--meshcat", "--out", str(tmp_path)]) == 130
    assert capsys.readouterr().err.strip().endswith(f"nftsmc-pin {command[0]}: interrupted "
                                                    "(Ctrl-C)")
    assert (tmp_path / "summary.json").exists()


@pytest.mark.parametrize("command", [
    ["simulate", "--scenario", "{fifo}"], ["montecarlo", "--scenario", "{fifo}"],
    ["tune", "--controller", "smc", "--bound", "K=1,2", "--scenario", "{fifo}"],
    ["simulate", "--urdf", URDF, "--gains-from", "{fifo}"],
    ["montecarlo", "--scenario", "{study}", "--gains-from", "{fifo}"]])
def test_a_fifo_input_is_refused_at_once(capsys, tmp_path, fifo, command):
    args = [part.format(fifo=fifo.path, study=small_study(tmp_path)) for part in command]
    err = fifo.call(lambda: one_line_error(capsys, [*args, "--out", str(tmp_path / "out"),
                                                    "--quiet"]))
    assert f"{fifo.path} is a FIFO (named pipe), not a regular file: refused" in err


def test_scenario_mujoco_options_and_urdf_torque_limit_run(capsys, tmp_path):
    pytest.importorskip("mujoco")
    scenario = tmp_path / "scenario.toml"
    scenario.write_text(f'urdf = "{URDF}"\nplant_engine = "mujoco"\n[mujoco]\ncontacts = false\n'
                        'joint_limits = true\ndamping = false\nintegrator = "Euler"\n')
    assert main(["simulate", "--scenario", str(scenario), "--gain", "torque_limit=urdf",
                 "--out", str(tmp_path / "out"), *FAST]) == 0
    settings = json.loads((tmp_path / "out" / "summary.json").read_text())["settings"]
    assert (settings["mujoco"]["integrator"], settings["mujoco"]["joint_limits"]) == ("Euler",
                                                                                      True)
    assert settings["scenario"]["gains"] == {"torque_limit": "urdf"}
    assert "Traceback" not in capsys.readouterr().err
