"""Studies lose nothing and duplicate nothing: one writer, the right study, only its rows,
no orphan workers, clear failures of the engine and the disk (issue 10).

The studies are tiny (the paper's arm, 0.2-1.5 s at 1 kHz); the tests that kill or race a
study run it as a child process (tests/study/_study_child.py).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import nftsmc_pin as nf
import nftsmc_pin.files as files_module
import nftsmc_pin.study.store as store_module
from nftsmc_pin.exceptions import (
    EngineUnavailableError,
    InvalidInputError,
    ResultsFileWarning,
    ResultsWriteError,
    StudyLockedError,
)
from nftsmc_pin.study import Study, monte_carlo
from nftsmc_pin.study.scenario import Scenario
from nftsmc_pin.study.store import ResultsFile
from tests.study._study_child import child_study

pytestmark = pytest.mark.filterwarnings("ignore::nftsmc_pin.exceptions.DiscretizationWarning")

CHILD = Path(__file__).resolve().parents[1] / "study" / "_study_child.py"
URDF = str(nf.paper_urdf())
CONTROLLERS = ("smc", "nftsmc")


def small_study(urdf: str = URDF, duration: float = 0.2) -> Study:
    return Study(Scenario(urdf=urdf, duration=duration),
                 {"initial_error": (-0.1, 0.1), "disturbance.sine": (0.0, 2.0)})


def file_rows(path: Path) -> tuple[dict, list[dict]]:
    """The header and rows of a results file; every line must be whole JSON."""
    lines = path.read_text().splitlines()
    return json.loads(lines[0])["study"], [json.loads(line) for line in lines[1:]]


def start_child(out: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(CHILD), str(out), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(condition, timeout: float = 60.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def children_of(pid: int) -> list[int]:
    """Live processes whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for its reaper is dead)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def rows_on_disk(path: Path) -> int:
    try:
        return max(0, len(path.read_text().splitlines()) - 1)
    except OSError:
        return 0


# -- one writer per results folder -------------------------------------------------------


def test_second_study_on_a_running_folder_is_refused_with_the_first_ones_pid(tmp_path):
    child = start_child(tmp_path, "serial", "20", "0.5", "plants")
    try:
        lock = tmp_path / "runs.jsonl.lock"
        wait_for(lambda: lock.exists() and lock.read_text().strip() == str(child.pid),
                 what="the child's lock")
        study = child_study(0.5, "plants")
        for resume in (True, False):  # a second --resume, or a second study started at once
            with pytest.raises(StudyLockedError, match=rf"in use by another study \(PID "
                                                       rf"{child.pid}\b") as caught:
                monte_carlo(study, CONTROLLERS, n=20, seed=0, out=tmp_path, resume=resume)
            assert len(str(caught.value).splitlines()) == 1
        assert child.wait(timeout=120) == 0, child.stderr.read()
    finally:
        child.kill()
    # the running study was not cut off from its file: every run on disk, exactly once
    _, rows = file_rows(tmp_path / "runs.jsonl")
    assert sorted((r["sample"], r["controller"]) for r in rows) == sorted(
        (i, c) for i in range(20) for c in CONTROLLERS)
    # and once it has finished, the folder can be resumed (nothing left to run)
    table = monte_carlo(child_study(0.5, "plants"), CONTROLLERS, n=20, seed=0,
                        out=tmp_path, resume=True)
    assert len(table.rows) == 40


def test_lock_is_held_for_the_whole_study_and_released_after(tmp_path):
    study = small_study()
    seen = []

    def progress(done, total):  # while the study runs, another writer is refused
        with pytest.raises(StudyLockedError, match=str(os.getpid())):
            ResultsFile(tmp_path / "runs.jsonl", {}, resume=True)
        seen.append(done)

    monte_carlo(study, CONTROLLERS, n=2, out=tmp_path, progress=progress)
    assert seen == [1, 2, 3, 4]
    monte_carlo(study, CONTROLLERS, n=2, out=tmp_path, resume=True)  # released


