"""The simulated robot: its own process and clock, held torques and misses, faults, cleanup."""

from __future__ import annotations

import multiprocessing
import multiprocessing.process
import os
import signal
import sys
import time

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.robot.simulated import Exchange

from ._robots import leftovers, ur5_robot, ur5_scenario


@pytest.fixture(scope="module")
def prepared():
    return ur5_scenario()[1]


def test_the_robot_runs_in_its_own_process_and_waits_for_its_first_torque(prepared):
    with ur5_robot(prepared) as robot:
        robot.start()
        assert robot.process.pid != os.getpid() and robot.process.is_alive()
        first = robot.read()
        assert first.t == 0.0
        np.testing.assert_array_equal(first.q, prepared.q0)
        time.sleep(0.02)  # brakes on until the first torque: its time does not advance
        assert robot.read(wait=0.0).t == 0.0
        assert robot.joint_names == list(nf.load_model(nf.example_robot_urdf("ur5")).names)[1:]
    assert leftovers() == ([], [])


def test_a_missing_torque_is_held_and_counted(prepared):
    model = prepared.plant
    data = model.createData()
    with ur5_robot(prepared) as robot:
        robot.start()
        state = robot.read()
        robot.send(pin.computeGeneralizedGravity(model, data, state.q))  # the clock starts
        give_up, later = time.monotonic() + 10.0, state
        while later.t < 0.02 and time.monotonic() < give_up:  # no torque for 20 periods
            later = robot.read()  # (as long as this machine takes: a count, not a speed)
    assert later.t >= 0.02
    assert robot.misses >= 10 and robot.periods >= robot.misses
    # held gravity compensation: the arm barely moved (zero torque would drop it)
    assert np.abs(later.q - prepared.q0).max() < 0.05
    assert leftovers() == ([], [])


def test_the_seqlock_refuses_a_state_being_written():
    exchange = Exchange(bytearray(Exchange.size(2, 2)), 2, 2)
    exchange.publish(3, 0.003, [1.0, 2.0], [3.0, 4.0])
    k, values = exchange.read_state()
    assert k == 3 and values.tolist() == [0.003, 1.0, 2.0, 3.0, 4.0]
    exchange.ints[0] += 1  # a writer in the middle of its write
    assert exchange.read_state() is None and exchange.read_torque() is None


def test_a_stalled_robot_keeps_its_time(prepared):
    with ur5_robot(prepared, faults=nf.Faults(stall_at=0.0)) as robot:
        robot.start()
        robot.send(np.zeros(6))
        times = {robot.read().t for _ in range(5)}
    assert times == {0.0}
    assert leftovers() == ([], [])


def test_a_dead_robot_is_said_to_be_gone(prepared):
    with ur5_robot(prepared, faults=nf.Faults(die_at=0.005)) as robot:
        robot.start()
        robot.read()
        robot.send(np.zeros(6))
        robot.process.join(5.0)
        assert robot.process.exitcode == -signal.SIGKILL
        with pytest.raises(nf.RobotError, match="process ended"):
            for _ in range(20):
                robot.read()
    assert leftovers() == ([], [])


def test_sensor_noise_is_the_run_cores(prepared):
    noise = nf.MeasurementNoise(q_std=1e-3, seed=3)
    with ur5_robot(prepared, noise=noise) as robot:
        robot.start()
        first = robot.read()
    expected = pin.integrate(prepared.plant, prepared.q0, noise.sampler(6)(1)[0][0])
    np.testing.assert_allclose(first.q, expected, atol=1e-15)


def test_bad_arguments_are_refused_before_any_process(prepared):
    with pytest.raises(nf.InvalidInputError, match="rate"):
        nf.SimulatedRobot(prepared.plant, rate=0.0)
    with pytest.raises(nf.InvalidInputError, match="q0"):
        nf.SimulatedRobot(prepared.plant, q0=np.full(6, 9.0))
    with pytest.raises(nf.InvalidInputError, match="faults"):
        nf.SimulatedRobot(prepared.plant, faults="stall")
    robot = ur5_robot(prepared)
    with pytest.raises(nf.RobotError, match="start"):
        robot.read()
    robot.close()
    robot.close()  # twice is fine
    with pytest.raises(nf.RobotError, match="once"):
        robot.start()
    assert leftovers() == ([], [])


