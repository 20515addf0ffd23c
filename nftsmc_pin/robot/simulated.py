"""A simulated robot behind the robot interface: a plant stepped in its own process.

:class:`SimulatedRobot` runs a plant (a Pinocchio model stepped by our RK4, or a
:class:`~nftsmc_pin.mujoco.plant.MujocoPlant`) in a child process started by the library's
one policy (:func:`nftsmc_pin.processes.start_method`), and behaves like a torque-controlled
arm on a network:

* **Its own time.** The child runs :func:`~nftsmc_pin.sim.loop.simulate` itself (the same
  plant loop, friction, substeps and checks as any run), with, as its "controller", the
  exchange with the parent: at each period k it publishes the state (t_k = k dt, q_k, v_k)
  at the wall-clock instant T_0 + k dt, waits for the torque answering it until
  T_0 + (k + 1) dt, and holds τ over [t_k, t_{k+1}). Its clock starts at the first torque
  (like an arm whose brakes release at the first command); until then it holds still.
* **Missed periods.** When no torque for state k has arrived by its deadline, the robot
  holds the last torque it received and counts a miss (:attr:`SimulatedRobot.misses`).
* **Shared memory.** State and torque travel through one ``multiprocessing.shared_memory``
  segment, each under a sequence counter (a seqlock: odd while written; a reader retries on
  a change), so neither side ever waits on a lock the other could die holding; a pipe
  wakes the child when a torque is sent (no spinning on its side), another wakes
  :meth:`~SimulatedRobot.read` when a state is published. The pipes carry bare wake-up bytes,
  never framed messages, and both ends are non-blocking: a read that Ctrl-C interrupts
  part-way loses only wake-ups (the state and torque are in the segment), never leaves a
  message half read for the next read to wait on. Each writer keeps its
  counter locally and writes absolute values, so a write interrupted half-way (Ctrl-C, an
  exception) leaves the counter odd only until the next write, which repairs it. The
  protocol relies on the CPU keeping loads and stores in order, as x86 (TSO) does; on
  weakly ordered CPUs (ARM, POWER) nothing here orders them, a torn state or torque can
  be read, and this simulated robot is not fit for use there.
* **Faults** for tests (:class:`Faults`): a robot that stalls (alive, its time stopped), a
  robot that dies (its process killed), states published late; sensor noise is the run
  core's :class:`~nftsmc_pin.sim.disturbance.MeasurementNoise` (``noise=``).
* **Nothing left behind.** :meth:`SimulatedRobot.close` (also on ``with`` exit and at
  garbage collection) stops the child (asked, then terminated, then killed) and unlinks the
  segment; the child exits by itself when the parent dies (its pipe closes).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import secrets
import signal
import time
import warnings
from dataclasses import dataclass
from multiprocessing import shared_memory

import numpy as np
import pinocchio as pin

from ..checks import positive_number
from ..exceptions import InvalidInputError, NftsmcError, RobotError, SimulationDivergedError
from ..model.dynamics import dof_names
from ..processes import start_method
from ..sim.loop import simulate
from ..sim.setup import RunSetup
from .clock import sleep_until
from .protocol import RobotState

# The int64 slots of the segment's header.
STATE_SEQ, STATE_K, TORQUE_SEQ, TORQUE_TAG, MISSES, CLOSE, STATUS, APPLIED = range(8)
HEADER = 8
# STATUS values.
STARTING, RUNNING, ENDED, FAULTED = 0, 1, 2, 3
#: The prefix of the segments' names (``/dev/shm/nftsmc_robot_<pid>_<random>`` on Linux).
PREFIX = "nftsmc_robot_"


@dataclass(frozen=True)
class Faults:
    """Faults a :class:`SimulatedRobot` injects, at times of its own clock [s].

    Attributes:
        stall_at: from this time on the robot publishes nothing (its process alive); its
            state 0 is always published.
        die_at: at this time its process kills itself (SIGKILL: no goodbye); at the
            earliest once its clock runs (the first torque).
        late_every: every n-th state (n >= 1) is published ``late_by`` after its instant
            (0: none).
        late_by: the delay of those states [s].
    """

    stall_at: float | None = None
    die_at: float | None = None
    late_every: int = 0
    late_by: float = 0.0


class _Closed(NftsmcError):
    """The parent asked the child to stop (or is gone): ends the child's run."""