def test_lock_released_when_the_study_fails(tmp_path):
    study = small_study()
    with pytest.raises(InvalidInputError, match="unknown engine"):
        monte_carlo(study, CONTROLLERS, n=2, out=tmp_path, engine="gpu")
    monte_carlo(study, CONTROLLERS, n=2, out=tmp_path)


# -- resume checks what it resumes -------------------------------------------------------


def test_changed_robot_file_is_another_study(tmp_path):
    urdf = tmp_path / "robot" / "arm.urdf"
    urdf.parent.mkdir()
    shutil.copy(URDF, urdf)
    out = tmp_path / "out"
    monte_carlo(small_study(str(urdf)), CONTROLLERS, n=2, out=out)
    before = (out / "runs.jsonl").read_text()
    text = urdf.read_text()
    changed = text.replace('<mass value="4', '<mass value="5', 1)
    assert changed != text
    urdf.write_text(changed)  # same path, another robot
    with pytest.raises(InvalidInputError, match=r"holds another study .*URDF's contents"):
        monte_carlo(small_study(str(urdf)), CONTROLLERS, n=2, out=out, resume=True)
    assert (out / "runs.jsonl").read_text() == before


def test_same_study_by_another_path_is_resumed(tmp_path, monkeypatch):
    robot = tmp_path / "robot"
    robot.mkdir()
    shutil.copy(URDF, robot / "arm.urdf")
    out = tmp_path / "out"
    full = monte_carlo(small_study(str(robot / "arm.urdf")), CONTROLLERS, n=3, seed=1)
    with pytest.raises(KeyboardInterrupt):
        monte_carlo(small_study(str(robot / "arm.urdf")), CONTROLLERS, n=3, seed=1, out=out,
                    progress=interrupt_after(2))
    # the same bytes, reached by a relative path, through a symlink, and as a copy elsewhere
    monkeypatch.chdir(tmp_path)
    (tmp_path / "link").symlink_to(robot)
    other = tmp_path / "elsewhere"
    other.mkdir()
    shutil.copy(URDF, other / "arm.urdf")
    for path in ("robot/arm.urdf", str(tmp_path / "link" / "arm.urdf"),
                 str(other / "arm.urdf")):
        table = monte_carlo(small_study(path), CONTROLLERS, n=3, seed=1, out=out, resume=True)
        assert table.rows == full.rows


def interrupt_after(k: int):
    def progress(done, total):
        if done >= k:
            raise KeyboardInterrupt
    return progress


def test_other_package_versions_are_another_study(tmp_path):
    study = small_study()
    monte_carlo(study, CONTROLLERS, n=2, out=tmp_path)
    path = tmp_path / "runs.jsonl"
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    assert set(header["study"]["versions"]) == {"nftsmc_pin", "pinocchio", "numpy"}
    assert len(header["study"]["urdf_sha256"]) == 64
    header["study"]["versions"]["pinocchio"] = "2.0.0"
    path.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    with pytest.raises(InvalidInputError, match=r"another study .*package versions.*2\.0\.0"):
        monte_carlo(study, CONTROLLERS, n=2, out=tmp_path, resume=True)


def test_results_file_of_an_earlier_version_is_refused_with_the_reason(tmp_path):
    study = small_study()
    monte_carlo(study, CONTROLLERS, n=2, out=tmp_path)
    path = tmp_path / "runs.jsonl"
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    del header["study"]["urdf_sha256"], header["study"]["versions"]  # the 0.1 format
    path.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    with pytest.raises(InvalidInputError, match=r"another study .*earlier nftsmc-pin"):
        monte_carlo(study, CONTROLLERS, n=2, out=tmp_path, resume=True)


# -- rows are checked against the study --------------------------------------------------