def test_the_mujoco_plant_runs_behind_the_same_interface():
    pytest.importorskip("mujoco")
    plant = nf.MujocoPlant(nf.example_robot_urdf("ur5"))
    model = plant.model
    with nf.SimulatedRobot(plant, 1000.0) as robot:
        assert robot.describe()["engine"] == "mujoco"
        robot.start()
        data = model.createData()
        state = robot.read()
        for _ in range(20):  # gravity compensation: the arm stays where it is
            robot.send(pin.computeGeneralizedGravity(model, data, state.q))
            state = robot.read()
    assert state.t > 0
    np.testing.assert_allclose(state.q, pin.neutral(model), atol=1e-3)
    assert leftovers() == ([], [])


def test_late_states_arrive_late(prepared):
    robot = ur5_robot(prepared, faults=nf.Faults(late_every=2, late_by=5e-4))
    result = nf.control_loop(robot, prepared.controller, prepared.reference, 0.1,
                             safety=nf.Safety(stale_periods=10_000, overrun="off"))
    late = result.settings["timing"]["arrival_late"]
    assert late["p99_us"] >= 400  # every other state at least 0.5 ms after its instant
    assert leftovers() == ([], [])


def test_an_interrupted_write_is_repaired_by_the_next():
    exchange = Exchange(bytearray(Exchange.size(2, 2)), 2, 2)
    exchange.write_torque(0, [1.0, 1.0])
    with pytest.raises(ValueError):
        exchange.write_torque(1, [1.0, 2.0, 3.0])  # fails half-way: its counter left odd
    assert exchange.read_torque() is None
    exchange.write_torque(2, [5.0, 6.0])
    tag, tau = exchange.read_torque()
    assert tag == 2 and tau.tolist() == [5.0, 6.0]
    with pytest.raises(ValueError):
        exchange.publish(1, 0.001, [1.0, 2.0, 3.0], [0.0, 0.0])
    exchange.publish(2, 0.002, [1.0, 2.0], [3.0, 4.0])
    assert exchange.read_state()[0] == 2


def test_a_failed_start_says_its_error_and_leaves_nothing(prepared, monkeypatch):
    robot = ur5_robot(prepared)

    def refuse(self):
        raise OSError(11, "Resource temporarily unavailable (fork)")

    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse)
    with pytest.raises(OSError, match="Resource temporarily unavailable"):
        robot.start()
    robot.close()  # again: nothing to do, no error
    assert leftovers() == ([], [])


class _CtrlCAtLine:
    """A trace function raising KeyboardInterrupt at the ``at``-th line run (any frame).

    Python runs a signal's handler between any two lines: this puts the Ctrl-C at a chosen
    one, deterministically.
    """

    def __init__(self, at: int):
        self.at, self.lines = at, 0

    def __call__(self, frame, event, arg):
        if event == "line":
            self.lines += 1
            if self.lines == self.at:
                raise KeyboardInterrupt
        return self


class _Blocked(Exception):
    """A read blocked (not an OSError, which the robot's read would take for a child gone)."""


def _alarm(signum, frame):
    raise _Blocked("read() blocked after a Ctrl-C interrupted the read before it")


def _read_in_time(robot, trace=None):
    """``robot.read()`` (traced by ``trace``), failing after 2 s instead of blocking."""
    signal.setitimer(signal.ITIMER_REAL, 2.0)
    sys.settrace(trace)
    try:
        return robot.read()
    finally:
        sys.settrace(None)
        signal.setitimer(signal.ITIMER_REAL, 0.0)


def test_a_ctrl_c_at_any_line_of_a_read_leaves_the_next_read_working(prepared):
    # The Ctrl-C of a run lands inside read() (the loop waits there) and the safe stop then
    # reads on: no line of the interrupted read may leave the pipes mid-message. Line `at`
    # of a read is interrupted, for at = 1, 2, ... until reads end before it (10 in a row).
    model = prepared.plant
    data = model.createData()
    previous = signal.signal(signal.SIGALRM, _alarm)
    at, longest, in_a_row = 1, 0, 0
    try:
        with nf.SimulatedRobot(model, 500.0, q0=prepared.q0, v0=prepared.v0) as robot:
            robot.start()
            state = robot.read()
            while in_a_row < 10 and at < 2000:
                robot.send(pin.computeGeneralizedGravity(model, data, state.q))
                trace = _CtrlCAtLine(at)
                try:
                    _read_in_time(robot, trace)
                    in_a_row, longest = in_a_row + 1, max(longest, trace.lines)
                except KeyboardInterrupt:
                    at, in_a_row = at + 1, 0
                state = _read_in_time(robot)
    finally:
        signal.signal(signal.SIGALRM, previous)
    assert at > max(longest, 50)  # every line of the longest read was interrupted once
    assert leftovers() == ([], [])