class Exchange:
    """The shared segment's two views: int64 counters and float64 t | q | v | τ."""

    def __init__(self, buffer, nq: int, nv: int):
        self.ints = np.ndarray((HEADER,), np.int64, buffer)
        self.floats = np.ndarray((1 + nq + 2 * nv,), np.float64, buffer, offset=8 * HEADER)
        self.nq, self.nv = nq, nv
        self.state = self.floats[:1 + nq + nv]
        self.tau = self.floats[1 + nq + nv:]
        self._state_seq = self._torque_seq = 0  # the last counter each writer completed

    @staticmethod
    def size(nq: int, nv: int) -> int:
        """Bytes of the segment."""
        return 8 * (HEADER + 1 + nq + 2 * nv)

    def publish(self, k: int, t: float, q, v) -> None:
        """Write state k (the child)."""
        ints, nq, seq = self.ints, self.nq, self._state_seq
        ints[STATE_SEQ] = seq + 1  # odd: being written
        self.state[0] = t
        self.state[1:1 + nq] = q
        self.state[1 + nq:] = v
        ints[STATE_K] = k
        ints[STATE_SEQ] = self._state_seq = seq + 2

    def read_state(self):
        """(k, a copy of t | q | v), or None while it is being written (the parent)."""
        ints = self.ints
        before = int(ints[STATE_SEQ])
        if before & 1:
            return None
        k, values = int(ints[STATE_K]), self.state.copy()
        return (k, values) if int(ints[STATE_SEQ]) == before else None

    def write_torque(self, tag: int, tau) -> None:
        """Write the torque answering state ``tag`` (the parent)."""
        ints, seq = self.ints, self._torque_seq
        ints[TORQUE_SEQ] = seq + 1  # odd: being written
        self.tau[:] = tau
        ints[TORQUE_TAG] = tag
        ints[TORQUE_SEQ] = self._torque_seq = seq + 2

    def read_torque(self):
        """(tag, a copy of τ), or None while it is being written (the child)."""
        ints = self.ints
        before = int(ints[TORQUE_SEQ])
        if before & 1 or before == 0:
            return None
        tag, tau = int(ints[TORQUE_TAG]), self.tau.copy()
        return (tag, tau) if int(ints[TORQUE_SEQ]) == before else None


