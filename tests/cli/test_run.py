"""``nftsmc-pin run`` on a simulated UR5: exit 0, 1 after a safety stop, 2, 3, 130 on Ctrl-C."""

from __future__ import annotations

import contextlib
import glob
import importlib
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
from nftsmc_pin.cli import main
from nftsmc_pin.robot.simulated import PREFIX, STATE_K

from ..robot._robots import leftovers

CHECKOUT = Path(nf.__file__).resolve().parents[1]
#: The paper's gains (no design first) and relaxed timing checks (a loaded test machine).
FAST = ["--gain", "k1=5", "--gain", "k2=0.8", "--gain", "gamma=1.5", "--gain", "beta=1.2",
        "--gain", "rho=0.7", "--gain", "delta=0.1", "--gain", "K=0.2",
        "--safety", "stale_periods=10000", "--safety", "overrun=off"]


def test_a_run_writes_its_log_and_says_its_timing(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--robot", "sim:ur5", "--duration", "0.2", "--out", str(out),
                 *FAST]) == 0
    text = capsys.readouterr().out
    assert "latency (state read to torque ready): p50" in text and "ended normally" in text
    result = nf.Result.load(out / "result.npz")  # loads and measures like any run
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stop"] is None and summary["timing"]["periods"] == len(result.t)
    assert "iae" in summary["metrics"] and result.settings["scenario"]["urdf"].endswith(".urdf")
    assert main(["run", "--robot", "sim:ur5", "--duration", "0.2", "--out", str(out)]) == 2
    assert "holds a finished result" in capsys.readouterr().err
    assert leftovers() == ([], [])