def test_lines_that_are_not_rows_of_the_study_are_set_aside_and_redone(tmp_path):
    study = small_study()
    full = monte_carlo(study, CONTROLLERS, n=3, seed=2, out=tmp_path)
    path = tmp_path / "runs.jsonl"
    lines = path.read_text().splitlines()
    good = [json.loads(line) for line in lines[1:]]
    stray = {**good[0], "sample": 99}  # a sample this study does not have
    alien = {**good[1], "controller": "pid"}  # an unknown controller
    forged = {**good[2], "seed": good[2]["seed"] + 1}  # another draw under a known key
    bad_status = {**good[3], "status": "great"}
    not_rows = ["[1, 2, 3]", '"text"', "42", '{"foo": 1}', "null",
                json.dumps({"sample": "0", "controller": "smc", "status": "ok"})]
    # keep rows 0, 1 and 4; drop 2, 3 and 5 (to be redone); add the strays and a duplicate
    kept = [lines[1], lines[2], lines[5]]
    body = kept + [json.dumps(x) for x in (stray, alien, forged, bad_status)] + not_rows + [
        lines[1], lines[6][:20]]
    path.write_text("\n".join([lines[0], *body]) + "\n")

    with pytest.warns(ResultsFileWarning) as caught:
        resumed = monte_carlo(study, CONTROLLERS, n=3, seed=2, out=tmp_path, resume=True)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and len(messages[0].splitlines()) == 1
    assert "12 line(s)" in messages[0] and "runs.rejected.jsonl" in messages[0]
    for reason in ("2 not a run of this study", "1 with other sample values", "1 duplicate",
                   "1 not JSON", "7 not a row"):
        assert reason in messages[0], reason
    assert resumed.rows == full.rows  # nothing foreign reached the table
    summary = resumed.summary()
    assert all(entry["runs"] == 3 for entry in summary.values())
    assert set(summary) == set(CONTROLLERS)
    _, rows = file_rows(path)
    assert sorted((r["sample"], r["controller"]) for r in rows) == sorted(
        (i, c) for i in range(3) for c in CONTROLLERS)
    aside = (tmp_path / "runs.rejected.jsonl").read_text().splitlines()
    assert len(aside) == 12 and json.loads(aside[0]) == stray  # kept, not destroyed


def test_a_nan_token_is_set_aside_like_any_bad_row(tmp_path):
    """json reads NaN, Infinity, -Infinity (rows never hold them): such a line is set aside."""
    study = small_study()
    full = monte_carlo(study, CONTROLLERS, n=2, seed=2, out=tmp_path)
    path = tmp_path / "runs.jsonl"
    lines = path.read_text().splitlines()
    tokens = [lines[1].replace('"iae_0": ', '"iae_0": NaN, "x": ', 1),
              lines[2].replace('"iae_0": ', '"iae_0": Infinity, "x": ', 1),
              lines[3].replace('"iae_0": ', '"iae_0": -Infinity, "x": ', 1)]
    assert all(a != b for a, b in zip(tokens, lines[1:4], strict=True))
    path.write_text("\n".join([lines[0], *tokens, lines[4]]) + "\n")
    with pytest.warns(ResultsFileWarning, match=r"3 line\(s\) are not rows of this study "
                      r"\(3 with NaN or Infinity \(not JSON\)\)"):
        resumed = monte_carlo(study, CONTROLLERS, n=2, seed=2, out=tmp_path, resume=True)
    assert resumed.rows == full.rows
    again = monte_carlo(study, CONTROLLERS, n=2, seed=2, out=tmp_path, resume=True)
    assert again.rows == full.rows  # and every later resume goes on
    assert not (tmp_path / "runs.jsonl.tmp").exists()
    assert (tmp_path / "runs.rejected.jsonl").read_text().splitlines() == tokens
    for line in path.read_text().splitlines():
        json.loads(line, parse_constant=lambda token: pytest.fail(f"{token} left in the file"))


def test_a_failed_rewrite_leaves_no_temporary_file(tmp_path, monkeypatch):
    study = small_study()
    monte_carlo(study, CONTROLLERS, n=1, seed=2, out=tmp_path)
    before = (tmp_path / "runs.jsonl").read_bytes()

    def failing_fsync(_fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files_module, "_sync", failing_fsync)
    with pytest.raises(ResultsWriteError, match=r"could not write .*runs.jsonl: No space left "
                       r"on device"):
        monte_carlo(study, CONTROLLERS, n=1, seed=2, out=tmp_path, resume=True)
    assert not (tmp_path / "runs.jsonl.tmp").exists()
    assert not list(tmp_path.glob(".runs.jsonl.*.part"))
    assert (tmp_path / "runs.jsonl").read_bytes() == before