class SimulatedRobot:
    """A plant in its own process, paced to the wall clock, behind the robot interface.

    Its :meth:`read` waits for the next state (``read_waits``: the loop need not sleep
    before it).

    Args:
        plant: a Pinocchio model (our RK4 steps it) or a
            :class:`~nftsmc_pin.mujoco.plant.MujocoPlant`.
        rate: its control rate [Hz]: one state every 1 / rate seconds.
        q0, v0: its initial state (default: the neutral configuration, at rest).
        disturbance, friction, noise, joint_dynamics, substeps: as
            :func:`~nftsmc_pin.sim.loop.simulate`'s, for the plant (``noise``: the sensors').
        faults: :class:`Faults` to inject (default none).
        max_duration: the longest the robot runs [s] before it stops by itself.
        start_timeout: how long :meth:`start` waits for the child's first state [s].

    Attributes:
        joint_names: the plant's joints (its URDF's names), in its order.
        model: the plant's Pinocchio model.
        misses: periods whose torque did not arrive in time (the last torque held), counted
            by the robot; ``periods``: the periods it ran; both kept after :meth:`close`.
        process: the child process while it runs (``process.pid``).

    Raises:
        InvalidInputError: as :func:`~nftsmc_pin.sim.loop.simulate` for the plant and its
            state, a rate that is not a positive number.
    """

    read_waits = True

    def __init__(self, plant, rate: float = 1000.0, *, q0=None, v0=None, disturbance=None,
                 friction=None, noise=None, joint_dynamics=None, substeps=None,
                 faults: Faults | None = None, max_duration: float = 3600.0,
                 start_timeout: float = 30.0):
        self.rate = positive_number("SimulatedRobot", "rate", rate, "Hz")
        self.dt = 1.0 / self.rate
        self.max_duration = positive_number("SimulatedRobot", "max_duration", max_duration, "s")
        self.start_timeout = positive_number("SimulatedRobot", "start_timeout", start_timeout,
                                             "s")
        self.faults = faults if faults is not None else Faults()
        if not isinstance(self.faults, Faults):
            raise InvalidInputError(f"SimulatedRobot: faults must be a Faults; got "
                                    f"{type(faults).__name__}")
        self.plant = plant
        model = plant if isinstance(plant, pin.Model) else getattr(plant, "model", None)
        if not isinstance(model, pin.Model):
            raise InvalidInputError(f"SimulatedRobot: plant must be a pinocchio.Model or a "
                                    f"MujocoPlant; got {type(plant).__name__}")
        q0 = pin.neutral(model) if q0 is None else q0
        v0 = np.zeros(model.nv) if v0 is None else v0
        options = {"disturbance": disturbance, "friction": friction, "noise": noise,
                   "joint_dynamics": joint_dynamics, "substeps": substeps}
        # Checked here, warnings said here, once (the child's run is silent):
        setup = RunSetup(plant, None, None, q0, v0, self.dt, self.dt, **options)
        self.q0, self.v0, self.options = setup.q0, setup.v0, options
        self.model, self.engine = setup.model, setup.engine or "pinocchio"
        self.joint_names = dof_names(self.model)
        self.misses = self.periods = 0
        self.process = None
        self._memory = self._exchange = self._wake = self._told = None
        self._last = None  # the last state read: (k, t | q | v)
        self._closed = False

    def describe(self) -> dict:
        """What the settings of a run record of this robot."""
        return {"kind": "simulated", "plant": self.model.name, "engine": self.engine,
                "rate": self.rate, "faults": repr(self.faults),
                "noise": repr(self.options["noise"]),
                "disturbance": repr(self.options["disturbance"])}

    # -- the interface ----------------------------------------------------------------------
    def start(self) -> None:
        """Start the child process; return when it has published its first state.

        Raises:
            RobotError: started twice, or the child did not answer within
                ``start_timeout`` (or ended first).
        """
        if self.process is not None or self._closed:
            raise RobotError("SimulatedRobot.start: a robot starts once (make a new one)")
        try:
            self._launch()
            self._wait_first_state()
        except BaseException:
            with contextlib.suppress(Exception):  # the first error is the one said
                self.close()
            raise

    def _launch(self) -> None:
        """The segment, the pipes and the child process, started."""
        nq, nv = self.model.nq, self.model.nv
        name = f"{PREFIX}{os.getpid()}_{secrets.token_hex(4)}"
        context = multiprocessing.get_context(start_method())
        self._memory = shared_memory.SharedMemory(name=name, create=True,
                                                  size=Exchange.size(nq, nv))
        self._exchange = Exchange(self._memory.buf, nq, nv)
        self._exchange.ints[:] = 0
        reader, self._wake = context.Pipe(duplex=False)  # torque sent: wakes the child
        self._told, teller = context.Pipe(duplex=False)  # state published: wakes read()
        try:
            for end in (self._wake, teller, self._told, reader):
                os.set_blocking(end.fileno(), False)  # never waits: a full pipe, an empty one
            self.process = context.Process(
                target=serve, name="nftsmc-simulated-robot", daemon=True,
                args=(self.plant, name, (reader, teller), (self._wake, self._told), self.q0,
                      self.v0, self.dt, self.options, self.faults, self.max_duration))
            self.process.start()
        finally:
            reader.close()  # the child's ends: the child holds its own copies
            teller.close()

    def _wait_first_state(self) -> None:
        give_up = time.perf_counter() + self.start_timeout
        while int(self._exchange.ints[STATUS]) == STARTING:
            if not self.process.is_alive():
                raise RobotError(f"the simulated robot's process ended before its first state "
                                 f"(exit code {self.process.exitcode})")
            if time.perf_counter() > give_up:
                raise RobotError(f"the simulated robot published no state within "
                                 f"{self.start_timeout:g} s")
            time.sleep(1e-3)

    def read(self, wait: float | None = None) -> RobotState:
        """The newest state; waits up to ``wait`` (default one period) for a newer one.

        Returns the same state again when none came (its time then does not advance).

        Raises:
            RobotError: the robot was not started or is closed, its process ended, or its
                plant faulted (diverged).
        """
        exchange = self._exchange
        if exchange is None:
            raise RobotError("SimulatedRobot.read: start() the robot first")
        last, told = self._last, self._told
        give_up = time.perf_counter() + (self.dt if wait is None else wait)
        while True:
            state = exchange.read_state()
            if state is not None and (last is None or state[0] > last[0]):
                break
            remaining = give_up - time.perf_counter()
            if remaining <= 0:
                self._check_alive()
                state = last if state is None else state
                if state is not None:
                    break
                remaining = 1e-4
            with contextlib.suppress(OSError):  # a child gone: _check_alive says
                if told.poll(remaining):
                    _drained(told)
        self._last = state
        values, nq = state[1], self.model.nq
        return RobotState(float(values[0]), values[1:1 + nq], values[1 + nq:])

    def _check_alive(self) -> None:
        status = int(self._exchange.ints[STATUS])
        if status == FAULTED:
            raise RobotError("the simulated robot faulted: its plant diverged (a torque it "
                             "could not take)")
        if not self.process.is_alive():
            raise RobotError(f"its process ended (exit code {self.process.exitcode})")

    def send(self, tau) -> None:
        """The torque [N m] for the state last read (the child is woken).

        Raises:
            RobotError: not started, or closed.
        """
        if self._exchange is None:
            raise RobotError("SimulatedRobot.send: start() the robot first")
        self._exchange.write_torque(-1 if self._last is None else self._last[0], tau)
        _nudge(self._wake, b"\x01")  # (a child woken already, or gone: read() says so)

    def close(self) -> None:
        """Stop the child (asked, terminated, killed) and unlink the segment; idempotent.

        Every step runs even when one fails (the segment is unlinked last, in a ``finally``).
        """
        self._closed = True
        process, exchange, self.process = self.process, self._exchange, None
        try:
            if exchange is not None:
                exchange.ints[CLOSE] = 1
                with contextlib.suppress(OSError, AttributeError):
                    _nudge(self._wake, b"\x00")
            if process is not None and process.pid is not None:  # (a process not started)
                _stop(process)
        finally:
            self._release(exchange)

    def _release(self, exchange) -> None:
        """The counters kept, the pipes closed, the segment unlinked and closed."""
        try:
            if exchange is not None and exchange.ints is not None:
                self.misses = int(exchange.ints[MISSES])
                self.periods = int(exchange.ints[STATE_K])
                self._exchange = exchange.ints = exchange.floats = None
                exchange.state = exchange.tau = None
            for end in (self._wake, self._told):
                if end is not None:
                    with contextlib.suppress(OSError):
                        end.close()
            self._wake = self._told = None
        finally:
            if self._memory is not None:
                memory, self._memory = self._memory, None
                with contextlib.suppress(FileNotFoundError):
                    memory.unlink()
                with contextlib.suppress(BufferError):  # a view still held: freed with it
                    memory.close()

    def __enter__(self) -> SimulatedRobot:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # at interpreter exit, contextlib may be gone
            return


