"""A study says before its work whether it fits in memory and how long it will take."""

from __future__ import annotations

import json
import tracemalloc
import warnings

import pytest

import nftsmc_pin as nf
from nftsmc_pin.cli.app import main
from nftsmc_pin.exceptions import InsufficientMemoryError, WorkNotice
from nftsmc_pin.study import Study, monte_carlo, workload
from nftsmc_pin.study import montecarlo as montecarlo_module
from nftsmc_pin.study.montecarlo import study_laws, study_tasks
from nftsmc_pin.study.runs import run_task
from nftsmc_pin.study.scenario import Scenario

URDF = str(nf.paper_urdf())
STUDY = Study(Scenario(urdf=URDF, duration=0.05), {"initial_error": (-0.1, 0.1)})


def test_the_estimate_bounds_what_a_study_holds():
    """tracemalloc of the samples, both task lists and the rows: at most the estimate."""
    n, laws = 300, study_laws(["computed_torque", "smc"])
    tracemalloc.start()
    try:
        tasks = study_tasks(STUDY, laws, n, 0, 2, "paper")
        tasks_again = study_tasks(STUDY, laws, n, 0, 2, "paper")
        row = run_task(tasks[0])
        rows = [json.loads(json.dumps(row)) for _ in tasks]  # as a resumed file holds them
        held = tracemalloc.get_traced_memory()[1]  # the peak
    finally:
        tracemalloc.stop()
    assert len(tasks_again) == len(rows) == 2 * n
    estimate = workload.study_bytes(n, 2, 2)
    assert held <= estimate <= 4 * held, (held, estimate)


def test_a_study_that_does_not_fit_is_refused_before_its_samples_are_drawn(monkeypatch):
    monkeypatch.setattr(workload, "available_memory", lambda: 4 * 10**9)
    monkeypatch.setattr(montecarlo_module, "study_tasks",
                        lambda *_, **__: pytest.fail("the samples were drawn"))
    with pytest.raises(InsufficientMemoryError) as info:
        monte_carlo(STUDY, controllers=["smc", "tsmc", "nftsmc"], n=10**9, gains="paper")
    message = str(info.value)
    assert message.startswith("monte_carlo: 1000000000 samples x 3 controller(s) need about "
                              "13.9 TB of memory for their samples and rows, but 4 GB are "
                              "available; at most ")
    fits = int(message.split("(--runs ")[1].split(")")[0])
    assert workload.study_bytes(fits, 3, 2) <= 0.9 * 4e9 < workload.study_bytes(fits + 1, 3, 2)
    assert info.value.needed == workload.study_bytes(10**9, 3, 2)


def test_the_command_line_refuses_it_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(workload, "available_memory", lambda: 4 * 10**9)
    study = tmp_path / "study.toml"
    study.write_text(f'urdf = "{URDF}"\nduration = 0.05\n[sample]\ninitial_error = [0, 0.1]\n')
    code = main(["montecarlo", "--scenario", str(study), "--runs", str(10**9), "--gains",
                 "paper", "--out", str(tmp_path / "out"), "--quiet", "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "need about 13.9 TB" in err
    assert not (tmp_path / "out" / "runs.jsonl").exists()


def test_a_long_study_says_how_long_before_it_starts(monkeypatch, tmp_path):
    """The probe's time is set (100 s per run): 3 samples x 2 laws = 10 min on 1 worker."""
    monkeypatch.setattr(workload, "FASTEST_RUN", 100.0)  # so that the floor does not skip it
    monkeypatch.setattr(workload, "probe_seconds", lambda task, nominal=None: 100.0)
    with pytest.warns(WorkNotice) as caught:
        table = monte_carlo(STUDY, controllers=["computed_torque", "smc"], n=3, gains="paper",
                            out=tmp_path / "out")
    notices = [str(w.message) for w in caught if w.category is WorkNotice]
    assert notices == ["this study will take about 10 min (6 runs of about 1e+02 s each "
                       "here, on 1 worker(s)); Ctrl-C stops it, --resume (resume=True) goes on"]
    assert len(table.rows) == 6  # and then it runs
    monkeypatch.setattr(workload, "probe_seconds", lambda task, nominal=None: 28 * 3600 / 3)
    with pytest.warns(WorkNotice, match=r"about 28 h \(6 runs .* on 2 worker.*Ctrl-C stops it "
                                        r"\(with an output folder, --resume would go on\)"):
        workload.say_duration(study_tasks(STUDY, study_laws(["smc", "tsmc"]), 3, 0, 2, "paper"),
                              2, resumable=False)


def test_a_short_study_is_neither_probed_nor_said(monkeypatch):
    monkeypatch.setattr(workload, "probe_seconds", lambda *_: pytest.fail("probed"))
    with warnings.catch_warnings():
        warnings.simplefilter("error", WorkNotice)
        monte_carlo(STUDY, controllers=["computed_torque"], n=2, gains="paper")
    # probed, but under a minute: nothing said
    monkeypatch.setattr(workload, "FASTEST_RUN", 100.0)
    monkeypatch.setattr(workload, "probe_seconds", lambda task, nominal=None: 1.0)
    tasks = study_tasks(STUDY, study_laws(["smc"]), 3, 0, 2, "paper")
    with warnings.catch_warnings():
        warnings.simplefilter("error", WorkNotice)
        assert workload.say_duration(tasks, 1) == pytest.approx(3.0)


def test_the_probe_times_a_run_and_stops_a_long_one(monkeypatch):
    """A 1000 s run (10**6 periods) is stopped after its first reports, not run through."""
    reports = []
    original = workload.scenario_of

    def counted(task):
        scenario = original(task)
        run = scenario.run

        def run_counted(progress=None, nominal=None):
            def spy(k, steps):
                reports.append(k)
                progress(k, steps)
            return run(progress=spy, nominal=nominal)
        object.__setattr__(scenario, "run", run_counted)
        return scenario

    monkeypatch.setattr(workload, "scenario_of", counted)
    long = Study(Scenario(urdf=URDF, duration=1000.0, controller="computed_torque"),
                 {"initial_error": (-0.1, 0.1)})
    task = study_tasks(long, study_laws(["computed_torque"]), 1, 0, 2, "paper")[0]
    seconds = workload.probe_seconds(task)
    assert seconds is not None and seconds > 0.0
    assert len(reports) >= 2 and max(reports) < 10**6 // 10  # stopped within its first tenth
    short = study_tasks(STUDY, study_laws(["computed_torque"]), 1, 0, 2, "paper")[0]
    assert workload.probe_seconds(short) > 0.0  # a short run is run through (twice)
