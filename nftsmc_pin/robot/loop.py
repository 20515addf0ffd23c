"""The fixed-rate loop that drives a robot: :func:`control_loop`.

Each period the loop waits for the robot's next state, checks it, computes the torque,
checks and clips it, and sends it before the period's deadline:

1. **Wait.** The robot publishes a state every dt = 1 / ``rate`` of its own clock. The
   loop learns when they arrive: the wall time of the robot's time 0, T_0, is the least
   ``arrival − t`` seen (over windows of 1024 states, so that a drifting robot clock is
   followed); the next state is expected at T_0 + t_prev + dt. An adapter whose ``read()``
   waits for the next state itself (``read_waits = True``: a socket's blocking receive,
   the simulated robot's pipe) is read at once: the process sleeps in the kernel until
   the state comes, one wake-up per period. Otherwise the loop sleeps until ``spin``
   before the state is due (:func:`~.clock.sleep_until`) and then polls ``read()`` until
   the robot's time advances (up to one period past the instant due): the first read that
   shows the new time is its arrival, so T_0 is learnt from when states appear, not from
   when the loop chose to read (which would let it drift a period late).
2. **Check** the state (:class:`~.safety.Guard`): finite, inside the position and velocity
   limits, newer than the last (a time that stops for ``stale_periods`` periods, or a read
   that fails, is "the robot stopped answering").
3. **Compute** τ with the controller at the reference's instant k = round(t / dt), the
   run core's (:class:`~nftsmc_pin.sim.setup.RunSetup`: the same checks of the controller,
   the reference and the limits as :func:`~nftsmc_pin.sim.loop.simulate`, the same log and
   settings), clip it to the effort limits, send it.
4. **Time** it: the latency (state read to torque computed, checked and clipped: the
   work of the loop), the send, whether the torque left after the deadline T_0 + t + dt
   (an overrun), how late the loop woke and the state arrived.

Python's cyclic garbage collector is paused during the run (its pauses can last
milliseconds). A check at level ``stop`` (or Ctrl-C) ends the run with :class:`~.safety.SafeStop`'s
command, then zero torque, and the robot is closed; the log is kept up to that instant.
The stop's command depends on its cause: a robot whose time froze (or that did not reach
the run's end), or whose ``read()`` failed, still takes torques: it gets the gravity
compensation of its last measured q (no damping: its last v is stale) for the stop's
duration; a robot whose ``send()`` failed gets one zero torque, tried once. An exception
of the adapter (any, not only :class:`~nftsmc_pin.exceptions.RobotError`) is a stop
"the robot stopped answering"; one of the controller stops safely and is raised again with
the log as its ``result`` attribute. A normal end sends zero torque before ``close()``.
Zero torque and ``close()`` run with SIGINT held back (a second Ctrl-C then waits for them).
Ctrl-C acts at once during the start-up (before the loop has the robot's first state:
KeyboardInterrupt, the robot closed, no log), the periods and a stop's braking (once each:
a KeyboardInterrupt per arming); anywhere else (between the
first state and the first period, zero torque, ``close()``, the log's making) it is noted
and acted on when it can (:class:`_CtrlC`), so that it never skips the stop, ``close()``
or the log; one whose KeyboardInterrupt a C library's callback swallowed is not lost either.

An adapter with ``compensates_gravity = True`` (UR's direct torque, Franka's torque
interface) adds G(q) itself: the loop sends τ − G(q) (τ the law's, clipped), and the safe
command without G (damping only); its zero torque is the robot's own gravity compensation.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time

import numpy as np
import pinocchio as pin

from ..checks import positive_number
from ..controllers.base import Controller
from ..exceptions import (
    InvalidInputError,
    NftsmcError,
    NumericalError,
    RobotError,
    RobotInterrupted,
)
from ..model.dynamics import gravity
from ..sim.result import Result
from ..sim.setup import RunSetup, claimed
from .clock import SPIN, histogram, no_collections, percentiles, sleep_until
from .protocol import check_robot, joint_order
from .safety import Guard, SafeStop, Safety

#: States per window of the arrival-time estimate T_0.
WINDOW = 1024
#: A run stops when the robot's time has not reached its end this long after it [s] (also
#: when the stale check is off or warns: the loop always ends).
LATE_END = 1.0


def control_loop(robot, controller, reference, duration: float, *, rate: float = 1000.0,
                 limits="urdf", model: pin.Model | None = None, safety: Safety | None = None,
                 stop=None, spin: float = SPIN, progress=None) -> Result:
    """Drive ``robot`` with ``controller`` along ``reference`` for ``duration`` seconds.

    The robot is started, driven at ``rate`` and closed (whatever happens). The run starts
    from the robot's first state: ``reference`` None holds it.

    Args:
        robot: an adapter (:mod:`nftsmc_pin.robot.protocol`), e.g. a
            :class:`~nftsmc_pin.robot.simulated.SimulatedRobot`.
        controller: as :func:`~nftsmc_pin.sim.loop.simulate`'s (a library law or your own).
        reference: the trajectory (a Reference), or None to hold the first state.
        duration: how long [s]: a whole number of periods.
        rate: the control rate [Hz] (the robot's, when it declares ``rate``).
        limits: ``"urdf"``: the model's effort, position and velocity limits; None: none
            (the finite, stale and overrun checks remain).
        model: the robot's Pinocchio model (default: the controller's ``model``, else the
            robot's).
        safety: the checks' levels and thresholds (default :class:`~.safety.Safety()`).
        stop: the safe stop's command (default :class:`~.safety.SafeStop()`).
        spin: how long before a state is due the loop wakes to read it [s], for an adapter
            whose ``read()`` does not wait (:mod:`.clock`).
        progress: called as ``progress(k, N)`` about every 1 % of the run.

    Returns:
        A :class:`~nftsmc_pin.sim.result.Result` as :func:`~nftsmc_pin.sim.loop.simulate`'s,
        one row per period run, ``t`` the robot's time from its first state. Its settings
        add ``timing`` (latency p50/p99/p99.9/max [µs] and its histogram, ``send``,
        ``wake_late``,
        ``arrival_late``, ``deadline_misses``, ``skipped_states``, ``robot_misses``,
        ``replaced_torques``: non-finite torques replaced by the safe command, with the
        finite check at warn or off),
        ``safety`` (levels, counts) and ``stop``: None, or the check, the time and the
        one-line reason of a safety stop.

    Raises:
        InvalidInputError: bad arguments, as ``simulate``'s (checked after the robot's first
            state: the reference and the state inside the limits), or a robot whose joints
            are not the model's.
        RobotError: the robot did not start or gave no first state.
        RobotInterrupted: Ctrl-C, after the safe stop; its ``result`` holds the log.
        Exception: the controller's (or a ``progress`` callback's) exception, raised again
            after the safe stop, its ``result`` attribute the log up to then.
    """
    ctrl_c = _CtrlC()
    # the handler's block outermost: no line of this function runs once it is put back (a
    # Ctrl-C there would replace the log's RobotInterrupted with a plain KeyboardInterrupt)
    with ctrl_c.installed():
        try:
            guard, order, model, stop = _checked(robot, controller, rate, model, limits,
                                                 safety, stop)
            run, failure = _drive(robot, controller, reference, duration, rate, model,
                                  (order, guard, stop, spin, progress), ctrl_c)
            if ctrl_c.pressed and run.check is None:  # after the periods, before the log
                run.interrupted = True
                run.check, run.reason = "interrupt", (f"safety stop at t = "
                                                      f"{run.stop_time:.4g} s: interrupted "
                                                      "(Ctrl-C)")
            result = run.result()
        except BaseException:  # an adapter is closed whatever fails (once)
            if not ctrl_c.closed and callable(getattr(robot, "close", None)):
                _closed(robot)
            raise
        return _outcome(run, failure, result, ctrl_c)  # (a Ctrl-C from here: only noted)


def _outcome(run, failure, result, ctrl_c):
    """The run's log; raised with the controller's exception, or RobotInterrupted."""
    if failure is not None:
        with contextlib.suppress(AttributeError, TypeError):
            failure.result = result
        raise failure
    if run.interrupted or ctrl_c.pressed:
        reason = (result.settings["stop"] or {}).get("reason", "interrupted (Ctrl-C)")
        raise RobotInterrupted(reason, result=result)
    return result


def _drive(robot, controller, reference, duration, rate, model, parts, ctrl_c):
    """Start the robot, run the loop, stop it, close it: (the run, an exception to raise).

    A Ctrl-C (``ctrl_c`` armed) stops the start-up at once: KeyboardInterrupt, the robot
    closed. From the robot's first state on, one is noted until the loop's periods begin
    (then acted on: a stop with an empty log), and again once they end (see :class:`_CtrlC`).
    """
    order, guard, stop, spin, progress = parts
    run = None
    try:
        _warm_up(controller, model)
        ctrl_c.arm()  # (a Ctrl-C whose KeyboardInterrupt a callback swallowed acts here)
        robot.start()
        first = robot.read()
        ctrl_c.armed = False  # from the first state on, the run keeps a log
        q0, v0 = _to_model(first.q, order), _to_model(first.v, order)
        setup = RunSetup(model, controller, reference, q0, v0, duration, 1.0 / rate,
                         progress=progress)
        run = _Loop(setup, robot, order, guard, stop, spin, ctrl_c)
        with claimed(setup.law, setup.dt), no_collections():
            failure = run.drive(first)
    finally:
        ctrl_c.armed, ctrl_c.closed = False, True  # a Ctrl-C in close(): noted
        if _closed(robot) and run is not None:
            run.interrupted = True
    return run, failure


class _CtrlC:
    """SIGINT while a run drives a robot: KeyboardInterrupt while :attr:`armed`, else noted.

    Installed for a :func:`control_loop` on the main thread when SIGINT has Python's
    default handler (a handler of your own is left in place, and acts as it does). Armed
    during the start-up (a robot that does not start can be interrupted), the loop's
    periods and a stop's braking (a second Ctrl-C then goes straight to zero torque);
    elsewhere (between the first state and the first period, zero torque, ``close()``,
    the log's making) a Ctrl-C is only noted (:attr:`pressed`), so that no Ctrl-C lands
    where it would skip the safe stop or lose the log: the loop acts on it when it can.
    A KeyboardInterrupt that code in between swallows (a C library's callback, which only
    prints "Exception ignored": numba compiling is one) is not lost either: the loop looks
    at :attr:`pressed` before the robot starts and at every period.
    """

    def __init__(self):
        self.armed, self.pressed = True, False
        self.closed = False  # whether the loop has closed the robot (or is closing it)

    def __call__(self, signum, frame) -> None:
        """The handler: noted; KeyboardInterrupt if armed (once: it disarms)."""
        self.pressed = True
        if self.armed:
            self.fire()

    def fire(self) -> None:
        """KeyboardInterrupt, disarmed first: one per arming.

        A second Ctrl-C cannot then land in the block that handles the first: it is only
        noted (:attr:`pressed`).
        """
        self.armed = False
        raise KeyboardInterrupt

    def arm(self) -> None:
        """Armed; a Ctrl-C noted meanwhile acts now (KeyboardInterrupt, disarmed)."""
        self.armed = True
        if self.pressed:
            self.fire()

    @contextlib.contextmanager
    def installed(self):
        """The handler set for the block, the one found put back after it."""
        if (threading.current_thread() is not threading.main_thread()
                or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
            yield self
            return
        previous = signal.signal(signal.SIGINT, self)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)


def _checked(robot, controller, rate, model, limits, safety, stop):
    """The run's checks before the robot starts: (guard, joint order, model, stop)."""
    check_robot(robot)
    rate = positive_number("control_loop", "rate", rate, "Hz")
    own = getattr(robot, "rate", None)
    if own is not None and abs(float(own) - rate) > 1e-9 * rate:
        raise InvalidInputError(f"control_loop: rate {rate:g} Hz is not the robot's own rate "
                                f"({float(own):g} Hz)")
    model = _model_of(robot, controller, model)
    order = joint_order(robot, model)
    safety = Safety() if safety is None else safety
    if not isinstance(safety, Safety):
        raise InvalidInputError(f"control_loop: safety must be a Safety; got "
                                f"{type(safety).__name__}")
    stop = SafeStop() if stop is None else stop
    return Guard(model, limits, safety), order, model, stop


@contextlib.contextmanager
def sigint_blocked():
    """SIGINT held back while the block runs; a Ctrl-C pressed meanwhile acts when it ends.

    Python runs its signal handlers on the main thread, whichever thread the operating
    system delivered the signal to, so the handler is replaced for the block (a thread mask
    would not do: another thread of the process may take the signal): a Ctrl-C is noted,
    then handed to the handler the block found (by default, ``KeyboardInterrupt``).
    Elsewhere than on the main thread, where no handler can be set, the block runs as is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pressed = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pressed.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if pressed and callable(previous):
            previous(signal.SIGINT, pressed[0])
        elif pressed and previous == signal.SIG_DFL:
            raise KeyboardInterrupt


def _closed(robot) -> bool:
    """``robot.close()`` with SIGINT held back; whether a Ctrl-C came meanwhile."""
    try:
        with sigint_blocked():
            robot.close()
    except KeyboardInterrupt:
        return True
    return False


def _warm_up(controller, model: pin.Model) -> None:
    """One call of a library law before the robot starts, so that its kernel is loaded now.

    Not in the first periods; a law of your own is not called (it may keep state).
    """
    if isinstance(controller, Controller) and controller.model.nq == model.nq:
        q, zero = pin.neutral(model), np.zeros(model.nv)
        with contextlib.suppress(NftsmcError):
            controller.compute(q, zero, q, zero, zero)


def _model_of(robot, controller, model) -> pin.Model:
    for candidate in (model, getattr(controller, "model", None), getattr(robot, "model", None)):
        if isinstance(candidate, pin.Model):
            return candidate
    raise InvalidInputError("control_loop needs the robot's Pinocchio model: give model=, or "
                            "a controller or robot with a model")


def _to_model(values, order) -> np.ndarray:
    """A robot-ordered vector in the model's order."""
    values = np.asarray(values, dtype=float)
    if order is None:
        return values
    out = np.empty_like(values)
    out[order] = values
    return out


class _Loop:
    """One run on a robot: its log, its timing, its stop."""

    def __init__(self, setup: RunSetup, robot, order, guard: Guard, stop, spin: float,
                 ctrl_c: _CtrlC | None = None):
        self.setup, self.robot, self.order, self.guard = setup, robot, order, guard
        self.stop_command, self.spin = stop, spin
        self.ctrl_c = _CtrlC() if ctrl_c is None else ctrl_c  # (not installed: never pressed)
        n = setup.steps
        self.recording = setup.recording()
        for array in (self.recording.log, self.recording.q_ref, self.recording.v_ref):
            array.fill(0.0)  # its pages touched now, not at the first write of the run
        self.times, self.latency, self.sending, self.wake_late, self.arrival_late = (
            np.full(n, 0.0) for _ in range(5))
        self.rows = self.overruns = self.skipped = self.stale_reads = 0
        self.s_row = setup.sliding_row()
        self.data = setup.model.createData()
        self.q, self.v = setup.q0.copy(), setup.v0.copy()
        self.check = self.reason = None
        self.stop_time = 0.0
        self.interrupted = False
        self.origin = self.window = math.inf  # T_0, and the window's least arrival - t
        self._refs = (0, 0, None)  # the chunk of references held: first, stop, arrays
        self._guess = time.perf_counter()  # T_0 until a state has come after a torque
        self.read_waits = bool(getattr(robot, "read_waits", False))
        self.compensates_gravity = bool(getattr(robot, "compensates_gravity", False))
        self.replaced = 0  # non-finite torques replaced (finite at warn or off)

    # -- the loop ---------------------------------------------------------------------------
    def drive(self, first):
        """:meth:`go`, then the stop or zero torque: the exception to raise again, or None.

        Ctrl-C is armed for the periods only (a Ctrl-C noted before them acts at once).
        """
        try:  # (disarmed inside: a Ctrl-C that lands as it disarms is caught below)
            self._armed_go(first)
        except KeyboardInterrupt:  # (disarmed: a second Ctrl-C here is only noted)
            self.interrupted = True
            self.halt("interrupt", "interrupted (Ctrl-C)")
        except BaseException as exc:  # the controller's, a progress callback's, ours
            if self.check is None:
                self.halt("error", f"the run failed: {type(exc).__name__}: {exc}")
            return exc
        else:
            if self.check is None:  # a normal end: zero torque before close()
                self.final_zero()
        return None

    def _armed_go(self, first) -> None:
        """:meth:`go` with Ctrl-C armed (disarmed however it ends)."""
        self.ctrl_c.arm()
        try:
            self.go(first)
        finally:
            self.ctrl_c.armed = False

    def go(self, first) -> None:
        """Run until the duration is done or a check stops the run."""
        setup, dt, guard = self.setup, self.setup.dt, self.guard
        stale_periods, t_first = guard.safety.stale_periods, first.t
        self.t_first = float(t_first)
        state, arrived, t_prev, stale, in_a_row = first, time.perf_counter(), None, 0, 0
        end = setup.duration + LATE_END  # after the first torque, whatever the checks' levels
        ctrl_c = self.ctrl_c
        while self.rows < setup.steps:
            if ctrl_c.pressed:  # its KeyboardInterrupt lost (a callback that ignores errors)
                ctrl_c.fire()
            if t_prev is not None:
                state, arrived = self._next(t_prev + dt * (1 + stale))
                if state is None:
                    return
                if arrived > self._guess + end:  # (_guess: when the first torque left)
                    return self.halt("stale", f"the robot stopped answering: its time "
                                     f"({t_prev:.4g} s) did not reach the run's end within "
                                     f"{LATE_END:g} s of it", takes_torques=True)
            t = float(state.t) - t_first
            if round(t / dt) >= setup.steps:  # the duration is done
                return
            if t_prev is not None and not t > t_prev + 0.5 * dt:  # no newer state
                stale += 1
                self.stale_reads += 1
                if stale >= stale_periods and guard.level("stale") != "off":
                    reason = guard.violated("stale", f"the robot stopped answering: its time "
                                            f"has not advanced for {stale} periods "
                                            f"({stale * dt * 1e3:.3g} ms)")
                    if reason:
                        return self.halt("stale", reason, takes_torques=True)
                continue
            if t_prev is not None and t > t_prev + 1.5 * dt:
                self.skipped += round((t - t_prev) / dt) - 1
            stale = 0
            if self.rows:
                self._arrived(arrived, t)
            late = self._period(state, t, arrived)
            if late is None:
                return
            in_a_row = in_a_row + 1 if late else 0
            if in_a_row >= guard.safety.overrun_periods and guard.level("overrun") != "off":
                reason = guard.violated("overrun", f"{in_a_row} torques in a row were sent "
                                        f"after their deadline (period {dt * 1e3:.3g} ms)")
                if reason:
                    return self.halt("overrun", reason)
            t_prev = t

    def _next(self, t_expected: float):
        """(the next state, its arrival), after sleeping until it is due; None if stopped.

        An adapter whose ``read()`` does not wait is polled from ``spin`` before the state
        is due until its time passes ``t_expected − dt/2`` (at most one period after the
        instant due): the arrival is the first read showing the new time.
        """
        try:
            if self.read_waits:
                return self.robot.read(), time.perf_counter()
            origin = self.origin if math.isfinite(self.origin) else self._guess
            due = origin + t_expected - self.spin
            woke = sleep_until(due, 0.0)
            if self.rows < len(self.wake_late):
                self.wake_late[self.rows] = woke - due
            newer, give_up = t_expected - 0.5 * self.setup.dt, due + self.spin + self.setup.dt
            while True:
                state = self.robot.read()
                arrived = time.perf_counter()
                if float(state.t) - self.t_first >= newer or arrived > give_up:
                    return state, arrived
        except Exception as exc:  # any adapter's error: the robot stopped answering
            self.halt("stale", f"the robot stopped answering: {type(exc).__name__}: {exc}",
                      takes_torques=not isinstance(exc, RobotError))
            return None, 0.0

    def _arrived(self, arrived: float, t: float) -> None:
        """Update T_0 with a fresh state (least arrival − t, per window)."""
        offset = arrived - t
        self.window = min(self.window, offset)
        self.origin = min(self.origin, offset)
        if self.rows % WINDOW == 0:
            self.origin, self.window = self.window, math.inf
        self.arrival_late[self.rows] = arrived - (self.origin + t)

    def _period(self, state, t: float, arrived: float):
        """Check, compute, send and log one state; whether it was late (None: stopped)."""
        setup, guard, order, i = self.setup, self.guard, self.order, self.rows
        q, v = _to_model(state.q, order), _to_model(state.v, order)
        self.q, self.v, self.stop_time = q, v, t
        reason = guard.state(q, v)
        if reason:
            return self.halt(guard.last, reason)
        k = min(round(t / setup.dt), setup.steps - 1)
        q_ref, v_ref, a_ref = self._references(k)
        try:
            tau = np.asarray(setup.controller.compute(q, v, q_ref, v_ref, a_ref), dtype=float)
        except NumericalError:  # a law's overflow: its torque is not finite
            tau = np.full(setup.nv, np.nan)
        except Exception as exc:
            self.halt("controller", f"the controller failed: {type(exc).__name__}: {exc}")
            raise
        if not guard.within(tau):  # the common case, finite and inside: one compiled call
            tau, reason = guard.torque(tau)
            if reason:
                return self.halt(guard.last, reason)
            if not np.isfinite(tau).all():  # finite at warn or off: never sent as it is
                tau = self._replacement(q, v)
        computed = time.perf_counter()
        try:
            self._send(tau, q)
        except Exception as exc:  # any adapter's error: the robot stopped answering
            return self.halt("stale", f"the robot stopped answering: {type(exc).__name__}: "
                             f"{exc}", takes_torques=False)
        sent = time.perf_counter()
        if i == 0:
            self._guess = sent - t
        self.sending[i] = sent - computed
        self._log(i, t, q, v, tau, q_ref, v_ref, computed - arrived)
        late = i > 0 and sent > self.origin + t + setup.dt
        self.overruns += late
        return late

    def _references(self, k: int):
        first, stop, arrays = self._refs
        if not first <= k < stop:
            first = (k // self.setup.chunk) * self.setup.chunk
            stop = min(self.setup.steps, first + self.setup.chunk)
            arrays = self.setup.references(first, stop)
            self._refs = (first, stop, arrays)
        j = k - first
        return arrays[0][j], arrays[1][j], arrays[2][j]

    def _log(self, i, t, q, v, tau, q_ref, v_ref, latency) -> None:
        setup = self.setup
        np.concatenate((q, v, tau, self.s_row), out=self.recording.log[i])
        self.recording.q_ref[i], self.recording.v_ref[i] = q_ref, v_ref
        self.times[i], self.latency[i] = t, latency
        self.rows = i + 1
        if setup.progress is not None and i % setup.report_every == 0:
            setup.progress(i, setup.steps)

    # -- the stop ---------------------------------------------------------------------------
    def _send(self, tau, q) -> None:
        """Send the model-ordered τ (τ − G(q) to a robot that compensates gravity itself)."""
        if self.compensates_gravity:
            tau = tau - gravity(self.setup.model, self.data, q)
        self.robot.send(tau if self.order is None else tau[self.order])

    def _replacement(self, q, v) -> np.ndarray:
        """What is sent instead of a non-finite τ: the safe command, or zero if not finite."""
        self.replaced += 1
        with contextlib.suppress(Exception):
            tau = self._safe(q, v)
            if np.isfinite(tau).all():
                return tau
        return np.zeros(self.setup.nv)

    def _safe(self, q, v) -> np.ndarray:
        """The stop's command at (q, v), clipped to the effort limits."""
        tau = np.asarray(self.stop_command.torque(self.setup.model, self.data, q, v),
                         dtype=float)
        limit = self.guard.effort
        return tau if limit is None else np.clip(tau, -limit, limit)

    def halt(self, check: str, reason: str, takes_torques: bool = True) -> None:
        """Stop safely: the safe command for its duration, then zero torque (see :mod:`.safety`).

        ``takes_torques``: whether the robot still takes torques (False: its ``send``
        failed: zero torque only). A ``stale`` stop sends the gravity compensation of the
        last q (v = 0, no reads); the others the safe command, reading each state.
        """
        self.check = check
        self.reason = f"safety stop at t = {self.stop_time:.4g} s: {reason}"
        # a robot gone, or a (second) Ctrl-C: straight to zero torque (disarmed inside the
        # block: a Ctrl-C that lands as it disarms is caught here too)
        with contextlib.suppress(Exception, KeyboardInterrupt):
            self._armed_brake(check, takes_torques)
        self.final_zero()

    def _armed_brake(self, check: str, takes_torques: bool) -> None:
        """:meth:`_brake` if the robot takes torques and q, v are finite, Ctrl-C armed.

        A Ctrl-C ends the braking; from its end on, one is only noted.
        """
        self.ctrl_c.armed = True
        try:
            finite = np.isfinite(self.q).all() and np.isfinite(self.v).all()
            if takes_torques and finite:
                self._brake(reads=check != "stale")
        finally:
            self.ctrl_c.armed = False

    def final_zero(self) -> None:
        """Zero torque (the adapter's), SIGINT held back; sent again once if it failed.

        A Ctrl-C or an error of the send itself: once more (zero twice is harmless).
        """
        zero = np.zeros(self.setup.nv)
        for _ in range(2):
            try:
                with sigint_blocked():
                    self.robot.send(zero)
                return
            except KeyboardInterrupt:
                self.interrupted = True
            except Exception:  # a robot gone: once more, then give up
                continue

    def _brake(self, reads: bool) -> None:
        """The safe command for the stop's duration, then back (ends early if not finite).

        With ``reads``, one per state read; else the last q's at rest (v = 0), one per period.
        """
        q, v, dt = self.q, self.v if reads else np.zeros(self.setup.nv), self.setup.dt
        end = time.perf_counter() + self.stop_command.duration
        while time.perf_counter() < end:
            tau = self._safe(q, v)
            if not np.isfinite(tau).all():
                return
            self._send(tau, q)
            sleep_until(time.perf_counter() + (0.5 if reads else 1.0) * dt, self.spin)
            if reads:
                state = self.robot.read()
                q, v = _to_model(state.q, self.order), _to_model(state.v, self.order)
                if not (np.isfinite(q).all() and np.isfinite(v).all()):
                    return

    # -- the log ----------------------------------------------------------------------------
    def result(self) -> Result:
        """The run's Result: the rows run, the robot's times, the timing and the stop."""
        setup, n, dt = self.setup, self.rows, self.setup.dt
        latency = self.latency[:n]
        describe = getattr(self.robot, "describe", None)
        timing = {
            "period_us": dt * 1e6, "periods": n, "latency": percentiles(latency),
            "latency_histogram": histogram(latency), "send": percentiles(self.sending[:n]),
            "share_of_period_p99": (None if not n else
                                    round(float(np.percentile(latency, 99)) / dt, 4)),
            "wake_late": None if self.read_waits else percentiles(self.wake_late[1:n]),
            "arrival_late": percentiles(self.arrival_late[1:n]),
            "deadline_misses": int(self.overruns), "skipped_states": int(self.skipped),
            "stale_reads": int(self.stale_reads),
            "robot_misses": getattr(self.robot, "misses", None),
            "replaced_torques": int(self.replaced),
        }
        stop = None if self.reason is None else {"check": self.check, "time": self.stop_time,
                                                 "reason": self.reason}
        setup.extra_settings = {
            "plant_engine": "robot", "loop": "control_loop", "rate": 1.0 / dt,
            "robot": describe() if callable(describe) else {"kind": type(self.robot).__name__},
            "timing": timing, "stop": stop,
            "safety": {"levels": self.guard.safety.to_dict(), "counts": self.guard.counts}}
        result = setup.result(self.recording, n, self.q, self.v)
        result.t = self.times[:n].copy()
        return result