def _nudge(end, byte: bytes) -> None:
    """Write one wake-up byte on the pipe ``end``; nothing when it is full or its reader gone.

    One ``os.write`` of one byte: it is written whole or not at all (a signal cannot split it).
    """
    with contextlib.suppress(BlockingIOError, BrokenPipeError):
        os.write(end.fileno(), byte)


def _drained(end) -> bool:
    """Empty the non-blocking pipe ``end`` of its wake-up bytes; False at its end (writer gone).

    Raw reads, no messages: a read interrupted (Ctrl-C) between two of them leaves nothing
    half read, and an empty pipe never blocks.
    """
    while True:
        try:
            chunk = os.read(end.fileno(), 65536)
        except BlockingIOError:  # empty: all read
            return True
        if not chunk:
            return False
        if len(chunk) < 65536:
            return True


def _stop(process, patience: float = 2.0) -> None:
    """Join ``process``; terminate it, then kill it, when it does not end in time."""
    process.join(patience)
    if process.is_alive():
        process.terminate()
        process.join(patience)
    if process.is_alive():
        process.kill()
        process.join()


# -- the child ------------------------------------------------------------------------------

class RobotSide:
    """The child's "controller" of :func:`simulate`: the exchange with the parent per period."""

    def __init__(self, exchange: Exchange, pipes, dt: float, faults: Faults):
        self.exchange, self.dt, self.faults = exchange, dt, faults
        self.reader, self.teller = pipes  # torques come / states go
        self.k, self.t0 = 0, None
        self.held = np.zeros(exchange.nv)

    def compute(self, q, v, q_ref, v_ref, a_ref):
        """Publish state k at its instant; the torque answering it, or the last one held."""
        k, dt, faults, exchange = self.k, self.dt, self.faults, self.exchange
        t = k * dt
        if exchange.ints[CLOSE]:
            raise _Closed("asked to close")
        if self.t0 is not None:  # faults act once the clock runs
            if faults.die_at is not None and t >= faults.die_at:
                os.kill(os.getpid(), signal.SIGKILL)
            if faults.stall_at is not None and t >= faults.stall_at:
                self._stall()
            late = faults.late_every and (k + 1) % faults.late_every == 0
            sleep_until(self.t0 + t + (faults.late_by if late else 0.0), spin=5e-5)
        exchange.publish(k, t, q, v)
        exchange.ints[STATUS] = RUNNING
        _nudge(self.teller, b"\x01")  # read() wakes
        if self.t0 is None:  # the clock starts at the first torque
            self._wait(None)
            self.t0 = time.perf_counter()
        else:
            self._wait(self.t0 + t + dt)
        self.k = k + 1
        return self.held

    def _wait(self, deadline: float | None) -> None:
        """Until the torque for this state comes (kept in ``held``) or ``deadline`` passes."""
        exchange, k = self.exchange, self.k
        while True:
            torque = exchange.read_torque()
            if torque is not None:
                self.held = torque[1]
                if torque[0] == k or deadline is None:  # (any first torque starts it)
                    exchange.ints[APPLIED] += 1
                    return
            remaining = 0.05 if deadline is None else deadline - time.perf_counter()
            if remaining <= 0:
                exchange.ints[MISSES] += 1
                return
            self._sleep(remaining)

    def _sleep(self, timeout: float) -> None:
        """Wait on the pipe up to ``timeout`` [s]; raise _Closed when asked or orphaned."""
        reader = self.reader
        try:
            if reader.poll(timeout) and not _drained(reader):
                raise _Closed("the parent is gone")
        except (EOFError, OSError):
            raise _Closed("the parent is gone") from None
        if self.exchange.ints[CLOSE]:
            raise _Closed("asked to close")

    def _stall(self) -> None:
        while True:  # alive, publishing nothing, until asked to close
            self._sleep(0.05)


