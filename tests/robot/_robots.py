"""Helpers of the robot tests: the UR5 and its scenario, a law that pushes, leftovers."""

from __future__ import annotations

import _thread
import contextlib
import glob
import multiprocessing
import os
import signal
import time

import numpy as np

import nftsmc_pin as nf
from nftsmc_pin.model.dynamics import dof_names
from nftsmc_pin.paper import NFTSMC_GAINS
from nftsmc_pin.robot.simulated import PREFIX

#: Relaxed timing checks for normal runs on a loaded machine: the tests check behaviour,
#: never speed (a stall of the test machine must not stop a run that tests something else).
RELAXED = nf.Safety(stale_periods=10_000, overrun="off")


def ur5_scenario(duration: float = 0.3):
    """The UR5's default scenario (nftsmc, the inside reference, 0.1 rad off), prepared.

    The paper's gains: a law without gains would be designed for the UR5 first (seconds).
    """
    scenario = nf.Scenario(urdf=str(nf.example_robot_urdf("ur5")), duration=duration,
                           gains=dict(NFTSMC_GAINS))
    return scenario, scenario.prepare()


def ur5_robot(prepared, **options) -> nf.SimulatedRobot:
    """A simulated UR5 at 1 kHz starting at the scenario's initial state."""
    return nf.SimulatedRobot(prepared.plant, 1000.0, q0=prepared.q0, v0=prepared.v0, **options)


class Push:
    """A law of its own: a constant torque ``tau`` [N m] whatever the state."""

    name = "push"

    def __init__(self, model, tau):
        self.model, self.tau = model, np.asarray(tau, dtype=float)

    def compute(self, q, v, q_ref, v_ref, a_ref):
        return self.tau.copy()


class NaNAfter:
    """A law of its own: gravity compensation, then NaN from ``after`` calls on."""

    name = "nan-after"

    def __init__(self, model, after: int):
        self.model, self.data, self.after, self.calls = model, model.createData(), after, 0

    def compute(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        tau = nf.gravity(self.model, self.data, q)
        return tau * np.nan if self.calls > self.after else tau


def leftovers() -> tuple[list, list]:
    """(child processes still alive, shared-memory segments of this process still there)."""
    children = [child for child in multiprocessing.active_children()]
    segments = glob.glob(f"/dev/shm/{PREFIX}{os.getpid()}_*")
    return children, segments


class Recorder:
    """An adapter around another, its joints listed in reverse, every torque sent kept."""

    def __init__(self, robot):
        self.robot, self.sent = robot, []
        self.joint_names = list(robot.joint_names)[::-1]

    def start(self):
        self.robot.start()

    def read(self):
        t, q, v = self.robot.read()
        return nf.RobotState(t, q[::-1], v[::-1])

    def send(self, tau):
        self.sent.append(np.array(tau[::-1]))
        self.robot.send(tau[::-1])

    def close(self):
        self.robot.close()


class CtrlCAfter:
    """A law of its own: gravity compensation; at call ``after`` the user presses Ctrl-C.

    ``swallow``: the Ctrl-C lands where its KeyboardInterrupt is swallowed (as in a C
    library's callback, which only prints it): SIGINT's handler run in the call, its
    KeyboardInterrupt ignored.
    """

    name = "ctrl-c-after"

    def __init__(self, model, after: int, swallow: bool = False):
        self.model, self.data, self.after, self.calls = model, model.createData(), after, 0
        self.swallow = swallow

    def compute(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        if self.calls == self.after and self.swallow:
            with contextlib.suppress(KeyboardInterrupt):
                signal.getsignal(signal.SIGINT)(signal.SIGINT, None)
        elif self.calls == self.after:
            _thread.interrupt_main()  # SIGINT's effect: KeyboardInterrupt in the main thread
        return nf.gravity(self.model, self.data, q)


class WallClock:
    """An adapter of its own in this process: states on the wall clock, every torque kept.

    Its ``read()`` does not wait: it returns the state of the period the wall clock is in
    (t = k dt), at ``q`` and ``v(k)``; ``freeze_at`` stops its time at that period (alive,
    taking torques); ``fail`` = (method, call, exception) makes that call raise.
    """

    read_waits = False

    def __init__(self, model, q, *, dt=1e-3, v=None, freeze_at=None, fail=None,
                 compensates_gravity=False):
        self.model, self.q, self.dt = model, np.asarray(q, dtype=float), dt
        self.joint_names = dof_names(model)
        self.v = v or (lambda k: np.zeros(model.nv))
        self.freeze_at, self.fail = freeze_at, fail
        self.compensates_gravity = compensates_gravity
        self.sent, self.reads, self.read_ks, self.closed = [], 0, [], 0
        self.origin = None

    def start(self):
        self.origin = time.perf_counter()

    def _maybe_fail(self, method: str, calls: int):
        if self.fail is not None and self.fail[0] == method and self.fail[1] == calls:
            raise self.fail[2]

    def read(self):
        self.reads += 1
        self._maybe_fail("read", self.reads)
        k = int((time.perf_counter() - self.origin) / self.dt)
        if self.freeze_at is not None:
            k = min(k, self.freeze_at)
        self.read_ks.append(k)
        return nf.RobotState(k * self.dt, self.q.copy(), np.asarray(self.v(k), dtype=float))

    def send(self, tau):
        self.sent.append(np.array(tau, dtype=float))
        self._maybe_fail("send", len(self.sent))

    def close(self):
        self.closed += 1


class Raises:
    """A law of its own: gravity compensation, then ``exception`` at call ``at``."""

    name = "raises"

    def __init__(self, model, at: int, exception: BaseException):
        self.model, self.data, self.at, self.exception, self.calls = (
            model, model.createData(), at, exception, 0)

    def compute(self, q, v, q_ref, v_ref, a_ref):
        self.calls += 1
        if self.calls == self.at:
            raise self.exception
        return nf.gravity(self.model, self.data, q)
