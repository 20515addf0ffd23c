"""Engines (issue 12): chunks of runs per task, ``auto``'s choice, the batched fallback, the
same table on every engine, and a chunked study resumed after its process was killed.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

import nftsmc_pin as nf
import nftsmc_pin.model.cache as model_cache
import nftsmc_pin.study.chunks as chunks_module
import nftsmc_pin.study.montecarlo as montecarlo_module
from nftsmc_pin.cli import main
from nftsmc_pin.exceptions import EngineNotice
from nftsmc_pin.study import Study, monte_carlo
from nftsmc_pin.study.chunks import Chunk, plan_chunks, run_chunk
from nftsmc_pin.study.engines import BatchedEngine, make_engine
from nftsmc_pin.study.runs import Task
from nftsmc_pin.study.scenario import Scenario
from tests.study._study_child import child_study

pytestmark = pytest.mark.filterwarnings("ignore::nftsmc_pin.exceptions.DiscretizationWarning")

CHILD = Path(__file__).resolve().parents[1] / "study" / "_study_child.py"
URDF = str(nf.paper_urdf())
CONTROLLERS = ("smc", "nftsmc", "tsmc")
#: Per-run keys only: every controller's runs share the paper's plant.
FIXED_PLANT = Study(Scenario(urdf=URDF, duration=0.3, noise={"q_std": 1e-5, "v_std": 1e-4}),
                    {"initial_error": (-0.1, 0.1), "disturbance.sine": (0.0, 2.0),
                     "friction.viscous": (0.0, 0.3), "noise.v_std": (0.0, 1e-3)})
#: The shipped file's ranges: every run on its own plant.
SAMPLED_PLANT = Study(FIXED_PLANT.scenario, {**FIXED_PLANT.ranges, "plant.payload": (-1.0, 1.0),
                                             "plant.mass_scale": (0.9, 1.1)})
#: A sampled gain: each run its own controller, no two runs batched together.
SAMPLED_GAIN = Study(Scenario(urdf=URDF, controller="smc", duration=0.3),
                     {"gains.K": (5.0, 15.0), "initial_error": (-0.1, 0.1)})
STUDIES = {"fixed_plant": FIXED_PLANT, "sampled_plant": SAMPLED_PLANT}


def same_rows(expected: list[dict], got: list[dict]) -> None:
    """Same rows, same order, sample values exactly, metrics to 1e-9 relative."""
    assert [(r["sample"], r["controller"]) for r in got] == [
        (r["sample"], r["controller"]) for r in expected]
    for want, row in zip(expected, got, strict=True):
        assert row.keys() == want.keys()
        for key, a in want.items():
            b = row[key]
            if isinstance(a, float) and isinstance(b, float):
                assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-300), (key, a, b)
            else:
                assert a == b, (key, a, b)


@pytest.fixture(scope="module")
def serial():
    return {name: monte_carlo(study, CONTROLLERS, n=5, seed=3)
            for name, study in STUDIES.items()}


@pytest.fixture
def chosen(monkeypatch):
    """The names of the engines monte_carlo makes."""
    names = []
    original = montecarlo_module.make_engine

    def recording(engine, **options):
        made = original(engine, **options)
        names.append((made.name, getattr(made, "workers", 1)))
        return made

    monkeypatch.setattr(montecarlo_module, "make_engine", recording)
    return names


# -- the same table on every engine ------------------------------------------------------


@pytest.mark.parametrize("name", sorted(STUDIES))
@pytest.mark.parametrize("engine, workers", [("auto", 2), ("auto", 1), ("processes", 2),
                                             ("batched", None)])
def test_engines_give_the_serial_table(serial, name, engine, workers):
    with pytest.warns(EngineNotice) if engine == "auto" else warnings.catch_warnings():
        if engine != "auto":
            warnings.simplefilter("ignore", EngineNotice)  # batched's fallback, said elsewhere
        table = monte_carlo(STUDIES[name], CONTROLLERS, n=5, seed=3, engine=engine,
                            workers=workers)
    same_rows(serial[name].rows, table.rows)


@pytest.mark.parametrize("name", sorted(STUDIES))
def test_dask_chunks_give_the_serial_table(serial, name):
    pytest.importorskip("dask.distributed")
    table = monte_carlo(STUDIES[name], CONTROLLERS, n=5, seed=3, engine="dask", workers=2)
    same_rows(serial[name].rows, table.rows)


# -- chunks ------------------------------------------------------------------------------


def tasks_of(study: Study, n: int, controllers=CONTROLLERS) -> list[Task]:
    from nftsmc_pin.study.samples import draw_samples

    base = montecarlo_module.asdict(study.scenario)
    samples = draw_samples(study.ranges, n, 0, 2)
    return [Task({**base, "controller": c}, c, s) for s in samples for c in controllers]


def test_chunks_batch_runs_that_share_a_plant_and_cut_the_rest_small():
    fixed = tasks_of(FIXED_PLANT, 20)
    chunks = plan_chunks(fixed, workers=2, batch_size=128)
    assert all(c.batched for c in chunks)
    assert sorted(t.key for c in chunks for t in c.tasks) == sorted(t.key for t in fixed)
    for chunk in chunks:  # one controller per batch, at least two chunks per worker
        assert len({t.controller for t in chunk.tasks}) == 1 and len(chunk.tasks) == 5
    assert [len(c.tasks) for c in plan_chunks(fixed, batch_size=8)] == [8, 8, 4] * 3

    # every run on its own plant: batched too, one controller per batch (one ABA per run)
    sampled = tasks_of(SAMPLED_PLANT, 20)
    chunks = plan_chunks(sampled, workers=2, batch_size=128)
    assert all(c.batched and len({t.controller for t in c.tasks}) == 1 for c in chunks)

    sampled = tasks_of(SAMPLED_GAIN, 20, ("smc",))
    chunks = plan_chunks(sampled, workers=2, batch_size=128)
    assert not any(c.batched for c in chunks)
    assert sorted(t.key for c in chunks for t in c.tasks) == sorted(t.key for t in sampled)
    # one run per serial task: each finished run reaches the file at once
    assert [len(c.tasks) for c in chunks] == [1] * 20
    # a robot the batched simulator does not take: serial chunks
    assert not any(c.batched for c in plan_chunks(fixed, workers=2, batch=False))


def test_a_worker_reads_the_robot_file_once(monkeypatch, tmp_path):
    calls = []
    original = Scenario.nominal_model

    def counting(self):
        calls.append(self.urdf)
        return original(self)

    monkeypatch.setattr(Scenario, "nominal_model", counting)
    model_cache.clear()  # a fresh worker process
    tasks = tasks_of(SAMPLED_PLANT, 3)
    rows = run_chunk(Chunk(tuple(tasks)))
    assert len(rows) == 9 and len(calls) == 1
    for task in tasks:  # one-run chunks, as a worker gets them: still read once
        assert len(run_chunk(Chunk((task,)))) == 1
    rows = run_chunk(Chunk(tuple(tasks_of(FIXED_PLANT, 3, ("smc",))), batched=True, threads=1))
    assert len(rows) == 3 and len(calls) == 1
    calls.clear()
    monte_carlo(SAMPLED_PLANT, CONTROLLERS, n=3, engine="serial")  # once for the whole study
    assert len(calls) == 1
    # a robot file changed under the same path is read again, never served stale
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(Path(URDF).read_text())
    task = Task({**tasks[0].scenario, "urdf": str(urdf)}, "smc", tasks[0].sample)
    calls.clear()
    first = chunks_module.nominal_model_of(task)
    assert chunks_module.nominal_model_of(task) is first and len(calls) == 1
    urdf.write_text(Path(URDF).read_text().replace('<mass value="4', '<mass value="5', 1))
    changed = chunks_module.nominal_model_of(task)
    assert len(calls) == 2
    assert [i.mass for i in changed.inertias] != [i.mass for i in first.inertias]


# -- auto's choice and the batched fallback ----------------------------------------------


@pytest.mark.parametrize("study, workers, n, engine, said", [
    (FIXED_PLANT, 2, 4, ("processes", 2), r"processes, 2 workers, each batching .*share"),
    (FIXED_PLANT, 1, 4, ("batched", 1), r"batched \(the runs share their plant\)"),
    (SAMPLED_PLANT, 2, 4, ("processes", 2), r"processes, 2 workers, each batching its chunks "
     r"\(each run on its own plant, plant\.mass_scale, plant\.payload sampled: one ABA per "
     r"run\)$"),
    (SAMPLED_PLANT, 1, 4, ("batched", 1), r"batched \(each run on its own plant"),
    (SAMPLED_GAIN, 2, 4, ("processes", 2),
     r"processes, 2 workers, one run per task \(the runs cannot be batched: gains\.K "
     r"sampled"),
    (SAMPLED_GAIN, 1, 4, ("serial", 1), r"serial \(one core; .*gains\.K"),
    (SAMPLED_PLANT, 2, 1, None, None),
])
def test_auto_picks_by_the_study_and_says_so_in_one_line(chosen, study, workers, n, engine,
                                                         said):
    controllers = ("smc",) if n == 1 or study is SAMPLED_GAIN else CONTROLLERS
    with pytest.warns(EngineNotice) as notices:
        monte_carlo(study, controllers, n=n, engine="auto", workers=workers)
    messages = [str(w.message) for w in notices if w.category is EngineNotice]
    assert len(messages) == 1 and len(messages[0].splitlines()) == 1
    if said is None:  # a single run: no pool is worth starting
        assert chosen == [("serial", 1)] and "serial (1 run" in messages[0]
    else:
        assert messages[0].startswith("engine auto: ")
        assert chosen[0][0] == engine[0] and re.search(said, messages[0])


def test_auto_on_a_finished_study_starts_no_pool(tmp_path, chosen):
    with pytest.warns(EngineNotice):
        monte_carlo(FIXED_PLANT, ("smc",), n=2, out=tmp_path, engine="auto")
    chosen.clear()
    with pytest.warns(EngineNotice, match="serial"):
        monte_carlo(FIXED_PLANT, ("smc",), n=2, out=tmp_path, engine="auto", resume=True)
    assert chosen == [("serial", 1)]


def test_batched_on_runs_that_cannot_share_a_batch_falls_back_with_one_notice():
    reference = monte_carlo(SAMPLED_GAIN, ("smc",), n=5, seed=3)
    with pytest.warns(EngineNotice) as notices:
        table = monte_carlo(SAMPLED_GAIN, ("smc",), n=5, seed=3, engine="batched")
    messages = [str(w.message) for w in notices if w.category is EngineNotice]
    assert len(messages) == 1 and len(messages[0].splitlines()) == 1
    assert messages[0] == ("engine batched: 5 of 5 runs each have their own controller or "
                           "reference (gains.K sampled); they run serially in this process")
    same_rows(reference.rows, table.rows)


def test_batched_on_sampled_plants_batches_them_without_notice(serial, monkeypatch):
    sizes = []
    original = chunks_module.simulate_batch

    def recording(plant, controller, reference, q0, *args, **kwargs):
        sizes.append((len(q0), kwargs.get("plants") is not None))
        return original(plant, controller, reference, q0, *args, **kwargs)

    monkeypatch.setattr(chunks_module, "simulate_batch", recording)
    with warnings.catch_warnings():
        warnings.simplefilter("error", EngineNotice)
        table = monte_carlo(SAMPLED_PLANT, CONTROLLERS, n=5, seed=3, engine="batched")
    assert sizes == [(5, True)] * 3  # one batch per controller, one plant per run
    same_rows(serial["sampled_plant"].rows, table.rows)


def test_batched_engine_options_are_checked():
    for bad in (0, -1, 2.5, True):
        with pytest.raises(nf.exceptions.InvalidInputError, match="batch_size"):
            BatchedEngine(batch_size=bad)
        with pytest.raises(nf.exceptions.InvalidInputError, match="min_batch"):
            BatchedEngine(min_batch=bad)
    assert make_engine("auto", workers=1).name == "serial"
    engine = make_engine("auto", workers=2)
    try:
        assert engine.name == "processes"
    finally:
        engine.close()


def test_cli_defaults_to_auto_and_says_which_engine(tmp_path, capsys):
    study = tmp_path / "study.toml"
    study.write_text(f'urdf = "{URDF}"\nduration = 0.2\n[sample.plant]\npayload = [0.0, 1.0]\n')
    code = main(["montecarlo", "--scenario", str(study), "--runs", "2", "--controllers",
                 "smc", "--out", str(tmp_path / "out"), "--no-figures", "--quiet",
                 "--workers", "1"])
    err = capsys.readouterr().err
    assert code == 0
    lines = [line for line in err.splitlines() if "engine auto" in line]
    assert lines == ["nftsmc-pin: EngineNotice: engine auto: batched (each run on its own "
                     "plant, plant.payload sampled: one ABA per run)"]


# -- a chunked study killed, then resumed -------------------------------------------------


@pytest.mark.parametrize("mode", ["shared", "plants", "gains"])
def test_chunked_study_killed_then_resumed_gives_the_serial_table(tmp_path, mode):
    n, duration = (24, 1.0) if mode == "gains" else (48, 2.0)
    args = ["processes", str(n), str(duration), mode]
    child = subprocess.Popen([sys.executable, str(CHILD), str(tmp_path), *args],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    path = tmp_path / "runs.jsonl"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and child.poll() is None:
            if path.exists() and len(path.read_text().splitlines()) > 1:
                break
            time.sleep(0.01)
        assert child.poll() is None, "the study finished before it could be killed"
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        child.kill()
    lines = path.read_text().splitlines()
    stored = [json.loads(line) for line in lines[1:]]  # every line whole
    assert 0 < len(stored) < 2 * n

    study = child_study(duration, mode)
    resumed = monte_carlo(study, ("smc", "nftsmc"), n=n, seed=0, engine="processes",
                          workers=2, out=tmp_path, resume=True)
    reference = monte_carlo(study, ("smc", "nftsmc"), n=n, seed=0)
    same_rows(reference.rows, resumed.rows)
    keys = [(r["sample"], r["controller"]) for r in
            (json.loads(line) for line in path.read_text().splitlines()[1:])]
    assert sorted(keys) == sorted(set(keys)) and len(keys) == 2 * n  # none twice