def serve(plant, name: str, pipes, parent_ends, q0, v0, dt: float, options: dict,
          faults: Faults, max_duration: float) -> None:
    """The child process: :func:`simulate` with :class:`RobotSide` as its controller.

    ``parent_ends``: the parent's ends of the two pipes, closed here (a forked child holds
    copies), so that the torque pipe ends when the parent does.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the robot on Ctrl-C
    for end in parent_ends:
        end.close()
    for end in pipes:  # (a spawned child's copies: made non-blocking as the parent's)
        os.set_blocking(end.fileno(), False)
    memory = shared_memory.SharedMemory(name=name)
    model = getattr(plant, "model", plant)
    exchange = Exchange(memory.buf, model.nq, model.nv)
    side = RobotSide(exchange, pipes, dt, faults)
    steps = max(1, round(max_duration / dt))
    status = ENDED
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # said by the parent when it checked the plant
            # One period first, unanswered: the plant's compiled steps are loaded before
            # the clock runs, not in its first periods.
            simulate(plant, None, None, q0, v0, dt, dt, **options)
            simulate(plant, side, None, q0, v0, steps * dt, dt, record_every=steps, **options)
    except _Closed:
        pass
    except SimulationDivergedError:
        status = FAULTED
    finally:
        exchange.ints[STATUS] = status
        exchange.ints = exchange.floats = exchange.state = exchange.tau = None
        side.exchange = None
        with contextlib.suppress(BufferError):
            memory.close()
