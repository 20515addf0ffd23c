"""``nftsmc-pin tune``: the sampled-data limit and the gains on a bound, in the text and the
JSON output; bounds with no admissible point refused in one line; the default cost in --help."""

from __future__ import annotations

import json

import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli import main

URDF = str(nf.paper_urdf())
SMALL = ["--maxiter", "2", "--popsize", "3", "--scenarios", "1", "--quiet", "--no-figures"]


def study(tmp_path, gains: str = "") -> str:
    """The paper's arm for 0.2 s at dt = 1 ms, a sampled initial error; SMC with ``gains``."""
    path = tmp_path / "study.toml"
    path.write_text(f'urdf = "{URDF}"\nduration = 0.2\ndt = 1e-3\ncontroller = "smc"\n'
                    f"[gains]\n{gains}\n[sample]\ninitial_error = [-0.1, 0.1]\n")
    return str(path)


def test_the_limit_and_a_gain_on_its_bound_are_printed(capsys, tmp_path):
    """The start K = 3 on the upper bound of 1..3 wins (IAE falls with K)."""
    assert main(["tune", "--scenario", study(tmp_path, "K = 3.0"), "--controller", "smc",
                 "--bound", "K=1,3", *SMALL, "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    assert ("  sampled-data limit: every candidate kept dt K/phi <= 1 (unstable from 2); the "
            "tuned gains give 0.5\n") in captured.out
    assert "  K = 3 sits on the upper bound of its range 1..3: widen it\n" in captured.out
    assert "DiscretizationWarning" not in captured.err
    report = json.loads((tmp_path / "out" / "tune.json").read_text())
    assert report["sampling_limit"] == 1.0 and report["sampling_ratio"] == pytest.approx(0.5)
    assert report["on_bounds"] == {"K": "upper"} and report["on_limit"] is False
    assert report["searched_bounds"] == {"K": [1.0, 3.0]}


def test_json_output_states_the_limit_and_the_cut_search_box(capsys, tmp_path):
    assert main(["tune", "--scenario", study(tmp_path), "--controller", "smc", "--bound",
                 "K=1,60", "--sampling-ratio", "1.5", *SMALL, "--json",
                 "--out", str(tmp_path / "out")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["sampling_limit"] == 1.5
    assert report["sampling_ratio"] <= 1.5
    assert report["baseline_sampling_ratio"] == pytest.approx(10 / 6)  # SMC's K = 10
    assert report["searched_bounds"]["K"][1] == pytest.approx(9.0, rel=1e-12)
    assert report["gains"]["K"] <= 9.0 and "on_bounds" in report


def test_the_text_says_when_the_start_is_no_candidate_and_the_search_box(capsys, tmp_path):
    assert main(["tune", "--scenario", study(tmp_path), "--controller", "smc", "--bound",
                 "K=1,60", *SMALL, "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "(dt K/phi = 1.67 > 1: not a candidate)" in out
    assert "; searched K over 1..6 of 1..60\n" in out


def test_a_law_without_a_limit_says_so(capsys, tmp_path):
    assert main(["tune", "--scenario", study(tmp_path), "--controller", "computed_torque",
                 "--bound", "kp=50,150", *SMALL, "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "  sampled-data limit: none (computed_torque has no boundary layer ratio dt K/phi)" \
        in out


@pytest.mark.parametrize(("args", "message"), [
    (["--bound", "K=20,60"], "the least is 3.333, at K = 20, phi = 0.006; lower K's lower "
                             "bound 20 to 6 or less, or allow a larger sampling ratio"),
    (["--bound", "K=1,5", "--sampling-ratio", "2"], "sampling_ratio must be below 2"),
    (["--bound", "K=1,5", "--sampling-ratio", "nan"], "sampling_ratio must be a finite number"),
])
def test_refusals_are_one_line_before_any_run(capsys, tmp_path, monkeypatch, args, message):
    from nftsmc_pin.study.scenario import Scenario

    def refuse(*_args, **_kwargs):
        raise AssertionError("a run started before the refusal")

    monkeypatch.setattr(Scenario, "run", refuse)
    assert main(["tune", "--scenario", study(tmp_path), "--controller", "smc", *args, *SMALL,
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("nftsmc-pin tune: error: ")
    assert message in err


def test_help_states_the_default_cost_and_why(capsys):
    with pytest.raises(SystemExit):
        main(["tune", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "The default cost is sum IAE alone (w_e = w_c = 0)" in text
    assert "tracking is what the laws are for" in text
    assert "dt K/phi <= --sampling-ratio" in text
    assert "--sampling-ratio R" in text and "default 1" in text
