"""The paper's main job: its runs in parallel processes, and its data files."""

from __future__ import annotations

import json
import os
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from nftsmc_pin import processes as _processes
from nftsmc_pin import reproduction
from nftsmc_pin.cli import main
from nftsmc_pin.exceptions import (
    DiscretizationWarning,
    InvalidGainError,
    InvalidInputError,
    SimulationDivergedError,
)
from nftsmc_pin.reproduction import run_paper
from nftsmc_pin.sim.result import Result

FIELDS = ("t", "q", "v", "tau", "q_ref", "v_ref", "e", "s", "q_final", "v_final")
DATA = Path(__file__).resolve().parents[1] / "data"


def assert_identical(first: Result, second: Result) -> None:
    """Bit for bit: every array equal (and of the same dtype and shape), same settings."""
    for name in FIELDS:
        a, b = getattr(first, name), getattr(second, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name
    assert first.settings == second.settings


@pytest.fixture(scope="module")
def serial_runs():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        return run_paper(dt=1e-3, duration=0.6)


# -- parallel runs ------------------------------------------------------------------------

@pytest.mark.parametrize("processes", [3, 2])
def test_parallel_runs_are_bit_identical_to_serial(serial_runs, processes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DiscretizationWarning)
        parallel = run_paper(dt=1e-3, duration=0.6, processes=processes)
    assert list(parallel) == list(serial_runs) == ["NFTSMC", "TSMC", "SMC"]
    for name, result in serial_runs.items():
        assert_identical(parallel[name], result)


def test_parallel_runs_relay_warnings_and_progress():
    calls = []
    with pytest.warns(DiscretizationWarning, match="TSMC: dt K/phi = 45"):
        results = run_paper(dt=1e-3, duration=0.3, processes=3,
                            progress=lambda *call: calls.append(call))
    assert list(results) == ["NFTSMC", "TSMC", "SMC"]
    for name in results:
        mine = [(k, n) for who, k, n in calls if who == name]
        assert mine[0] == (0, 300) and mine[-1] == (300, 300)
        assert [k for k, _ in mine] == sorted(k for k, _ in mine)


@pytest.mark.filterwarnings("ignore::nftsmc_pin.exceptions.DiscretizationWarning")
def test_parallel_run_that_diverges_raises_the_serial_exception():
    """A failed child's run is run again here: the same exception, the same partial result."""
    gains = {"SMC": {"K": 1e7, "phi": 1e-9}}  # a violent switching law at 1 kHz
    with pytest.raises(SimulationDivergedError) as serial:
        run_paper(dt=1e-3, duration=0.5, gains=gains, controllers=("SMC",))
    with pytest.raises(SimulationDivergedError) as parallel:
        run_paper(dt=1e-3, duration=0.5, gains=gains, controllers=("NFTSMC", "SMC"),
                  processes=2)
    assert str(parallel.value) == str(serial.value)
    assert parallel.value.time == serial.value.time
    assert_identical(parallel.value.result, serial.value.result)


def test_bad_gains_raise_before_any_process_starts(monkeypatch):
    monkeypatch.setattr(reproduction, "run_jobs", lambda *a, **k: pytest.fail("started"))
    with pytest.raises(InvalidGainError, match="beta"):
        run_paper(dt=1e-3, duration=0.1, gains={"TSMC": {"beta": 3.0}}, processes=3)


@pytest.mark.parametrize("processes", [0, -1, 1.5, True, "2"])
def test_processes_must_be_a_positive_integer(processes):
    with pytest.raises(InvalidInputError, match=f"processes must be an integer >= 1; got "
                                                f"{processes!r}"):
        run_paper(dt=1e-3, duration=0.01, processes=processes)


def test_unknown_or_repeated_controller_is_refused():
    with pytest.raises(InvalidInputError, match=r"controllers must be among .*'PID'"):
        run_paper(dt=1e-3, duration=0.01, controllers=("NFTSMC", "PID"))
    with pytest.raises(InvalidInputError, match="controllers must not repeat"):
        run_paper(dt=1e-3, duration=0.01, controllers=("SMC", "SMC"), processes=2)


def _square(x, progress=None):
    return x * x


def _die_in_a_child(parent, value, progress=None):
    if os.getpid() != parent:
        os._exit(3)
    return value


def test_jobs_in_spawned_processes():
    """The start method used off Linux: a fresh interpreter, arguments pickled."""
    results = _processes.run_jobs([("a", _square, (3,)), ("b", _square, (4,))], 2,
                                  method="spawn")
    assert results == {"a": 9, "b": 16}


def test_job_whose_process_dies_runs_here_with_a_warning():
    jobs = [("lost", _die_in_a_child, (os.getpid(), 7)), ("fine", _square, (5,))]
    with pytest.warns(RuntimeWarning, match=r"running lost ended \(exit code 3\)"):
        results = _processes.run_jobs(jobs, 2)
    assert results == {"lost": 7, "fine": 25} and list(results) == ["lost", "fine"]


def test_default_processes():
    assert _processes.default_processes(3) == (3 if _processes.usable_cpus() > 1 else 1)
    assert _processes.start_method() in ("fork", "spawn")


# -- data files ---------------------------------------------------------------------------

def _compression(path: Path) -> set[int]:
    with zipfile.ZipFile(path) as archive:
        return {info.compress_type for info in archive.infolist()}


@pytest.mark.parametrize("compress, kind", [(False, zipfile.ZIP_STORED),
                                            (True, zipfile.ZIP_DEFLATED)])
def test_save_load_round_trip_in_both_formats(serial_runs, tmp_path, compress, kind):
    result = serial_runs["TSMC"]
    path = result.save(tmp_path / "run.npz", compress=compress)
    assert path == tmp_path / "run.npz" and _compression(path) == {kind}
    assert_identical(Result.load(path), result)
    with np.load(path) as archive:  # plain NumPy reads it too
        np.testing.assert_array_equal(archive["tau"], result.tau)
        assert json.loads(str(archive["settings"])) == result.settings
    assert sorted(os.listdir(tmp_path)) == ["run.npz"]  # no temporary file left


def test_compressed_file_is_smaller(serial_runs, tmp_path):
    result = serial_runs["SMC"]
    plain = result.save(tmp_path / "plain.npz").stat().st_size
    deflated = result.save(tmp_path / "deflated.npz", compress=True).stat().st_size
    raw = sum(getattr(result, name).nbytes for name in FIELDS)
    assert deflated < plain and raw <= plain < raw + 10_000


def test_files_of_the_previous_version_load(serial_runs, tmp_path):
    """0.1.0 wrote ``np.savez_compressed(path, settings=json.dumps(settings), **arrays)``."""
    result = serial_runs["NFTSMC"]
    old = tmp_path / "old.npz"
    np.savez_compressed(old, settings=json.dumps(result.settings),
                        **{name: getattr(result, name) for name in FIELDS})
    assert_identical(Result.load(old), result)
    # A file written by 0.1.0 itself (50 steps of the paper's NFTSMC at 1 kHz).
    stored = Result.load(DATA / "result_0.1.0.npz")
    assert stored.settings["controller"] == "NFTSMC" and stored.settings["steps"] == 50
    assert stored.q.shape == stored.tau.shape == (50, 2)
    np.testing.assert_array_equal(stored.t, np.arange(50) * 1e-3)
    np.testing.assert_array_equal(stored.e, stored.q - stored.q_ref)
    np.testing.assert_array_equal(stored.q[0], stored.settings["q0"])


def test_interrupted_write_keeps_the_previous_file(serial_runs, tmp_path, monkeypatch):
    result = serial_runs["SMC"]
    path = result.save(tmp_path / "run.npz")
    before = path.read_bytes()
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise OSError("disk full")
        return original(*args, **kwargs)

    original = np.lib.format.write_array
    monkeypatch.setattr(np.lib.format, "write_array", failing)
    with pytest.raises(OSError, match="disk full"):
        serial_runs["TSMC"].save(path)
    assert path.read_bytes() == before and sorted(os.listdir(tmp_path)) == ["run.npz"]


def test_load_refuses_what_is_not_a_result(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("not an archive")
    with pytest.raises(InvalidInputError, match=r"is not a run written by Result\.save"):
        Result.load(text)
    single = tmp_path / "one.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(InvalidInputError, match="holds one array"):
        Result.load(single)
    partial = tmp_path / "partial.npz"
    np.savez(partial, t=np.zeros(3), settings="{}")
    with pytest.raises(InvalidInputError, match="it has no q, v, tau"):
        Result.load(partial)
    bad = tmp_path / "bad.npz"
    np.savez(bad, settings="{not json", **{name: np.zeros(1) for name in FIELDS})
    with pytest.raises(InvalidInputError, match="settings are not JSON"):
        Result.load(bad)


# -- the command ----------------------------------------------------------------------------

def test_paper_command_serial_and_parallel_write_the_same_files(tmp_path, capsys):
    args = ["paper", "--dt", "1e-3", "--duration", "0.4", "--no-figures", "--quiet"]
    assert main([*args, "--processes", "1", "--out", str(tmp_path / "serial")]) == 0
    assert main([*args, "--processes", "3", "--out", str(tmp_path / "parallel")]) == 0
    assert main([*args, "--out", str(tmp_path / "default")]) == 0
    for name in ("summary.json", "nftsmc.npz", "tsmc.npz", "smc.npz"):
        serial = (tmp_path / "serial" / name).read_bytes()
        assert (tmp_path / "parallel" / name).read_bytes() == serial, name
        assert (tmp_path / "default" / name).read_bytes() == serial, name
    assert _compression(tmp_path / "default" / "tsmc.npz") == {zipfile.ZIP_STORED}
    err = capsys.readouterr().err
    assert err.count("DiscretizationWarning: TSMC") == 3  # once per command, in each mode


def test_paper_command_compress(tmp_path, capsys):
    assert main(["paper", "--dt", "1e-3", "--duration", "0.2", "--no-figures", "--quiet",
                 "--controllers", "SMC", "--compress", "--out", str(tmp_path)]) == 0
    assert _compression(tmp_path / "smc.npz") == {zipfile.ZIP_DEFLATED}
    assert Result.load(tmp_path / "smc.npz").tau.shape == (200, 2)


@pytest.mark.parametrize("value", ["0", "two"])
def test_paper_command_refuses_bad_processes(value, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["paper", "--processes", value])
    assert exit_.value.code == 2
    assert "--processes" in capsys.readouterr().err


def test_paper_help_documents_the_options(capsys):
    with pytest.raises(SystemExit):
        main(["paper", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "--compress" in help_text and "uncompressed" in help_text
    assert "--processes N" in help_text and "results are the same" in help_text