def test_the_same_controllers_in_another_order_resume_the_study(tmp_path):
    """smc tsmc, then tsmc smc: the same study, resumed (nothing redone, nothing refused)."""
    study = small_study()
    monte_carlo(study, ["smc", "tsmc"], n=2, seed=1, out=tmp_path)
    path = tmp_path / "runs.jsonl"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")  # one run to redo
    done = []
    resumed = monte_carlo(study, ["tsmc", "smc"], n=2, seed=1, out=tmp_path, resume=True,
                          progress=lambda k, n: done.append(k))
    assert done == [4]  # only the missing run
    assert [(r["sample"], r["controller"]) for r in resumed.rows] == [
        (0, "tsmc"), (0, "smc"), (1, "tsmc"), (1, "smc")]
    _, rows = file_rows(path)
    assert sorted((r["sample"], r["controller"]) for r in rows) == sorted(
        (i, c) for i in range(2) for c in ("smc", "tsmc"))
    with pytest.raises(InvalidInputError, match=r"differs in: controllers"):  # not any set
        monte_carlo(study, ["tsmc"], n=2, seed=1, out=tmp_path, resume=True)


def test_a_controller_named_twice_is_refused_before_the_study(tmp_path, capsys):
    from nftsmc_pin.cli.app import main

    study = tmp_path / "study.toml"
    study.write_text(f'urdf = "{URDF}"\nduration = 0.05\n[sample]\ninitial_error = [0, 0.1]\n')
    for twice in (["smc", "smc"], ["smc", "tsmc", "nftsmc_pin.controllers.smc:SMC"]):
        code = main(["montecarlo", "--scenario", str(study), "--runs", "2", "--controllers",
                     *twice, "--out", str(tmp_path / "out"), "--quiet", "--no-figures"])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert "controller(s) ['smc'] given twice" in err
        assert not (tmp_path / "out" / "runs.jsonl").exists()