def test_a_safety_stop_exits_1_with_its_reason(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "--robot", "sim:ur5", "--duration", "2", "--out", str(out), "--json",
                 "--fault", "die_at=0.05", *FAST[:-4], "--safety", "overrun=off"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert "the robot stopped answering" in summary["stop"]["reason"]
    assert nf.Result.load(out / "result.npz").t[-1] < 0.5
    assert leftovers() == ([], [])


def test_a_users_adapter_and_bad_options(tmp_path, capsys):
    assert main(["run", "--robot", "nosuchmodule:Arm", "--urdf", "ur5", "--out",
                 str(tmp_path / "a")]) == 2
    assert "cannot import the module 'nosuchmodule'" in capsys.readouterr().err
    assert main(["run", "--robot", "mine:Arm", "--out", str(tmp_path / "b")]) == 2
    assert "needs --urdf" in capsys.readouterr().err
    assert main(["run", "--robot", "sim:ur5", "--safety", "torque=clip", "--out",
                 str(tmp_path / "c")]) == 2
    assert "--safety torque must be one of off, warn, stop" in capsys.readouterr().err


def test_ctrl_c_stops_safely_and_exits_130(tmp_path):
    # Started with SIGINT ignored, as a shell starts a background job (the test suite may
    # itself be one): the run heeds Ctrl-C all the same. In its own process group, all of
    # which is killed if it hangs (the simulated robot's process with it), saying its output.
    env = {**os.environ, "PYTHONPATH": str(CHECKOUT)}
    out = tmp_path / "run"
    command = [sys.executable, "-m", "nftsmc_pin.cli", "run", "--robot", "sim:ur5",
               "--duration", "60", "--out", str(out), *FAST]
    process = subprocess.Popen(["/bin/sh", "-c", 'trap "" INT; exec "$@"', "sh", *command],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=env, start_new_session=True)
    try:
        give_up = time.monotonic() + 60
        while _robot_period(process.pid) < 100:  # the loop under way: the robot's clock runs
            assert time.monotonic() < give_up and process.poll() is None
            time.sleep(0.05)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
    except (subprocess.TimeoutExpired, AssertionError):
        _kill_group(process.pid)
        printed, err = process.communicate()
        pytest.fail(f"the run did not end after Ctrl-C (exit {process.returncode}); it "
                    f"printed:\n{printed}\n{err}")
    try:
        assert process.returncode == 130, err
        assert "nftsmc-pin run: interrupted (Ctrl-C): stopped safely at t = " in err
        assert len(nf.Result.load(out / "result.npz").t) > 0
        assert not _has_child(process.pid)
    finally:
        _kill_group(process.pid)  # (nothing is left: this is for a failing test)


def _kill_group(pgid: int) -> None:
    """Kill process group ``pgid`` (a run and its children); unlink the run's segment."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pgid, signal.SIGKILL)
    for path in glob.glob(f"/dev/shm/{PREFIX}{pgid}_*"):  # (its resource tracker killed too)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)


def test_a_ctrl_c_while_the_log_is_written_waits_for_it_and_exits_130(tmp_path, monkeypatch,
                                                                     capsys):
    command = importlib.import_module("nftsmc_pin.cli.run")
    write = command._write

    def pressed_then_written(*args):
        signal.getsignal(signal.SIGINT)(signal.SIGINT, None)  # the user presses Ctrl-C now
        return write(*args)

    monkeypatch.setattr(command, "_write", pressed_then_written)
    out = tmp_path / "run"
    assert main(["run", "--robot", "sim:ur5", "--duration", "0.1", "--out", str(out),
                 *FAST]) == 130
    assert "nftsmc-pin run: interrupted (Ctrl-C)" in capsys.readouterr().err
    assert all((out / name).is_file() for name in ("result.npz", "result.csv", "summary.json"))
    assert leftovers() == ([], [])


def _robot_period(pid: int) -> int:
    """The period the simulated robot of process ``pid`` is at (-1 before it exists).

    Read from its shared-memory segment (its header's int64 slots, STATE_K the second).
    """
    for path in glob.glob(f"/dev/shm/{PREFIX}{pid}_*"):
        with contextlib.suppress(OSError):
            header = np.frombuffer(Path(path).read_bytes()[:64], dtype=np.int64)
            return int(header[STATE_K])
    return -1


def _has_child(pid: int) -> bool:
    """Whether process ``pid`` has a child (the simulated robot) alive."""
    for status in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = status.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            return True
    return False


def test_a_users_adapter_runs_as_module_class(tmp_path, monkeypatch, capsys):
    (tmp_path / "myadapter.py").write_text(
        "import nftsmc_pin as nf\n"
        "class Arm(nf.SimulatedRobot):\n"
        "    def __init__(self, rate=1000.0):\n"
        "        super().__init__(nf.load_model(nf.example_robot_urdf('ur5')), rate)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "run"
    assert main(["run", "--robot", "myadapter:Arm", "--urdf", "ur5", "--robot-option",
                 "rate=1000", "--duration", "0.2", "--out", str(out), *FAST]) == 0
    result = nf.Result.load(out / "result.npz")
    assert result.settings["robot"]["kind"] == "simulated"
    assert abs(result.q - result.q[0]).max() < 0.05  # no reference: the first state held
    sys.modules.pop("myadapter", None)
    assert leftovers() == ([], [])


ADAPTER = """
import nftsmc_pin as nf
CLOSED = []
class Arm(nf.SimulatedRobot):
    def __init__(self, rate=1000.0):
        super().__init__(nf.load_model(nf.example_robot_urdf('ur5')), rate)
    def close(self):
        if not self._closed:
            CLOSED.append(True)
        super().close()
    def __del__(self):  # only the closes of the run counted
        pass
class Crashes:
    name = "crashes"
    def __init__(self, model):
        self.model, self.data, self.calls = model, model.createData(), 0
    def compute(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        if self.calls == 20:
            raise ZeroDivisionError("a bug in the law")
        return nf.gravity(self.model, self.data, q)
"""


def test_bad_safety_and_robot_options_are_one_line_errors_and_the_adapter_is_closed(
        tmp_path, monkeypatch, capsys):
    (tmp_path / "myarm.py").write_text(ADAPTER)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["run", "--robot", "sim:ur5", "--safety", "foo=1", "--out",
                 str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--safety foo: not a check or threshold" in err and "Traceback" not in err
    assert main(["run", "--robot", "myarm:Arm", "--urdf", "ur5", "--robot-option", "host=1",
                 "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "--robot-option: myarm:Arm refused the options ['host']" in err
    import myarm

    assert main(["run", "--robot", "myarm:Arm", "--urdf", "ur5", "--robot-option",
                 "rate=500", "--rate", "1000", "--out", str(tmp_path / "c"), *FAST]) == 2
    assert "not the robot's own rate" in capsys.readouterr().err
    assert myarm.CLOSED == [True]  # built, refused by the loop's checks, closed
    sys.modules.pop("myarm", None)
    assert leftovers() == ([], [])


def test_a_controller_crash_exits_3_after_the_safe_stop_with_its_log(tmp_path, monkeypatch,
                                                                     capsys):
    (tmp_path / "mylaw.py").write_text(ADAPTER)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "run"
    assert main(["run", "--robot", "sim:ur5", "--controller", "mylaw:Crashes", "--duration",
                 "1", "--out", str(out), *FAST[-4:]]) == 3
    err = capsys.readouterr().err
    assert "failed: the run crashed:" in err and "a bug in the law" in err
    result = nf.Result.load(out / "result.npz")
    assert len(result.t) == 19 and result.settings["stop"]["check"] == "controller"
    sys.modules.pop("mylaw", None)
    assert leftovers() == ([], [])


def test_gains_from_runs_the_given_initial_error_and_rate(tmp_path, capsys):
    from nftsmc_pin.cli.app import build_parser
    from nftsmc_pin.cli.run import scenario_of

    design = tmp_path / "design.json"  # a design file as `design --out` writes (no robot)
    design.write_text(json.dumps({"controller": "nftsmc", "gains": {"k1": 5.0, "K": 0.2},
                                  "scenario": {"initial_error": 0.05, "dt": 2e-3,
                                               "duration": 3.0, "actuator_limit": "urdf"}}))
    urdf = nf.example_robot_urdf("ur5")
    args = build_parser().parse_args(["run", "--robot", "sim:ur5", "--gains-from", str(design),
                                      "--initial-error", "0.2", "--rate", "250"])
    scenario = scenario_of(args, str(urdf))
    assert scenario.initial_error == 0.2 and scenario.dt == 4e-3 and scenario.duration == 5.0
    assert scenario.gains["k1"] == 5.0 and scenario.actuator_limit == "urdf"
    err = capsys.readouterr().err
    assert "initial_error 0.2 (designed for 0.05)" in err and "dt 0.004 (designed for 0.002)" in err
    args = build_parser().parse_args(["run", "--robot", "sim:ur5", "--gains-from", str(design)])
    assert scenario_of(args, str(urdf)).initial_error == 0.05  # the design's, when not given


def test_counts_of_safety_and_faults_are_whole_numbers(tmp_path, capsys):
    from nftsmc_pin.cli.options import key_values

    counts = key_values(["stale_periods=10", "overrun_periods=3", "late_every=2"], "--fault")
    assert counts == {"stale_periods": 10, "overrun_periods": 3, "late_every": 2}
    assert all(type(value) is int for value in counts.values())
    assert main(["run", "--robot", "sim:ur5", "--safety", "stale_periods=2.5", "--out",
                 str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--safety stale_periods=2.5: stale_periods must be an integer" in err
