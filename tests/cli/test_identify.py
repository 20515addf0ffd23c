"""``nftsmc-pin identify`` on a robot's CSV log, and ``design --budget`` on what it wrote."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import main
from nftsmc_pin.model.dynamics import dof_names
from tests.identification._runs import MASS, SMOOTHING, VISCOUS, noisy, ours, ur5


def write_csv(path, log, names):
    with open(path, "w", newline="") as stream:  # plain code, as a robot's logger would
        writer = csv.writer(stream)
        writer.writerow(["t", *[f"{k}.{j}" for k in ("q", "v", "tau") for j in names]])
        for k in range(len(log.t)):
            writer.writerow([log.t[k], *log.q[k], *log.v[k], *log.tau[k]])
    return path


@pytest.fixture(scope="module")
def budget(tmp_path_factory):
    folder = tmp_path_factory.mktemp("identify")
    log = write_csv(folder / "run.csv", noisy(ours(), 1), dof_names(ur5()))
    out = folder / "budget.json"
    code = main(["identify", "--urdf", "ur5", "--log", str(log), "--payload-frame", "tool0",
                 "--friction", "--smoothing", str(SMOOTHING), "--out", str(out), "--json"])
    assert code == 0
    return out


def test_identify_writes_the_estimates_and_their_budget(budget):
    data = json.loads(budget.read_text())
    assert data["payload"]["mass"] == pytest.approx(MASS, rel=0.02)
    lo, hi = data["payload"]["interval"]
    assert lo <= MASS <= hi and len(data["payload"]["com"]) == 3
    assert np.allclose(data["friction"]["viscous"], VISCOUS, rtol=0.1)
    assert len(data["friction"]["coulomb_interval"]) == 6
    assert data["budget"]["payload_frame"] == "tool0"
    assert data["budget"]["payload"][0] <= MASS <= data["budget"]["payload"][1]


def test_identify_prints_its_estimates(budget, capsys, tmp_path):
    code = main(["identify", "--urdf", "ur5", "--log", str(budget.parent / "run.csv"),
                 "--payload-frame", "tool0", "--out", str(tmp_path / "b.json")])
    out = capsys.readouterr().out
    assert code == 0 and "payload at tool0: mass" in out and "friction not identified" in out


def test_identify_refuses_what_the_log_cannot_tell(tmp_path, capsys):
    model = nf.load_model(nf.paper_urdf())
    reference = nf.ExcitationReference.inside(model, 0.5, 2.0, 3, 0)
    q0, v0, _ = reference.at(model, 0.0)
    run = nf.simulate(model, nf.ComputedTorque(model), reference, q0, v0, 1.0, 1e-3)
    path = run.save(tmp_path / "run.npz")
    code = main(["identify", "--urdf", str(nf.paper_urdf()), "--log", str(path),
                 "--payload-frame", "ee_link", "--out", str(tmp_path / "b.json")])
    err = capsys.readouterr().err
    assert code == 2 and "offset is not identifiable" in err and not (tmp_path / "b.json").exists()
    assert main(["identify", "--urdf", "ur5", "--log", str(path), "--out",
                 str(tmp_path / "c.json")]) == 2
    assert "give --payload-frame, --friction or --mass-scale" in capsys.readouterr().err


def test_design_takes_the_budget_and_options_override_it(tmp_path, capsys):
    """A friction-only identification on the paper's arm, designed for with a disturbance."""
    arm = str(nf.paper_urdf())
    model = nf.load_model(arm)
    reference = nf.ExcitationReference.inside(model, 0.5, 2.0, 3, 0)
    q0, v0, _ = reference.at(model, 0.0)
    friction = nf.Friction(viscous=[0.5, 0.3], coulomb=[0.4, 0.2], smoothing=1e-2)
    run = nf.simulate(model, nf.ComputedTorque(model), reference, q0, v0, 2.0, 1e-3,
                      friction=friction)
    budget = tmp_path / "budget.json"
    assert main(["identify", "--urdf", arm, "--log", str(run.save(tmp_path / "run.npz")),
                 "--friction", "--smoothing", "1e-2", "--out", str(budget), "--json"]) == 0
    identified = json.loads(budget.read_text())["budget"]
    out = tmp_path / "design.json"
    assert main(["design", "--urdf", arm, "--controller", "smc", "--budget", str(budget),
                 "--disturbance", "1", "--duration", "1", "--out", str(out), "--json"]) == 0
    designed = json.loads(out.read_text())["budget"]
    assert designed["viscous"] == identified["viscous"] and designed["disturbance"] == 1.0
    lo, hi = designed["viscous"][0]
    assert lo <= 0.5 <= hi
    capsys.readouterr()
    assert main(["design", "--urdf", "ur5", "--budget", str(budget), "--out",
                 str(tmp_path / "other.json")]) == 2
    assert "was identified on 'two_link'" in capsys.readouterr().err


@pytest.mark.parametrize("option, value, words", [
    ("--widen", "0.5", "argument --widen: must be a number >= 1; got '0.5'"),
    ("--widen", "nan", "argument --widen: must be a number >= 1; got 'nan'"),
    ("--confidence", "1.5", "argument --confidence: must be between 0.5 and 0.9999")])
def test_identify_checks_widen_and_confidence_before_the_fit(budget, option, value, words,
                                                             capsys, tmp_path, monkeypatch):
    import nftsmc_pin.cli.identify as command

    monkeypatch.setattr(command, "identify", lambda *a, **k: pytest.fail("fitted"))
    with pytest.raises(SystemExit) as stop:
        main(["identify", "--urdf", "ur5", "--log", str(budget.parent / "run.csv"),
              "--payload-frame", "tool0", option, value, "--out", str(tmp_path / "b.json")])
    assert stop.value.code == 2 and words in capsys.readouterr().err


def test_design_names_the_budget_file_and_refuses_one_of_other_joints(budget, tmp_path, capsys):
    data = json.loads(budget.read_text())
    data["budget"]["payload"] = [2.0, 1.0]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    args = ["design", "--urdf", "ur5", "--controller", "smc", "--duration", "0.2", "--out"]
    assert main([*args, str(tmp_path / "d.json"), "--budget", str(bad)]) == 2
    assert f"--budget {bad}" in capsys.readouterr().err
    assert main([*args, str(tmp_path / "e.json"), "--budget", str(budget), "--lock",
                 "wrist_3_joint"]) == 2
    assert "give the same --lock" in capsys.readouterr().err