def test_a_sampled_gain_a_controller_does_not_have_is_refused_before_the_first_run(
        tmp_path, capsys):
    """[sample.gains] K goes to every controller: computed torque has none (was exit 0)."""
    from nftsmc_pin.cli.app import main

    study = Study(Scenario(urdf=URDF, duration=0.05), {"gains.K": (1.0, 2.0)})
    with pytest.raises(InvalidInputError, match=r"\[sample.gains\] goes to every controller "
                       r"of the study, computed_torque too: unknown gain\(s\) \['K'\] for "
                       r"ComputedTorque; its gains: kp, kd, torque_limit"):
        monte_carlo(study, ["smc", "computed_torque"], n=2, out=tmp_path / "api")
    assert not (tmp_path / "api" / "runs.jsonl").exists()
    path = tmp_path / "study.toml"
    path.write_text(f'urdf = "{URDF}"\nduration = 0.05\n[sample.gains]\nbogus = [1, 2]\n')
    code = main(["montecarlo", "--scenario", str(path), "--runs", "2", "--controllers", "smc",
                 "--out", str(tmp_path / "out"), "--quiet", "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "unknown gain(s) ['bogus'] for SMC; its gains: lam, K, phi, torque_limit" in err
    assert not (tmp_path / "out" / "runs.jsonl").exists()
    # a gain every controller has runs
    table = monte_carlo(study, ["smc", "tsmc"], n=1)
    assert [row["status"] for row in table.rows] == ["ok", "ok"]


def test_a_results_file_of_valid_json_that_is_no_study_is_refused(tmp_path):
    study = small_study()
    for first in ('{"study": 5}', '[{"study": {}}]', '{"study": {"n": 2}}'):
        (tmp_path / "runs.jsonl").write_text(first + "\n")
        with pytest.raises(InvalidInputError, match=r"not a study|another study"):
            monte_carlo(study, CONTROLLERS, n=2, out=tmp_path, resume=True)


# -- no orphans ---------------------------------------------------------------------------


@pytest.mark.parametrize("engine, sig, grace", [
    ("processes", signal.SIGKILL, 5.0), ("processes", signal.SIGTERM, 5.0),
    ("dask", signal.SIGKILL, 15.0)], ids=["processes-SIGKILL", "processes-SIGTERM", "dask-SIGKILL"])
def test_killed_study_leaves_no_worker_running(tmp_path, engine, sig, grace):
    if engine == "dask":
        pytest.importorskip("dask.distributed")
    child = start_child(tmp_path, engine, "400" if engine == "dask" else "40", "2.0", "gains")
    workers = []
    try:
        workers = wait_for(lambda: len(children_of(child.pid)) >= 2 and children_of(child.pid),
                           what="two workers")
        os.kill(child.pid, sig)
        child.wait(timeout=10)
        deadline = time.monotonic() + grace  # the issue: "within a few seconds"
        while any(alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        survivors = [pid for pid in workers if alive(pid)]
        assert not survivors, f"workers {survivors} outlived their study"
    finally:  # never leave a process behind, even when the test fails
        child.kill()
        for pid in [*children_of(child.pid), *workers]:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


# -- an unreachable engine, a full disk -------------------------------------------------------


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_unreachable_dask_scheduler_fails_fast_and_leaves_no_results_file(tmp_path):
    pytest.importorskip("dask.distributed")
    address = f"tcp://127.0.0.1:{free_port()}"
    start = time.monotonic()
    with pytest.raises(EngineUnavailableError, match=rf"no Dask scheduler .*{address}") as caught:
        monte_carlo(small_study(), CONTROLLERS, n=2, engine="dask", address=address,
                    out=tmp_path)
    assert time.monotonic() - start < 15.0
    assert len(str(caught.value).splitlines()) == 1
    assert not (tmp_path / "runs.jsonl").exists()
    monte_carlo(small_study(), CONTROLLERS, n=2, out=tmp_path)  # the folder is free


def full_disk_after(k: int):
    """A store._write that writes half of the (k+1)-th line and then fails with ENOSPC."""
    calls = []
    original = store_module._write

    def write(fd, data):
        calls.append(len(data))
        if len(calls) > k:
            os.write(fd, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        original(fd, data)

    return write


def test_full_disk_gives_one_line_and_a_file_that_resume_continues(tmp_path, monkeypatch):
    study = small_study()
    full = monte_carlo(study, CONTROLLERS, n=3, seed=4)
    with monkeypatch.context() as patch:
        patch.setattr(store_module, "_write", full_disk_after(3))  # the header and 2 rows
        with pytest.raises(ResultsWriteError, match="No space left on device") as caught:
            monte_carlo(study, CONTROLLERS, n=3, seed=4, out=tmp_path)
    message = str(caught.value)
    assert len(message.splitlines()) == 1 and "--resume" in message
    assert isinstance(caught.value, OSError)
    _, rows = file_rows(tmp_path / "runs.jsonl")  # every line whole: the half line was cut
    assert len(rows) == 2
    resumed = monte_carlo(study, CONTROLLERS, n=3, seed=4, out=tmp_path, resume=True)
    assert resumed.rows == full.rows


def test_full_disk_at_the_header_leaves_no_file(tmp_path, monkeypatch):
    monkeypatch.setattr(store_module, "_write", full_disk_after(0))
    with pytest.raises(ResultsWriteError, match="header"):
        monte_carlo(small_study(), CONTROLLERS, n=2, out=tmp_path)
    assert not (tmp_path / "runs.jsonl").exists()


def test_output_folder_that_is_a_file_is_one_clear_error(tmp_path):
    target = tmp_path / "taken"
    target.write_text("not a folder")
    with pytest.raises(ResultsWriteError, match="cannot create the output folder"):
        monte_carlo(small_study(), CONTROLLERS, n=2, out=target)
