"""The loop on a simulated UR5: a normal run, and each fault it must stop safely on."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import warnings

import numpy as np
import pinocchio as pin
import pytest

import nftsmc_pin as nf
from nftsmc_pin.robot import loop

from ._robots import (
    RELAXED,
    CtrlCAfter,
    NaNAfter,
    Push,
    Raises,
    Recorder,
    WallClock,
    leftovers,
    ur5_robot,
    ur5_scenario,
)


@pytest.fixture(scope="module")
def ur5():
    return ur5_scenario()


def test_a_normal_run_is_a_result_like_simulates(ur5, tmp_path):
    scenario, prepared = ur5
    robot = ur5_robot(prepared)
    result = nf.control_loop(robot, prepared.controller, prepared.reference, 0.3,
                             safety=RELAXED)
    assert leftovers() == ([], [])
    settings = result.settings
    assert settings["stop"] is None and settings["plant_engine"] == "robot"
    timing = settings["timing"]
    assert timing["periods"] == len(result.t) > 0
    assert timing["latency"]["p50_us"] > 0 and timing["robot_misses"] == robot.misses
    assert sum(timing["latency_histogram"]["counts"]) == len(result.t)
    assert timing["wake_late"] is None  # its read waits for the state: no sleep before it
    assert np.all(np.diff(result.t) > 0) and result.t[-1] < 0.3
    # the same Result: saved, loaded, measured like any run
    loaded = nf.Result.load(result.save(tmp_path / "run.npz"))
    np.testing.assert_array_equal(loaded.q, result.q)
    assert loaded.dof_names == robot.joint_names
    assert np.isfinite(nf.metrics(loaded).iae).all()
    # tracking: the simulated robot's error is the simulation's, within 2x (or a hair)
    sim = nf.simulate(prepared.plant, scenario.make_controller(prepared.plant),
                      prepared.reference, prepared.q0, prepared.v0, 0.3, 1e-3)
    rms = [np.sqrt(np.mean(run.e ** 2)) for run in (result, sim)]
    assert rms[0] <= 2 * rms[1] + 1e-3, rms


def test_computed_torque_compensates_the_robots_period(ur5):
    _, prepared = ur5
    law = nf.ComputedTorque(prepared.plant)
    assert law.hold_period is None  # until a run gives it its period
    result = nf.control_loop(ur5_robot(prepared), law, prepared.reference, 0.02,
                             safety=RELAXED)
    assert result.settings["hold_period"] == law.hold_period == 1e-3
    assert leftovers() == ([], [])


def after_start(robot, delay: float, action) -> list:
    """Call ``action()`` ``delay`` seconds after the robot has started (its timer in the list)."""
    timers = []
    original = robot.start

    def start():
        original()
        timers.append(threading.Timer(delay, action))
        timers[0].start()

    robot.start = start
    return timers


def test_a_killed_robot_stops_the_loop_with_its_log(ur5):
    _, prepared = ur5
    robot = ur5_robot(prepared)
    killed = after_start(robot, 0.15, lambda: os.kill(robot.process.pid, signal.SIGKILL))
    result = nf.control_loop(robot, prepared.controller, prepared.reference, 5.0,
                             safety=nf.Safety(overrun="off"))
    killed[0].join()
    stop = result.settings["stop"]
    assert stop["check"] == "stale" and "the robot stopped answering" in stop["reason"]
    assert stop["reason"].startswith(f"safety stop at t = {stop['time']:.4g} s:")
    assert len(result.t) > 0 and result.t[-1] <= stop["time"] < 1.0  # the log up to it
    assert leftovers() == ([], [])


def test_a_stalled_robot_stops_the_loop(ur5):
    _, prepared = ur5
    robot = ur5_robot(prepared, faults=nf.Faults(stall_at=0.05))
    result = nf.control_loop(robot, prepared.controller, prepared.reference, 5.0,
                             safety=nf.Safety(stale_periods=5, overrun="off"))
    stop = result.settings["stop"]
    assert stop["check"] == "stale" and "has not advanced for 5 periods" in stop["reason"]
    assert result.t[-1] < 0.05 + 1e-9
    assert leftovers() == ([], [])


def test_a_torque_beyond_the_limits_is_clipped_and_counted(ur5):
    _, prepared = ur5
    model = prepared.plant
    limit = np.array(model.effortLimit)
    push = Push(model, nf.gravity(model, model.createData(), prepared.q0) * 0 + 2 * limit)
    push.tau[:] = 0.0
    push.tau[0] = 3 * limit[0]  # the base joint: the arm turns, slowly, inside its limits
    robot = ur5_robot(prepared)
    with pytest.warns(nf.SafetyWarning, match="clipped"):
        result = nf.control_loop(robot, push, None, 0.1,
                                 safety=nf.Safety(stale_periods=10_000, overrun="off",
                                                  position="off", velocity="off"))
    assert result.settings["safety"]["counts"]["torque"] == len(result.t)
    np.testing.assert_array_equal(result.tau[:, 0], limit[0])  # what was sent, clipped
    assert leftovers() == ([], [])


def test_a_velocity_beyond_the_limits_stops_safely(ur5):
    _, prepared = ur5
    model = prepared.plant
    push = Push(model, np.zeros(6))
    push.tau[5] = model.effortLimit[5]  # the last wrist spins up past 3.2 rad/s
    robot = ur5_robot(prepared)
    result = nf.control_loop(robot, push, None, 2.0, safety=RELAXED)
    stop = result.settings["stop"]
    assert stop["check"] == "velocity" and "wrist_3_joint" in stop["reason"]
    assert abs(result.v[-1, 5]) <= model.velocityLimit[5]  # the log stops before it
    assert result.t[-1] < 1.0
    assert leftovers() == ([], [])


def test_a_nan_from_the_controller_stops_safely(ur5):
    _, prepared = ur5
    robot = ur5_robot(prepared)
    result = nf.control_loop(robot, NaNAfter(prepared.plant, 50), None, 1.0, safety=RELAXED)
    stop = result.settings["stop"]
    assert stop["check"] == "finite" and "torque is not finite" in stop["reason"]
    assert len(result.t) == 50 and np.isfinite(result.tau).all()
    assert leftovers() == ([], [])


def test_the_ctrl_c_tests_run_with_sigint_raising():
    # (tests/conftest.py's fixture: with SIGINT ignored, as in a shell's background job,
    # the Ctrl-C tests below would pass or fail by test order)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ctrl_c_stops_safely_and_keeps_the_log(ur5):
    _, prepared = ur5
    robot = ur5_robot(prepared)
    with pytest.raises(nf.RobotInterrupted) as caught:
        nf.control_loop(robot, CtrlCAfter(prepared.plant, 40), None, 5.0, safety=RELAXED)
    result = caught.value.result
    assert result.settings["stop"]["check"] == "interrupt"
    assert "interrupted (Ctrl-C)" in str(caught.value) and len(result.t) > 0
    assert leftovers() == ([], [])


def test_joints_are_matched_by_name_and_a_stop_brakes_then_sends_zero(ur5):
    _, prepared = ur5
    model = prepared.plant
    robot = Recorder(ur5_robot(prepared))  # its joints in the reverse order
    result = nf.control_loop(robot, NaNAfter(model, 30), None, 1.0, model=model,
                             safety=RELAXED)
    assert result.settings["stop"]["check"] == "finite"
    np.testing.assert_allclose(result.q[0], prepared.q0)  # read back in the model's order
    data = model.createData()
    np.testing.assert_allclose(robot.sent[0], nf.gravity(model, data, prepared.q0))
    braking = robot.sent[30:-1]  # after the NaN: damping + gravity, then zero torque
    assert len(braking) >= 10 and all(np.isfinite(tau).all() for tau in braking)
    q, v = result.q_final, result.v_final  # the state the stop saw
    expected = pin.rnea(model, data, q, v, -nf.SafeStop().damping * v)
    np.testing.assert_allclose(braking[0], expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))
    with pytest.raises(nf.InvalidInputError, match="do not match the URDF's joints"):
        robot.joint_names = ["a", "b", "c", "d", "e", "f"]
        nf.control_loop(robot, NaNAfter(model, 30), None, 1.0, model=model)
    assert leftovers() == ([], [])


def test_bad_arguments_are_refused_before_the_robot_starts(ur5):
    _, prepared = ur5
    robot = ur5_robot(prepared)
    for kwargs, match in (({"rate": 500.0}, "robot's own rate"), ({"limits": "max"}, "limits"),
                          ({"safety": "strict"}, "Safety")):
        with pytest.raises(nf.InvalidInputError, match=match):
            nf.control_loop(robot, prepared.controller, None, 0.1, **kwargs)
    with pytest.raises(nf.InvalidInputError, match="not a robot adapter"):
        nf.control_loop(object(), prepared.controller, None, 0.1)
    assert robot.process is None
    robot.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert leftovers() == ([], [])


def test_a_stalled_robot_ends_the_run_even_with_the_stale_check_off(ur5):
    _, prepared = ur5
    robot = ur5_robot(prepared, faults=nf.Faults(stall_at=0.02))
    result = nf.control_loop(robot, prepared.controller, prepared.reference, 0.1,
                             safety=nf.Safety(stale="off", overrun="off"))
    stop = result.settings["stop"]
    assert stop["check"] == "stale" and "did not reach the run's end within 1 s" in stop["reason"]
    assert leftovers() == ([], [])


# -- adapters of one's own (in this process, on the wall clock) -----------------------------

def _hold(prepared, robot, duration=0.1, law=None, **kwargs):
    law = Push(prepared.plant, np.full(6, 1.0)) if law is None else law
    return nf.control_loop(robot, law, None, duration, model=prepared.plant,
                           **{"safety": RELAXED, **kwargs})


def test_a_robot_that_compensates_gravity_gets_the_laws_torque_minus_gravity(ur5):
    _, prepared = ur5
    model, q0 = prepared.plant, prepared.q0
    data, damping = model.createData(), nf.SafeStop().damping
    g = nf.gravity(model, data, q0)
    fast = np.zeros(6)
    fast[0] = 100.0  # beyond the velocity limit at the 20th period: a stop that brakes
    robot = WallClock(model, q0, v=lambda k: fast if k >= 20 else np.zeros(6),
                      compensates_gravity=True)
    result = _hold(prepared, robot, 1.0)
    assert result.settings["stop"]["check"] == "velocity"
    np.testing.assert_allclose(robot.sent[0], 1.0 - g, atol=1e-9)  # the law's 1 N m, no G
    braking = robot.sent[len(result.t):-1]
    assert braking, "the safe command was sent"
    expected = pin.rnea(model, data, q0, fast, -damping * fast) - g  # damping only, no G
    limit = model.effortLimit
    np.testing.assert_allclose(braking[0], np.clip(expected + g, -limit, limit) - g,
                               atol=1e-9)
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))
    assert robot.closed == 1


@pytest.mark.parametrize("fail", [("read", 20, RuntimeError("network hiccup")),
                                  ("read", 20, TimeoutError("no packet")),
                                  ("send", 10, OSError("socket closed"))])
def test_any_adapter_error_stops_safely_and_keeps_the_log(ur5, fail):
    _, prepared = ur5
    robot = WallClock(prepared.plant, prepared.q0, fail=fail)
    result = _hold(prepared, robot, 1.0)
    stop = result.settings["stop"]
    assert stop["check"] == "stale" and type(fail[2]).__name__ in stop["reason"]
    assert len(result.t) > 0 and robot.closed == 1
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))
    if fail[0] == "read":  # it still takes torques: gravity of its last q before zero
        g = nf.gravity(prepared.plant, prepared.plant.createData(), prepared.q0)
        np.testing.assert_allclose(robot.sent[-2], g, atol=1e-9)


def test_a_frozen_robot_clock_gets_the_gravity_hold_before_zero(ur5):
    _, prepared = ur5
    robot = WallClock(prepared.plant, prepared.q0, freeze_at=30)
    result = _hold(prepared, robot, 1.0, safety=nf.Safety(overrun="off", stale_periods=5))
    assert result.settings["stop"]["check"] == "stale"
    g = nf.gravity(prepared.plant, prepared.plant.createData(), prepared.q0)
    holding = robot.sent[len(result.t):-1]
    assert len(holding) >= 10  # about 0.2 s of it, one per period
    np.testing.assert_allclose(holding[0], g, atol=1e-9)
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))


def test_a_robot_whose_read_does_not_wait_is_read_as_each_state_comes(ur5):
    _, prepared = ur5
    robot = WallClock(prepared.plant, prepared.q0)
    result = _hold(prepared, robot, 0.3)
    timing = result.settings["timing"]
    assert result.settings["stop"] is None
    # Counts, not speed. A state is skipped when this machine stalls the loop a whole
    # period (0 of 300 on a quiet machine; 40 of 300 seen under a loaded test suite); a stale
    # read is the loop reading before the state is due, which the arrival estimate avoids
    # (108 of 300 when it drifted a period late).
    assert timing["skipped_states"] <= 0.25 * len(result.t), timing
    assert timing["stale_reads"] <= 0.1 * len(result.t), timing
    assert set(timing["wake_late"]) >= {"p50_us", "max_us"}  # it slept before polling
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))  # a normal end: zero torque


@pytest.mark.parametrize("level", ["warn", "off"])
def test_a_non_finite_torque_is_never_sent_whatever_the_level(ur5, level):
    _, prepared = ur5
    robot = WallClock(prepared.plant, prepared.q0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", nf.SafetyWarning)
        result = _hold(prepared, robot, 0.1, law=NaNAfter(prepared.plant, 5),
                       safety=nf.Safety(finite=level, overrun="off", stale_periods=10_000))
    assert result.settings["stop"] is None
    assert all(np.isfinite(tau).all() for tau in robot.sent)
    assert result.settings["timing"]["replaced_torques"] == len(result.t) - 5 > 0


def test_a_controller_exception_stops_safely_and_keeps_the_log(ur5):
    _, prepared = ur5
    robot = WallClock(prepared.plant, prepared.q0)
    with pytest.raises(nf.RunFailedError, match="ZeroDivisionError: bug") as caught:
        _hold(prepared, robot, 1.0, law=Raises(prepared.plant, 20, ZeroDivisionError("bug")))
    result = caught.value.result
    assert result.settings["stop"]["check"] == "controller" and len(result.t) == 19
    assert len(robot.sent) > 25  # the safe command, then zero
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))
    assert robot.closed == 1


def test_a_second_ctrl_c_during_the_zero_torque_sends_it_again(ur5):
    _, prepared = ur5

    class Interrupting(WallClock):
        def send(self, tau):
            super().send(tau)
            if not np.any(tau) and len(self.sent) > 5 and not getattr(self, "done", False):
                self.done = True
                raise KeyboardInterrupt

    robot = Interrupting(prepared.plant, prepared.q0)
    with pytest.raises(nf.RobotInterrupted) as caught:
        _hold(prepared, robot, 0.05)
    assert len(caught.value.result.t) > 0
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))
    np.testing.assert_array_equal(robot.sent[-2], np.zeros(6))  # sent again
    assert robot.closed == 1


def test_ctrl_c_during_close_lets_close_finish(ur5):
    _, prepared = ur5

    class SlowClose(WallClock):
        def close(self):
            os.kill(os.getpid(), signal.SIGINT)  # the user presses Ctrl-C now
            time.sleep(0.01)
            self.closed += 1

    # Another thread in the process, as a user's program (or this test suite) has: the
    # system may hand it the signal, which a mask on the loop's thread would not hold back.
    done = threading.Event()
    other = threading.Thread(target=lambda: done.wait(10.0), daemon=True)
    other.start()
    robot = SlowClose(prepared.plant, prepared.q0)
    try:
        with pytest.raises(nf.RobotInterrupted) as caught:
            _hold(prepared, robot, 0.05)
    finally:
        done.set()
        other.join()
    assert robot.closed == 1 and len(caught.value.result.t) > 0


def test_an_adapter_is_closed_when_the_checks_before_the_run_refuse(ur5):
    _, prepared = ur5
    robot = WallClock(prepared.plant, prepared.q0)
    with pytest.raises(nf.InvalidInputError, match="limits"):
        nf.control_loop(robot, prepared.controller, None, 0.1, limits="max")
    assert robot.closed == 1 and robot.origin is None


#: The loop's steps: the calls made by these functions (those they make are not counted).
_STEPS = {getattr(loop, name, None) for name in ("control_loop", "_drive")} | {
    getattr(loop._Loop, name, None) for name in ("drive", "halt")}
_STEP_CODES = {function.__code__ for function in _STEPS if function is not None}


class _CtrlCAtCall:
    """A trace function: the SIGINT handler run as the loop's ``at``-th step starts.

    Python runs a signal's handler when a function starts (among other points): this puts
    a Ctrl-C at each step of the loop (its checks, warm-up, start, first read, set-up,
    periods, stop, close, log), deterministically.
    """

    def __init__(self, at: int):
        self.at, self.calls = at, 0

    def __call__(self, frame, event, arg):
        if event == "call" and frame.f_back is not None and (
                frame.f_back.f_code in _STEP_CODES):
            self.calls += 1
            if self.calls == self.at:
                self.callee = frame.f_back.f_code.co_name, frame.f_code.co_name
                handler = signal.getsignal(signal.SIGINT)  # what Python runs on SIGINT
                handler(signal.SIGINT, frame)
        return None


def test_a_ctrl_c_at_any_step_of_the_loop_stops_safely(ur5):
    # Before the robot's first state: a plain KeyboardInterrupt, the robot closed (if
    # touched). From it on: RobotInterrupted with the log, after zero torque (the last
    # sent) and close(); as the handler is put back at the end, the log is returned.
    _, prepared = ur5
    stop, at = nf.SafeStop(duration=0.002), 0
    while True:
        at += 1
        robot, trace = WallClock(prepared.plant, prepared.q0), _CtrlCAtCall(at)
        sys.settrace(trace)
        try:
            _hold(prepared, robot, 0.005, stop=stop)
            outcome = "returned"
        except nf.RobotInterrupted as caught:
            outcome = "interrupted" if caught.result is not None else "no log"
        except KeyboardInterrupt:
            outcome = "plain" if robot.reads == 0 else "plain after the first state"
        finally:
            sys.settrace(None)
        if trace.calls < at:  # the run ended before its at-th call: every step was tried
            assert outcome == "returned" and robot.closed == 1
            break
        expected = "plain" if robot.reads == 0 else "interrupted"
        if trace.callee == ("control_loop", "__exit__"):  # the handler put back: run over
            expected = "returned"
        # (as the handler is made and installed: the robot untouched, not closed)
        untouched = robot.origin is None and trace.callee[1] in ("__init__", "helper", "__enter__")
        closed = 0 if untouched else 1
        assert (outcome, robot.closed) == (expected, closed), f"Ctrl-C at call {at}"
        if robot.sent:
            np.testing.assert_array_equal(robot.sent[-1], np.zeros(6), f"call {at}")
    assert at > 5


#: The code of the loop's steps whose every line a Ctrl-C is put at.
_LINE_CODES = {function.__code__ for function in (
    loop.control_loop, loop._drive, loop._outcome, loop._Loop.drive, loop._Loop._armed_go,
    loop._Loop.go, loop._Loop.halt, loop._Loop._armed_brake)}


class _CtrlCAtLine:
    """A trace function: the SIGINT handler run at the loop's ``at``-th line event (and at
    the ``presses − 1`` lines after it): a double Ctrl-C, its second press at the very next
    line, deterministically (Python runs a signal's handler between bytecodes)."""

    def __init__(self, at: int, presses: int):
        self.at, self.presses, self.lines = at, presses, 0

    def __call__(self, frame, event, arg):
        if event == "call":
            return self if frame.f_code in _LINE_CODES else None
        if event == "line":
            self.lines += 1
            if self.at <= self.lines < self.at + self.presses:
                signal.getsignal(signal.SIGINT)(signal.SIGINT, frame)
        return self


@pytest.mark.parametrize("presses", [1, 2])
@pytest.mark.parametrize("first", [False, True], ids=["one", "after-the-laws"])
def test_a_ctrl_c_or_two_at_any_line_of_the_loop_ends_on_zero_torque(ur5, presses, first):
    # Once a torque has been sent: zero torque the last one sent, the robot closed once,
    # the log kept (RobotInterrupted with it, or the result if the Ctrl-C came too late);
    # ``first``: after a Ctrl-C at the law's first call (so that the lines' one is a
    # second Ctrl-C, in the stop's braking, zero torque, close, the log).
    _, prepared = ur5
    stop, at = nf.SafeStop(duration=0.001), 0
    while True:
        at += 1
        robot, trace = WallClock(prepared.plant, prepared.q0), _CtrlCAtLine(at, presses)
        law = CtrlCAfter(prepared.plant, 1) if first else None
        sys.settrace(trace)
        try:
            log = _hold(prepared, robot, 0.002, law=law, stop=stop)
        except nf.RobotInterrupted as caught:
            log = caught.result
        except KeyboardInterrupt:
            log = None
        finally:
            sys.settrace(None)
        if trace.lines < at:  # every line was tried
            break
        if robot.sent:
            assert (robot.closed, log is not None) == (1, True), f"Ctrl-C at line event {at}"
            np.testing.assert_array_equal(robot.sent[-1], np.zeros(6),
                                          f"Ctrl-C at line event {at}")
    assert at > 20


def test_a_ctrl_c_whose_keyboard_interrupt_is_swallowed_still_stops_the_run(ur5):
    _, prepared = ur5
    robot = WallClock(prepared.plant, prepared.q0)
    with pytest.raises(nf.RobotInterrupted) as caught:  # (before: the whole 1 s run)
        _hold(prepared, robot, 1.0, law=CtrlCAfter(prepared.plant, 20, swallow=True))
    assert len(caught.value.result.t) == 20 and robot.closed == 1
    np.testing.assert_array_equal(robot.sent[-1], np.zeros(6))
